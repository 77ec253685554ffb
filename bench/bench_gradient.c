/* Benchmark of the gradient inverse design in the edges space (prints figures; never fails on
 * timing). Default mesh (37 x 16), one target time t = 10; the target is K of a two-level
 * layout that no family draws: the spine plus three diagonal veins from it.
 *   --timing      one full-path evaluation, one continuation evaluation, one gradient (vjp),
 *                 medians of repeats on one core, and the ratio gradient / forward;
 *   --recovery    the search from the uniform network (start 0) with each gradient algorithm
 *                 and continuation, --seconds S each (default 120 s), and the full-path error
 *                 of the best layout found; --masks adds the fork family and 4 segments with
 *                 GN_CRS2_LM (2 T starts on --threads T, default 2); --targets LIST picks the
 *                 targets (diagonal, fork_b, bowl, saddle; default diagonal; --fork-b adds
 *                 fork_b), the presets at t = 10 with --amplitude A (default 1e-3);
 *                 --csv FILE logs every trial (elapsed, objective, verified, origin) for
 *                 analysis/plot_error_time.py;
 *   --library     the lettered hierarchies of --designs DIR (default designs) and the uniform
 *                 network, as corners of the edges space's box, run to t = 10 and 25: mean,
 *                 RMS and largest |K|, the spread of w, and the preset amplitude each fits
 *                 best; and the bound on a constant |K| that growth can give (w in [0, 1]);
 *   --reach       the best error for the presets (bowl, saddle, alternating) at five
 *                 amplitudes 1e-4 .. 1e-2, at t = 10 and 25: the best letter of the library
 *                 (full paths), then an edges search from it (--seconds S per t = 10 row,
 *                 default 60, --seconds-t25 S per t = 25 row, default S; --reach-t10: t = 10
 *                 only); implies --library and --start best-letter unless --start is given;
 *   --start X     start 0 of the edges searches: uniform (default), fork_c (fork_c's layout,
 *                 a sheet that buckles; --from-fork-c is the same) or best-letter (the
 *                 library's layout closest to the target); --starts N edges starts (default 1;
 *                 start s > 0 adds noise of 0.1 of the box to start 0), on --threads T;
 *   --verify-every V  edges searches: a full path every V evaluations (default 10);
 *   --evals N     at most N evaluations per start (with a large --seconds: a budget that the
 *                 load of a shared machine does not change);
 *   --restart     edges searches: NLopt restarts from the best verified point after a branch
 *                 jump or a stall (vm_search_params.restart);
 *   --escape 0|1  the saddle escape of the shape solver (mechanics.escape), default 1;
 *   --diagnose    the lowest Hessian eigenvalue along the uniform, diagonal and fork_b paths,
 *                 and every failed evaluation of --diagnose-evals N evaluations of LD_MMA
 *                 (fork_b, saddle 1e-3) and LD_CCSAQ (diagonal); N < 0: the objective along
 *                 the steepest descent from the start instead.
 * usage: bench_gradient [--timing] [--recovery] [--library] [--reach] [--seconds S]
 *                       [--threads T] [--algorithms A,B,...] [--mesh M H] ... (--help lists
 *                       every option; no mode: --timing) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "veinmorph/design.h"
#include "veinmorph/scene.h"
#include "veinmorph/inverse_forward.h"
#include "veinmorph/inverse_library.h"
#include "model/clock.h"

/* CPU time of the process (all threads), for figures on a shared machine. */
static double cpu_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_d(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_d);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void die(const char *what, const vm_error *err)
{
    fprintf(stderr, "bench_gradient: %s: %s\n", what, err ? err->message : "failed");
    exit(1);
}

/* The spine plus three diagonal veins (rows -H/2 and 0 up-right, H/2 down-right). */
static void diagonal_mask(const vm_mesh *m, unsigned char *mask)
{
    memset(mask, 0, (size_t)m->n_edges);
    for (int k = -m->half_rows; k < m->half_rows; k++)
        mask[vm_mesh_edge(m, vm_mesh_node(m, k, 0), vm_mesh_node(m, k + 1, 0))] = 1;
    const int rows[3] = {-m->half_rows / 2, 0, m->half_rows / 2};
    for (int r = 0; r < 3; r++)
        vm_lattice_draw_segment(m, 0.5 * abs(rows[r]), rows[r] * 0.86602540378443864676,
                                r == 2 ? -60 : 60, 0.6 * m->midline, mask);
}

/* A seeded random tree of major edges from the source: branch 0 leaves the source into the
 * sheet (angle in [-75, 75] degrees), each further branch leaves a random node of the tree so
 * far at a random angle; lengths 0.25 .. 0.6 of the midline; 5 branches. Connected by
 * construction (each segment starts on a tree node), so it is a valid layout that no family
 * draws. Reproducible: the tree depends on the seed alone. */
static void tree_mask(const vm_mesh *m, unsigned long seed, unsigned char *mask)
{
    unsigned long long st = 0x9e3779b97f4a7c15ULL * (seed + 1);
#define TREE_RAND() ((st = st * 6364136223846793005ULL + 1442695040888963407ULL), \
                     (double)(st >> 11) * 0x1.0p-53)
    memset(mask, 0, (size_t)m->n_edges);
    for (int b = 0; b < 5; b++) {
        int v = m->source;
        if (b > 0) {
            /* A random node touched by a major edge. */
            int n_on = 0;
            for (int e = 0; e < m->n_edges; e++)
                n_on += mask[e] ? 1 : 0;
            int pick = (int)(TREE_RAND() * n_on), e = 0;
            for (; e < m->n_edges; e++)
                if (mask[e] && pick-- == 0)
                    break;
            v = m->edges[2 * e + (TREE_RAND() < 0.5)];
        }
        const double ang = b == 0 ? -75 + 150 * TREE_RAND() : -180 + 360 * TREE_RAND();
        const double len = (0.25 + 0.35 * TREE_RAND()) * m->midline;
        vm_lattice_draw_segment(m, m->xy[2 * v], m->xy[2 * v + 1], ang, len, mask);
    }
#undef TREE_RAND
}

/* The metric stage's objective at a design (plain or scale-free): how near the metric model
 * comes to a target at that target's own layout. */
static double metric_objective(const vm_mesh *m, const vm_forward_config *fc,
                               const vm_target *t, const vm_design *d, int scale_free,
                               int smooth_steps)
{
    vm_forward_metric_config mc = {
        .base = fc, .scale_free = scale_free, .smooth_steps = smooth_steps};
    const vm_forward_model model = vm_forward_metric(&mc);
    const size_t NT = (size_t)m->n_nodes * (size_t)t->n_times;
    double *K = malloc(sizeof(double) * NT), *w = malloc(sizeof(double) * NT);
    void *work = NULL;
    vm_error err;
    vm_forward_out fo = {.K = K, .w = w};
    vm_eval_result res = {.objective = NAN};
    if (model.create(model.config, m, t, &work, &err) == VM_OK &&
        model.eval(work, d, &fo, &err) == VM_OK)
        vm_objective_from_fields(t, K, w, &res);
    model.destroy(work);
    free(K);
    free(w);
    return res.objective;
}

/* K of the design at time t (a full path), as a target. */
static vm_target *target_of(const vm_mesh *m, const vm_forward_config *fc, const vm_design *d,
                            double t)
{
    const int N = m->n_nodes;
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    for (int v = 0; v < N; v++)
        K[v] = 1;
    vm_target *probe = NULL, *out = NULL;
    vm_error err;
    vm_target_create(m, 1, &t, NULL, K, &probe, NULL);
    const vm_forward_model model = vm_forward_real(fc);
    void *work = NULL;
    vm_forward_out fo = {.K = K, .w = w};
    if (model.create(model.config, m, probe, &work, &err) != VM_OK ||
        model.eval(work, d, &fo, &err) != VM_OK ||
        vm_target_create(m, 1, &t, NULL, K, &out, &err) != VM_OK)
        die("target", &err);
    model.destroy(work);
    vm_target_destroy(probe);
    free(K);
    free(w);
    return out;
}

static vm_space *edges_space(const vm_mesh *m)
{
    vm_space_params sp;
    vm_space_params_default(&sp);
    sp.kind = VM_SPACE_EDGES;
    vm_space *space = NULL;
    vm_error err;
    if (vm_space_create(m, &sp, &space, &err) != VM_OK)
        die("space", &err);
    return space;
}

/* The full-path objective of layout x (what `veinmorph run` of the written design gives);
 * *selfx (may be NULL) receives the edge-triangle crossings of its shapes (-1: unknown). */
static double verified_objective(const vm_mesh *m, const vm_space *space,
                                 const vm_forward_config *fc, const vm_target *t,
                                 const double *x, int *selfx)
{
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    vm_space_work *sw = NULL;
    vm_design *d = NULL;
    void *work = NULL;
    vm_error err;
    const size_t NT = (size_t)m->n_nodes * (size_t)t->n_times;
    double *K = malloc(sizeof(double) * NT);
    double *w = malloc(sizeof(double) * NT);
    vm_forward_out fo = {.K = K, .w = w, .self_intersections = -1};
    vm_eval_result res = {.objective = NAN};
    if (vm_space_work_create(space, &sw, &err) == VM_OK &&
        vm_space_design(space, sw, x, &d, &err) == VM_OK &&
        model.create(model.config, m, t, &work, &err) == VM_OK &&
        model.eval(work, d, &fo, &err) == VM_OK)
        vm_objective_from_fields(t, K, w, &res);
    if (selfx)
        *selfx = fo.self_intersections;
    model.destroy(work);
    vm_design_destroy(d);
    vm_space_work_destroy(sw);
    free(K);
    free(w);
    return res.objective;
}

/* ---------- the library: lettered layouts as corners of the edges space's box ---------- */

enum { LIB_MAX = 64, LIB_T = 2 };
static const double lib_times[LIB_T] = {10, 25};

