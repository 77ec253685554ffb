/* `mpirun -n N veinmorph sweep` and `... design`: a sweep's cases, or an inverse design's
 * starts, over MPI ranks (built with -Dmpi). The sweep first; the design at the end reuses
 * its messages and its polling (see "design" below).
 *
 * Rank 0 owns the result file: it prepares it as every sweep does (vm_sweep_run_driven),
 * then hands out cases one at a time to whichever worker thread asks (dynamic balancing:
 * cases differ ten-fold in cost), and replays what the workers send into the HDF5 sink. A
 * worker runs a case exactly as a single-process sweep does, into a forwarding sink that
 * serialises each sink call (begin case, output time, summary, end case) into one message
 * to rank 0. So the file is the one a single-process sweep writes, and only rank 0 touches
 * it: no parallel HDF5, no file locking across nodes, and a killed job leaves a file that
 * one process wrote and flushed after every finished case, which --resume takes as it is.
 *
 * Rank 0 also computes cases (a design: starts) in -j threads beside its coordinating
 * thread (unless VEINMORPH_MPI_RANK0=coordinate): on a 2-core machine a coordinator alone
 * would leave a core idle. Every wait polls (MPI_Iprobe, then a 0.5 ms sleep) so that a
 * waiting rank yields its core; Open MPI's blocking calls spin.
 *
 * Threads: the world is started with MPI_THREAD_SERIALIZED; on rank 0 only the main thread
 * calls MPI, on a worker every MPI call is inside the critical section vm_mpi. */
#include <limits.h>
#include <mpi.h>
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cli/cli.h"
#include "model/clock.h"
#include "inverse/search_driver.h"
#include "pipeline/sweep_internal.h"
#include "veinmorph/inverse_run.h"

enum {
    TAG_REQUEST = 1,    /* worker -> 0: [slot] a thread's first request for a case */
    TAG_SINK = 2,       /* worker -> 0: [kind, case, ...] one sink call */
    TAG_DONE = 3,       /* worker -> 0: [slot, case, status, message, summary], and a request */
    TAG_TRIAL = 4,      /* design, worker -> 0: one finished evaluation */
    TAG_START = 5,      /* design, worker -> 0: [slot, a start's result], and a request */
    TAG_HALT = 6,       /* design, 0 -> worker: the search is stopping (budget, time, log) */
    TAG_ASSIGN = 16     /* 0 -> worker, + slot: [case], -1 when there is none left */
};
enum { SINK_BEGIN = 1, SINK_TIME, SINK_SUMMARY, SINK_END };

static int mpi_active, mpi_rank, mpi_size;
static int unreleased; /* rank 0: worker threads still waiting for an answer */

int vm_cli_mpi_size(void)
{
    return mpi_active ? mpi_size : 0;
}

int vm_cli_mpi_rank(void)
{
    return mpi_active ? mpi_rank : 0;
}

int vm_cli_mpi_start(int *argc, char ***argv)
{
    /* Only when mpirun (or srun with PMIx) started us: a plain `veinmorph` stays a plain
     * process, with no singleton MPI runtime behind it. */
    if (!getenv("OMPI_COMM_WORLD_SIZE") && !getenv("PMIX_RANK") && !getenv("PMI_RANK"))
        return 0;
    int provided = 0;
    if (MPI_Init_thread(argc, argv, MPI_THREAD_SERIALIZED, &provided) != MPI_SUCCESS) {
        fprintf(stderr, "veinmorph: MPI_Init_thread failed\n");
        return -1;
    }
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    MPI_Comm_rank(MPI_COMM_WORLD, &mpi_rank);
    MPI_Comm_size(MPI_COMM_WORLD, &mpi_size);
    mpi_active = 1;
    if (provided < MPI_THREAD_SERIALIZED) {
        fprintf(stderr, "veinmorph: this MPI gives thread level %d, sweeps need "
                "MPI_THREAD_SERIALIZED\n", provided);
        return -1;
    }
    return 1;
}

int vm_cli_mpi_end(int code)
{
    if (!mpi_active)
        return code;
    if (mpi_rank != 0 && code != VM_EXIT_OK) {
        /* A worker that cannot go on (its input did not load, MPI failed): rank 0 would
         * wait for it. */
        MPI_Abort(MPI_COMM_WORLD, code);
    }
    if (unreleased > 0) {
        /* Rank 0 stopped with worker threads it could not reach (stopped, or one died):
         * the file is closed; finalising would wait for them. */
        fprintf(stderr, "veinmorph: %d worker thread%s did not report back; ending the MPI "
                "job\n", unreleased, unreleased > 1 ? "s" : "");
        MPI_Abort(MPI_COMM_WORLD, code ? code : VM_EXIT_FAILED);
    }
    /* Every rank waits here for the others without spinning (a worker that is done must not
     * take a core from rank 0, which may still be writing or running the best layout),
     * then finalises. */
    MPI_Request req;
    if (MPI_Ibarrier(MPI_COMM_WORLD, &req) == MPI_SUCCESS) {
        int done = 0;
        while (MPI_Test(&req, &done, MPI_STATUS_IGNORE) == MPI_SUCCESS && !done) {
            const struct timespec ts = {0, 2000000};
            nanosleep(&ts, NULL);
        }
    }
    MPI_Finalize();
    return code;
}

