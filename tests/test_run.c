/* The run pipeline end to end on small scenes: the result layout, agreement with the flow
 * module called directly, stopping midway, refusing bad input before any file exists,
 * reproducibility, flow-only and prescribed-field scenes, and a result sink in memory. */
#include <hdf5.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"
#include "veinmorph/run.h"
#include "veinmorph/scene.h"
#include "vmtest.h"
#include "describe_check.h"
#include "pipeline/run_internal.h"

static const char small_scene[] = "[mesh]\nmidline = 9\nhalf_rows = 4\n"
                                  "[design]\nfamily = fork\nrows = 0 4\n"
                                  "[flow]\nt_end = 10\n"
                                  "[analysis]\nregression_t_min = 1\nregression_t_max = 5\n";

static vm_scene *load(const char *name, const char *const *sets, int n_sets)
{
    vm_scene *sc = NULL;
    vm_error err;
    if (vm_scene_load(vm_test_path(name), sets, n_sets, &sc, &err) != VM_OK)
        fprintf(stderr, "load %s: %s\n", name, err.message);
    return sc;
}

/* Reads a whole dataset as doubles; returns the element count (0 when absent). */
static long read_all(hid_t file, const char *name, double **out, hsize_t dims[3])
{
    *out = NULL;
    if (H5Lexists(file, name, H5P_DEFAULT) <= 0)
        return 0;
    hid_t d = H5Dopen2(file, name, H5P_DEFAULT);
    hid_t s = H5Dget_space(d);
    dims[0] = dims[1] = dims[2] = 1;
    H5Sget_simple_extent_dims(s, dims, NULL);
    const long n = (long)H5Sget_simple_extent_npoints(s);
    *out = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, *out);
    H5Sclose(s);
    H5Dclose(d);
    return n;
}

static long long root_int(hid_t file, const char *name)
{
    long long v = -1;
    if (H5Aexists(file, name) > 0) {
        hid_t a = H5Aopen(file, name, H5P_DEFAULT);
        H5Aread(a, H5T_NATIVE_LLONG, &v);
        H5Aclose(a);
    }
    return v;
}