typedef struct lib_entry {
    char name[64];
    double *x;        /* E: the edges-space point (hi on the major edges, lo elsewhere; 0 for
                         the uniform network), so a search can start from it */
    double *K, *w;    /* LIB_T x N, from the full path, at lib_times */
    int selfx;        /* edge-triangle crossings at those times (-1: unknown) */
    int converged;
} lib_entry;
static lib_entry lib[LIB_MAX];
static int n_lib;
static double lib_wall;

/* Runs the uniform network and every design of `dir` (vm_layout_library: the lettered
 * layouts as box corners) to t = 25 once. The letters are two-level layouts at R0 = 0.2,
 * ratio 1000: the box corner of their mask is exactly their design (docs/inverse.md), so K
 * here is what `veinmorph run` of the letter gives at these times. */
static void build_library(const vm_mesh *m, const vm_forward_config *fc, const char *dir)
{
    if (n_lib)
        return;
    const int N = m->n_nodes, E = m->n_edges;
    vm_space *space = edges_space(m);
    vm_error err;
    vm_layout_library *ll = NULL;
    if (vm_layout_library_load(m, space, dir, &ll, &err) != VM_OK)
        die("library", &err);
    if (ll->n > LIB_MAX)
        ll->n = LIB_MAX;
    double *ones = malloc(sizeof(double) * (size_t)N * LIB_T);
    for (int v = 0; v < N * LIB_T; v++)
        ones[v] = 1;
    vm_target *probe = NULL;
    if (vm_target_create(m, LIB_T, lib_times, NULL, ones, &probe, &err) != VM_OK)
        die("library target", &err);
    free(ones);
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    const size_t NT = (size_t)N * LIB_T;
    double *K = malloc(sizeof(double) * NT * (size_t)ll->n);
    double *w = malloc(sizeof(double) * NT * (size_t)ll->n);
    vm_eval_result *res = calloc((size_t)ll->n, sizeof *res);
    const double t0 = vm_clock_seconds();
    if (vm_layout_library_run(ll, m, space, probe, &model, 1, NULL, res, K, w, &err) != VM_OK)
        die("library run", &err);
    lib_wall = vm_clock_seconds() - t0;
    for (int i = 0; i < ll->n; i++) {
        lib_entry *le = &lib[n_lib++];
        snprintf(le->name, sizeof le->name, "%s", ll->name[i]);
        le->x = malloc(sizeof(double) * (size_t)E);
        memcpy(le->x, ll->x + (size_t)i * E, sizeof(double) * (size_t)E);
        le->K = malloc(sizeof(double) * NT);
        le->w = malloc(sizeof(double) * NT);
        memcpy(le->K, K + (size_t)i * NT, sizeof(double) * NT);
        memcpy(le->w, w + (size_t)i * NT, sizeof(double) * NT);
        le->selfx = res[i].self_intersections;
        le->converged = res[i].converged;
    }
    free(K);
    free(w);
    free(res);
    vm_layout_library_destroy(ll);
    vm_target_destroy(probe);
    vm_space_destroy(space);
}

static int lib_time_index(double t)
{
    for (int j = 0; j < LIB_T; j++)
        if (fabs(t - lib_times[j]) < 1e-9)
            return j;
    return -1;
}

/* The library entry with the least relative error against single-time target t (-1 when the
 * target time is not a library time); *error receives it. */
static int lib_best(const vm_target *t, double *error)
{
    const int j = lib_time_index(t->times[0]);
    int best = -1;
    *error = INFINITY;
    for (int i = 0; j >= 0 && i < n_lib; i++) {
        const double e = vm_target_relative_error(t, 0, lib[i].K + (size_t)j * t->n_nodes);
        if (e < *error) {
            *error = e;
            best = i;
        }
    }
    return best;
}

/* The amplitude A > 0 at which A phi fits K best in the relative L2 error over the interior,
 * A = |K|^2 / <K, phi>, and that error sqrt(1 - <K, phi>^2 / (|K|^2 |phi|^2)); A = NaN when
 * K leans the other way (<K, phi> <= 0: no positive amplitude beats the flat sheet's 1). */
static void best_fit(const vm_target *shape, const double *K, double *A, double *e)
{
    double a = 0, k = 0, b = 0;
    for (int v = 0; v < shape->n_nodes; v++)
        if (shape->interior[v]) {
            a += K[v] * shape->K[v];
            k += K[v] * K[v];
            b += shape->K[v] * shape->K[v];
        }
    if (!(a > 0)) {
        *A = NAN;
        *e = 1;
        return;
    }
    *A = k / a;
    *e = sqrt(fmax(0.0, 1.0 - a * a / (k * b)));
}

/* J0 by its power series (|x| <= 8 here: 40 terms are ample). */
static double bessel_j0(double x)
{
    double term = 1, sum = 1;
    for (int k = 1; k < 40; k++) {
        term *= -(x * x / 4) / ((double)k * k);
        sum += term;
    }
    return sum;
}

/* The library table and the growth bound (see docs/inverse.md, "What is reachable"). */
static void print_library(const vm_mesh *m, const vm_forward_config *fc)
{
    const int N = m->n_nodes;
    vm_error err;
    vm_target *phi[LIB_T][3];
    const vm_target_preset presets[3] = {VM_PRESET_BOWL, VM_PRESET_SADDLE,
                                         VM_PRESET_ALTERNATING};
    for (int j = 0; j < LIB_T; j++)
        for (int p = 0; p < 3; p++)
            if (vm_target_from_preset(m, presets[p], 1.0, 1.5, 1, &lib_times[j], NULL,
                                      &phi[j][p], &err) != VM_OK)
                die("preset", &err);
    const unsigned char *in = phi[0][0]->interior;
    printf("\nLibrary: the uniform network and the 13 letters as box corners of the edges space "
           "(%dx%d), full paths to t = 25 (%.1f s for all, one thread)\n",
           m->midline, m->half_rows, lib_wall);
    printf("| layout | t | mean K | RMS K | max abs K | w min .. max | bowl: best A (error) | "
           "saddle: best A (error) | alternating: best A (error) | self-intersections |\n"
           "|---|---|---|---|---|---|---|---|---|---|\n");
    double wspread[LIB_T] = {0, 0}, rms_max[LIB_T] = {0, 0};
    for (int i = 0; i < n_lib; i++)
        for (int j = 0; j < LIB_T; j++) {
            const double *K = lib[i].K + (size_t)j * N, *w = lib[i].w + (size_t)j * N;
            double s = 0, s2 = 0, mx = 0, wlo = INFINITY, whi = -INFINITY;
            int n = 0;
            for (int v = 0; v < N; v++)
                if (in[v]) {
                    s += K[v];
                    s2 += K[v] * K[v];
                    mx = fmax(mx, fabs(K[v]));
                    wlo = fmin(wlo, w[v]);
                    whi = fmax(whi, w[v]);
                    n++;
                }
            wspread[j] = fmax(wspread[j], whi - wlo);
            rms_max[j] = fmax(rms_max[j], sqrt(s2 / n));
            printf("| %-7s | %2g | %+.2e | %.2e | %.2e | %.3f .. %.3f |", lib[i].name,
                   lib_times[j], s / n, sqrt(s2 / n), mx, wlo, whi);
            for (int p = 0; p < 3; p++) {
                double A, e;
                best_fit(phi[j][p], K, &A, &e);
                if (isnan(A))
                    printf(" - |");
                else
                    printf(" %.2e (%.3f) |", A, e);
            }
            printf(" %d%s |\n", lib[i].selfx, lib[i].converged ? "" : " (not converged)");
        }
    /* The bound. Growth is isotropic: an edge's rest length is rho0 (1 + (m/rho0)(w_j+w_k)/2),
     * the discrete form of the conformal metric rho0^2 exp(2u) |dx|^2 with
     * exp(u) = 1 + (m/rho0) w, so u lies in [0, ln(1 + m/rho0)]. Its curvature is
     * K = -exp(-2u) Laplacian(u) / rho0^2. For K >= A > 0 everywhere (a bowl; a saddle the
     * same with the signs turned), u + A rho0^2 |x - x0|^2 / 4 is superharmonic, so on a disk
     * of radius R about x0, u(x0) - mean over its circle >= A rho0^2 R^2 / 4: the spread of u
     * bounds A <= 4 ln(1 + m/rho0) / (rho0^2 R^2) with R the largest disk inside the sheet.
     * For the alternating field A cos(k (x - x_min)) the same mean-value identity (linear
     * in u) gives u(x0) - mean = A rho0^2 (1 - J0(k R)) / k^2 at a crest or trough x0. */
    double R = 0;
    for (int v = 0; v < N; v++) {
        if (!in[v])
            continue;
        double dmin = INFINITY;
        for (int b = 0; b < N; b++)
            if (m->boundary[b])
                dmin = fmin(dmin, hypot(m->xy[2 * v] - m->xy[2 * b],
                                        m->xy[2 * v + 1] - m->xy[2 * b + 1]));
        R = fmax(R, dmin);
    }
    const double rho0 = fc->shape.rho0, gm = fc->shape.m;
    const double u_max = log1p(gm / rho0);
    double xmin = INFINITY, xmax = -INFINITY;
    for (int v = 0; v < N; v++) {
        xmin = fmin(xmin, m->xy[2 * v]);
        xmax = fmax(xmax, m->xy[2 * v]);
    }
    const double kw = 2 * 3.14159265358979323846 * 1.5 / (xmax - xmin);
    double alt_gain = 0; /* the largest (1 - J0(k R0)) / k^2 over crest/trough nodes */
    for (int v = 0; v < N; v++) {
        if (!in[v] || fabs(fabs(cos(kw * (m->xy[2 * v] - xmin))) - 1) > 0.02)
            continue;
        double dmin = INFINITY;
        for (int b = 0; b < N; b++)
            if (m->boundary[b])
                dmin = fmin(dmin, hypot(m->xy[2 * v] - m->xy[2 * b],
                                        m->xy[2 * v + 1] - m->xy[2 * b + 1]));
        /* (1 - J0) grows with R up to J0's first minimum (k R = 3.83) */
        const double kr = fmin(kw * dmin, 3.8317);
        alt_gain = fmax(alt_gain, (1 - bessel_j0(kr)) / (kw * kw));
    }
    printf("\nGrowth bound (rho0 = %g, m = %g, w in [0, 1]: u = ln(1 + m w / rho0) spreads by at "
           "most %.3f; largest disk inside the sheet R = %.2f):\n",
           rho0, gm, u_max, R);
    printf("  bowl or saddle, |K| constant: A <= 4 u_max / (rho0^2 R^2) = %.2e\n",
           4 * u_max / (rho0 * rho0 * R * R));
    printf("  alternating (1.5 periods), linearised: A <= u_max k^2 / (rho0^2 (1 - J0(k R0))) = "
           "%.2e\n", u_max / (rho0 * rho0 * alt_gain));
    for (int j = 0; j < LIB_T; j++) {
        const double u_t = log1p(gm * wspread[j] / rho0);
        printf("  with the largest w spread the library reaches at t = %g (%.3f): bowl/saddle "
               "%.2e, alternating %.2e; largest RMS K there %.2e\n",
               lib_times[j], wspread[j], 4 * u_t / (rho0 * rho0 * R * R),
               u_t / (rho0 * rho0 * alt_gain), rms_max[j]);
    }
    for (int j = 0; j < LIB_T; j++)
        for (int p = 0; p < 3; p++)
            vm_target_destroy(phi[j][p]);
}