static void nap(void)
{
    const struct timespec ts = {0, 500000};
    nanosleep(&ts, NULL);
}

/* ---- messages: items padded to 8 bytes so arrays of doubles stay aligned ---- */

typedef struct buf {
    unsigned char *p;
    size_t len, cap, pos;
    int bad; /* out of memory, or read past the end */
} buf;

/* Room for `need` bytes in all; 0 when out of memory. */
static int reserve(buf *b, size_t need)
{
    if (need <= b->cap)
        return 1;
    size_t cap = b->cap ? 2 * b->cap : 256;
    while (cap < need)
        cap *= 2;
    unsigned char *p = realloc(b->p, cap);
    if (!p)
        return 0;
    b->p = p;
    b->cap = cap;
    return 1;
}

static void put_bytes(buf *b, const void *x, size_t n)
{
    const size_t padded = (n + 7) & ~(size_t)7;
    if (b->bad)
        return;
    if (!reserve(b, b->len + padded)) {
        b->bad = 1;
        return;
    }
    if (n)
        memcpy(b->p + b->len, x, n);
    memset(b->p + b->len + n, 0, padded - n);
    b->len += padded;
}

static void put_int(buf *b, long long v)
{
    put_bytes(b, &v, sizeof v);
}

static void put_double(buf *b, double v)
{
    put_bytes(b, &v, sizeof v);
}

/* An array as its byte count and its bytes; NULL goes as count -1. */
static void put_array(buf *b, const void *x, size_t bytes)
{
    put_int(b, x ? (long long)bytes : -1);
    if (x)
        put_bytes(b, x, bytes);
}

static void put_string(buf *b, const char *s)
{
    put_array(b, s, s ? strlen(s) + 1 : 0);
}

static void *get_bytes(buf *b, size_t n)
{
    const size_t padded = (n + 7) & ~(size_t)7;
    if (b->bad || b->pos + padded > b->len) {
        b->bad = 1;
        return NULL;
    }
    void *x = b->p + b->pos;
    b->pos += padded;
    return x;
}

static long long get_int(buf *b)
{
    long long v = 0;
    const void *x = get_bytes(b, sizeof v);
    if (x)
        memcpy(&v, x, sizeof v);
    return v;
}

static double get_double(buf *b)
{
    double v = 0;
    const void *x = get_bytes(b, sizeof v);
    if (x)
        memcpy(&v, x, sizeof v);
    return v;
}

/* The array's bytes inside the message (aligned to 8), NULL when it was NULL; the byte
 * count must be `bytes` (or anything, for bytes == SIZE_MAX, then *got holds it). */
static void *get_array(buf *b, size_t bytes, size_t *got)
{
    const long long n = get_int(b);
    if (n < 0)
        return NULL;
    if (bytes != SIZE_MAX && (size_t)n != bytes) {
        b->bad = 1;
        return NULL;
    }
    if (got)
        *got = (size_t)n;
    return get_bytes(b, (size_t)n);
}

static const char *get_string(buf *b)
{
    size_t n = 0;
    char *s = get_array(b, SIZE_MAX, &n);
    if (s && (n == 0 || s[n - 1] != '\0')) {
        b->bad = 1;
        return NULL;
    }
    return s;
}

/* ---- worker side: the forwarding sink ---- */

typedef struct fwd_sink {
    vm_sink base;
    int n_nodes; /* of the case in progress */
    buf b;
} fwd_sink;

/* Sends one message to rank 0 (in the worker's MPI critical section). */
static vm_status send_to_root(buf *b, int tag, vm_error *err)
{
    if (b->bad)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    if (b->len > INT_MAX)
        return vm_error_set(err, VM_ERR_INVALID, "MPI: a message of %zu bytes is too long",
                            b->len);
    int rc;
#pragma omp critical(vm_mpi)
    rc = MPI_Send(b->p, (int)b->len, MPI_BYTE, 0, tag, MPI_COMM_WORLD);
    if (rc != MPI_SUCCESS)
        return vm_error_set(err, VM_ERR_IO, "MPI: cannot send to rank 0 (MPI error %d)", rc);
    return VM_OK;
}

static vm_status fwd_begin(vm_sink *sink, int c, const vm_case_head *h, vm_error *err)
{
    fwd_sink *f = (fwd_sink *)sink;
    buf *b = &f->b;
    const vm_mesh *m = h->mesh;
    const size_t N = (size_t)m->n_nodes, E = (size_t)m->n_edges, F = (size_t)m->n_faces;
    f->n_nodes = m->n_nodes;
    b->len = 0;
    b->bad = 0;
    put_int(b, SINK_BEGIN);
    put_int(b, c);
    put_int(b, h->has_flow);
    put_int(b, h->has_shape);
    put_string(b, h->integrator);
    put_double(b, h->dt);
    put_double(b, h->h);
    put_int(b, m->midline);
    put_int(b, m->half_rows);
    put_int(b, m->n_nodes);
    put_int(b, m->n_edges);
    put_int(b, m->n_faces);
    put_int(b, m->source);
    put_array(b, m->xy, 2 * N * sizeof(double));
    put_array(b, m->lattice, 2 * N * sizeof(int));
    put_array(b, m->edges, 2 * E * sizeof(int));
    put_array(b, m->faces, 3 * F * sizeof(int));
    put_array(b, m->boundary, N);
    put_int(b, h->design != NULL);
    if (h->design) {
        const vm_design *d = h->design;
        put_int(b, d->n_edges);
        put_int(b, d->n_major);
        put_array(b, d->resistance, (size_t)d->n_edges * sizeof(double));
        put_array(b, d->major, (size_t)d->n_edges);
        put_double(b, d->R0);
        put_double(b, d->ratio);
        put_double(b, d->R_min);
        put_double(b, d->R_maj);
        put_double(b, d->cost);
    }
    return send_to_root(b, TAG_SINK, err);
}

