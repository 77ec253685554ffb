/* Stiff and extreme parameters through the whole pipeline (vm_scene_load + vm_run), one
 * test per row of docs/extremes.md: each case either runs accurately, its error measured
 * against the modal (exact) solution or against the solver's own gradient tolerance, or is
 * refused with a reason. Prints one line per row with the measured figures; the doc's table
 * quotes them. VM_TEST_LIGHT=1 (the sanitizer build) shrinks the 301-midline case. */
#include "model/clock.h"
#include "veinmorph/run.h"
#include "veinmorph/scene.h"
#include "vmtest.h"

#include <hdf5.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char tmpdir[256];

/* Runs the scene of `sets` (--set strings) into tmpdir/name.h5. */
static vm_status run(const char *name, const char *const *sets, int n, vm_error *err, char *path,
                     double *seconds)
{
    snprintf(path, 512, "%s/%s.h5", tmpdir, name);
    vm_scene *sc = NULL;
    vm_error_clear(err);
    vm_status st = vm_scene_load(NULL, sets, n, &sc, err);
    if (st != VM_OK)
        return st;
    const double t0 = vm_clock_seconds();
    st = vm_run(sc, path, NULL, NULL, err);
    *seconds = vm_clock_seconds() - t0;
    vm_scene_destroy(sc);
    return st;
}

/* Whole dataset as doubles (caller frees); NULL when absent. */
static double *read_all(const char *path, const char *name, long *n)
{
    *n = 0;
    hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0)
        return NULL;
    double *v = NULL;
    hid_t d = H5Dopen2(f, name, H5P_DEFAULT);
    if (d >= 0) {
        hid_t sp = H5Dget_space(d);
        *n = H5Sget_simple_extent_npoints(sp);
        v = malloc(sizeof(double) * (size_t)(*n > 0 ? *n : 1));
        if (v && H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v) < 0) {
            free(v);
            v = NULL;
        }
        H5Sclose(sp);
        H5Dclose(d);
    }
    H5Fclose(f);
    return v;
}

static long complete_of(const char *path)
{
    long c = -1;
    hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0)
        return -1;
    hid_t a = H5Aopen(f, "complete", H5P_DEFAULT);
    if (a >= 0) {
        H5Aread(a, H5T_NATIVE_LONG, &c);
        H5Aclose(a);
    }
    H5Fclose(f);
    return c;
}

#define MAX_SET 16

/* Flow row: runs `sets` with the default integrator and with exact; max |w - w_exact| over
 * every node and output time must be <= tol. */
static void flow_row(const char *name, const char *const *sets, int n, double tol)
{
    const char *s2[MAX_SET + 2];
    memcpy(s2, sets, sizeof *sets * (size_t)n);
    s2[n] = "mechanics.enabled=false";
    vm_error err;
    char p1[512], p2[512];
    double sec1, sec2;
    const vm_status st1 = run(name, s2, n + 1, &err, p1, &sec1);
    CHECK(st1 == VM_OK, "%s: %s", name, err.message);
    char name2[128];
    snprintf(name2, sizeof name2, "%s_exact", name);
    s2[n + 1] = "flow.integrator=exact";
    const vm_status st2 = run(name2, s2, n + 2, &err, p2, &sec2);
    CHECK(st2 == VM_OK, "%s (exact): %s", name, err.message);
    if (st1 != VM_OK || st2 != VM_OK)
        return;
    long n1, n2;
    double *w1 = read_all(p1, "/flow/relative_fluid", &n1), *w2 = read_all(p2, "/flow/relative_fluid", &n2);
    CHECK(w1 && w2 && n1 == n2 && n1 > 0, "%s: relative_fluid %ld vs %ld values", name, n1, n2);
    double e = 0, wmax = 0;
    for (long j = 0; w1 && w2 && j < n1 && n1 == n2; j++) {
        e = fmax(e, fabs(w1[j] - w2[j]));
        wmax = fmax(wmax, fabs(w1[j]));
    }
    CHECK(e <= tol, "%s: max |w - w_exact| = %.3g > %.3g", name, e, tol);
    CHECK(complete_of(p1) == 1, "%s: not complete", name);
    printf("| %s | runs | max abs(w - w_exact) = %.2g (max w %.3g); %.2f s, exact %.2f s |\n", name, e,
           wmax, sec1, sec2);
    free(w1);
    free(w2);
}