static void timing(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                   const unsigned char *mask)
{
    vm_space *space = edges_space(m);
    vm_space_work *sw = NULL;
    vm_error err;
    if (vm_space_work_create(space, &sw, &err) != VM_OK)
        die("space work", &err);
    const int N = m->n_nodes, E = m->n_edges;
    double lo, hi;
    vm_space_param_bounds(space, 0, &lo, &hi);
    double *x = malloc(sizeof(double) * (size_t)E), *g = malloc(sizeof(double) * (size_t)E);
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    double *dK = malloc(sizeof(double) * (size_t)N), *dR = malloc(sizeof(double) * (size_t)E);
    unsigned long long rs = 7;
    for (int e = 0; e < E; e++) {
        rs = rs * 6364136223846793005ULL + 1442695040888963407ULL;
        const double u = (double)(rs >> 11) * 0x1.0p-53;
        x[e] = 0.6 * (mask[e] ? hi : lo) + 0.2 * (2 * u - 1);
    }
    vm_forward_config cc = *fc;
    cc.continuation = 1;
    cc.verify_every = 1000000;
    const vm_forward_model model = vm_forward_real(&cc);
    void *work = NULL;
    if (model.create(model.config, m, t, &work, &err) != VM_OK)
        die("model", &err);
    vm_forward_out fo = {.K = K, .w = w};
    enum { R = 5 };
    double t_full[3], t_cont[R], t_grad[R], t_both[R];
    vm_design *d = NULL;
    for (int r = 0; r < 3; r++) {
        model.reset(work);
        vm_space_design(space, sw, x, &d, &err);
        const double t0 = vm_clock_seconds();
        if (model.eval(work, d, &fo, &err) < 0)
            die("full path", &err);
        t_full[r] = vm_clock_seconds() - t0;
        vm_design_destroy(d);
    }
    int solves = 0;
    for (int r = 0; r < R; r++) {
        /* A small step, as between consecutive iterates. */
        for (int e = 0; e < E; e += 7)
            x[e] += 1e-3 * ((r + e) % 3 - 1);
        vm_space_design(space, sw, x, &d, &err);
        double t0 = vm_clock_seconds();
        if (model.eval(work, d, &fo, &err) < 0)
            die("continuation", &err);
        t_cont[r] = vm_clock_seconds() - t0;
        solves += fo.n_solves;
        vm_eval_result res;
        vm_objective_from_fields(t, K, w, &res);
        vm_objective_gradient(t, K, dK);
        t0 = vm_clock_seconds();
        if (model.vjp(work, dK, dR, &err) != VM_OK)
            die("gradient", &err);
        vm_space_resistance_vjp(space, x, dR, g);
        t_grad[r] = vm_clock_seconds() - t0;
        t_both[r] = t_cont[r] + t_grad[r];
        vm_design_destroy(d);
        if (fo.verified)
            printf("(evaluation %d followed the full path: continuation did not converge)\n", r);
    }
    const double mf = median(t_full, 3), mc = median(t_cont, R), mg = median(t_grad, R),
                 mb = median(t_both, R);
    printf("| mesh | full-path evaluation | continuation evaluation | gradient (vjp) | "
           "continuation + gradient | gradient / full path | gradient / continuation |\n");
    printf("|---|---|---|---|---|---|---|\n");
    printf("| %dx%d, t = 10, %d edges | %.3f s | %.3f s | %.3f s | %.3f s | %.2f | %.2f |\n",
           m->midline, m->half_rows, E, mf, mc, mg, mb, mg / mf, mg / mc);
    printf("(medians: 3 full paths, %d continuation evaluations with %d shape solves in all)\n",
           R, solves);
    model.destroy(work);
    vm_space_work_destroy(sw);
    vm_space_destroy(space);
    free(x);
    free(g);
    free(K);
    free(w);
    free(dK);
    free(dR);
}

/* --diagnose (a): the path t = 0..t_end of a design as `veinmorph run` follows it, and at
 * each output time the lowest Hessian eigenvalue off the six rigid motions (inverse
 * iteration, vm_shape_lowest_mode), the bending fraction of the energy and max |z|. */
static void diagnose_path(const vm_mesh *m, const vm_forward_config *fc, const char *label,
                          const double *resistance, int t_end)
{
    vm_flow *flow = NULL;
    vm_shape *shape = NULL;
    vm_error err;
    if (vm_flow_create(m, resistance, &fc->flow, &flow, &err) != VM_OK ||
        vm_shape_create(m, &fc->shape, &shape, &err) != VM_OK)
        die("diagnose", &err);
    const int n = 3 * m->n_nodes;
    double *vec = malloc(sizeof(double) * (size_t)n);
    printf("\n%s: path t = 0..%d\n| t | converged | energy | bend / energy | max |z| | "
           "lowest eigenvalue off rigid | residual | stable (adjoint's test) | shift | "
           "inverse iterations | lowest mode's max |dz| / max |d| |\n"
           "|---|---|---|---|---|---|---|---|---|---|---|\n",
           label, t_end);
    for (int t = 0; t <= t_end; t++) {
        if (vm_flow_advance(flow, t, &err) != VM_OK ||
            vm_shape_set_fluid(shape, vm_flow_relative_fluid(flow), &err) != VM_OK)
            die("diagnose flow", &err);
        vm_shape_report rep;
        if (vm_shape_relax(shape, &rep, &err) < 0)
            die("diagnose relax", &err);
        vm_shape_mode_report mr;
        if (vm_shape_lowest_mode(shape, 2000, 1e-5, 0, vec, &mr, &err) != VM_OK)
            die("diagnose mode", &err);
        const double *x = vm_shape_positions(shape);
        double zmax = 0, dmax = 0, dzmax = 0;
        for (int v = 0; v < m->n_nodes; v++) {
            zmax = fmax(zmax, fabs(x[3 * v + 2]));
            dzmax = fmax(dzmax, fabs(vec[3 * v + 2]));
            for (int a = 0; a < 3; a++)
                dmax = fmax(dmax, fabs(vec[3 * v + a]));
        }
        printf("| %d | %d | %.10g | %.3g | %.3g | %.4g | %.2g | %d | %.2g | %d | %.3f |\n", t,
               rep.converged, rep.energy, rep.energy > 0 ? rep.energy_bend / rep.energy : 0.0,
               zmax, mr.lambda, mr.residual, mr.stable, mr.shift, mr.iterations,
               dmax > 0 ? dzmax / dmax : 0.0);
        fflush(stdout);
    }
    free(vec);
    vm_shape_destroy(shape);
    vm_flow_destroy(flow);
}

/* --diagnose (b): the real model, printing every failed evaluation's or gradient's error. */
typedef struct loud_work {
    const vm_forward_model *inner;
    void *work;
    long evals, failed_eval, failed_vjp;
} loud_work;
static const vm_forward_model *loud_inner;
static loud_work *loud_last;

static vm_status loud_create(const void *config, const vm_mesh *mesh, const vm_target *target,
                             void **work, vm_error *err)
{
    (void)config;
    loud_work *l = calloc(1, sizeof *l);
    l->inner = loud_inner;
    vm_status st = l->inner->create(l->inner->config, mesh, target, &l->work, err);
    *work = l;
    loud_last = l;
    return st;
}
static vm_status loud_eval(void *work, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    loud_work *l = work;
    l->evals++;
    vm_status st = l->inner->eval(l->work, d, out, err);
    if (st < 0) {
        l->failed_eval++;
        printf("  evaluation %ld failed: %s\n", l->evals, err->message);
    }
    return st;
}
static vm_status loud_vjp(void *work, const double *dK, double *dR, vm_error *err)
{
    loud_work *l = work;
    vm_status st = l->inner->vjp(l->work, dK, dR, err);
    if (st != VM_OK) {
        l->failed_vjp++;
        printf("  gradient of evaluation %ld failed: %s\n", l->evals, err->message);
    }
    return st;
}
static void loud_destroy(void *work)
{
    loud_work *l = work;
    if (!l)
        return;
    l->inner->destroy(l->work);
    printf("  (%ld evaluations, %ld failed forward, %ld failed gradients)\n", l->evals,
           l->failed_eval, l->failed_vjp);
    free(l);
}
static void loud_reset(void *work)
{
    loud_work *l = work;
    l->inner->reset(l->work);
}