enum { HAS_PRESSURE = 1, HAS_FLUID = 2, HAS_W = 4, HAS_POSITIONS = 8, HAS_K = 16 };

static vm_status fwd_time(vm_sink *sink, int c, const vm_time_record *r, vm_error *err)
{
    fwd_sink *f = (fwd_sink *)sink;
    buf *b = &f->b;
    const size_t N = (size_t)f->n_nodes;
    b->len = 0;
    b->bad = 0;
    put_int(b, SINK_TIME);
    put_int(b, c);
    put_double(b, r->t);
    put_int(b, r->shape_done);
    put_int(b, r->regressed);
    put_array(b, r->pressure, N * sizeof(double));
    put_array(b, r->fluid, N * sizeof(double));
    put_array(b, r->w, N * sizeof(double));
    put_array(b, r->positions, 3 * N * sizeof(double));
    put_array(b, r->K, N * sizeof(double));
    put_bytes(b, &r->rep, sizeof r->rep);
    put_bytes(b, &r->self, sizeof r->self);
    put_bytes(b, &r->reg, sizeof r->reg);
    return send_to_root(b, TAG_SINK, err);
}

static vm_status fwd_summary(vm_sink *sink, int c, const vm_run_summary *sum, int fitted,
                             vm_error *err)
{
    fwd_sink *f = (fwd_sink *)sink;
    buf *b = &f->b;
    b->len = 0;
    b->bad = 0;
    put_int(b, SINK_SUMMARY);
    put_int(b, c);
    put_int(b, fitted);
    put_bytes(b, sum, sizeof *sum);
    return send_to_root(b, TAG_SINK, err);
}

static vm_status fwd_end(vm_sink *sink, int c, int complete, vm_error *err)
{
    fwd_sink *f = (fwd_sink *)sink;
    buf *b = &f->b;
    b->len = 0;
    b->bad = 0;
    put_int(b, SINK_END);
    put_int(b, c);
    put_int(b, complete);
    return send_to_root(b, TAG_SINK, err);
}

static const vm_sink_ops fwd_ops = {
    .begin_case = fwd_begin,
    .put_time = fwd_time,
    .put_summary = fwd_summary,
    .end_case = fwd_end,
};

/* Waits (polling) for rank 0's answer to this thread's request: a case index, or -1. */
static int wait_assignment(int slot)
{
    for (;;) {
        int flag = 0, rc = MPI_SUCCESS;
        long long c = -1;
#pragma omp critical(vm_mpi)
        {
            rc = MPI_Iprobe(0, TAG_ASSIGN + slot, MPI_COMM_WORLD, &flag, MPI_STATUS_IGNORE);
            if (rc == MPI_SUCCESS && flag)
                rc = MPI_Recv(&c, 1, MPI_LONG_LONG, 0, TAG_ASSIGN + slot, MPI_COMM_WORLD,
                              MPI_STATUS_IGNORE);
        }
        if (rc != MPI_SUCCESS)
            return -1;
        if (flag)
            return (int)c;
        nap();
    }
}

/* One worker thread: ask, run, report, until rank 0 says there is nothing left. */
static vm_status worker_thread(const vm_sweep *sw, const vm_cli_options *o, int slot,
                               volatile sig_atomic_t *stop, vm_error *err)
{
    fwd_sink f = {.base.ops = &fwd_ops};
    buf req = {0};
    put_int(&req, slot);
    vm_status st = send_to_root(&req, TAG_REQUEST, err);
    free(req.p);
    while (st == VM_OK) {
        const int c = wait_assignment(slot);
        if (c < 0 || c >= sw->n_cases)
            break;
        vm_scene *scene = NULL;
        vm_error e;
        vm_run_summary sum;
        memset(&sum, 0, sizeof sum);
        vm_status cs = vm_sweep_case_load(sw, c, o->sets, o->n_sets, &scene, &e);
        if (cs == VM_OK)
            cs = vm_sweep_case_run(scene, &f.base, c, stop, &sum, &e);
        vm_scene_destroy(scene);
        buf *b = &f.b;
        b->len = 0;
        b->bad = 0;
        put_int(b, slot);
        put_int(b, c);
        put_int(b, cs);
        put_string(b, cs == VM_OK ? "" : e.message);
        put_bytes(b, &sum, sizeof sum);
        st = send_to_root(b, TAG_DONE, err);
    }
    free(f.b.p);
    return st;
}