static void test_layout_and_flow_agreement(void)
{
    vm_test_write("small.ini", small_scene);
    vm_scene *sc = load("small.ini", NULL, 0);
    if (!sc)
        return;
    vm_error err;
    vm_run_summary sum;
    const char *out = vm_test_path("small.h5");
    const time_t t_start = time(NULL);
    const vm_run_hooks hooks = {.command_line = "veinmorph run 'small scene.ini' --set a.b=c"};
    CHECK(vm_run(sc, out, &hooks, &sum, &err) == VM_OK, "%s", err.message);
    CHECK(sum.n_outputs == 11 && sum.n_shapes == 11 && sum.n_converged == 11,
          "outputs %d shapes %d converged %d", sum.n_outputs, sum.n_shapes, sum.n_converged);

    hid_t f = H5Fopen(out, H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(f >= 0, "cannot open %s", out);
    if (f < 0) {
        vm_scene_destroy(sc);
        return;
    }
    CHECK(root_int(f, "complete") == 1, "complete = %lld", root_int(f, "complete"));
    /* Every dataset says its units and what it holds; the root says where it came from. */
    CHECK(vm_test_check_described(f) == 27, "a shape run writes 27 datasets");
    vm_test_check_provenance(f, hooks.command_line, t_start);
    char text[256];
    CHECK(vm_test_text_attr(f, "flow/time", text, sizeof text) == -1, "no stray attribute");
    hid_t dk = H5Dopen2(f, "/shape/gaussian_curvature", H5P_DEFAULT);
    CHECK(vm_test_text_attr(dk, "units", text, sizeof text) == 0 &&
              strcmp(text, "1/length^2 (length in the unit of rho0)") == 0,
          "curvature units '%s'", text);
    H5Dclose(dk);
    double *t, *w, *x, *conv, *rt, *K;
    hsize_t d[3];
    CHECK(read_all(f, "/flow/time", &t, d) == 11 && t[10] == 10.0, "time");
    const long nw = read_all(f, "/flow/relative_fluid", &w, d);
    vm_mesh *mesh = NULL;
    vm_mesh_create(9, 4, &mesh, NULL);
    const int N = mesh->n_nodes;
    CHECK(nw == 11L * N && d[0] == 11 && d[1] == (hsize_t)N, "relative_fluid %ld", nw);
    CHECK(read_all(f, "/shape/positions", &x, d) == 11L * N * 3 && d[2] == 3, "positions");
    CHECK(read_all(f, "/shape/converged", &conv, d) == 11, "converged");
    CHECK(read_all(f, "/regression/time", &rt, d) == 5 && rt[0] == 1.0 && rt[4] == 5.0,
          "regression window");
    CHECK(read_all(f, "/shape/gaussian_curvature", &K, d) == 11L * N, "curvature");

    /* The stored w is what the flow module gives for the same design and parameters. */
    vm_design *des = NULL;
    vm_flow *flow = NULL;
    vm_flow_params fp = vm_flow_params_default();
    if (w && vm_design_build(mesh, &sc->design, &des, &err) == VM_OK &&
        vm_flow_create(mesh, des->resistance, &fp, &flow, &err) == VM_OK) {
        double worst = 0.0;
        for (int j = 0; j <= 10; j++) {
            vm_flow_advance(flow, j, &err);
            const double *wf = vm_flow_relative_fluid(flow);
            for (int v = 0; v < N; v++)
                worst = fmax(worst, fabs(wf[v] - w[(size_t)j * N + v]));
        }
        CHECK(worst == 0.0, "stored w differs from the flow's by %.3g", worst);
    }
    /* Curvature is zero on the boundary, and the sheet has buckled (nonzero K) by t = 10. */
    double kmax = 0.0, kbound = 0.0;
    for (int v = 0; K && v < N; v++) {
        kmax = fmax(kmax, fabs(K[10L * N + v]));
        if (mesh->boundary[v])
            kbound = fmax(kbound, fabs(K[10L * N + v]));
    }
    CHECK(kbound == 0.0 && kmax > 1e-4, "K boundary %.3g, max %.3g", kbound, kmax);
    vm_flow_destroy(flow);
    vm_design_destroy(des);
    vm_mesh_destroy(mesh);
    free(t), free(w), free(x), free(conv), free(rt), free(K);
    H5Fclose(f);

    /* Same scene, same seed: the same positions, bit for bit. */
    const char *out2 = vm_test_path("small2.h5");
    CHECK(vm_run(sc, out2, NULL, NULL, &err) == VM_OK, "%s", err.message);
    hid_t f1 = H5Fopen(out, H5F_ACC_RDONLY, H5P_DEFAULT);
    hid_t f2 = H5Fopen(out2, H5F_ACC_RDONLY, H5P_DEFAULT);
    double *x1, *x2;
    const long n1 = read_all(f1, "/shape/positions", &x1, d);
    const long n2 = read_all(f2, "/shape/positions", &x2, d);
    CHECK(n1 == n2 && n1 > 0 && memcmp(x1, x2, sizeof(double) * (size_t)n1) == 0,
          "positions differ between two identical runs");
    free(x1), free(x2);
    H5Fclose(f1);
    H5Fclose(f2);
    vm_scene_destroy(sc);
}

static void stop_at_three(void *user, const vm_run_progress *p)
{
    volatile sig_atomic_t *stop = user;
    if (p->index == 3)
        *stop = 1;
}

static void test_stop_midway(void)
{
    vm_scene *sc = load("small.ini", NULL, 0);
    if (!sc)
        return;
    volatile sig_atomic_t stop = 0;
    vm_run_hooks hooks = {.progress = stop_at_three, .user = (void *)&stop, .stop = &stop};
    vm_error err;
    vm_run_summary sum;
    const char *out = vm_test_path("stopped.h5");
    CHECK(vm_run(sc, out, &hooks, &sum, &err) == VM_ERR_INTERRUPTED, "status: %s", err.message);
    CHECK(sum.n_outputs == 4, "kept %d output times", sum.n_outputs);
    hid_t f = H5Fopen(out, H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(f >= 0, "stopped run left no readable file");
    if (f >= 0) {
        double *t, *x;
        hsize_t d[3];
        CHECK(root_int(f, "complete") == 0, "complete = %lld", root_int(f, "complete"));
        CHECK(read_all(f, "/flow/time", &t, d) == 4, "times kept");
        CHECK(read_all(f, "/shape/positions", &x, d) > 0 && d[0] == 4, "positions kept %llu",
              (unsigned long long)d[0]);
        free(t), free(x);
        H5Fclose(f);
    }
    vm_scene_destroy(sc);
}

static void test_refusals_leave_no_file(void)
{
    /* Explicit Euler far beyond its stability bound (about 2 C Rc = 2e-4 here) is refused
     * when the flow is built, before any file exists. */
    const char *sets[] = {"flow.integrator=euler", "flow.C=0.01", "flow.Rc=0.01"};
    vm_scene *sc = load("small.ini", sets, 3);
    CHECK(sc != NULL, "scene with euler did not load");
    if (sc) {
        vm_error err;
        const char *out = vm_test_path("unstable.h5");
        const vm_status st = vm_run(sc, out, NULL, NULL, &err);
        CHECK(st == VM_ERR_UNSTABLE && strstr(err.message, "bdf2"), "euler: %d %s", st,
              err.message);
        CHECK(access(out, F_OK) != 0, "a refused run left %s", out);
        vm_scene_destroy(sc);
    }
    /* An output folder that does not exist: a clear error naming the path. */
    sc = load("small.ini", NULL, 0);
    if (sc) {
        vm_error err;
        const vm_status st = vm_run(sc, "/nonexistent-dir/x.h5", NULL, NULL, &err);
        CHECK(st == VM_ERR_IO && strstr(err.message, "/nonexistent-dir/x.h5"), "%s", err.message);
        vm_scene_destroy(sc);
    }
}

static void test_flow_only_and_prescribed(void)
{
    const char *sets[] = {"mechanics.enabled=false", "output.store=relative_fluid"};
    vm_scene *sc = load("small.ini", sets, 2);
    if (sc) {
        vm_error err;
        const char *out = vm_test_path("flowonly.h5");
        CHECK(vm_run(sc, out, NULL, NULL, &err) == VM_OK, "%s", err.message);
        hid_t f = H5Fopen(out, H5F_ACC_RDONLY, H5P_DEFAULT);
        CHECK(H5Lexists(f, "/shape", H5P_DEFAULT) == 0, "flow-only scene wrote /shape");
        CHECK(vm_test_check_described(f) == 9, "a flow-only run storing w writes 9 datasets");
        vm_test_check_provenance(f, "", 0); /* no hooks: an empty command line */
        CHECK(H5Lexists(f, "/flow/pressure", H5P_DEFAULT) == 0, "store excluded pressure");
        CHECK(H5Lexists(f, "/flow/relative_fluid", H5P_DEFAULT) > 0, "relative_fluid missing");
        H5Fclose(f);
        vm_scene_destroy(sc);
    }

    /* A prescribed uniform field: no flow network, no design; uniform growth keeps the sheet
     * flat, so K is zero to rounding everywhere. */
    vm_mesh *mesh = NULL;
    vm_mesh_create(9, 4, &mesh, NULL);
    FILE *csv = fopen(vm_test_path("field.csv"), "w");
    for (int v = 0; csv && v < mesh->n_nodes; v++)
        fprintf(csv, "%s0.5", v ? "," : "");
    if (csv) {
        fputc('\n', csv);
        fclose(csv);
    }
    char scene[512];
    snprintf(scene, sizeof scene,
             "[mesh]\nmidline = 9\nhalf_rows = 4\n[mechanics]\nfluid_field = field.csv\n");
    vm_test_write("prescribed.ini", scene);
    sc = load("prescribed.ini", NULL, 0);
    if (sc) {
        vm_error err;
        const char *out = vm_test_path("prescribed.h5");
        CHECK(vm_run(sc, out, NULL, NULL, &err) == VM_OK, "%s", err.message);
        hid_t f = H5Fopen(out, H5F_ACC_RDONLY, H5P_DEFAULT);
        double *K;
        hsize_t d[3];
        const long n = read_all(f, "/shape/gaussian_curvature", &K, d);
        double kmax = 0.0;
        for (long j = 0; j < n; j++)
            kmax = fmax(kmax, fabs(K[j]));
        CHECK(n == mesh->n_nodes && kmax < 1e-8, "n %ld, max |K| %.3g", n, kmax);
        vm_test_check_described(f);
        CHECK(H5Lexists(f, "/design", H5P_DEFAULT) == 0 &&
                  H5Lexists(f, "/flow/pressure", H5P_DEFAULT) == 0,
              "prescribed scene built a flow network");
        free(K);
        H5Fclose(f);
        vm_scene_destroy(sc);
    }
    vm_mesh_destroy(mesh);
}

/* A result sink in memory (pipeline/sink.h): the seam that needs no file. It keeps the
 * relative fluid and curvature of every output time, counts the calls in order, and fails
 * put_time at output `fail_at` (-1: never). */
typedef struct memory_sink {
    vm_sink base;
    int n_nodes, begins, times, summaries, ends, last_complete, order_ok, fail_at;
    double *w, *K; /* 11 x n_nodes */
    vm_run_summary sum;
} memory_sink;

static vm_status mem_begin(vm_sink *sink, int c, const vm_case_head *h, vm_error *err)
{
    memory_sink *m = (memory_sink *)sink;
    m->order_ok &= c == 0 && m->begins == 0 && h->has_flow && h->has_shape && h->design;
    m->begins++;
    m->n_nodes = h->mesh->n_nodes;
    m->w = calloc(11 * (size_t)m->n_nodes, sizeof(double));
    m->K = calloc(11 * (size_t)m->n_nodes, sizeof(double));
    return m->w && m->K ? VM_OK : vm_error_set(err, VM_ERR_NOMEM, "out of memory");
}

static vm_status mem_time(vm_sink *sink, int c, const vm_time_record *r, vm_error *err)
{
    memory_sink *m = (memory_sink *)sink;
    m->order_ok &= c == 0 && m->begins == 1 && m->summaries == 0 && m->times < 11;
    if (m->times == m->fail_at)
        return vm_error_set(err, VM_ERR_IO, "memory sink: full");
    if (m->times < 11 && r->w && r->K) {
        memcpy(m->w + (size_t)m->times * m->n_nodes, r->w, sizeof(double) * m->n_nodes);
        memcpy(m->K + (size_t)m->times * m->n_nodes, r->K, sizeof(double) * m->n_nodes);
    }
    m->times++;
    return VM_OK;
}

static vm_status mem_summary(vm_sink *sink, int c, const vm_run_summary *sum, int fitted,
                             vm_error *err)
{
    memory_sink *m = (memory_sink *)sink;
    (void)err;
    m->order_ok &= c == 0 && fitted && m->summaries == 0 && m->ends == 0;
    m->summaries++;
    m->sum = *sum;
    return VM_OK;
}

static vm_status mem_end(vm_sink *sink, int c, int complete, vm_error *err)
{
    memory_sink *m = (memory_sink *)sink;
    (void)err;
    m->order_ok &= c == 0 && m->ends == 0;
    m->ends++;
    m->last_complete = complete;
    return VM_OK;
}

static const vm_sink_ops memory_ops = {mem_begin, mem_time, mem_summary, mem_end};

/* The pipeline hands a sink exactly what the HDF5 sink writes: the same w and K, bit for
 * bit, as the file of vm_run; one begin, 11 output times, one summary and one end, in that
 * order. A sink that fails mid-run fails the run with its message, and the case still
 * ends once, incomplete. */
static void test_memory_sink(void)
{
    vm_test_write("small.ini", small_scene);
    vm_scene *sc = load("small.ini", NULL, 0);
    if (!sc)
        return;
    vm_error err;
    vm_run_summary fsum;
    const char *out = vm_test_path("sink.h5");
    CHECK(vm_run(sc, out, NULL, &fsum, &err) == VM_OK, "%s", err.message);
    for (int fail_at = -1; fail_at <= 3; fail_at += 4) {
        vm_run_state *state = NULL;
        CHECK(vm_run_prepare(sc, &state, &err) == VM_OK, "%s", err.message);
        if (!state)
            break;
        memory_sink m = {.base.ops = &memory_ops, .order_ok = 1, .fail_at = fail_at};
        vm_run_summary sum;
        const vm_status st = vm_run_execute_sink(state, &m.base, 0, NULL, &sum, &err);
        if (fail_at < 0) {
            CHECK(st == VM_OK, "%s", err.message);
            CHECK(m.order_ok && m.begins == 1 && m.times == 11 && m.summaries == 1 &&
                      m.ends == 1 && m.last_complete == 1,
                  "calls: order %d, %d begin, %d times, %d summaries, %d ends, complete %d",
                  m.order_ok, m.begins, m.times, m.summaries, m.ends, m.last_complete);
            CHECK(m.sum.tau == fsum.tau && m.sum.peak_r == fsum.peak_r &&
                      m.sum.max_abs_K == fsum.max_abs_K && sum.tau == fsum.tau,
                  "summary: tau %.17g vs the file's run %.17g", m.sum.tau, fsum.tau);
            hid_t f = H5Fopen(out, H5F_ACC_RDONLY, H5P_DEFAULT);
            double *w = NULL, *K = NULL;
            hsize_t d[3];
            const long nw = read_all(f, "/flow/relative_fluid", &w, d);
            const long nk = read_all(f, "/shape/gaussian_curvature", &K, d);
            CHECK(nw == 11L * m.n_nodes && nk == nw,
                  "file %ld / %ld values, sink %d nodes", nw, nk, m.n_nodes);
            CHECK(w && K && memcmp(w, m.w, sizeof(double) * (size_t)nw) == 0 &&
                      memcmp(K, m.K, sizeof(double) * (size_t)nk) == 0,
                  "the sink's w or K differ from the file's");
            free(w);
            free(K);
            if (f >= 0)
                H5Fclose(f);
        } else {
            CHECK(st == VM_ERR_IO && strstr(err.message, "memory sink: full"),
                  "a failing sink: status %d, '%s'", st, err.message);
            CHECK(m.times == fail_at && m.summaries == 0 && m.ends == 1 && m.last_complete == 0,
                  "after the failure: %d times, %d summaries, %d ends, complete %d", m.times,
                  m.summaries, m.ends, m.last_complete);
        }
        free(m.w);
        free(m.K);
        vm_run_state_destroy(state);
    }
    vm_scene_destroy(sc);
}

int main(void)
{
    vm_init();
    snprintf(vm_test_dir, sizeof vm_test_dir, "/tmp/vm_test_run_XXXXXX");
    if (!mkdtemp(vm_test_dir)) {
        perror("mkdtemp");
        return 1;
    }
    test_layout_and_flow_agreement();
    test_stop_midway();
    test_refusals_leave_no_file();
    test_flow_only_and_prescribed();
    test_memory_sink();
    const int rc = vm_test_summary("test_run");
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", vm_test_dir);
    if (rc == 0 && system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", vm_test_dir);
    return rc;
}
