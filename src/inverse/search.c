/* The NLopt multistart driver of the inverse design. Starts run in parallel under OpenMP;
 * each thread owns its NLopt object (one per start), its forward-model workspace, its
 * mapping scratch and its mask cache, so threads share nothing mutable except the trial
 * hook, which is called inside one named critical section (HDF5 from Debian is not
 * thread-safe, and the hook writes the trial log). A start's sequence of evaluations
 * depends only on (seed, start), so the result is the same for any thread count. */
#include <math.h>
#include <nlopt.h>
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/inverse_search.h"
#include "inverse/search_driver.h"
#include "model/clock.h"

/* What NLopt sees for a failed forward solve: finite, so that every algorithm copes, and far
 * above any relative error a real layout reaches. */
#define FAILED_OBJECTIVE 1e6

static const char *const allowed_algorithms[] = {
    "GN_CRS2_LM", "GN_ISRES",  "GN_DIRECT_L", "GN_DIRECT",     "GN_ESCH",
    "LN_SBPLX",   "LN_BOBYQA", "LN_COBYLA",   "LN_NELDERMEAD", "LN_PRAXIS",
    "LN_NEWUOA_BOUND", "LD_MMA", "LD_CCSAQ", "LD_SLSQP", "LD_LBFGS",
};

/* NLopt's gradient-based algorithms are named LD_* and GD_*. */
static int is_gradient_algorithm(const char *name)
{
    return name[0] && name[1] == 'D' && name[2] == '_';
}
#define N_ALLOWED (int)(sizeof allowed_algorithms / sizeof allowed_algorithms[0])

void vm_search_params_default(vm_search_params *p)
{
    memset(p, 0, sizeof *p);
    snprintf(p->algorithm, sizeof p->algorithm, "LN_SBPLX");
    p->n_starts = 4;
    p->max_evals = 200;
    p->max_time = 0;
    p->seed = 1;
    p->n_threads = 1;
    p->cache_size = 4096;
    p->xtol_rel = 1e-4;
    p->initial_step = 0.25;
    p->perturbation = 0.1;
}

static int algorithm_allowed(const char *name, nlopt_algorithm *alg)
{
    for (int j = 0; j < N_ALLOWED; j++)
        if (strcmp(name, allowed_algorithms[j]) == 0) {
            *alg = nlopt_algorithm_from_string(name);
            return (int)*alg >= 0;
        }
    return 0;
}

vm_status vm_search_params_check(const vm_search_params *p, vm_error *err)
{
    nlopt_algorithm alg;
    if (!algorithm_allowed(p->algorithm, &alg)) {
        char list[400] = "";
        size_t len = 0;
        for (int j = 0; j < N_ALLOWED; j++)
            len += (size_t)snprintf(list + len, sizeof list - len, "%s%s", j ? ", " : "",
                                    allowed_algorithms[j]);
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.algorithm = %s is not known (allowed: %s)", p->algorithm,
                            list);
    }
    if (p->n_starts < 1 || p->n_starts > 100000)
        return vm_error_set(err, VM_ERR_INVALID, "search.starts = %d (allowed: 1 .. 100000)",
                            p->n_starts);
    if (p->max_evals < 1)
        return vm_error_set(err, VM_ERR_INVALID, "search.max_evals = %d must be >= 1",
                            p->max_evals);
    if (!(isfinite(p->max_time) && p->max_time >= 0))
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.max_time = %g must be >= 0 seconds (0: no limit)",
                            p->max_time);
    if (!(isfinite(p->max_cpu) && p->max_cpu >= 0))
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.max_cpu = %g must be >= 0 CPU seconds (0: no limit)",
                            p->max_cpu);
    if (p->n_threads < 1 || p->n_threads > 1024)
        return vm_error_set(err, VM_ERR_INVALID, "threads = %d (allowed: 1 .. 1024)",
                            p->n_threads);
    if (p->cache_size < 0)
        return vm_error_set(err, VM_ERR_INVALID, "search.cache = %d must be >= 0",
                            p->cache_size);
    if (!(isfinite(p->xtol_rel) && p->xtol_rel >= 0))
        return vm_error_set(err, VM_ERR_INVALID, "search.xtol_rel = %g must be >= 0",
                            p->xtol_rel);
    if (!(isfinite(p->perturbation) && p->perturbation >= 0 && p->perturbation <= 1))
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.perturbation = %g (allowed: 0 .. 1, a fraction of each "
                            "bound interval)",
                            p->perturbation);
    if (!(isfinite(p->penalty) && p->penalty >= 0))
        return vm_error_set(err, VM_ERR_INVALID, "search penalty = %g must be >= 0",
                            p->penalty);
    if (!(isfinite(p->move_limit) && p->move_limit >= 0 && p->move_limit <= 1))
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.move_limit = %g (allowed: 0 .. 1, a fraction of each bound "
                            "interval; 0: off)",
                            p->move_limit);
    if (p->move_limit > 0 && !is_gradient_algorithm(p->algorithm))
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.move_limit = %g is for the gradient algorithms (LD_*), not "
                            "%s",
                            p->move_limit, p->algorithm);
    if (p->inner_maxeval < 0)
        return vm_error_set(err, VM_ERR_INVALID, "search inner_maxeval = %d must be >= 0",
                            p->inner_maxeval);
    if (!(isfinite(p->objective_scale) && p->objective_scale >= 0))
        return vm_error_set(err, VM_ERR_INVALID, "search objective_scale = %g must be >= 0",
                            p->objective_scale);
    if (!(isfinite(p->initial_step) && p->initial_step >= 0 && p->initial_step <= 1))
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.initial_step = %g (allowed: 0 .. 1, a fraction of each "
                            "bound interval)",
                            p->initial_step);
    return VM_OK;
}