static vm_status run_worker(const vm_sweep *sw, const vm_cli_options *o,
                            volatile sig_atomic_t *stop, vm_error *err)
{
    vm_status st = VM_OK;
#pragma omp parallel num_threads(o->threads)
    {
        vm_error e;
        vm_error_clear(&e);
        const vm_status ts = worker_thread(sw, o, omp_get_thread_num(), stop, &e);
        if (ts != VM_OK)
#pragma omp critical(vm_mpi_worker)
        {
            if (st == VM_OK) {
                st = ts;
                *err = e;
            }
        }
    }
    return st;
}

/* ---- rank 0: the coordinator and its computing threads ---- */

typedef struct coordinator {
    vm_sweep_job *job;
    int n;
    int next;                 /* the next case to hand out (under critical vm_mpi_queue) */
    int *owner;               /* per case: the rank running it, -1 none, -2 finished */
    vm_error *replay_err;     /* per case: the first failure to write what a worker sent */
    int compute_threads;      /* rank 0's own, beside the coordinator */
    int slots;                /* worker threads of the other ranks */
    volatile sig_atomic_t *stop;
    vm_status fatal;          /* an MPI failure: the driver's error */
    vm_error fatal_err;
} coordinator;

/* The next case to run, or -1 (none left, or stopping). */
static int claim(coordinator *k)
{
    int c = -1;
#pragma omp critical(vm_mpi_queue)
    {
        if (!(k->stop && *k->stop))
            while (k->next < k->n && c < 0) {
                if (!vm_sweep_job_resumed(k->job, k->next))
                    c = k->next;
                k->next++;
            }
    }
    return c;
}

static int answer(coordinator *k, int rank, int slot)
{
    const int c = claim(k);
    const long long v = c;
    if (c >= 0)
        k->owner[c] = rank;
    else
        unreleased--;
    return MPI_Send(&v, 1, MPI_LONG_LONG, rank, TAG_ASSIGN + slot, MPI_COMM_WORLD);
}

/* Replays one sink call a worker sent into the file's sink. */
static void replay(coordinator *k, buf *b)
{
    if (!k->job)
        return;
    vm_sink *sink = vm_sweep_job_sink(k->job);
    const int kind = (int)get_int(b), c = (int)get_int(b);
    if (b->bad || c < 0 || c >= k->n)
        return;
    vm_error *e = &k->replay_err[c];
    vm_error tmp;
    vm_error *into = e->status == VM_OK ? e : &tmp; /* keep the first failure */
    vm_status st = VM_OK;
    if (kind == SINK_BEGIN) {
        vm_case_head h = {.scene = vm_sweep_job_scene(k->job, c)};
        vm_mesh m;
        vm_design d;
        memset(&m, 0, sizeof m);
        memset(&d, 0, sizeof d);
        h.has_flow = (int)get_int(b);
        h.has_shape = (int)get_int(b);
        h.integrator = get_string(b);
        h.dt = get_double(b);
        h.h = get_double(b);
        m.midline = (int)get_int(b);
        m.half_rows = (int)get_int(b);
        m.n_nodes = (int)get_int(b);
        m.n_edges = (int)get_int(b);
        m.n_faces = (int)get_int(b);
        m.source = (int)get_int(b);
        const size_t N = (size_t)(m.n_nodes > 0 ? m.n_nodes : 0),
                     E = (size_t)(m.n_edges > 0 ? m.n_edges : 0),
                     F = (size_t)(m.n_faces > 0 ? m.n_faces : 0);
        m.xy = get_array(b, 2 * N * sizeof(double), NULL);
        m.lattice = get_array(b, 2 * N * sizeof(int), NULL);
        m.edges = get_array(b, 2 * E * sizeof(int), NULL);
        m.faces = get_array(b, 3 * F * sizeof(int), NULL);
        m.boundary = get_array(b, N, NULL);
        h.mesh = &m;
        if (get_int(b)) {
            d.n_edges = (int)get_int(b);
            d.n_major = (int)get_int(b);
            const size_t DE = (size_t)(d.n_edges > 0 ? d.n_edges : 0);
            d.resistance = get_array(b, DE * sizeof(double), NULL);
            d.major = get_array(b, DE, NULL);
            d.R0 = get_double(b);
            d.ratio = get_double(b);
            d.R_min = get_double(b);
            d.R_maj = get_double(b);
            d.cost = get_double(b);
            h.design = &d;
        }
        if (b->bad || (h.has_flow && !h.integrator))
            st = vm_error_set(into, VM_ERR_INTERNAL, "MPI: a malformed case head");
        else
            st = sink->ops->begin_case(sink, c, &h, into);
    } else if (kind == SINK_TIME) {
        vm_time_record r;
        memset(&r, 0, sizeof r);
        size_t n = 0;
        r.t = get_double(b);
        r.shape_done = (int)get_int(b);
        r.regressed = (int)get_int(b);
        r.pressure = get_array(b, SIZE_MAX, &n);
        r.fluid = get_array(b, SIZE_MAX, &n);
        r.w = get_array(b, SIZE_MAX, &n);
        r.positions = get_array(b, SIZE_MAX, &n);
        r.K = get_array(b, SIZE_MAX, &n);
        const void *rep = get_bytes(b, sizeof r.rep), *self = get_bytes(b, sizeof r.self),
                   *reg = get_bytes(b, sizeof r.reg);
        if (b->bad || !rep || !self || !reg) {
            st = vm_error_set(into, VM_ERR_INTERNAL, "MPI: a malformed output time");
        } else {
            memcpy(&r.rep, rep, sizeof r.rep);
            memcpy(&r.self, self, sizeof r.self);
            memcpy(&r.reg, reg, sizeof r.reg);
            /* A case whose writing failed already is not written further. */
            if (e->status == VM_OK)
                st = sink->ops->put_time(sink, c, &r, into);
        }
    } else if (kind == SINK_SUMMARY) {
        const int fitted = (int)get_int(b);
        vm_run_summary sum;
        const void *x = get_bytes(b, sizeof sum);
        if (!x)
            st = vm_error_set(into, VM_ERR_INTERNAL, "MPI: a malformed summary");
        else {
            memcpy(&sum, x, sizeof sum);
            if (e->status == VM_OK)
                st = sink->ops->put_summary(sink, c, &sum, fitted, into);
        }
    } else if (kind == SINK_END) {
        const int complete = (int)get_int(b);
        st = sink->ops->end_case(sink, c, complete && e->status == VM_OK, into);
    }
    (void)st;
}