static void diagnose_search(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                            const char *label, const char *alg, int max_evals,
                            const double *x0)
{
    vm_space *space = edges_space(m);
    vm_forward_config cc = *fc;
    cc.continuation = 1;
    cc.verify_every = 10;
    const vm_forward_model real = vm_forward_real(&cc);
    loud_inner = &real;
    const vm_forward_model model = {loud_create, loud_eval, loud_destroy, &cc, loud_vjp,
                                    loud_reset};
    vm_search_params p;
    vm_search_params_default(&p);
    snprintf(p.algorithm, sizeof p.algorithm, "%s", alg);
    p.n_starts = 1;
    p.max_evals = max_evals;
    p.n_threads = 1;
    p.xtol_rel = 0;
    p.start_x = x0;
    printf("\n%s, %s, %d evaluations from %s:\n", label, alg, max_evals,
           x0 ? "fork_c's layout" : "the uniform network");
    vm_search_summary s;
    vm_error err;
    if (vm_search(space, t, &model, &p, NULL, &s, &err) < 0)
        die(alg, &err);
    printf("  best verified %.4f, %ld evaluations, %ld failed, %.1f s\n", s.best_objective,
           s.n_evals, s.n_failed, s.wall);
    vm_search_summary_free(&s);
    vm_space_destroy(space);
}

/* --diagnose (c): objective and gradient at x (full path), then the full-path objective
 * along the steepest-descent direction, steps scaled so the largest change is `frac` of the
 * box half-width. */
static void diagnose_line(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                          const char *label, const double *x_in)
{
    vm_space *space = edges_space(m);
    vm_space_work *sw = NULL;
    vm_error err;
    if (vm_space_work_create(space, &sw, &err) != VM_OK)
        die("space work", &err);
    const int N = m->n_nodes, E = m->n_edges;
    double lo, hi;
    vm_space_param_bounds(space, 0, &lo, &hi);
    double *x = calloc((size_t)E, sizeof(double)), *g = malloc(sizeof(double) * (size_t)E);
    double *xt = malloc(sizeof(double) * (size_t)E);
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    double *dK = malloc(sizeof(double) * (size_t)N), *dR = malloc(sizeof(double) * (size_t)E);
    if (x_in)
        memcpy(x, x_in, sizeof(double) * (size_t)E);
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    void *work = NULL;
    if (model.create(model.config, m, t, &work, &err) != VM_OK)
        die("model", &err);
    vm_forward_out fo = {.K = K, .w = w};
    vm_design *d = NULL;
    vm_space_design(space, sw, x, &d, &err);
    if (model.eval(work, d, &fo, &err) < 0)
        die("eval", &err);
    vm_design_destroy(d);
    vm_eval_result res;
    vm_objective_from_fields(t, K, w, &res);
    double kn = 0, ktn = 0, wmin = 1e300, wmax = -1e300;
    for (int v = 0; v < N; v++) {
        kn += K[v] * K[v];
        ktn += t->K[v] * t->K[v];
        wmin = fmin(wmin, w[v]);
        wmax = fmax(wmax, w[v]);
    }
    vm_objective_gradient(t, K, dK);
    if (model.vjp(work, dK, dR, &err) != VM_OK)
        die("vjp", &err);
    vm_space_resistance_vjp(space, x, dR, g);
    double gn = 0, gi = 0;
    for (int e = 0; e < E; e++) {
        gn += g[e] * g[e];
        gi = fmax(gi, fabs(g[e]));
    }
    printf("\n%s: objective %.6f, |K| %.3g, |K*| %.3g, w in [%.3g, %.3g], |grad| %.3g, "
           "|grad|_inf %.3g\n| step (largest change / box half-width) | objective | "
           "predicted |\n|---|---|---|\n",
           label, res.objective, sqrt(kn), sqrt(ktn), wmin, wmax, sqrt(gn), gi);
    const double fracs[5] = {0.01, 0.03, 0.1, 0.3, 1.0};
    for (int k = 0; k < 5; k++) {
        const double a = fracs[k] * 0.5 * (hi - lo) / gi;
        for (int e = 0; e < E; e++) {
            const double v = x[e] - a * g[e];
            xt[e] = v < lo ? lo : v > hi ? hi : v;
        }
        vm_space_design(space, sw, xt, &d, &err);
        vm_eval_result r2 = {.objective = NAN};
        if (model.eval(work, d, &fo, &err) >= 0)
            vm_objective_from_fields(t, K, w, &r2);
        vm_design_destroy(d);
        printf("| %.2f | %.6f | %.6f |\n", fracs[k], r2.objective, res.objective - a * gn);
        fflush(stdout);
    }
    model.destroy(work);
    vm_space_work_destroy(sw);
    vm_space_destroy(space);
    free(x);
    free(g);
    free(xt);
    free(K);
    free(w);
    free(dK);
    free(dR);
}

/* ---------- descent: where an edges search's CPU goes, and the descent's levers ---------- */
static vm_forward_stats descent_stats; /* the last edges search's forward counts */
static int descent_dim;                /* its dimension */
static int descent_jump_continue = 0;  /* --jump continue: no restart after a branch jump */
static int descent_inner_maxeval = 0;  /* --inner-maxeval N: MMA/CCSAQ inner iterations */
static double descent_scale = -1;      /* --objective-scale S: what NLopt sees (-1: the
                                          library's default) */
static double descent_pre_scale = -1;  /* --prestage-objective-scale S: the same for the
                                          metric prestage (-1: the library's default) */
static int descent_anchor = 1;         /* --anchor 0|1: continuation from the best state
                                          (the default) or from the last one */
/* The best verified objective of the search in progress at each CPU mark (process CPU
 * seconds since the search began; one thread: that thread's). */
enum { DESCENT_MARKS = 6 };
static const double descent_mark[DESCENT_MARKS] = {15, 30, 60, 90, 120, 180};
static double descent_best, descent_at[DESCENT_MARKS], descent_cpu0;
static double descent_cpu_limit = 0;   /* --descent-cpu S: stop an edges search after S s */
static volatile sig_atomic_t descent_stop;

static void descent_begin(void)
{
    descent_best = INFINITY;
    for (int k = 0; k < DESCENT_MARKS; k++)
        descent_at[k] = NAN;
    descent_cpu0 = cpu_seconds();
    descent_stop = 0;
}

/* From the trial hook: a mark passed keeps the best so far (the trial that crosses a mark
 * counts after it). */
static void descent_trial(const vm_trial *tr)
{
    const double c = cpu_seconds() - descent_cpu0;
    for (int k = 0; k < DESCENT_MARKS; k++)
        if (c > descent_mark[k] && isnan(descent_at[k]))
            descent_at[k] = descent_best;
    if (tr->res->verified && tr->res->objective < descent_best)
        descent_best = tr->res->objective;
    if (descent_cpu_limit > 0 && c > descent_cpu_limit)
        descent_stop = 1;
}

/* Parses one of descent's options at argv[*a]; 1 when it was one (*a moved past it), 0 when
 * not, -1 when its value is bad. */
static int descent_option(int argc, char **argv, int *a)
{
    const char *o = argv[*a];
    if (*a + 1 >= argc)
        return 0;
    const char *v = argv[*a + 1];
    if (!strcmp(o, "--jump") && (!strcmp(v, "continue") || !strcmp(v, "restart")))
        descent_jump_continue = !strcmp(v, "continue");
    else if (!strcmp(o, "--inner-maxeval"))
        descent_inner_maxeval = atoi(v);
    else if (!strcmp(o, "--objective-scale"))
        descent_scale = atof(v);
    else if (!strcmp(o, "--prestage-objective-scale"))
        descent_pre_scale = atof(v);
    else if (!strcmp(o, "--anchor") && (!strcmp(v, "0") || !strcmp(v, "1")))
        descent_anchor = atoi(v);
    else if (!strcmp(o, "--descent-cpu"))
        descent_cpu_limit = atof(v);
    else
        return 0;
    ++*a;
    return descent_inner_maxeval >= 0 && (descent_scale >= 0 || descent_scale == -1) &&
                   (descent_pre_scale >= 0 || descent_pre_scale == -1)
               ? 1
               : -1;
}

static void descent_usage(FILE *f)
{
    fprintf(f, "descent's levers (edges searches; each row also prints its CPU by part):\n"
               "  --jump restart|continue  after a branch jump, with --restart: restart NLopt "
               "from the best verified point (default) or go on from the full path's state\n"
               "  --inner-maxeval N   MMA/CCSAQ inner iterations per outer step (0: no limit)\n"
               "  --objective-scale S NLopt sees S times the objective (unset or 0: the "
               "library's default, 1)\n"
               "  --prestage-objective-scale S  the same for the metric prestage\n"
"  --anchor 0|1        continuation solves start from the lowest-objective state since the "
               "last full path (1, the library's default) or from the last evaluation's (0)\n"
               "  --descent-cpu S     stop an edges search after S s of process CPU (one "
               "thread: a budget the load does not change)\n");
}

/* Sets descent's levers on an edges search. */
static void descent_apply(vm_forward_config *cc, vm_search_params *p)
{
    cc->continuation_last = !descent_anchor;
    p->jump_continue = descent_jump_continue;
    p->inner_maxeval = descent_inner_maxeval;
    if (descent_scale >= 0)
        p->objective_scale = descent_scale;
}

/* One line per part of the last edges search's CPU (thread CPU seconds, one start per
 * thread, so the load of the machine does not change them). */