/* splitmix64: a counter-based generator, so start s's point needs no shared state. */
static uint64_t splitmix(uint64_t *state)
{
    uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

void vm_search_start_point(const vm_space *space, const vm_search_params *params, int s,
                           double *x)
{
    const int D = vm_space_dim(space);
    const int edges = vm_space_get_params(space)->kind == VM_SPACE_EDGES;
    uint64_t state =
        (uint64_t)params->seed * 0x100000001b3ULL + (uint64_t)s * 0x9e3779b97f4a7c15ULL;
    for (int j = 0; j < D; j++) {
        double lo, hi;
        vm_space_param_bounds(space, j, &lo, &hi);
        const double u = (double)(splitmix(&state) >> 11) * 0x1.0p-53;
        if (edges) {
            /* The uniform network, perturbed for every start but the first (with two
             * centres, start_x_odd: every start but the first of each). */
            const double *c =
                params->start_x_odd && s % 2 ? params->start_x_odd : params->start_x;
            const double x0 = c ? c[j] : 0.0;
            const int exact = s == 0 || (params->start_x_odd && s == 1);
            const double v = x0 + (exact ? 0.0 : params->perturbation * (hi - lo) * (2 * u - 1));
            x[j] = v < lo ? lo : v > hi ? hi : v;
        } else {
            x[j] = lo + u * (hi - lo);
        }
    }
}

void vm_search_summary_free(vm_search_summary *summary)
{
    if (!summary)
        return;
    free(summary->best_x);
    summary->best_x = NULL;
}

/* ---------- per-thread mask cache ---------- */

typedef struct cache_entry {
    uint64_t hash;
    double ratio;
    int used;
    vm_eval_result res;
} cache_entry;

typedef struct mask_cache {
    int size, bytes;          /* slots; bytes of one packed mask */
    cache_entry *entry;
    unsigned char *packed;    /* size x bytes */
} mask_cache;

static void cache_free(mask_cache *c)
{
    free(c->entry);
    free(c->packed);
}

static int cache_init(mask_cache *c, int size, int n_edges)
{
    memset(c, 0, sizeof *c);
    c->size = size;
    c->bytes = (n_edges + 7) / 8;
    if (size == 0)
        return 1;
    c->entry = calloc((size_t)size, sizeof *c->entry);
    c->packed = malloc((size_t)size * (size_t)c->bytes);
    return c->entry && c->packed;
}

static void pack(const unsigned char *mask, int n, unsigned char *out)
{
    memset(out, 0, (size_t)(n + 7) / 8);
    for (int e = 0; e < n; e++)
        if (mask[e])
            out[e >> 3] |= (unsigned char)(1u << (e & 7));
}

static uint64_t hash_bytes(const unsigned char *p, int n, double ratio)
{
    uint64_t h = 0xcbf29ce484222325ULL; /* FNV-1a */
    for (int j = 0; j < n; j++) {
        h ^= p[j];
        h *= 0x100000001b3ULL;
    }
    uint64_t rb;
    memcpy(&rb, &ratio, sizeof rb);
    h ^= rb;
    h *= 0x100000001b3ULL;
    return h;
}

/* Linear probing over a short window; a full window overwrites its first slot, so the
 * cache never allocates after creation. */
#define PROBE 8

static const vm_eval_result *cache_find(const mask_cache *c, uint64_t h, double ratio,
                                        const unsigned char *packed)
{
    for (int j = 0; c->size && j < PROBE; j++) {
        const int slot = (int)((h + (uint64_t)j) % (uint64_t)c->size);
        const cache_entry *e = &c->entry[slot];
        if (!e->used)
            return NULL;
        if (e->hash == h && e->ratio == ratio &&
            memcmp(c->packed + (size_t)slot * c->bytes, packed, (size_t)c->bytes) == 0)
            return &e->res;
    }
    return NULL;
}

static void cache_put(mask_cache *c, uint64_t h, double ratio, const unsigned char *packed,
                      const vm_eval_result *res)
{
    if (!c->size)
        return;
    int slot = (int)(h % (uint64_t)c->size);
    for (int j = 0; j < PROBE; j++) {
        const int s = (int)((h + (uint64_t)j) % (uint64_t)c->size);
        if (!c->entry[s].used) {
            slot = s;
            break;
        }
    }
    cache_entry *e = &c->entry[slot];
    e->hash = h;
    e->ratio = ratio;
    e->used = 1;
    e->res = *res;
    memcpy(c->packed + (size_t)slot * c->bytes, packed, (size_t)c->bytes);
}

/* ---------- one thread's state ---------- */

typedef struct search_shared search_shared;
static int out_of_time(const search_shared *sh);

struct search_shared {
    const vm_space *space;
    const vm_target *target;
    const vm_forward_model *model;
    const vm_search_params *params;
    const vm_search_hooks *hooks;
    const vm_search_driver *driver; /* NULL in one process */
    double t_start, deadline;     /* deadline: INFINITY without max_time */
    double cpu_deadline;          /* job CPU seconds (vm_search_job_cpu); INFINITY: none */
    int dim, n_free;
    int gradient;                 /* the algorithm uses gradients */
    double scale;                 /* what NLopt sees of the objective (objective_scale) */
    int *free_index;              /* n_free */
    double *lo, *hi;              /* dim */
    int *replay_index;            /* n_starts x replay_width, -1 for none; NULL without replay */
    int replay_width;
    volatile int abort_all;       /* set (inside the critical section) when a hook failed */
    vm_error hook_err;
};

double vm_search_job_cpu(const vm_search_driver *driver)
{
    return driver && driver->cpu_seconds ? driver->cpu_seconds(driver->user) : vm_cpu_seconds();
}

/* The wall-clock limit (max_time) or the job's CPU budget (max_cpu) is spent, or (a worker)
 * rank 0 said the search is stopping. */
static int out_of_time(const search_shared *sh)
{
    return vm_clock_seconds() > sh->deadline ||
           (sh->cpu_deadline < INFINITY && vm_search_job_cpu(sh->driver) > sh->cpu_deadline) ||
           (sh->driver && sh->driver->halted && sh->driver->halted(sh->driver->user));
}

typedef struct thread_state {
    search_shared *sh;
    void *model_work;
    vm_space_work *space_work;
    unsigned char *mask, *packed;
    double *K, *w;
    double *dJ_dK, *dJ_dR, *grad_full; /* gradient scratch (gradient algorithms only) */
    mask_cache cache;
    /* the start in progress */
    nlopt_opt opt;
    int start, eval;
    int replay_ok;
    double *x_full;               /* dim */
    double best_obj, *best_x;     /* dim */
    int last_verified;            /* the last evaluation followed the full path */
    int restart_wanted;           /* params.restart: this NLopt run was stopped to restart */
    int same_count;               /* evaluations in a row with the objective last_obj */
    double last_obj;
    double restart_obj;           /* the best objective at the last restart */
    int round_start;              /* move_limit: the evaluation index that opened the round */
    double round_first;           /* its objective */
    long n_restarts;
    vm_eval_result best_res;
    long n_evals, n_forward, n_hits, n_replayed, n_failed;
    double forward_wall;
    double cpu_optimize, cpu_objective, cpu_evaluate; /* thread CPU seconds */
    int stopped;
} thread_state;

static void thread_free(thread_state *ts)
{
    if (ts->model_work)
        ts->sh->model->destroy(ts->model_work);
    vm_space_work_destroy(ts->space_work);
    free(ts->mask);
    free(ts->packed);
    free(ts->K);
    free(ts->w);
    free(ts->dJ_dK);
    free(ts->dJ_dR);
    free(ts->grad_full);
    free(ts->x_full);
    free(ts->best_x);
    cache_free(&ts->cache);
}

static vm_status thread_init(thread_state *ts, search_shared *sh, vm_error *err)
{
    memset(ts, 0, sizeof *ts);
    ts->sh = sh;
    const vm_mesh *mesh = vm_space_mesh(sh->space);
    const size_t NT = (size_t)mesh->n_nodes * (size_t)sh->target->n_times;
    const size_t D = (size_t)sh->dim;
    ts->mask = malloc((size_t)mesh->n_edges);
    ts->packed = malloc((size_t)(mesh->n_edges + 7) / 8);
    ts->K = malloc(sizeof(double) * NT);
    ts->w = malloc(sizeof(double) * NT);
    ts->x_full = malloc(sizeof(double) * D);
    ts->best_x = calloc(D, sizeof(double));
    int ok = ts->mask && ts->packed && ts->K && ts->w && ts->x_full && ts->best_x;
    if (sh->gradient) {
        ts->dJ_dK = malloc(sizeof(double) * NT);
        ts->dJ_dR = malloc(sizeof(double) * (size_t)mesh->n_edges);
        ts->grad_full = malloc(sizeof(double) * D);
        ok = ok && ts->dJ_dK && ts->dJ_dR && ts->grad_full;
    }
    /* The mask cache serves the mask spaces, where many parameter values map to one layout;
     * a continuous space seldom meets a layout twice. */
    const int cache = vm_space_differentiable(sh->space) ? 0 : sh->params->cache_size;
    if (!ok || !cache_init(&ts->cache, cache, mesh->n_edges))
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a search thread");
    vm_status st = vm_space_work_create(sh->space, &ts->space_work, err);
    if (st == VM_OK)
        st = sh->model->create(sh->model->config, mesh, sh->target, &ts->model_work, err);
    return st;
}

static int replay_lookup(const search_shared *sh, int start, int eval)
{
    if (!sh->replay_index || eval >= sh->replay_width)
        return -1;
    return sh->replay_index[(size_t)start * sh->replay_width + eval];
}

/* The two-level penalty P(x) = mean over the free parameters of 4 (x-lo)(hi-x)/(hi-lo)^2:
 * 0 at either bound, 1 in the middle. With grad, adds penalty * dP/dx to it. */
static double penalty(const search_shared *sh, const double *x, double *grad)
{
    double P = 0.0;
    const double scale = 1.0 / (sh->n_free > 0 ? sh->n_free : 1);
    for (int j = 0; j < sh->n_free; j++) {
        const int k = sh->free_index[j];
        const double lo = sh->lo[k], hi = sh->hi[k], w = hi - lo;
        const double v = x[k] < lo ? lo : x[k] > hi ? hi : x[k];
        P += 4 * (v - lo) * (hi - v) / (w * w) * scale;
        if (grad)
            grad[k] += sh->params->penalty * 4 * (lo + hi - 2 * v) / (w * w) * scale;
    }
    return P;
}

static void mark_failed(thread_state *ts, vm_eval_result *res)
{
    res->objective = INFINITY;
    for (int j = 0; j < VM_TARGET_MAX_TIMES; j++)
        res->error[j] = res->slope[j] = res->intercept[j] = res->r[j] = NAN;
    res->converged = 0;
    res->grad_norm = NAN;
    ts->n_failed++;
}

/* Evaluates the full parameter vector ts->x_full into *res (cache, then the model); with
 * `want_grad`, also dJ/dx into ts->grad_full (zero where the evaluation failed). */
static void evaluate(thread_state *ts, vm_eval_result *res, int want_grad)
{
    search_shared *sh = ts->sh;
    const vm_mesh *mesh = vm_space_mesh(sh->space);
    double ratio;
    vm_space_mask(sh->space, ts->space_work, ts->x_full, ts->mask, &ratio);
    pack(ts->mask, mesh->n_edges, ts->packed);
    const uint64_t h = hash_bytes(ts->packed, ts->cache.bytes, ratio);
    const vm_eval_result *hit = cache_find(&ts->cache, h, ratio, ts->packed);
    if (hit) {
        *res = *hit;
        res->cached = 1;
        res->wall = 0.0;
        ts->n_hits++;
        return;
    }
    const double t0 = vm_clock_seconds(), c0 = vm_clock_thread_cpu();
    memset(res, 0, sizeof *res);
    res->grad_norm = NAN;
    res->self_intersections = -1;
    vm_design *d = NULL;
    vm_error e;
    vm_error_clear(&e);
    vm_status st = vm_space_design_masked(sh->space, ts->x_full, ts->mask, ratio, &d, &e);
    if (st == VM_OK) {
        res->cost = d->cost;
        res->n_major = d->n_major;
        vm_forward_out fo = {.K = ts->K, .w = ts->w};
        st = sh->model->eval(ts->model_work, d, &fo, &e);
        if (st >= 0) {
            vm_objective_from_fields(sh->target, ts->K, ts->w, res);
            res->converged = fo.converged;
            res->verified = fo.verified;
            res->branch_jump = fo.branch_jump;
            res->self_intersections = fo.self_intersections;
        }
        if (st >= 0 && sh->params->penalty > 0 && isfinite(res->objective))
            res->objective += sh->params->penalty * penalty(sh, ts->x_full, NULL);
        if (st >= 0 && want_grad && isfinite(res->objective)) {
            vm_objective_gradient(sh->target, ts->K, ts->dJ_dK);
            st = sh->model->vjp(ts->model_work, ts->dJ_dK, ts->dJ_dR, &e);
            if (st >= 0) {
                vm_space_resistance_vjp(sh->space, ts->x_full, ts->dJ_dR, ts->grad_full);
                if (sh->params->penalty > 0)
                    penalty(sh, ts->x_full, ts->grad_full);
                double g2 = 0.0;
                for (int j = 0; j < sh->n_free; j++) {
                    const double gj = ts->grad_full[sh->free_index[j]];
                    g2 += gj * gj;
                }
                res->grad_norm = sqrt(g2);
                if (!isfinite(res->grad_norm))
                    st = VM_ERR_NUMERIC;
            }
        }
    }
    vm_design_destroy(d);
    ts->n_forward++;
    if (st < 0 || !isfinite(res->objective))
        mark_failed(ts, res);
    if (want_grad && !(res->grad_norm >= 0))
        memset(ts->grad_full, 0, sizeof(double) * (size_t)sh->dim);
    res->wall = vm_clock_seconds() - t0;
    ts->forward_wall += res->wall;
    ts->cpu_evaluate += vm_clock_thread_cpu() - c0;
    cache_put(&ts->cache, h, ratio, ts->packed, res);
}

static double objective_timed(unsigned n, const double *xf, double *grad, thread_state *ts);

/* The objective NLopt calls; its CPU time is kept apart from NLopt's own. */
static double objective(unsigned n, const double *xf, double *grad, void *data)
{
    thread_state *ts = data;
    const double c0 = vm_clock_thread_cpu();
    const double f = objective_timed(n, xf, grad, ts);
    const double scale = ts->sh->scale;
    if (scale != 1 && grad)
        for (unsigned j = 0; j < n; j++)
            grad[j] *= scale;
    ts->cpu_objective += vm_clock_thread_cpu() - c0;
    return scale * f;
}

static double objective_timed(unsigned n, const double *xf, double *grad, thread_state *ts)
{
    search_shared *sh = ts->sh;
    for (unsigned j = 0; j < n; j++)
        ts->x_full[sh->free_index[j]] = xf[j];
    if (sh->abort_all || out_of_time(sh) || (sh->hooks && sh->hooks->stop && *sh->hooks->stop)) {
        ts->stopped = 1;
        nlopt_force_stop(ts->opt);
        if (grad)
            memset(grad, 0, sizeof(double) * n);
        return FAILED_OBJECTIVE;
    }
    vm_eval_result res;
    int replayed = 0;
    if (ts->replay_ok) {
        const int r = replay_lookup(sh, ts->start, ts->eval);
        const vm_replay *rp = sh->hooks->replay;
        /* A row logged without a gradient cannot answer a gradient algorithm. */
        if (r >= 0 && (!grad || (rp->grad && !isnan(rp->grad[(size_t)r * sh->dim])))) {
            int same = 1;
            for (int j = 0; j < sh->dim && same; j++) {
                const double a = rp->x[(size_t)r * sh->dim + j], b = ts->x_full[j];
                same = fabs(a - b) <= 1e-12 * fmax(1.0, fabs(b));
            }
            if (same) {
                res = rp->res[r];
                if (grad)
                    memcpy(ts->grad_full, rp->grad + (size_t)r * sh->dim,
                           sizeof(double) * (size_t)sh->dim);
                replayed = 1;
                ts->n_replayed++;
            } else {
                ts->replay_ok = 0; /* the path diverged (e.g. another algorithm): go live */
            }
        } else {
            ts->replay_ok = 0;
        }
        /* Going live after a replay: no continuation state is held for this start. */
        if (!ts->replay_ok && sh->model->reset)
            sh->model->reset(ts->model_work);
    }
    if (!replayed)
        evaluate(ts, &res, grad != NULL);
    if (grad)
        for (unsigned j = 0; j < n; j++)
            grad[j] = ts->grad_full[sh->free_index[j]];
    ts->n_evals++;
    /* The best of a start is the best verified evaluation (K from the full path, as a run of
     * the layout gives it): a continuation evaluation guides the algorithm but is never the
     * answer. */
    ts->last_verified = res.verified;
    if (res.verified && res.objective < ts->best_obj) {
        ts->best_obj = res.objective;
        memcpy(ts->best_x, ts->x_full, sizeof(double) * (size_t)sh->dim);
        ts->best_res = res;
    }
    if (!replayed && sh->hooks && sh->hooks->trial) {
        const vm_mesh *mesh = vm_space_mesh(sh->space);
        vm_trial tr = {.start = ts->start,
                       .eval = ts->eval,
                       .dim = sh->dim,
                       .x = ts->x_full,
                       .grad = grad ? ts->grad_full : NULL,
                       .mask = ts->mask,
                       .n_edges = mesh->n_edges,
                       .res = &res,
                       .elapsed = vm_clock_seconds() - sh->t_start};
#pragma omp critical(vm_hdf5)
        {
            if (!sh->abort_all) {
                vm_error e;
                vm_error_clear(&e);
                if (sh->hooks->trial(sh->hooks->user, &tr, &e) < 0) {
                    sh->abort_all = 1;
                    sh->hook_err = e;
                }
            }
        }
    }
    if (ts->eval == ts->round_start)
        ts->round_first = res.objective;
    ts->eval++;
    /* params.restart: a branch jump, or a run whose steps have shrunk to nothing. */
    if (sh->gradient && sh->params->restart && ts->opt) {
        ts->same_count = res.objective == ts->last_obj ? ts->same_count + 1 : 0;
        ts->last_obj = res.objective;
        if ((res.branch_jump && !sh->params->jump_continue) ||
            ts->same_count + 1 >= VM_SEARCH_STALL) {
            ts->restart_wanted = 1;
            nlopt_force_stop(ts->opt);
        }
    }
    return isfinite(res.objective) ? res.objective : FAILED_OBJECTIVE;
}

/* Runs start s on this thread. */
static void run_start(thread_state *ts, int s, int *nlopt_code)
{
    search_shared *sh = ts->sh;
    const vm_search_params *p = sh->params;
    ts->start = s;
    ts->eval = 0;
    ts->replay_ok = sh->replay_index != NULL;
    if (sh->model->reset)
        sh->model->reset(ts->model_work);
    vm_search_start_point(sh->space, p, s, ts->x_full);
    for (int j = 0; j < sh->dim; j++)
        if (sh->lo[j] == sh->hi[j])
            ts->x_full[j] = sh->lo[j];
    if (sh->n_free == 0) {
        objective(0, NULL, NULL, ts);
        *nlopt_code = NLOPT_SUCCESS;
        return;
    }
    nlopt_algorithm alg = NLOPT_LN_SBPLX;
    algorithm_allowed(p->algorithm, &alg);
    const unsigned n = (unsigned)sh->n_free;
    double *lo = malloc(sizeof(double) * n), *hi = malloc(sizeof(double) * n);
    double *xf = malloc(sizeof(double) * n), *dx = malloc(sizeof(double) * n);
    double *tlo = NULL, *thi = NULL; /* move_limit's bounds */
    ts->opt = lo && hi && xf && dx ? nlopt_create(alg, n) : NULL;
    if (!ts->opt) {
        *nlopt_code = NLOPT_OUT_OF_MEMORY;
        goto done;
    }
    for (unsigned j = 0; j < n; j++) {
        const int k = sh->free_index[j];
        lo[j] = sh->lo[k];
        hi[j] = sh->hi[k];
        xf[j] = ts->x_full[k];
        dx[j] = p->initial_step * (hi[j] - lo[j]);
    }
    /* Stochastic algorithms draw from NLopt's generator, which is thread-local in Debian's
     * build: seeding it per start makes the start's path independent of the thread. */
    nlopt_srand(p->seed * 7919UL + (unsigned long)s);
    double f = 0.0;
    ts->same_count = 0;
    ts->last_obj = NAN;
    ts->restart_obj = NAN;
    int restarts = 0; /* of this start */
    /* move_limit: the trust region's bounds about the round's start point. */
    const int rounds = sh->gradient && p->move_limit > 0;
    double limit = p->move_limit;
    if (rounds) {
        tlo = malloc(sizeof(double) * n);
        thi = malloc(sizeof(double) * n);
        if (!tlo || !thi) {
            *nlopt_code = NLOPT_OUT_OF_MEMORY;
            goto done;
        }
    }
    for (;;) {
        int maxeval = p->max_evals - ts->eval;
        if (rounds) {
            for (unsigned j = 0; j < n; j++) {
                const double r = limit * (hi[j] - lo[j]);
                tlo[j] = fmax(lo[j], xf[j] - r);
                thi[j] = fmin(hi[j], xf[j] + r);
            }
            if (maxeval > VM_SEARCH_ROUND)
                maxeval = VM_SEARCH_ROUND;
            ts->round_start = ts->eval;
            ts->round_first = NAN;
        }
        nlopt_set_lower_bounds(ts->opt, rounds ? tlo : lo);
        nlopt_set_upper_bounds(ts->opt, rounds ? thi : hi);
        nlopt_set_min_objective(ts->opt, objective, ts);
        nlopt_set_maxeval(ts->opt, maxeval);
        if (p->inner_maxeval > 0 && (alg == NLOPT_LD_MMA || alg == NLOPT_LD_CCSAQ))
            nlopt_set_param(ts->opt, "inner_maxeval", p->inner_maxeval);
        if (p->xtol_rel > 0)
            nlopt_set_xtol_rel(ts->opt, p->xtol_rel);
        if (p->initial_step > 0 && alg != NLOPT_GN_CRS2_LM && alg != NLOPT_GN_ISRES &&
            alg != NLOPT_GN_DIRECT_L && alg != NLOPT_GN_DIRECT && alg != NLOPT_GN_ESCH &&
            !sh->gradient)
            nlopt_set_initial_step(ts->opt, dx);
        /* The time limit is enforced by the objective through the shared deadline rather
         * than nlopt_set_maxtime, so that all starts stop together. */
        ts->restart_wanted = 0;
        const double c0 = vm_clock_thread_cpu(), obj0 = ts->cpu_objective;
        *nlopt_code = (int)nlopt_optimize(ts->opt, xf, &f);
        ts->cpu_optimize += vm_clock_thread_cpu() - c0 - (ts->cpu_objective - obj0);
        if (rounds && !ts->restart_wanted && !ts->stopped && !sh->abort_all &&
            ts->eval < p->max_evals && *nlopt_code > 0) {
            /* The round ended: widen the region after a success, narrow it otherwise, and
             * go on from the round's best point (xf) with the continuation state as it is. */
            const double fu = f / sh->scale;
            limit = fu < ts->round_first ? fmin(1.0, 2 * limit) : fmax(1e-3, 0.5 * limit);
            nlopt_destroy(ts->opt);
            ts->opt = nlopt_create(alg, n);
            if (!ts->opt) {
                *nlopt_code = NLOPT_OUT_OF_MEMORY;
                break;
            }
            continue;
        }
        if (!ts->restart_wanted || ts->stopped || sh->abort_all || ts->eval >= p->max_evals ||
            !isfinite(ts->best_obj))
            break;
        /* params.restart: a fresh NLopt run from the best verified point. The continuation
         * state is kept only when the last evaluation was the full path of that point. */
        ts->n_restarts++;
        const int at_best = ts->last_verified &&
                            memcmp(ts->x_full, ts->best_x, sizeof(double) * (size_t)sh->dim) == 0;
        if (!at_best && sh->model->reset)
            sh->model->reset(ts->model_work);
        for (unsigned j = 0; j < n; j++)
            xf[j] = ts->best_x[sh->free_index[j]];
        /* From the same best point as the last restart, a fresh run would retrace the same
         * steps to the same jump (seen: a 10-evaluation cycle): perturb the point by a tenth
         * of `perturbation` of the box, from a generator of (seed, start, restart). */
        /* (per-start counts only: the thread's totals depend on the schedule) */
        if (++restarts > 1 && ts->best_obj == ts->restart_obj) {
            uint64_t state = (uint64_t)p->seed * 0x9e3779b97f4a7c15ULL +
                             (uint64_t)s * 0x100000001b3ULL + (uint64_t)restarts;
            for (unsigned j = 0; j < n; j++) {
                const double u = (double)(splitmix(&state) >> 11) * 0x1.0p-53;
                const double v = xf[j] + 0.1 * p->perturbation * (hi[j] - lo[j]) * (2 * u - 1);
                xf[j] = v < lo[j] ? lo[j] : v > hi[j] ? hi[j] : v;
            }
            if (sh->model->reset)
                sh->model->reset(ts->model_work);
        }
        ts->restart_obj = ts->best_obj;
        ts->same_count = 0;
        ts->last_obj = NAN;
        nlopt_destroy(ts->opt);
        ts->opt = nlopt_create(alg, n);
        if (!ts->opt) {
            *nlopt_code = NLOPT_OUT_OF_MEMORY;
            goto done;
        }
    }
    /* The algorithm's answer, when its last evaluation was a continuation one, once more on
     * the full path (a reset forgets the continuation state), so it can be the start's best. */
    if (!ts->last_verified && sh->model->reset && !ts->stopped && !sh->abort_all) {
        sh->model->reset(ts->model_work);
        double *g = sh->gradient ? malloc(sizeof(double) * n) : NULL;
        if (!sh->gradient || g)
            objective(n, xf, g, ts);
        free(g);
    }
    nlopt_destroy(ts->opt);
    ts->opt = NULL;
done:
    free(lo);
    free(hi);
    free(tlo);
    free(thi);
    free(xf);
    free(dx);
}

vm_status vm_search_check(const vm_space *space, const vm_forward_model *model,
                          const vm_search_params *params, vm_error *err)
{
    if (!is_gradient_algorithm(params->algorithm))
        return VM_OK;
    if (!vm_space_differentiable(space))
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.algorithm = %s needs gradients, and the %s space maps its "
                            "parameters to a layout piecewise-constantly (no gradient): use "
                            "space = edges, or a derivative-free algorithm (GN_*, LN_*)",
                            params->algorithm,
                            vm_space_kind_name(vm_space_get_params(space)->kind));
    if (!model->vjp)
        return vm_error_set(err, VM_ERR_INVALID,
                            "search.algorithm = %s needs gradients, and this forward model has "
                            "none",
                            params->algorithm);
    return VM_OK;
}