/* A worker's result: record it (a failure to write it wins over the worker's success). */
static void finished(coordinator *k, buf *b, int *slot)
{
    *slot = (int)get_int(b);
    const int c = (int)get_int(b);
    const vm_status status = (vm_status)get_int(b);
    const char *msg = get_string(b);
    vm_run_summary sum;
    const void *x = get_bytes(b, sizeof sum);
    if (b->bad || !k->job || c < 0 || c >= k->n || !x)
        return;
    memcpy(&sum, x, sizeof sum);
    k->owner[c] = -2;
    const vm_error *e = &k->replay_err[c];
    if (status == VM_OK && e->status != VM_OK)
        vm_sweep_job_case_done(k->job, c, e->status, e->message, &sum);
    else
        vm_sweep_job_case_done(k->job, c, status, msg ? msg : "", &sum);
}

/* Receives and handles every message there is; 1 when it handled any. */
static int serve(coordinator *k, buf *b)
{
    int any = 0;
    for (;;) {
        int flag = 0, count = 0;
        MPI_Status s;
        int rc = MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &s);
        if (rc == MPI_SUCCESS && flag)
            rc = MPI_Get_count(&s, MPI_BYTE, &count);
        if (rc != MPI_SUCCESS) {
            k->fatal = vm_error_set(&k->fatal_err, VM_ERR_IO, "MPI error %d on rank 0", rc);
            return any;
        }
        if (!flag)
            return any;
        any = 1;
        if (!reserve(b, (size_t)count)) {
            k->fatal = vm_error_set(&k->fatal_err, VM_ERR_NOMEM, "out of memory");
            return any;
        }
        b->len = (size_t)count;
        b->pos = 0;
        b->bad = 0;
        rc = MPI_Recv(b->p, count, MPI_BYTE, s.MPI_SOURCE, s.MPI_TAG, MPI_COMM_WORLD,
                      MPI_STATUS_IGNORE);
        if (rc == MPI_SUCCESS && s.MPI_TAG == TAG_SINK) {
            replay(k, b);
        } else if (rc == MPI_SUCCESS && (s.MPI_TAG == TAG_REQUEST || s.MPI_TAG == TAG_DONE)) {
            int slot = 0;
            if (s.MPI_TAG == TAG_DONE)
                finished(k, b, &slot);
            else
                slot = (int)get_int(b);
            rc = answer(k, s.MPI_SOURCE, slot);
        }
        if (rc != MPI_SUCCESS) {
            k->fatal = vm_error_set(&k->fatal_err, VM_ERR_IO, "MPI error %d on rank 0", rc);
            return any;
        }
    }
}

/* After a stop, how long rank 0 waits for the cases out on workers to report back (they
 * stop after their current output time) before it closes the file without them. */
#define STOP_GRACE_SECONDS 0.5

static void coordinate(coordinator *k)
{
    buf b = {0};
    double stop_seen = -1.0;
    while (unreleased > 0 && k->fatal == VM_OK) {
        if (serve(k, &b))
            continue;
        if (k->stop && *k->stop) {
            const double now = vm_clock_seconds();
            if (stop_seen < 0)
                stop_seen = now;
            else if (now - stop_seen > STOP_GRACE_SECONDS)
                break;
        }
        nap();
    }
    free(b.p);
}