/* Max |w_a - w_b| between two flow-only runs of `sets` plus one extra --set each. */
static double flow_diff(const char *name, const char *const *sets, int n, const char *a,
                        const char *b)
{
    const char *s2[MAX_SET + 2];
    memcpy(s2, sets, sizeof *sets * (size_t)n);
    s2[n] = "mechanics.enabled=false";
    vm_error err;
    char p1[512], p2[512], n1s[160], n2s[160];
    double sec;
    snprintf(n1s, sizeof n1s, "%s_a", name);
    snprintf(n2s, sizeof n2s, "%s_b", name);
    s2[n + 1] = a;
    const vm_status st1 = run(n1s, s2, n + 2, &err, p1, &sec);
    CHECK(st1 == VM_OK, "%s (%s): %s", name, a, err.message);
    s2[n + 1] = b;
    const vm_status st2 = run(n2s, s2, n + 2, &err, p2, &sec);
    CHECK(st2 == VM_OK, "%s (%s): %s", name, b, err.message);
    long n1 = 0, n2 = 0;
    double *w1 = read_all(p1, "/flow/relative_fluid", &n1), *w2 = read_all(p2, "/flow/relative_fluid", &n2);
    double e = NAN;
    if (w1 && w2 && n1 == n2 && n1 > 0) {
        e = 0;
        for (long j = 0; j < n1; j++)
            e = fmax(e, fabs(w1[j] - w2[j]));
    }
    free(w1);
    free(w2);
    return e;
}

/* Shape row: every shape converged with gradient norm <= gtol. */
static void shape_row(const char *name, const char *const *sets, int n)
{
    vm_error err;
    char p[512];
    double sec;
    const vm_status st = run(name, sets, n, &err, p, &sec);
    CHECK(st == VM_OK, "%s: %s", name, err.message);
    if (st != VM_OK)
        return;
    long nc, ng, ni;
    double *conv = read_all(p, "/shape/converged", &nc), *g = read_all(p, "/shape/gradient_norm", &ng);
    double *it = read_all(p, "/shape/iterations", &ni);
    CHECK(conv && g && it && nc == ng && nc > 0, "%s: shape datasets missing", name);
    int all = 1, max_it = 0;
    double gmax = 0;
    for (long j = 0; conv && g && it && j < nc; j++) {
        all &= conv[j] == 1;
        gmax = fmax(gmax, g[j]);
        max_it = it[j] > max_it ? (int)it[j] : max_it;
    }
    CHECK(all, "%s: a shape did not converge", name);
    CHECK(complete_of(p) == 1, "%s: not complete", name);
    printf("| %s | runs | all %ld shapes converged, max gradient norm %.2g, up to %d iterations; "
           "%.2f s |\n", name, nc, gmax, max_it, sec);
    free(conv);
    free(g);
    free(it);
}

/* Refusal row: fails with `want` before any file is written, message holding `needle`. */
static void refused_row(const char *name, const char *const *sets, int n, vm_status want,
                        const char *needle)
{
    vm_error err;
    char p[512];
    double sec = 0;
    snprintf(p, sizeof p, "%s/%s.h5", tmpdir, name);
    unlink(p);
    const vm_status st = run(name, sets, n, &err, p, &sec);
    CHECK(st == want, "%s: status %d (%s), want %d: %s", name, st, vm_strerror(st), want, err.message);
    CHECK(strstr(err.message, needle) != NULL, "%s: message '%s' lacks '%s'", name, err.message, needle);
    CHECK(access(p, F_OK) != 0, "%s: a refused run left %s", name, p);
    printf("| %s | refused | %s |\n", name, err.message);
}

#define N(a) ((int)(sizeof a / sizeof a[0]))
#define MESH "mesh.midline=9", "mesh.half_rows=4"