struct vm_search_remote {
    search_shared *sh;
    int n_starts, next;       /* next: under critical vm_search_claim */
    int *codes;
    double *start_best, *start_x;
    vm_eval_result *start_res;
    long n_evals, n_forward, n_hits, n_replayed, n_failed, n_restarts;
    int any_stopped;
};

static int search_stopping(const search_shared *sh)
{
    return sh->abort_all || out_of_time(sh) ||
           (sh->hooks && sh->hooks->stop && *sh->hooks->stop);
}

int vm_search_remote_stopping(const vm_search_remote *r)
{
    return search_stopping(r->sh);
}

int vm_search_remote_next(vm_search_remote *r)
{
    int s = -1;
#pragma omp critical(vm_search_claim)
    {
        if (search_stopping(r->sh)) {
            r->any_stopped = r->next < r->n_starts;
        } else if (r->next < r->n_starts) {
            s = r->next++;
        }
    }
    return s;
}

int vm_search_remote_dim(const vm_search_remote *r)
{
    return r->sh->dim;
}

int vm_search_remote_n_starts(const vm_search_remote *r)
{
    return r->n_starts;
}

void vm_search_remote_trial(vm_search_remote *r, const vm_trial *tr)
{
    search_shared *sh = r->sh;
    if (!sh->hooks || !sh->hooks->trial)
        return;
#pragma omp critical(vm_hdf5)
    {
        if (!sh->abort_all) {
            vm_error e;
            vm_error_clear(&e);
            if (sh->hooks->trial(sh->hooks->user, tr, &e) < 0) {
                sh->abort_all = 1;
                sh->hook_err = e;
            }
        }
    }
}