static void descent_print_parts(const vm_search_summary *s, double cpu)
{
    const vm_forward_stats *f = &descent_stats;
    printf("  best verified by CPU");
    for (int k = 0; k < DESCENT_MARKS; k++)
        if (!isnan(descent_at[k]))
            printf(" %g s %.4f%s", descent_mark[k], descent_at[k], k + 1 < DESCENT_MARKS ? "," : "");
    printf(" (end %.1f s %.4f)\n", cpu, descent_best);
    /* Where the answer sits in the box [-ln(1000)/2, ln(1000)/2] (the objective does not
     * change along the all-ones direction, the box does). */
    const double hb = 0.5 * log(1000.0);
    double lo = INFINITY, hi = -INFINITY, mean = 0;
    int at_lo = 0, at_hi = 0;
    for (int e = 0; e < descent_dim; e++) {
        const double v = s->best_x[e];
        lo = fmin(lo, v);
        hi = fmax(hi, v);
        mean += v / descent_dim;
        at_lo += v <= -hb + 1e-9;
        at_hi += v >= hb - 1e-9;
    }
    printf("  best x: min %.3f, max %.3f, mean %.3f (box +-%.3f); %d at the lower bound, %d at "
           "the upper\n", lo, hi, mean, hb, at_lo, at_hi);
    const double full = f->cpu_full_verify + f->cpu_full_fallback + f->cpu_full_fresh;
    const double parts = f->cpu_flow + f->cpu_continuation + f->cpu_verify_continuation + full +
                         f->cpu_vjp_shape + f->cpu_vjp_flow + f->cpu_check + s->cpu_optimizer;
    printf("  CPU parts (s): continuation %.1f (%ld evals, %ld Newton its, %ld factorisations) | "
           "full path %.1f [verify %.1f (%ld), fallback %.1f (%ld), fresh %.1f (%ld); setup "
           "%.2f; %ld Newton its, %ld factorisations] | continuation at verifications %.1f | "
           "gradient %.1f (shape %.1f, flow %.1f; %ld) | flow %.1f | self-check %.2f | NLopt "
           "%.2f | objective rest %.2f | evaluate %.1f | process %.1f, parts %.1f | escapes %ld, "
           "jumps %ld\n",
           f->cpu_continuation, f->n_continuation, f->newton_continuation, f->factor_continuation,
           full, f->cpu_full_verify, f->n_verify, f->cpu_full_fallback, f->n_fallback,
           f->cpu_full_fresh, f->n_fresh, f->cpu_full_setup, f->newton_full, f->factor_full,
           f->cpu_verify_continuation, f->cpu_vjp_shape + f->cpu_vjp_flow, f->cpu_vjp_shape,
           f->cpu_vjp_flow, f->n_vjp, f->cpu_flow, f->cpu_check, s->cpu_optimizer,
           s->cpu_objective - s->cpu_evaluate, s->cpu_evaluate, cpu, parts, f->escapes,
           f->n_jumps);
    fflush(stdout);
}
/* ---------- end of descent's block ---------- */

typedef struct progress {
    double first_hit_t, first_hit_cpu;
    double cpu0;          /* cpu_seconds() at the row's beginning (its start stages included) */
    long n, first_hit_n;
    long verified, jumps;
    FILE *csv;            /* one row per trial, or NULL */
    const char *label, *space, *alg, *origin;
} progress;

static vm_status on_trial(void *user, const vm_trial *tr, vm_error *err)
{
    (void)err;
    progress *p = user; /* the search calls this hook serialised */
    p->n++;
    p->verified += tr->res->verified;
    p->jumps += tr->res->branch_jump;
    descent_trial(tr);
    if (p->csv)
        fprintf(p->csv, "%s,%s,%s,%d,%d,%.4f,%.10g,%d,%s,%.2f\n", p->label, p->space, p->alg,
                tr->start, tr->eval, tr->elapsed, tr->res->objective, tr->res->verified,
                p->origin, cpu_seconds() - p->cpu0);
    if (p->first_hit_t < 0 && tr->res->verified && tr->res->objective <= 0.05) {
        p->first_hit_t = tr->elapsed;
        p->first_hit_cpu = cpu_seconds() - p->cpu0;
        p->first_hit_n = p->n;
    }
    return VM_OK;
}

static FILE *csv_out;
static int edge_starts = 1;   /* --starts: starts of an edges search */
static int verify_every = 10; /* edges searches: --verify-every */
static int restart = 0;       /* edges searches: --restart (vm_search_params.restart) */
static int max_evals = 100000; /* every search: --evals (with a large --seconds, a noise-free
                                  budget on a loaded machine) */
static const char *prestage = "none"; /* edges searches: --prestage none|metric|scaled */
static int prestage_evals = 100;      /* --prestage-evals */
static int prestage_smooth = 0;       /* --prestage-smooth */
static double move_limit = 0;         /* edges searches: --move-limit (trust region) */
static int prestage_mix = 0;          /* --prestage-mix: odd starts from start 0's own point */
static const char *prestage_alg = "LD_MMA";

/* ---- options of the CPU budget and the library start (their own block) ----
 *   --cpu-seconds S       every search stops after S CPU seconds of the process (all threads,
 *                         vm_search_params.max_cpu), its start stages (library, prestage)
 *                         counted in: a budget the load of a shared machine does not change
 *                         (2 threads for 600 s are 1200 CPU seconds); wall is reported too;
 *   --start library       start 0 of an edges search: the best verified layout of the
 *                         library (vm_layout_library: --designs DIR and the uniform network)
 *                         run against the target itself on the search's threads, its CPU
 *                         counted in the row (unlike best-letter, which picks from --library's
 *                         runs at t = 10 and 25);
 *   --prestage-from X     the prestage begins at X = start (start 0, default) or uniform (the
 *                         uniform network, whatever start 0 is): with --prestage-mix and
 *                         --start library, start 0 is the prestage's answer from the uniform
 *                         network and start 1 the library's best. */
static double cpu_budget = 0;        /* --cpu-seconds */
static int prestage_from_uniform = 0; /* --prestage-from uniform */
static const char *lib_dir = "designs"; /* --designs, for --start library */
static const char *start_kind; /* --start (defined with its default below) */

/* One option of this block at argv[*a]; returns 1 when it was one (and advances *a). */
static int design_option(int argc, char **argv, int *a)
{
    if (!strcmp(argv[*a], "--cpu-seconds") && *a + 1 < argc) {
        cpu_budget = atof(argv[++*a]);
        return 1;
    }
    if (!strcmp(argv[*a], "--prestage-from") && *a + 1 < argc) {
        const char *v = argv[++*a];
        if (strcmp(v, "start") && strcmp(v, "uniform")) {
            fprintf(stderr, "bench_gradient: --prestage-from %s (allowed: start, uniform)\n", v);
            exit(2);
        }
        prestage_from_uniform = !strcmp(v, "uniform");
        return 1;
    }
    return 0;
}

/* --start library: the library against target t, on `threads` threads; prints each entry's
 * full-path objective, logs them (start -1, eval i, origin library:NAME) and returns the best
 * entry's point (owned), its name in `name`. */
static double *library_start(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                             const vm_space *space, int threads, progress *pr, char *name,
                             size_t size)
{
    vm_error err;
    vm_layout_library *ll = NULL;
    if (vm_layout_library_load(m, space, lib_dir, &ll, &err) != VM_OK)
        die("library", &err);
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    vm_eval_result *res = calloc((size_t)ll->n, sizeof *res);
    const double t0 = vm_clock_seconds(), c0 = cpu_seconds();
    if (vm_layout_library_run(ll, m, space, t, &model, threads, NULL, res, NULL, NULL, &err) != VM_OK)
        die("library run", &err);
    const int b = vm_layout_library_best(res, ll->n);
    if (b < 0) {
        fprintf(stderr, "bench_gradient: no library layout could be evaluated\n");
        exit(1);
    }
    printf("  library (%d layouts, %.1f s, CPU %.1f s):", ll->n, vm_clock_seconds() - t0,
           cpu_seconds() - c0);
    for (int i = 0; i < ll->n; i++) {
        printf(" %s %.4f%s", ll->name[i], res[i].objective, i == b ? " (best)" : "");
        if (pr->csv)
            fprintf(pr->csv, "%s,%s,%s,-1,%d,%.4f,%.10g,1,library:%s,%.2f\n", pr->label,
                    pr->space, pr->alg, i, vm_clock_seconds() - t0, res[i].objective,
                    ll->name[i], cpu_seconds() - pr->cpu0);
    }
    printf("\n");
    fflush(stdout);
    snprintf(name, size, "%s", ll->name[b]);
    double *x = malloc(sizeof(double) * (size_t)ll->n_edges);
    memcpy(x, ll->x + (size_t)b * ll->n_edges, sizeof(double) * (size_t)ll->n_edges);
    free(res);
    vm_layout_library_destroy(ll);
    return x;
}

typedef struct row_result {
    double best, full_path, wall, first_hit_t;
    long n_evals, n_verified, n_jumps, n_failed, n_restarts, first_hit_n;
    double cpu; /* CPU seconds of the process during the row (all threads, start stages
                   included, the closing full-path check not) */
    double first_hit_cpu; /* CPU seconds of the row at the first verified <= 5 % (-1: never) */
    int selfx;
    char origin[96]; /* what start 0 was (--start library: the library's best) */
} row_result;

/* One search. kind: the edges space (continuation on, verify_every 10, start 0 at x0 or the
 * uniform network when x0 is NULL, starts s > 0 perturbed from it, edge_starts of them) or a
 * mask space (fork family or 4 segments, full paths, uniform random starts, verified by
 * construction). origin names start 0 in the trial log. */