static vm_status run_cases_mpi(void *user, vm_sweep_job *job, int threads, vm_error *err)
{
    coordinator *k = user;
    k->job = job;
    k->n = vm_sweep_job_n_cases(job);
    k->stop = vm_sweep_job_stop(job);
    k->owner = malloc(sizeof(int) * (size_t)(k->n > 0 ? k->n : 1));
    k->replay_err = calloc((size_t)(k->n > 0 ? k->n : 1), sizeof *k->replay_err);
    if (!k->owner || !k->replay_err)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    for (int c = 0; c < k->n; c++) {
        k->owner[c] = -1;
        if (vm_sweep_job_resumed(job, c))
            vm_sweep_job_case_done(job, c, VM_OK, "", NULL);
    }
    (void)threads;
    /* Thread 0, the one that initialised MPI, coordinates; the others compute. */
#pragma omp parallel num_threads(1 + k->compute_threads)
    {
        if (omp_get_thread_num() == 0) {
            coordinate(k);
        } else {
            int c;
            while ((c = claim(k)) >= 0) {
                vm_error e;
                vm_run_summary sum;
                const vm_status st = vm_sweep_case_run(vm_sweep_job_scene(job, c),
                                                       vm_sweep_job_sink(job), c, k->stop,
                                                       &sum, &e);
                k->owner[c] = -2;
                vm_sweep_job_case_done(job, c, st, e.message, &sum);
            }
        }
    }
    /* Cases still out on a worker that never reported back (stopped, or the rank died). */
    for (int c = 0; c < k->n; c++)
        if (k->owner[c] >= 0) {
            char msg[128];
            snprintf(msg, sizeof msg, "interrupted: rank %d did not report it back",
                     k->owner[c]);
            vm_sweep_job_case_done(job, c, VM_ERR_INTERRUPTED, msg, NULL);
        }
    if (k->fatal != VM_OK) {
        *err = k->fatal_err;
        return k->fatal;
    }
    return VM_OK;
}

/* Rank 0 when the sweep failed before its cases ran (a bad scene): every worker thread
 * gets "none left". */
static void release_all(coordinator *k)
{
    k->n = 0;
    k->next = 0;
    coordinate(k);
}

/* VEINMORPH_MPI_RANK0: compute (the default: rank 0 computes beside coordinating) or
 * coordinate (rank 0 only hands out work; needs a second rank). */
static vm_status rank0_computes(int *compute, vm_error *err)
{
    const char *mode = getenv("VEINMORPH_MPI_RANK0");
    *compute = !(mode && strcmp(mode, "coordinate") == 0);
    if (mode && *compute && strcmp(mode, "compute") != 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "VEINMORPH_MPI_RANK0 = %s: allowed compute, coordinate", mode);
    if (!*compute && mpi_size == 1)
        return vm_error_set(err, VM_ERR_INVALID,
                            "VEINMORPH_MPI_RANK0 = coordinate needs at least 2 ranks");
    return VM_OK;
}

vm_status vm_cli_mpi_sweep(const vm_sweep *sw, const vm_cli_options *o, const char *out,
                           const vm_sweep_hooks *hooks, vm_error *err)
{
    if (mpi_rank != 0)
        return run_worker(sw, o, hooks->stop, err);
    int compute = 1;
    const vm_status mst = rank0_computes(&compute, err);
    if (mst != VM_OK)
        return mst;
    coordinator k = {.compute_threads = compute ? o->threads : 0,
                     .slots = (mpi_size - 1) * o->threads,
                     .fatal = VM_OK};
    unreleased = k.slots;
    const vm_sweep_driver driver = {.run_cases = run_cases_mpi, .user = &k};
    vm_status st = vm_sweep_run_driven(sw, o->sets, o->n_sets, out, o->threads, hooks, o->resume,
                                       &driver, err);
    if (!k.job) /* the driver never ran */
        release_all(&k);
    free(k.owner);
    free(k.replay_err);
    return st;
}

/* ---- design: an inverse design's starts over the ranks ----
 *
 * The same scheme as the sweep: rank 0 runs the whole design (file, trial log, best layout,
 * its forward run) and its search serves the other ranks from one extra thread; a worker
 * builds the same search from the same file and runs the starts rank 0 hands it, sending
 * each trial (logged by rank 0 as it arrives) and each start's result. */

typedef struct design_worker {
    unsigned char *asked; /* per thread: a request is out (the first, or a start's result) */
    int halted;           /* rank 0 sent TAG_HALT (omp atomic: every search thread reads it) */
} design_worker;

static int worker_halted(void *user)
{
    design_worker *w = user;
    int h;
#pragma omp atomic read
    h = w->halted;
    return h;
}

/* Receives rank 0's halt if it has come (in the worker's MPI critical section). */
static void poll_halt(design_worker *w)
{
    if (worker_halted(w))
        return;
    int flag = 0, got = 0;
#pragma omp critical(vm_mpi)
    got = MPI_Iprobe(0, TAG_HALT, MPI_COMM_WORLD, &flag, MPI_STATUS_IGNORE) == MPI_SUCCESS &&
          flag &&
          MPI_Recv(NULL, 0, MPI_BYTE, 0, TAG_HALT, MPI_COMM_WORLD, MPI_STATUS_IGNORE) ==
              MPI_SUCCESS;
    if (got) {
#pragma omp atomic write
        w->halted = 1;
    }
}

static int worker_claim(void *user, int thread)
{
    design_worker *w = user;
    if (!w->asked[thread]) {
        buf b = {0};
        vm_error e;
        put_int(&b, thread);
        const vm_status st = send_to_root(&b, TAG_REQUEST, &e);
        free(b.p);
        if (st != VM_OK)
            return -1;
    }
    w->asked[thread] = 0;
    return wait_assignment(thread);
}