void vm_search_remote_done(vm_search_remote *r, const vm_start_result *res)
{
    const int s = res->start;
    if (s < 0 || s >= r->n_starts)
        return;
    r->codes[s] = res->code;
    r->start_best[s] = res->best_obj;
    memcpy(r->start_x + (size_t)s * (size_t)r->sh->dim, res->best_x,
           sizeof(double) * (size_t)r->sh->dim);
    r->start_res[s] = res->best_res;
    r->n_evals += res->n_evals;
    r->n_forward += res->n_forward;
    r->n_hits += res->n_hits;
    r->n_replayed += res->n_replayed;
    r->n_failed += res->n_failed;
    r->n_restarts += res->n_restarts;
    r->any_stopped |= res->stopped;
}

vm_status vm_search(const vm_space *space, const vm_target *target,
                    const vm_forward_model *model, const vm_search_params *params,
                    const vm_search_hooks *hooks, vm_search_summary *summary, vm_error *err)
{
    return vm_search_driven(space, target, model, params, hooks, NULL, summary, err);
}

vm_status vm_search_driven(const vm_space *space, const vm_target *target,
                           const vm_forward_model *model, const vm_search_params *params,
                           const vm_search_hooks *hooks, const vm_search_driver *driver,
                           vm_search_summary *summary, vm_error *err)
{
    if (summary)
        memset(summary, 0, sizeof *summary);
    vm_status st = vm_search_params_check(params, err);
    if (st != VM_OK)
        return st;
    if (!space || !target || !model || !model->eval || !summary)
        return vm_error_set(err, VM_ERR_INVALID, "vm_search: NULL argument");
    if (target->n_nodes != vm_space_mesh(space)->n_nodes)
        return vm_error_set(err, VM_ERR_INVALID,
                            "target has %d nodes, the search space's mesh %d", target->n_nodes,
                            vm_space_mesh(space)->n_nodes);
    if ((st = vm_search_check(space, model, params, err)) != VM_OK)
        return st;
    const int gradient = is_gradient_algorithm(params->algorithm);
    summary->best_objective = INFINITY;
    summary->best_start = -1;

    search_shared sh;
    memset(&sh, 0, sizeof sh);
    sh.space = space;
    sh.target = target;
    sh.model = model;
    sh.params = params;
    sh.hooks = hooks;
    sh.gradient = gradient;
    sh.scale = params->objective_scale > 0 ? params->objective_scale : 1.0;
    sh.dim = vm_space_dim(space);
    const size_t D = (size_t)sh.dim;
    const int S = params->n_starts;
    int *codes = malloc(sizeof(int) * (size_t)S);
    double *start_best = malloc(sizeof(double) * (size_t)S);
    double *start_x = malloc(sizeof(double) * (size_t)S * D);
    vm_eval_result *start_res = malloc(sizeof(vm_eval_result) * (size_t)S);
    sh.lo = malloc(sizeof(double) * D);
    sh.hi = malloc(sizeof(double) * D);
    sh.free_index = malloc(sizeof(int) * D);
    summary->best_x = calloc(D, sizeof(double));
    if (!codes || !start_best || !start_x || !start_res || !sh.lo || !sh.hi || !sh.free_index ||
        !summary->best_x) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    vm_space_bounds(space, sh.lo, sh.hi);
    for (int j = 0; j < sh.dim; j++)
        if (sh.hi[j] > sh.lo[j])
            sh.free_index[sh.n_free++] = j;
    if (hooks && hooks->replay && hooks->replay->n > 0) {
        const vm_replay *rp = hooks->replay;
        int width = 0;
        for (int r = 0; r < rp->n; r++)
            if (rp->eval[r] + 1 > width)
                width = rp->eval[r] + 1;
        sh.replay_width = width;
        sh.replay_index = malloc(sizeof(int) * (size_t)S * (size_t)width);
        if (!sh.replay_index) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory for the replay index");
            goto done;
        }
        for (size_t j = 0; j < (size_t)S * (size_t)width; j++)
            sh.replay_index[j] = -1;
        for (int r = 0; r < rp->n; r++)
            if (rp->start[r] >= 0 && rp->start[r] < S && rp->eval[r] >= 0)
                sh.replay_index[(size_t)rp->start[r] * width + rp->eval[r]] = r;
    }
    sh.t_start = vm_clock_seconds();
    sh.deadline = params->max_time > 0 ? sh.t_start + params->max_time : INFINITY;
    sh.driver = driver;
    const double cpu_start = vm_search_job_cpu(driver);
    sh.cpu_deadline = params->max_cpu > 0 && !(driver && driver->halted)
                          ? cpu_start + params->max_cpu
                          : INFINITY;

    for (int s = 0; s < S; s++) {
        codes[s] = 0;
        start_best[s] = INFINITY;
    }
    vm_status thread_status = VM_OK;
    vm_error thread_err;
    vm_error_clear(&thread_err);
    long n_evals = 0, n_forward = 0, n_hits = 0, n_replayed = 0, n_failed = 0, n_restarts = 0;
    double cpu_opt = 0, cpu_obj = 0, cpu_eval = 0;
    int any_stopped = 0;
    const int T = driver && driver->serve && driver->serve_only ? 0
                  : params->n_threads < S                         ? params->n_threads
                                                                  : S;
    vm_search_remote remote = {.sh = &sh,
                               .n_starts = S,
                               .codes = codes,
                               .start_best = start_best,
                               .start_x = start_x,
                               .start_res = start_res};
    /* With a serving driver (rank 0 of an MPI search), thread 0 serves the other ranks. */
    const int serving = driver && driver->serve;