static row_result search_row(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                             const char *label, const char *alg, double seconds, int threads,
                             int starts, vm_space_kind kind, const double *x0,
                             const char *origin)
{
    vm_space *space = NULL;
    vm_forward_config cc = *fc;
    if (kind == VM_SPACE_EDGES) {
        space = edges_space(m);
        cc.continuation = 1;
        cc.verify_every = verify_every;
        memset(&descent_stats, 0, sizeof descent_stats);
        descent_dim = vm_space_dim(space);
        cc.stats = &descent_stats;
    } else {
        vm_space_params spp;
        vm_space_params_default(&spp);
        spp.kind = kind;
        vm_error e;
        if (vm_space_create(m, &spp, &space, &e) != VM_OK)
            die("space", &e);
    }
    const vm_forward_model model = vm_forward_real(&cc);
    vm_search_params p;
    vm_search_params_default(&p);
    snprintf(p.algorithm, sizeof p.algorithm, "%s", alg);
    p.n_starts = kind == VM_SPACE_EDGES ? edge_starts : starts;
    p.max_evals = max_evals;
    p.max_time = seconds;
    p.n_threads = threads;
    p.xtol_rel = 0;
    double *x_pre = NULL, *x_zero = NULL, *x_lib = NULL;
    double pre_wall = 0, pre_cpu = 0, pre_obj = NAN;
    long pre_evals = 0;
    double row_cpu0 = cpu_seconds(), row_t0 = vm_clock_seconds();
    progress pr = {.first_hit_t = -1,
                   .first_hit_cpu = -1,
                   .cpu0 = row_cpu0,
                   .csv = csv_out,
                   .label = label,
                   .space = vm_space_kind_name(kind),
                   .alg = alg,
                   .origin = kind == VM_SPACE_EDGES ? origin : "random"};
    char lib_origin[96];
    if (kind == VM_SPACE_EDGES && !strcmp(start_kind, "library")) {
        char best[64];
        x_lib = library_start(m, fc, t, space, threads, &pr, best, sizeof best);
        x0 = x_lib;
        snprintf(lib_origin, sizeof lib_origin, "library %s", best);
        origin = lib_origin;
        pr.origin = origin;
    }
    if (kind == VM_SPACE_EDGES) {
        p.start_x = x0;
        p.restart = restart;
        p.move_limit = move_limit;
        if (strcmp(prestage, "none")) {
            /* The metric-curvature stage: its best point starts every start of the full
             * model's search. */
            vm_forward_metric_config mc = {.base = fc,
                                           .scale_free = !strcmp(prestage, "scaled"),
                                           .smooth_steps = prestage_smooth};
            const vm_forward_model mm = vm_forward_metric(&mc);
            vm_search_params pp = p;
            snprintf(pp.algorithm, sizeof pp.algorithm, "%s", prestage_alg);
            pp.n_starts = 1;
            pp.max_evals = prestage_evals;
            pp.restart = 0;
            pp.move_limit = 0;
            pp.n_threads = 1;
            if (descent_pre_scale >= 0)
                pp.objective_scale = descent_pre_scale; /* descent's option */
            pp.max_cpu = 0;
            if (prestage_from_uniform)
                pp.start_x = NULL;
            vm_search_summary ps;
            vm_error pe;
            const double c0 = cpu_seconds();
            if (vm_search(space, t, &mm, &pp, NULL, &ps, &pe) < 0)
                die("prestage", &pe);
            pre_cpu = cpu_seconds() - c0;
            pre_wall = ps.wall;
            pre_obj = ps.best_objective;
            pre_evals = ps.n_evals;
            x_pre = ps.best_x;
            ps.best_x = NULL;
            p.start_x = x_pre;
            if (prestage_mix) {
                x_zero = calloc((size_t)m->n_edges, sizeof(double));
                p.start_x_odd = x0 ? x0 : x_zero;
            }
            /* The full path of its answer is for this line only: its cost is left out of
             * the row's CPU and wall (start 0 evaluates the point again, as the tool does). */
            const double c1 = cpu_seconds(), t1 = vm_clock_seconds();
            const double pre_full = verified_objective(m, space, fc, t, x_pre, NULL);
            row_cpu0 += cpu_seconds() - c1;
            row_t0 += vm_clock_seconds() - t1;
            pr.cpu0 = row_cpu0;
            printf("  prestage %s (%s, %ld evaluations, from %s): metric objective %.4f, full "
                   "path %.4f, %.1f s (CPU %.1f s)\n",
                   prestage, prestage_alg, pre_evals,
                   prestage_from_uniform ? "the uniform network" : origin, pre_obj, pre_full,
                   pre_wall, pre_cpu);
            fflush(stdout);
        }
    }
    if (kind == VM_SPACE_EDGES)
        descent_apply(&cc, &p); /* the search's levers, not the prestage's */
    if (cpu_budget > 0)
        p.max_cpu = fmax(1e-3, cpu_budget - (cpu_seconds() - row_cpu0));
    const double start_wall = vm_clock_seconds() - row_t0;
    vm_search_hooks h = {.trial = on_trial, .user = &pr};
    if (kind == VM_SPACE_EDGES)
        h.stop = &descent_stop;
    vm_search_summary s;
    vm_error err;
    descent_begin();
    const vm_status st = vm_search(space, t, &model, &p, &h, &s, &err);
    const double cpu = cpu_seconds() - row_cpu0;
    if (st < 0)
        die(alg, &err);
    if (kind == VM_SPACE_EDGES)
        descent_print_parts(&s, cpu);
    row_result r = {.best = s.best_objective,
                    .wall = s.wall,
                    .first_hit_t = pr.first_hit_t,
                    .first_hit_n = pr.first_hit_n,
                    .n_evals = s.n_evals,
                    .n_verified = pr.verified,
                    .n_jumps = pr.jumps,
                    .n_failed = s.n_failed,
                    .n_restarts = s.n_restarts,
                    .cpu = cpu,
                    .selfx = -1};
    r.full_path = verified_objective(m, space, fc, t, s.best_x, &r.selfx);
    r.wall += start_wall;
    r.first_hit_cpu = pr.first_hit_cpu;
    snprintf(r.origin, sizeof r.origin, "%s", origin ? origin : "uniform");
    (void)pre_wall;
    (void)pre_cpu;
    free(x_lib);
    free(x_pre);
    free(x_zero);
    if (csv_out)
        fflush(csv_out);
    vm_search_summary_free(&s);
    vm_space_destroy(space);
    return r;
}

static void print_row(const char *label, vm_space_kind kind, const char *alg, const char *origin,
                      const row_result *r)
{
    (void)origin; /* r->origin names start 0 */
    char first[80] = "never";
    if (r->first_hit_t >= 0)
        snprintf(first, sizeof first, "%.1f s, CPU %.1f s (%ld evals)", r->first_hit_t,
                 r->first_hit_cpu, r->first_hit_n);
    printf("| %-22s | %-8s | %-10s | %-16s | %8.4f | %8.4f | %d | %5ld (%ld full path, %ld "
           "branch jumps, %ld failed, %ld restarts) | %6.1f s (CPU %.1f s) | %s |\n",
           label, vm_space_kind_name(kind), alg, kind == VM_SPACE_EDGES ? r->origin : "random",
           r->best, r->full_path, r->selfx, r->n_evals, r->n_verified, r->n_jumps, r->n_failed,
           r->n_restarts, r->wall, r->cpu, first);
    fflush(stdout);
}

static const char *const table_head =
    "| target | space | algorithm | start 0 | best | full path | self-intersections | "
    "evaluations | wall | first verified <= 5 % |\n|---|---|---|---|---|---|---|---|---|---|\n";

/* start 0 of an edges search on target t: the uniform network, fork_c or the library's best
 * layout for t. Fills name (what the log calls it). */
static const char *start_kind = "uniform";
static const double *x_fork_c;
static const double *edges_start(const vm_target *t, char *name, size_t size)
{
    if (!strcmp(start_kind, "fork_c")) {
        snprintf(name, size, "fork_c");
        return x_fork_c;
    }
    if (!strcmp(start_kind, "best-letter")) {
        double e;
        const int i = lib_best(t, &e);
        if (i < 0) {
            fprintf(stderr, "bench_gradient: --start best-letter needs a target at t = 10 "
                            "or 25\n");
            exit(2);
        }
        snprintf(name, size, "%s", lib[i].name);
        return lib[i].x;
    }
    snprintf(name, size, "uniform");
    return NULL;
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: bench_gradient [MODE ...] [OPTION ...]   (no mode: --timing)\n"
            "modes:\n"
            "  --timing            cost of a full-path, a continuation and a gradient evaluation\n"
            "  --diagnose          lowest Hessian eigenvalues along paths, failed evaluations\n"
            "  --recovery          edges searches (each of --algorithms) on --targets\n"
            "  --library           the letters and the uniform network at t = 10, 25; the "
            "growth bound\n"
            "  --reach             the presets at 5 amplitudes, t = 10 and 25 (with --library)\n"
            "options:\n"
            "  --seconds S         per search (default 120 for --recovery, 60 for --reach)\n"
            "  --seconds-t25 S     per --reach row at t = 25 (default: --seconds)\n"
            "  --reach-t10         --reach at t = 10 only\n"
            "  --threads T         threads of a search (default 2)\n"
            "  --algorithms A,B    gradient algorithms of --recovery (default "
            "LD_MMA,LD_CCSAQ,LD_LBFGS,LD_SLSQP)\n"
            "  --masks             --recovery also runs the fork family and 4 segments "
            "(GN_CRS2_LM, 2 T starts)\n"
            "  --targets LIST      --recovery targets: diagonal,fork_b,bowl,saddle (default "
            "diagonal)\n"
            "  --fork-b            adds fork_b to --targets\n"
            "  --amplitude A       of the bowl and saddle targets of --recovery (default 1e-3)\n"
            "  --start X           start 0 of an edges search: uniform, fork_c, best-letter "
            "(default uniform; best-letter for --reach), library\n"
            "  --cpu-seconds S     CPU budget of a search, all threads, start stages counted\n"
            "  --prestage-from X   the prestage begins at start 0 (start, default) or uniform\n"
            "  --from-fork-c       --start fork_c\n"
            "  --starts N          starts of an edges search (default 1; s > 0 perturbed)\n"
            "  --evals N           at most N evaluations per start (default 100000)\n"
            "  --restart           edges searches restart NLopt after a branch jump or a stall\n"
            "  --verify-every V    an edges search follows the full path every V evaluations "
            "(default 10)\n"
            "  --escape 0|1        the shape solver's saddle escape (mechanics.escape; default "
            "1)\n"
            "  --diagnose-evals N  evaluations of each --diagnose search (default 30; < 0: a "
            "steepest-descent line)\n"
            "  --designs DIR       the letters' design files (default designs)\n"
            "  --mesh M H          mesh (default 37 16)\n"
            "  --prestage X        edges searches: none (default), metric or scaled: the "
            "metric-curvature stage first\n"
            "  --prestage-evals N  its evaluations (default 100)\n"
            "  --prestage-smooth N its diffusion steps (default 0)\n"
            "  --prestage-mix      odd starts from start 0's own point, not the prestage's\n"
            "  --move-limit F      edges searches: trust region of F of the box (default 0: "
            "off)\n"
            "  --targets also takes tree1, tree2, tree3 (seeded random trees of major edges)\n"
            "  --csv FILE          every trial of --recovery / --reach for "
            "analysis/plot_error_time.py\n"
            "  --help              this list\n");
    descent_usage(f);
}