static void worker_finished(void *user, int thread, const vm_start_result *r)
{
    design_worker *w = user;
    buf b = {0};
    vm_error e;
    put_int(&b, thread);
    put_int(&b, r->start);
    put_int(&b, r->code);
    put_double(&b, r->best_obj);
    put_array(&b, r->best_x, (size_t)r->dim * sizeof(double));
    put_bytes(&b, &r->best_res, sizeof r->best_res);
    put_int(&b, r->n_evals);
    put_int(&b, r->n_forward);
    put_int(&b, r->n_hits);
    put_int(&b, r->n_replayed);
    put_int(&b, r->n_failed);
    put_int(&b, r->n_restarts);
    put_int(&b, r->stopped);
    put_double(&b, vm_cpu_seconds());
    /* The result is also this thread's next request; when it cannot be sent, the next
     * claim asks again (and fails there). */
    w->asked[thread] = send_to_root(&b, TAG_START, &e) == VM_OK;
    free(b.p);
}

/* The worker's trial hook: the trial, with this process's CPU seconds so far (rank 0 counts
 * the job's CPU budget), to rank 0, and a look for rank 0's halt (called in the search's
 * critical section after every evaluation). */
static vm_status worker_trial(void *user, const vm_trial *t, vm_error *err)
{
    buf b = {0};
    put_int(&b, t->start);
    put_int(&b, t->eval);
    put_int(&b, t->dim);
    put_int(&b, t->n_edges);
    put_double(&b, t->elapsed);
    put_array(&b, t->x, (size_t)t->dim * sizeof(double));
    put_array(&b, t->grad, (size_t)t->dim * sizeof(double));
    put_array(&b, t->mask, (size_t)t->n_edges);
    put_bytes(&b, t->res, sizeof *t->res);
    put_double(&b, vm_cpu_seconds());
    const vm_status st = send_to_root(&b, TAG_TRIAL, err);
    free(b.p);
    poll_halt(user);
    return st;
}

/* Rank 0's serving thread of the search. */
typedef struct design_root {
    int slots;
    volatile sig_atomic_t *stop; /* the signal flag: after it, wait briefly for the workers */
    vm_status fatal;
    vm_error fatal_err;
    int *open;                   /* per rank: its threads not yet told there is no start */
    double *cpu;                 /* per rank: the CPU seconds it last reported */
    double others_cpu;           /* their sum (omp atomic: the search threads read it) */
    int halt_sent;
} design_root;

/* The job's CPU seconds: rank 0's own and every worker's as last reported. */
static double root_cpu_seconds(void *user)
{
    design_root *d = user;
    double others;
#pragma omp atomic read
    others = d->others_cpu;
    return vm_cpu_seconds() + others;
}

/* A worker's CPU report (a process's CPU seconds only grow). */
static void root_cpu_report(design_root *d, int rank, double cpu)
{
    if (!(cpu > d->cpu[rank]))
        return;
    const double delta = cpu - d->cpu[rank];
    d->cpu[rank] = cpu;
#pragma omp atomic update
    d->others_cpu += delta;
}

static int design_answer(design_root *d, vm_search_remote *r, int rank, int slot)
{
    const int s = vm_search_remote_next(r);
    const long long v = s;
    if (s < 0) {
        unreleased--;
        d->open[rank]--;
    }
    return MPI_Send(&v, 1, MPI_LONG_LONG, rank, TAG_ASSIGN + slot, MPI_COMM_WORLD);
}

/* Once the search stops (the job's CPU budget or the time limit spent, the log failing, a
 * signal), every worker still searching is told, so that it stops within an evaluation as
 * rank 0's threads do instead of running on its own clock. */
static int design_halt(design_root *d, vm_search_remote *r)
{
    if (d->halt_sent || !vm_search_remote_stopping(r))
        return MPI_SUCCESS;
    d->halt_sent = 1;
    for (int rank = 1; rank < mpi_size; rank++) {
        if (d->open[rank] <= 0)
            continue;
        const int rc = MPI_Send(NULL, 0, MPI_BYTE, rank, TAG_HALT, MPI_COMM_WORLD);
        if (rc != MPI_SUCCESS)
            return rc;
    }
    return MPI_SUCCESS;
}

static void design_message(design_root *d, vm_search_remote *r, int tag, int source, buf *b,
                           int *rc)
{
    if (tag == TAG_REQUEST) {
        *rc = design_answer(d, r, source, (int)get_int(b));
    } else if (tag == TAG_TRIAL) {
        vm_trial t;
        memset(&t, 0, sizeof t);
        t.start = (int)get_int(b);
        t.eval = (int)get_int(b);
        t.dim = (int)get_int(b);
        t.n_edges = (int)get_int(b);
        t.elapsed = get_double(b);
        const size_t D = (size_t)(t.dim > 0 ? t.dim : 0), E = (size_t)(t.n_edges > 0 ? t.n_edges : 0);
        t.x = get_array(b, D * sizeof(double), NULL);
        t.grad = get_array(b, D * sizeof(double), NULL);
        t.mask = get_array(b, E, NULL);
        const void *res = get_bytes(b, sizeof(vm_eval_result));
        const double cpu = get_double(b);
        vm_eval_result er;
        if (!b->bad && res && t.x && t.mask && t.dim == vm_search_remote_dim(r)) {
            root_cpu_report(d, source, cpu);
            memcpy(&er, res, sizeof er);
            t.res = &er;
            vm_search_remote_trial(r, &t);
        }
    } else if (tag == TAG_START) {
        const int slot = (int)get_int(b);
        vm_start_result res;
        memset(&res, 0, sizeof res);
        res.start = (int)get_int(b);
        res.code = (int)get_int(b);
        res.best_obj = get_double(b);
        res.dim = vm_search_remote_dim(r);
        res.best_x = get_array(b, (size_t)res.dim * sizeof(double), NULL);
        const void *br = get_bytes(b, sizeof res.best_res);
        res.n_evals = get_int(b);
        res.n_forward = get_int(b);
        res.n_hits = get_int(b);
        res.n_replayed = get_int(b);
        res.n_failed = get_int(b);
        res.n_restarts = get_int(b);
        res.stopped = (int)get_int(b);
        const double cpu = get_double(b);
        if (!b->bad && br && res.best_x) {
            root_cpu_report(d, source, cpu);
            memcpy(&res.best_res, br, sizeof res.best_res);
            vm_search_remote_done(r, &res);
        }
        *rc = design_answer(d, r, source, slot);
    }
}