#pragma omp parallel num_threads(T + serving) reduction(+ : n_evals, n_forward, n_hits, \
                                                          n_replayed, n_failed, n_restarts, \
                                                          cpu_opt, cpu_obj, cpu_eval) \
    reduction(| : any_stopped)
    {
        const int serve = serving && omp_get_thread_num() == 0;
        const int thread = omp_get_thread_num() - serving;
        thread_state ts;
        memset(&ts, 0, sizeof ts);
        vm_error e;
        vm_error_clear(&e);
        const vm_status ist = serve ? VM_OK : thread_init(&ts, &sh, &e);
        if (ist != VM_OK) {
#pragma omp critical(vm_search_err)
            {
                thread_status = ist;
                thread_err = e;
            }
        }
#pragma omp barrier
        if (serve) {
            driver->serve(driver->user, &remote);
        } else if (driver) {
            /* Starts as the driver hands them out: from rank 0's shared counter, or asked
             * of rank 0 by a worker. A thread that could not start still answers every
             * start it is given (as not run), so that rank 0 does not wait for it. */
            for (;;) {
                const int s = driver->claim ? driver->claim(driver->user, thread)
                                            : vm_search_remote_next(&remote);
                if (s < 0 || s >= S)
                    break;
                vm_start_result r = {
                    .start = s, .best_obj = INFINITY, .dim = sh.dim, .best_x = ts.best_x};
                const long e0 = ts.n_evals, f0 = ts.n_forward, h0 = ts.n_hits,
                           r0 = ts.n_replayed, x0 = ts.n_failed, q0 = ts.n_restarts;
                if (thread_status != VM_OK || search_stopping(&sh)) {
                    any_stopped = 1;
                    r.stopped = 1;
                    if (ts.best_x)
                        memset(ts.best_x, 0, sizeof(double) * D);
                } else {
                    ts.best_obj = INFINITY;
                    ts.stopped = 0;
                    run_start(&ts, s, &r.code);
                    r.best_obj = ts.best_obj;
                    r.best_res = ts.best_res;
                    r.stopped = ts.stopped;
                    any_stopped |= ts.stopped;
                }
                r.n_evals = ts.n_evals - e0;
                r.n_forward = ts.n_forward - f0;
                r.n_hits = ts.n_hits - h0;
                r.n_replayed = ts.n_replayed - r0;
                r.n_failed = ts.n_failed - x0;
                r.n_restarts = ts.n_restarts - q0;
                codes[s] = r.code;
                start_best[s] = r.best_obj;
                if (ts.best_x)
                    memcpy(start_x + (size_t)s * D, ts.best_x, sizeof(double) * D);
                else
                    memset(start_x + (size_t)s * D, 0, sizeof(double) * D);
                start_res[s] = r.best_res;
                if (!ts.best_x)
                    r.best_x = start_x + (size_t)s * D;
                if (driver->finished)
                    driver->finished(driver->user, thread, &r);
            }
        } else if (thread_status == VM_OK) {
#pragma omp for schedule(dynamic, 1)
            for (int s = 0; s < S; s++) {
                if (sh.abort_all || out_of_time(&sh) || (hooks && hooks->stop && *hooks->stop)) {
                    any_stopped = 1;
                    continue;
                }
                ts.best_obj = INFINITY;
                ts.stopped = 0;
                run_start(&ts, s, &codes[s]);
                start_best[s] = ts.best_obj;
                memcpy(start_x + (size_t)s * D, ts.best_x, sizeof(double) * D);
                start_res[s] = ts.best_res;
                any_stopped |= ts.stopped;
            }
        }
        if (!serve) {
            n_evals += ts.n_evals;
            n_forward += ts.n_forward;
            n_hits += ts.n_hits;
            n_replayed += ts.n_replayed;
            n_failed += ts.n_failed;
            n_restarts += ts.n_restarts;
            cpu_opt += ts.cpu_optimize;
            cpu_obj += ts.cpu_objective;
            cpu_eval += ts.cpu_evaluate;
            thread_free(&ts);
        }
    }
    n_evals += remote.n_evals;
    n_forward += remote.n_forward;
    n_hits += remote.n_hits;
    n_replayed += remote.n_replayed;
    n_failed += remote.n_failed;
    n_restarts += remote.n_restarts;
    any_stopped |= remote.any_stopped;
    if (thread_status != VM_OK) {
        st = thread_status;
        if (err)
            *err = thread_err;
        goto done;
    }
    summary->wall = vm_clock_seconds() - sh.t_start;
    summary->cpu = vm_search_job_cpu(driver) - cpu_start;
    summary->n_evals = n_evals;
    summary->n_forward = n_forward;
    summary->n_cache_hits = n_hits;
    summary->n_replayed = n_replayed;
    summary->n_failed = n_failed;
    summary->n_restarts = n_restarts;
    summary->cpu_optimizer = cpu_opt;
    summary->cpu_objective = cpu_obj;
    summary->cpu_evaluate = cpu_eval;
    summary->evals_per_second = summary->wall > 0 ? n_forward / summary->wall : 0;
    summary->stopped = any_stopped || sh.abort_all;
    for (int s = 0; s < S; s++) {
        if (s < 64)
            summary->nlopt_result[s] = codes[s];
        /* Lowest start wins a tie, so the answer does not depend on scheduling. */
        if (start_best[s] < summary->best_objective) {
            summary->best_objective = start_best[s];
            summary->best_start = s;
            memcpy(summary->best_x, start_x + (size_t)s * D, sizeof(double) * D);
            summary->best = start_res[s];
        }
    }
    if (sh.abort_all) {
        st = sh.hook_err.status < 0 ? sh.hook_err.status : VM_ERR_IO;
        if (err)
            *err = sh.hook_err;
    } else {
        st = summary->stopped ? VM_WARN_STOPPED : VM_OK;
    }
done:
    if (st < 0)
        vm_search_summary_free(summary);
    free(sh.replay_index);
    free(sh.lo);
    free(sh.hi);
    free(sh.free_index);
    free(codes);
    free(start_best);
    free(start_x);
    free(start_res);
    return st;
}