/* A preset target at one time. */
static vm_target *preset_target(const vm_mesh *m, vm_target_preset pr, double amp, double t)
{
    vm_target *pt = NULL;
    vm_error err;
    if (vm_target_from_preset(m, pr, amp, 1.5, 1, &t, NULL, &pt, &err) != VM_OK)
        die("preset", &err);
    return pt;
}

int main(int argc, char **argv)
{
    vm_init();
    int do_timing = 0, do_recovery = 0, do_reach = 0, do_library = 0, threads = 2;
    int midline = 37, half = 16, with_masks = 0, two_targets = 0, reach_times = 2;
    double seconds = -1, seconds25 = -1, amplitude = 1e-3;
    const char *algs = "LD_MMA,LD_CCSAQ,LD_LBFGS,LD_SLSQP", *targets_arg = NULL;
    const char *designs = "designs";
    int start_given = 0;
    int do_diagnose = 0, diagnose_evals = 30, escape = 1;
    for (int a = 1; a < argc; a++) {
        const int dopt = descent_option(argc, argv, &a);
        if (dopt < 0) {
            fprintf(stderr, "bench_gradient: bad value of %s\n", argv[a - 1]);
            return 2;
        }
        if (dopt || design_option(argc, argv, &a))
            continue;
        if (!strcmp(argv[a], "--timing"))
            do_timing = 1;
        else if (!strcmp(argv[a], "--recovery"))
            do_recovery = 1;
        else if (!strcmp(argv[a], "--reach"))
            do_reach = 1;
        else if (!strcmp(argv[a], "--library"))
            do_library = 1;
        else if (!strcmp(argv[a], "--seconds") && a + 1 < argc)
            seconds = atof(argv[++a]);
        else if (!strcmp(argv[a], "--seconds-t25") && a + 1 < argc)
            seconds25 = atof(argv[++a]);
        else if (!strcmp(argv[a], "--threads") && a + 1 < argc)
            threads = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--algorithms") && a + 1 < argc)
            algs = argv[++a];
        else if (!strcmp(argv[a], "--masks"))
            with_masks = 1;
        else if (!strcmp(argv[a], "--fork-b"))
            two_targets = 1;
        else if (!strcmp(argv[a], "--targets") && a + 1 < argc)
            targets_arg = argv[++a];
        else if (!strcmp(argv[a], "--amplitude") && a + 1 < argc)
            amplitude = atof(argv[++a]);
        else if (!strcmp(argv[a], "--reach-t10"))
            reach_times = 1;
        else if (!strcmp(argv[a], "--from-fork-c")) {
            start_kind = "fork_c";
            start_given = 1;
        } else if (!strcmp(argv[a], "--start") && a + 1 < argc) {
            start_kind = argv[++a];
            start_given = 1;
        } else if (!strcmp(argv[a], "--starts") && a + 1 < argc)
            edge_starts = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--designs") && a + 1 < argc)
            designs = lib_dir = argv[++a];
        else if (!strcmp(argv[a], "--escape") && a + 1 < argc)
            escape = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--restart"))
            restart = 1;
        else if (!strcmp(argv[a], "--evals") && a + 1 < argc)
            max_evals = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--verify-every") && a + 1 < argc)
            verify_every = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--prestage") && a + 1 < argc)
            prestage = argv[++a];
        else if (!strcmp(argv[a], "--prestage-mix"))
            prestage_mix = 1;
        else if (!strcmp(argv[a], "--move-limit") && a + 1 < argc)
            move_limit = atof(argv[++a]);
        else if (!strcmp(argv[a], "--prestage-smooth") && a + 1 < argc)
            prestage_smooth = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--prestage-evals") && a + 1 < argc)
            prestage_evals = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--prestage-algorithm") && a + 1 < argc)
            prestage_alg = argv[++a];
        else if (!strcmp(argv[a], "--diagnose"))
            do_diagnose = 1;
        else if (!strcmp(argv[a], "--diagnose-evals") && a + 1 < argc)
            diagnose_evals = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--csv") && a + 1 < argc) {
            csv_out = fopen(argv[++a], "w");
            if (!csv_out) {
                fprintf(stderr, "bench_gradient: cannot write %s\n", argv[a]);
                return 1;
            }
            fprintf(csv_out,
                    "target,space,algorithm,start,eval,elapsed,objective,verified,origin,cpu\n");
        } else if (!strcmp(argv[a], "--mesh") && a + 2 < argc) {
            midline = atoi(argv[++a]);
            half = atoi(argv[++a]);
        } else if (!strcmp(argv[a], "--help") || !strcmp(argv[a], "-h")) {
            usage(stdout);
            return 0;
        } else {
            fprintf(stderr, "bench_gradient: unknown or incomplete option '%s'\n", argv[a]);
            usage(stderr);
            return 2;
        }
    }
    if (!do_timing && !do_recovery && !do_reach && !do_library && !do_diagnose)
        do_timing = 1;
    if (do_reach && !start_given)
        start_kind = "best-letter";
    if (threads < 1 || midline < 3 || half < 1 || edge_starts < 1 || !(amplitude > 0) ||
        verify_every < 1 || max_evals < 1 || (escape != 0 && escape != 1)) {
        fprintf(stderr, "bench_gradient: bad --threads, --starts, --amplitude, --verify-every, "
                        "--evals, --escape or --mesh\n");
        return 2;
    }
    if (strcmp(start_kind, "uniform") && strcmp(start_kind, "fork_c") &&
        strcmp(start_kind, "best-letter") && strcmp(start_kind, "library")) {
        fprintf(stderr, "bench_gradient: --start %s (allowed: uniform, fork_c, best-letter, "
                        "library)\n",
                start_kind);
        return 2;
    }
    /* --recovery targets */
    enum { N_TARGETS = 7 };
    int want[N_TARGETS] = {1, two_targets, 0, 0, 0, 0, 0};
    const char *const target_names[N_TARGETS] = {"diagonal", "fork_b", "bowl", "saddle",
                                                 "tree1", "tree2", "tree3"};
    if (targets_arg) {
        want[0] = want[1] = 0;
        char list[256];
        snprintf(list, sizeof list, "%s", targets_arg);
        for (char *save = NULL, *tk = strtok_r(list, ",", &save); tk;
             tk = strtok_r(NULL, ",", &save)) {
            int k = 0;
            while (k < N_TARGETS && strcmp(tk, target_names[k]))
                k++;
            if (k == N_TARGETS) {
                fprintf(stderr, "bench_gradient: --targets: unknown target '%s' (allowed: "
                                "diagonal, fork_b, bowl, saddle, tree1, tree2, tree3)\n", tk);
                return 2;
            }
            want[k] = 1;
        }
        want[1] |= two_targets;
    }
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create(midline, half, &m, &err) != VM_OK)
        die("mesh", &err);
    vm_forward_config fc = {.flow = vm_flow_params_default(),
                            .shape = vm_shape_params_default(),
                            .output_every = 1,
                            .warm_every = 1};
    /* The saddle escape (mechanics.escape) on unless --escape 0: the target's own path too. */
    fc.shape.escape = escape;
    unsigned char *mask = malloc((size_t)m->n_edges);
    diagonal_mask(m, mask);
    vm_design *d = NULL;
    if (vm_design_from_mask(m, mask, 0.2, 1000, &d, &err) != VM_OK)
        die("design", &err);
    vm_target *t = NULL;
    if (do_timing || do_diagnose || (do_recovery && want[0]))
        t = target_of(m, &fc, d, 10);
    /* fork_c's layout (spine, rows 0 +-8 +-16) on the corners of the box, a sheet that
     * buckles, instead of the near-flat uniform one. */
    double *x_fork = NULL;
    if (!strcmp(start_kind, "fork_c")) {
        vm_design_params fp;
        vm_design_params_default(&fp);
        fp.family = VM_FAMILY_FORK;
        fp.spine = 1;
        fp.n_rows = 0;
        for (int k = 0; k <= m->half_rows; k += 8)
            fp.rows[fp.n_rows++] = k;
        vm_design *dfc = NULL;
        if (vm_design_build(m, &fp, &dfc, &err) != VM_OK)
            die("fork_c", &err);
        const double hb = 0.5 * log(1000.0);
        x_fork = malloc(sizeof(double) * (size_t)m->n_edges);
        for (int e = 0; e < m->n_edges; e++)
            x_fork[e] = dfc->major[e] ? hb : -hb;
        vm_design_destroy(dfc);
        x_fork_c = x_fork;
    }
    if (do_library || do_reach || !strcmp(start_kind, "best-letter"))
        build_library(m, &fc, designs);
    if (do_timing)
        timing(m, &fc, t, mask);
    if (do_library || do_reach)
        print_library(m, &fc);
    if (do_diagnose) {
        vm_space *space = edges_space(m);
        vm_space_work *sw = NULL;
        vm_design *du = NULL;
        double *x0 = calloc((size_t)m->n_edges, sizeof(double));
        if (vm_space_work_create(space, &sw, &err) != VM_OK ||
            vm_space_design(space, sw, x0, &du, &err) != VM_OK)
            die("uniform", &err);
        if (diagnose_evals >= 0) {
            diagnose_path(m, &fc, "uniform network (edges x = 0)", du->resistance, 10);
            diagnose_path(m, &fc, "diagonal veins", d->resistance, 10);
        }
        vm_design_params fb;
        vm_design_params_default(&fb);
        fb.family = VM_FAMILY_FORK;
        fb.spine = 1;
        fb.n_rows = 0;
        for (int k = 0; k <= m->half_rows; k += 4)
            fb.rows[fb.n_rows++] = k;
        vm_design *dfb = NULL;
        if (vm_design_build(m, &fb, &dfb, &err) != VM_OK)
            die("fork_b", &err);
        if (diagnose_evals >= 0)
            diagnose_path(m, &fc, "fork_b", dfb->resistance, 10);
        vm_target *tfb = target_of(m, &fc, dfb, 10);
        if (diagnose_evals < 0) {
            diagnose_line(m, &fc, tfb, "fork_b t=10 from the start", x_fork_c);
            diagnose_line(m, &fc, t, "diagonal veins t=10 from the start", x_fork_c);
            goto diagnosed;
        }
        diagnose_search(m, &fc, tfb, "fork_b t=10", "LD_MMA", diagnose_evals, x_fork_c);
        diagnose_search(m, &fc, t, "diagonal veins t=10", "LD_CCSAQ", diagnose_evals, x_fork_c);
        vm_target *pt = NULL;
        const double t10 = 10;
        if (vm_target_from_preset(m, VM_PRESET_SADDLE, 1e-3, 1.5, 1, &t10, NULL, &pt, &err) !=
            VM_OK)
            die("preset", &err);
        diagnose_search(m, &fc, pt, "saddle 1e-3 t=10", "LD_MMA", diagnose_evals, x_fork_c);
        vm_target_destroy(pt);
    diagnosed:
        vm_target_destroy(tfb);
        vm_design_destroy(dfb);
        vm_design_destroy(du);
        vm_space_work_destroy(sw);
        vm_space_destroy(space);
        free(x0);
    }
    if (do_recovery) {
        const double sec = seconds > 0 ? seconds : 120;
        printf("\nRecovery at t = 10 (%dx%d), edges space with continuation (verify_every %d, "
               "%d start%s), saddle escape %d, restart %d, %g s limit per search, %d thread%s\n",
               midline, half, verify_every, edge_starts, edge_starts > 1 ? "s" : "", escape,
               restart, sec, threads, threads > 1 ? "s" : "");
        if (cpu_budget > 0)
            printf("CPU budget %g s per search (all threads, start stages included)\n",
                   cpu_budget);
        printf("%s", table_head);
        vm_target *tt[N_TARGETS] = {t};
        const vm_design *layout[N_TARGETS] = {d};
        vm_design *dtree[3] = {NULL, NULL, NULL};
        char labels[N_TARGETS][48] = {"diagonal veins t=10", "fork_b t=10", "", "",
                                      "random tree 1 t=10", "random tree 2 t=10",
                                      "random tree 3 t=10"};
        snprintf(labels[2], sizeof labels[2], "bowl %.0e t=10", amplitude);
        snprintf(labels[3], sizeof labels[3], "saddle %.0e t=10", amplitude);
        vm_design *dfb = NULL;
        if (want[1]) {
            vm_design_params fb;
            vm_design_params_default(&fb);
            fb.family = VM_FAMILY_FORK;
            fb.spine = 1;
            fb.n_rows = 0;
            for (int k = 0; k <= m->half_rows; k += 4)
                fb.rows[fb.n_rows++] = k; /* fork_b: rows every 4th */
            if (vm_design_build(m, &fb, &dfb, &err) != VM_OK)
                die("fork_b", &err);
            tt[1] = target_of(m, &fc, dfb, 10);
            layout[1] = dfb;
        }
        for (int k = 4; k < N_TARGETS; k++)
            if (want[k]) {
                unsigned char *tm = malloc((size_t)m->n_edges);
                tree_mask(m, (unsigned long)(k - 3), tm);
                if (vm_design_from_mask(m, tm, 0.2, 1000, &dtree[k - 4], &err) != VM_OK)
                    die("random tree", &err);
                int nm = 0;
                for (int e = 0; e < m->n_edges; e++)
                    nm += tm[e];
                free(tm);
                tt[k] = target_of(m, &fc, dtree[k - 4], 10);
                layout[k] = dtree[k - 4];
                printf("%s: %d major edges\n", labels[k], nm);
            }
        if (want[2])
            tt[2] = preset_target(m, VM_PRESET_BOWL, amplitude, 10);
        if (want[3])
            tt[3] = preset_target(m, VM_PRESET_SADDLE, amplitude, 10);
        for (int k = 0; k < N_TARGETS; k++) {
            if (!want[k])
                continue;
            if (layout[k]) {
                printf("  %s: the metric model at the target's own layout: objective %.4f "
                       "(plain); scale-free with 0, 4, 16, 64, 256 smoothing steps:",
                       labels[k], metric_objective(m, &fc, tt[k], layout[k], 0, 0));
                for (int sm = 0; sm <= 256; sm = sm ? 4 * sm : 4)
                    printf(" %.4f", metric_objective(m, &fc, tt[k], layout[k], 1, sm));
                printf("\n");
            }
            if (with_masks)
                for (int sp = 0; sp < 2; sp++) {
                    const vm_space_kind kind = sp ? VM_SPACE_SEGMENTS : VM_SPACE_FAMILY;
                    const row_result r = search_row(m, &fc, tt[k], labels[k], "GN_CRS2_LM", sec,
                                                    threads, 2 * threads, kind, NULL, NULL);
                    print_row(labels[k], kind, "GN_CRS2_LM", NULL, &r);
                }
            char origin[32];
            const double *x0 = edges_start(tt[k], origin, sizeof origin);
            char list[256];
            snprintf(list, sizeof list, "%s", algs);
            for (char *save = NULL, *al = strtok_r(list, ",", &save); al;
                 al = strtok_r(NULL, ",", &save)) {
                const row_result r = search_row(m, &fc, tt[k], labels[k], al, sec, threads, 1,
                                                VM_SPACE_EDGES, x0, origin);
                print_row(labels[k], VM_SPACE_EDGES, al, origin, &r);
            }
        }
        for (int k = 1; k < N_TARGETS; k++)
            vm_target_destroy(tt[k]);
        for (int k = 0; k < 3; k++)
            vm_design_destroy(dtree[k]);
        vm_design_destroy(dfb);
    }
    if (do_reach) {
        const double s10 = seconds > 0 ? seconds : 60, s25 = seconds25 > 0 ? seconds25 : s10;
        printf("\nPresets: the best letter of the library, then an edges-space search (LD_MMA, "
               "continuation, %d start%s on %d thread%s, %g s per t = 10 row, %g s per t = 25 "
               "row, %dx%d, start 0: %s, saddle escape %d, restart %d)\n",
               edge_starts, edge_starts > 1 ? "s" : "", threads, threads > 1 ? "s" : "", s10,
               s25, midline, half, start_kind, escape, restart);
        printf("| target | best letter (full path) | search best | search full path | "
               "self-intersections | evaluations | wall (CPU) |\n|---|---|---|---|---|---|---|\n");
        const vm_target_preset presets[3] = {VM_PRESET_BOWL, VM_PRESET_SADDLE,
                                             VM_PRESET_ALTERNATING};
        const double amps[5] = {1e-4, 3e-4, 1e-3, 3e-3, 1e-2};
        for (int ti = 0; ti < reach_times; ti++)
            for (int pi = 0; pi < 3; pi++)
                for (int ai = 0; ai < 5; ai++) {
                    vm_target *pt = preset_target(m, presets[pi], amps[ai], lib_times[ti]);
                    char label[64], origin[32];
                    snprintf(label, sizeof label, "%s %.0e t=%g",
                             vm_target_preset_name(presets[pi]), amps[ai], lib_times[ti]);
                    double le;
                    const int li = lib_best(pt, &le);
                    const double *x0 = edges_start(pt, origin, sizeof origin);
                    const row_result r =
                        search_row(m, &fc, pt, label, "LD_MMA", ti ? s25 : s10, threads, 1,
                                   VM_SPACE_EDGES, x0, origin);
                    printf("| %-22s | %s %.4f | %8.4f | %8.4f | %d | %5ld (%ld full path, %ld "
                           "branch jumps, %ld failed, %ld restarts) | %6.1f s (CPU %.1f s) |\n",
                           label, li >= 0 ? lib[li].name : "-", le, r.best, r.full_path,
                           r.selfx, r.n_evals, r.n_verified, r.n_jumps, r.n_failed,
                           r.n_restarts, r.wall, r.cpu);
                    fflush(stdout);
                    vm_target_destroy(pt);
                }
    }
    vm_target_destroy(t);
    vm_design_destroy(d);
    free(x_fork);
    free(mask);
    for (int i = 0; i < n_lib; i++) {
        free(lib[i].x);
        free(lib[i].K);
        free(lib[i].w);
    }
    vm_mesh_destroy(m);
    if (csv_out)
        fclose(csv_out);
    return 0;
}