int main(void)
{
    vm_init();
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    snprintf(tmpdir, sizeof tmpdir, "%s/vm-extremes-XXXXXX", getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp");
    if (!mkdtemp(tmpdir))
        return 2;
    const int light = getenv("VM_TEST_LIGHT") && atoi(getenv("VM_TEST_LIGHT"));
    printf("| case | outcome | figures |\n|---|---|---|\n");

    /* The flow: stiff and extreme networks against the modal solution. */
    const char *const rc[] = {MESH, "flow.Rc=1e-6", "flow.t_end=10"};
    flow_row("Rc = 1e-6", rc, N(rc), 1e-8);
    /* C and C Rc tiny: the chebyshev default refuses (its cost grows as the stiffness),
     * and the L-stable bdf2 runs, its error against exact shown. */
    const char *const c[] = {MESH, "flow.C=1e-6", "flow.t_end=10", "mechanics.enabled=false"};
    refused_row("C = 1e-6 (default integrator)", c, N(c), VM_ERR_INVALID, "too stiff");
    const char *const rcc[] = {MESH, "flow.Rc=1e-6", "flow.C=1e-6", "flow.t_end=10",
                               "mechanics.enabled=false"};
    refused_row("Rc = C = 1e-6 (default integrator)", rcc, N(rcc), VM_ERR_INVALID, "too stiff");
    const char *const cb[] = {MESH, "flow.C=1e-6", "flow.t_end=10", "flow.integrator=bdf2"};
    flow_row("C = 1e-6, integrator = bdf2", cb, N(cb), 1e-6);
    const char *const rccb[] = {MESH, "flow.Rc=1e-6", "flow.C=1e-6", "flow.t_end=10",
                                "flow.integrator=bdf2"};
    flow_row("Rc = C = 1e-6, integrator = bdf2", rccb, N(rccb), 1e-6);
    const char *const ratio[] = {MESH, "design.family=fork", "design.rows=0 2 4", "design.ratio=1e9",
                                 "flow.t_end=20"};
    flow_row("ratio = 1e9 (fork)", ratio, N(ratio), 1e-8);
    /* Rp -> 0: w depends linearly on Rp near 0, so w(1e-12) - w(1e-9) must be 1e-3 of
     * w(1e-9) - w(1e-6). The exact integrator is the inaccurate one here (its dense
     * eigendecomposition works at a condition number of 1/Rp). */
    {
        const char *const base[] = {MESH, "flow.t_end=10"};
        const double d12 = flow_diff("rp12", base, N(base), "flow.Rp=1e-12", "flow.Rp=1e-9");
        const double d9 = flow_diff("rp9", base, N(base), "flow.Rp=1e-9", "flow.Rp=1e-6");
        CHECK(fabs(d12 / d9 - 1e-3) <= 1e-4, "Rp scaling: %.3g / %.3g = %.3g, want 1e-3", d12, d9,
              d12 / d9);
        const char *const rp[] = {MESH, "flow.Rp=1e-12", "flow.t_end=10"};
        const double ex = flow_diff("rpex", rp, N(rp), "flow.integrator=chebyshev",
                                    "flow.integrator=exact");
        CHECK(ex < 1e-4, "Rp = 1e-12: chebyshev and exact differ by %.3g", ex);
        printf("| Rp = 1e-12 | runs | max abs(w(1e-12) - w(1e-9)) = %.2g = %.4g x max abs(w(1e-9) - "
               "w(1e-6)) (linear in Rp: 1e-3); integrator exact is off by %.2g here |\n",
               d12, d12 / d9, ex);
    }
    const char *const tend[] = {MESH, "flow.t_end=1e5", "flow.output_every=1000"};
    flow_row("t_end = 1e5 (every 1000)", tend, N(tend), 1e-8);
    const char *const m3[] = {"mesh.midline=3", "mesh.half_rows=1", "flow.t_end=5"};
    flow_row("midline = 3 (flow)", m3, N(m3), 1e-8);

    /* The shape solver at the ends of its parameters. */
    const char *const m3s[] = {"mesh.midline=3", "mesh.half_rows=1", "flow.t_end=5",
                               "analysis.regression=false"};
    shape_row("midline = 3 (shapes, no regression)", m3s, N(m3s));
    refused_row("midline = 3 with regression", m3, N(m3), VM_ERR_INVALID, "3 interior nodes");
    const char *const m10[] = {MESH, "mechanics.m=10", "flow.t_end=5"};
    shape_row("m = 10", m10, N(m10));
    const char *const k6[] = {MESH, "mechanics.kappa=1e-6", "flow.t_end=5", "mechanics.max_iter=2000"};
    shape_row("kappa = 1e-6, max_iter = 2000", k6, N(k6));
    const char *const k3[] = {MESH, "mechanics.kappa=1e3", "flow.t_end=5"};
    shape_row("kappa = 1e3", k3, N(k3));
    const char *const mk[] = {MESH, "mechanics.m=10", "mechanics.kappa=1e-6", "flow.t_end=5",
                              "mechanics.max_iter=2000"};
    shape_row("m = 10, kappa = 1e-6, max_iter = 2000", mk, N(mk));
    /* With the default 200 iterations the soft sheet does not converge at t = 1: the run
     * goes on (on_failure = continue) and says so in /shape/converged, never hides it. */
    {
        const char *const k6d[] = {MESH, "mechanics.kappa=1e-6", "flow.t_end=5"};
        vm_error err;
        char p[512];
        double sec;
        const vm_status st = run("k6default", k6d, N(k6d), &err, p, &sec);
        CHECK(st == VM_OK, "kappa 1e-6 default: %s", err.message);
        long nc = 0, ng = 0;
        double *conv = read_all(p, "/shape/converged", &nc), *g = read_all(p, "/shape/gradient_norm", &ng);
        int flagged = 0, honest = conv && g && nc == ng;
        for (long j = 0; honest && j < nc; j++) {
            flagged += conv[j] == 0;
            honest &= (conv[j] == 1) == (g[j] <= 1e-8); /* the flag agrees with the gradient */
        }
        CHECK(honest && flagged > 0, "kappa 1e-6 default: %d unconverged flagged, flags honest %d",
              flagged, honest);
        printf("| kappa = 1e-6, default max_iter = 200 | runs, flagged | %d of %ld shapes not "
               "converged (converged = 0, gradient > gtol); raise max_iter |\n", flagged, nc);
        free(conv);
        free(g);
    }

    /* The biggest mesh: flow only; 0 <= w <= 1 and non-decreasing mean (the capacitors fill). */
    {
        const char *const big[] = {light ? "mesh.midline=101" : "mesh.midline=301",
                                   light ? "mesh.half_rows=50" : "mesh.half_rows=150",
                                   "flow.t_end=4", "mechanics.enabled=false"};
        vm_error err;
        char p[512];
        double sec;
        const vm_status st = run("midline301", big, N(big), &err, p, &sec);
        CHECK(st == VM_OK, "midline 301: %s", err.message);
        long n;
        double *w = read_all(p, "/flow/relative_fluid", &n);
        const long T = 5, nodes = n / T;
        int bounded = w != NULL && n == T * nodes, monotone = bounded;
        double prev = -1;
        for (long t = 0; bounded && t < T; t++) {
            double mean = 0;
            for (long v = 0; v < nodes; v++) {
                const double x = w[t * nodes + v];
                bounded &= x >= -1e-12 && x <= 1 + 1e-12;
                mean += x / (double)nodes;
            }
            monotone &= mean >= prev;
            prev = mean;
        }
        CHECK(bounded && monotone, "midline 301: w out of [0, 1] or mean w decreasing");
        printf("| %s (flow only) | runs | %ld nodes, 0 <= w <= 1, mean w rises to %.3g; %.2f s |\n",
               big[0], nodes, prev, sec);
        free(w);
        const char *const bige[] = {big[0], big[1], "flow.t_end=4", "mechanics.enabled=false",
                                    "flow.integrator=exact"};
        refused_row("midline 301, integrator = exact", bige, N(bige), VM_ERR_INVALID, "exact");
    }

    /* Refusals: explicit Euler on a stiff network. */
    const char *const eu[] = {MESH, "flow.Rc=1e-6", "flow.C=1e-6", "flow.integrator=euler",
                              "flow.t_end=1"};
    refused_row("euler with Rc = C = 1e-6, dt = 0.01", eu, N(eu), VM_ERR_UNSTABLE, "dt");

    char cmd[600];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", tmpdir);
    return vm_test_summary("extremes");
}