static void design_serve(void *user, vm_search_remote *r)
{
    design_root *d = user;
    buf b = {0};
    double stop_seen = -1.0;
    while (unreleased > 0 && d->fatal == VM_OK) {
        int flag = 0, count = 0;
        MPI_Status st;
        int rc = MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &st);
        if (rc == MPI_SUCCESS && flag)
            rc = MPI_Get_count(&st, MPI_BYTE, &count);
        if (rc == MPI_SUCCESS && flag) {
            if (!reserve(&b, (size_t)count)) {
                d->fatal = vm_error_set(&d->fatal_err, VM_ERR_NOMEM, "out of memory");
                break;
            }
            b.len = (size_t)count;
            b.pos = 0;
            b.bad = 0;
            rc = MPI_Recv(b.p, count, MPI_BYTE, st.MPI_SOURCE, st.MPI_TAG, MPI_COMM_WORLD,
                          MPI_STATUS_IGNORE);
            if (rc == MPI_SUCCESS)
                design_message(d, r, st.MPI_TAG, st.MPI_SOURCE, &b, &rc);
        }
        if (rc == MPI_SUCCESS)
            rc = design_halt(d, r);
        if (rc != MPI_SUCCESS) {
            d->fatal = vm_error_set(&d->fatal_err, VM_ERR_IO, "MPI error %d on rank 0", rc);
            break;
        }
        if (flag)
            continue;
        /* Stopped by a signal, the workers got it too and report within an evaluation; when
         * a rank died, Open MPI ends the job a second later, and the file must be closed by
         * then. (After the time limit, every start in flight is waited for.) */
        if (vm_search_remote_stopping(r) && d->stop && *d->stop) {
            const double now = vm_clock_seconds();
            if (stop_seen < 0)
                stop_seen = now;
            else if (now - stop_seen > STOP_GRACE_SECONDS)
                break;
        }
        nap();
    }
    free(b.p);
}

vm_status vm_cli_mpi_design(const struct vm_inverse_config *cfg, const char *out, int threads,
                            const struct vm_inverse_hooks *hooks,
                            struct vm_inverse_summary *sum, vm_error *err)
{
    if (mpi_rank != 0) {
        design_worker w = {.asked = calloc((size_t)threads, 1)};
        if (!w.asked)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        const vm_search_driver driver = {.user = &w,
                                         .claim = worker_claim,
                                         .finished = worker_finished,
                                         .halted = worker_halted};
        const vm_search_hooks sh = {.trial = worker_trial, .user = &w, .stop = hooks->stop};
        const vm_status st = vm_inverse_search_worker(cfg, threads, &sh, &driver, err);
        /* A halt sent after this rank's last trial came before its last "no start" (one
         * sender, one receiver: in order), so it is here now; take it. */
        poll_halt(&w);
        free(w.asked);
        return st;
    }
    int compute = 1;
    const vm_status mst = rank0_computes(&compute, err);
    if (mst != VM_OK)
        return mst;
    /* A worker's search runs min(threads, starts) threads, each asking for starts. */
    const int per_rank = threads < cfg->search.n_starts ? threads : cfg->search.n_starts;
    design_root d = {.slots = (mpi_size - 1) * per_rank,
                     .stop = hooks->stop,
                     .fatal = VM_OK,
                     .open = calloc((size_t)mpi_size, sizeof(int)),
                     .cpu = calloc((size_t)mpi_size, sizeof(double))};
    if (!d.open || !d.cpu) {
        free(d.open);
        free(d.cpu);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    for (int rank = 1; rank < mpi_size; rank++)
        d.open[rank] = per_rank;
    unreleased = d.slots;
    const vm_search_driver driver = {.user = &d,
                                     .serve = design_serve,
                                     .serve_only = !compute,
                                     .cpu_seconds = root_cpu_seconds};
    vm_status st = vm_inverse_run_driven(cfg, out, threads, 0, hooks, &driver, sum, err);
    if (st >= 0 && d.fatal != VM_OK) {
        *err = d.fatal_err;
        st = d.fatal;
    }
    free(d.open);
    free(d.cpu);
    return st;
}
