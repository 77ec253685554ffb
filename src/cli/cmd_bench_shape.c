/* `veinmorph bench shape`: figures for the shape solvers, printed to stdout.
 *
 * - the whole run of the default scene on one core: fork_c, flow to t = 100, a shape at
 *   every integer time t = 0..100, curvature and regression at each (what `veinmorph run
 *   experiments/default.ini` computes, without the HDF5 output); median wall time over
 *   repeats, for Newton and for L-BFGS at the same gtol; Newton iterations per time point
 *   (median, max), factorisations and time per factorisation;
 * - the shape series alone for Newton's variants (factor reuse modes, supernodal vs
 *   simplicial);
 * - accuracy against a tightly converged reference at t = 10 and t = 25 (cold start), for
 *   each minimiser and a range of gtol: error of the curvature field, energy error,
 *   iterations, median time;
 * - a larger mesh (midline 101, half_rows 43) with the same design: time per time point of
 *   a warm series and peak RSS.
 *
 * The fluid is the fork_c flow solution from the flow module (design by vm_design_build
 * with designs/fork_c.ini's parameters, flow defaults as in experiments/default.ini). */
#include "veinmorph/analysis.h"
#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/shape.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include "model/clock.h"

int vm_cli_bench_shape(int argc, char **argv);

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* designs/fork_c.ini: spine, major rows 0, +-8, +-16, R0 0.2, ratio 1000. */
static vm_status fork_c_design(const vm_mesh *m, vm_design **d, vm_error *err)
{
    vm_design_params dp;
    vm_design_params_default(&dp);
    dp.family = VM_FAMILY_FORK;
    dp.spine = 1;
    dp.n_rows = 3;
    dp.rows[0] = 0;
    dp.rows[1] = 8;
    dp.rows[2] = 16;
    dp.R0 = 0.2;
    dp.ratio = 1000;
    return vm_design_build(m, &dp, d, err);
}

/* The fork_c flow on mesh m, at t = 0 (experiments/default.ini's flow: the defaults). */
static vm_status fork_c_flow(const vm_mesh *m, vm_flow **flow, vm_error *err)
{
    vm_design *d = NULL;
    *flow = NULL;
    vm_status st = fork_c_design(m, &d, err);
    if (st == VM_OK) {
        const vm_flow_params fp = vm_flow_params_default();
        st = vm_flow_create(m, d->resistance, &fp, flow, err);
    }
    vm_design_destroy(d);
    return st;
}

/* w of the fork_c flow at time t (n_nodes values into w). */
static vm_status bench_fluid(const vm_mesh *m, double t, double *w, vm_error *err)
{
    vm_flow *f = NULL;
    vm_status st = fork_c_flow(m, &f, err);
    if (st == VM_OK)
        st = vm_flow_advance(f, t, err);
    if (st == VM_OK)
        memcpy(w, vm_flow_relative_fluid(f), sizeof(double) * (size_t)m->n_nodes);
    vm_flow_destroy(f);
    return st;
}

/* The whole default run without output: flow t = 0..T, a shape at every integer time,
 * curvature and regression at each, the time-constant fit at the end. */
typedef struct whole_stats {
    double seconds, flow_seconds, shape_seconds, analysis_seconds, factor_seconds;
    int factorizations, iterations, reused, cg, not_converged, pre_evals;
    double it_median, it_max;
    double time_median, time_max; /* wall seconds per output time t >= 1: flow + shape +
                                     analysis */
    double tau;
} whole_stats;

/* --per-time: whole_run prints each output time's solver counts. */
static int per_time;

static int whole_run(const vm_mesh *m, const vm_shape_params *p, int T, whole_stats *out,
                     double *K_all, double *E_all)
{
    const int N = m->n_nodes;
    vm_flow *flow = NULL;
    vm_shape *s = NULL;
    vm_error err;
    double *K = malloc(sizeof(double) * N), *work = malloc(sizeof(double) * 2 * N);
    double *its = malloc(sizeof(double) * (T + 1)), *meanw = malloc(sizeof(double) * (T + 1));
    double *times = malloc(sizeof(double) * (T + 1)), *secs = malloc(sizeof(double) * (T + 1));
    memset(out, 0, sizeof *out);
    const vm_surface surf = vm_surface_from_mesh(m);
    int rc = 0;
    const double t_start = vm_clock_seconds();
    if (fork_c_flow(m, &flow, &err) != VM_OK || vm_shape_create(m, p, &s, &err) != VM_OK) {
        fprintf(stderr, "bench shape: %s\n", err.message);
        rc = 1;
        goto done;
    }
    for (int t = 0; t <= T; t++) {
        double t0 = vm_clock_seconds();
        const double t_time = t0;
        if (vm_flow_advance(flow, t, &err) != VM_OK) {
            fprintf(stderr, "bench shape: flow: %s\n", err.message);
            rc = 1;
            goto done;
        }
        const double *w = vm_flow_relative_fluid(flow);
        double mw = 0;
        for (int v = 0; v < N; v++)
            mw += w[v];
        meanw[t] = mw / N;
        times[t] = t;
        out->flow_seconds += vm_clock_seconds() - t0;
        t0 = vm_clock_seconds();
        vm_shape_report r;
        vm_shape_set_fluid(s, w, NULL);
        const vm_status st = vm_shape_relax(s, &r, &err);
        if (st < 0) {
            fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
            rc = 1;
            goto done;
        }
        out->shape_seconds += vm_clock_seconds() - t0;
        out->not_converged += !r.converged;
        its[t] = r.iterations;
        out->iterations += r.iterations;
        out->factorizations += r.n_factorizations;
        out->reused += r.n_reused;
        out->cg += r.cg_iterations;
        out->pre_evals += r.pre_evals;
        out->factor_seconds += r.factor_seconds;
        if (per_time)
            printf("    t %3d: iterations %3d  factorisations %3d  PCG steps %3d (%4d CG its)  "
                   "max shift %.3g  predictor %d  L-BFGS pre-phase %3d evals  E %.15g\n",
                   t, r.iterations, r.n_factorizations, r.n_reused, r.cg_iterations,
                   r.max_shift, r.extrapolated, r.pre_evals, r.energy);
        if (E_all)
            E_all[t] = r.energy;
        t0 = vm_clock_seconds();
        vm_regression reg;
        if (vm_gaussian_curvature(&surf, vm_shape_positions(s), K, NULL, &err) != VM_OK ||
            (t >= 1 && vm_regression_fit(w, K, m->boundary, N, work, &reg, &err) < 0)) {
            fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
            rc = 1;
            goto done;
        }
        if (K_all)
            memcpy(K_all + (size_t)t * N, K, sizeof(double) * N);
        out->analysis_seconds += vm_clock_seconds() - t0;
        secs[t] = vm_clock_seconds() - t_time;
    }
    vm_tau_fit fit;
    out->tau = T >= 4 && vm_fit_tau(times + 1, meanw + 1, T, &fit, NULL) == VM_OK ? fit.tau : NAN;
    out->seconds = vm_clock_seconds() - t_start;
    /* Iterations per time point over t = 1..T (t = 0 is the flat sheet). */
    out->it_max = 0;
    for (int t = 1; t <= T; t++)
        out->it_max = fmax(out->it_max, its[t]);
    out->it_median = median(its + 1, T);
    out->time_max = 0;
    for (int t = 1; t <= T; t++)
        out->time_max = fmax(out->time_max, secs[t]);
    out->time_median = median(secs + 1, T);
done:
    vm_shape_destroy(s);
    vm_flow_destroy(flow);
    free(K);
    free(work);
    free(its);
    free(meanw);
    free(times);
    free(secs);
    return rc;
}

static void print_whole(const char *label, const whole_stats *st, double spread)
{
    printf("  %-8s total %7.3f s (spread %.3f s)  flow %.3f  shapes %.3f  analysis %.3f  "
           "iterations %d, per time median %.0f max %.0f  factorisations %d (%.2f ms each)  "
           "PCG steps %d (%d CG its)  L-BFGS pre-phase %d evals  unconverged %d  tau %.3f\n",
           label, st->seconds, spread, st->flow_seconds, st->shape_seconds, st->analysis_seconds,
           st->iterations, st->it_median, st->it_max, st->factorizations,
           st->factorizations ? 1e3 * st->factor_seconds / st->factorizations : 0.0, st->reused,
           st->cg, st->pre_evals, st->not_converged, st->tau);
    fflush(stdout);
}

/* One cold solve (flat start) at time t; positions and K out. */
static int cold_solve(const vm_mesh *m, const vm_shape_params *p, double t, double *K,
                      vm_shape_report *rep, double *seconds)
{
    vm_shape *s = NULL;
    vm_error err;
    double *w = malloc(sizeof(double) * m->n_nodes);
    int rc = 0;
    bench_fluid(m, t, w, NULL);
    const double t0 = vm_clock_seconds();
    if (vm_shape_create(m, p, &s, &err) != VM_OK || vm_shape_set_fluid(s, w, &err) != VM_OK ||
        vm_shape_relax(s, rep, &err) < 0) {
        fprintf(stderr, "bench shape: %s\n", err.message);
        rc = 1;
    }
    *seconds = vm_clock_seconds() - t0;
    if (!rc && K) {
        const vm_surface surf = vm_surface_from_mesh(m);
        vm_gaussian_curvature(&surf, vm_shape_positions(s), K, NULL, NULL);
    }
    vm_shape_destroy(s);
    free(w);
    return rc;
}

static void usage(void)
{
    printf("usage: veinmorph bench shape [--midline M] [--half-rows H] [--times T] "
           "[--repeats R] [--big-times TB] [--only whole|variants|accuracy|big] [--no-lbfgs] "
           "[--factor supernodal|simplicial|auto] [--reuse 0|1|2] [--extrapolate 0|1] "
           "[--pre-gtol G] [--per-time] [--quick]\n"
           "  Prints solver figures for the sheet's shape on the fork_c flow (see the source "
           "for what each part measures). Defaults: 37 x 16 mesh, T = 100, R = 3, TB = 10;\n"
           "  --factor, --reuse, --extrapolate, --pre-gtol change the base Newton parameters; "
           "--per-time "
           "prints each output time's counts in the whole runs.\n");
}

/* Runs whole_run R times; *st gets the last run's counts with the median wall times, and
 * *spread the range of the totals. */
static int whole_median(const vm_mesh *m, const vm_shape_params *p, int T, int R,
                        whole_stats *st, double *spread)
{
    double *tot = malloc(sizeof(double) * R), *sh = malloc(sizeof(double) * R);
    double *fl = malloc(sizeof(double) * R), *an = malloc(sizeof(double) * R);
    double *fa = malloc(sizeof(double) * R);
    int rc = 0;
    for (int r = 0; r < R && !rc; r++) {
        rc = whole_run(m, p, T, st, NULL, NULL);
        tot[r] = st->seconds;
        sh[r] = st->shape_seconds;
        fl[r] = st->flow_seconds;
        an[r] = st->analysis_seconds;
        fa[r] = st->factor_seconds;
    }
    if (!rc) {
        st->seconds = median(tot, R);
        *spread = tot[R - 1] - tot[0]; /* sorted by median() */
        st->shape_seconds = median(sh, R);
        st->flow_seconds = median(fl, R);
        st->analysis_seconds = median(an, R);
        st->factor_seconds = median(fa, R);
    }
    free(tot);
    free(sh);
    free(fl);
    free(an);
    free(fa);
    return rc;
}

int vm_cli_bench_shape(int argc, char **argv)
{
    int M = 37, H = 16, T = 100, R = 3, TB = 10, quick = 0, lbfgs = 1;
    const char *only = NULL;
    vm_shape_params def = vm_shape_params_default();
    for (int a = 1; a < argc; a++) {
        if (strcmp(argv[a], "--midline") == 0 && a + 1 < argc)
            M = atoi(argv[++a]);
        else if (strcmp(argv[a], "--half-rows") == 0 && a + 1 < argc)
            H = atoi(argv[++a]);
        else if (strcmp(argv[a], "--times") == 0 && a + 1 < argc)
            T = atoi(argv[++a]);
        else if (strcmp(argv[a], "--repeats") == 0 && a + 1 < argc)
            R = atoi(argv[++a]);
        else if (strcmp(argv[a], "--big-times") == 0 && a + 1 < argc)
            TB = atoi(argv[++a]);
        else if (strcmp(argv[a], "--only") == 0 && a + 1 < argc)
            only = argv[++a];
        else if (strcmp(argv[a], "--factor") == 0 && a + 1 < argc) {
            const char *f = argv[++a];
            def.factor = strcmp(f, "simplicial") == 0   ? VM_FACTOR_SIMPLICIAL
                         : strcmp(f, "supernodal") == 0 ? VM_FACTOR_SUPERNODAL
                                                        : VM_FACTOR_AUTO;
        } else if (strcmp(argv[a], "--reuse") == 0 && a + 1 < argc)
            def.reuse_factor = atoi(argv[++a]);
        else if (strcmp(argv[a], "--extrapolate") == 0 && a + 1 < argc)
            def.extrapolate = atoi(argv[++a]);
        else if (strcmp(argv[a], "--pre-gtol") == 0 && a + 1 < argc)
            def.pre_gtol = atof(argv[++a]);
        else if (strcmp(argv[a], "--per-time") == 0)
            per_time = 1;
        else if (strcmp(argv[a], "--no-lbfgs") == 0)
            lbfgs = 0;
        else if (strcmp(argv[a], "--quick") == 0)
            quick = 1;
        else if (strcmp(argv[a], "--help") == 0) {
            usage();
            return 0;
        } else {
            fprintf(stderr, "bench shape: unknown argument '%s' (try --help)\n", argv[a]);
            return 2;
        }
    }
    if (quick) {
        T = T < 20 ? T : 20;
        R = 1;
        TB = TB < 3 ? TB : 3;
    }
    if (T < 1 || R < 1 || TB < 1) {
        fprintf(stderr, "bench shape: --times, --repeats and --big-times must be >= 1\n");
        return 2;
    }
    if (only && strcmp(only, "whole") != 0 && strcmp(only, "variants") != 0 &&
        strcmp(only, "accuracy") != 0 && strcmp(only, "big") != 0) {
        fprintf(stderr, "bench shape: --only %s is unknown (whole, variants, accuracy, big)\n",
                only);
        return 2;
    }
#define PART(name) (!only || strcmp(only, name) == 0)
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create(M, H, &m, &err) != VM_OK) {
        fprintf(stderr, "bench shape: %s\n", err.message);
        return 1;
    }
    int rc = 0;
    printf("bench shape: mesh %d x %d (%d nodes, %d edges), fluid: fork_c flow (chebyshev, "
           "Rp 0.001, empty start), eps %g kappa %g, gtol %g\n",
           M, H, m->n_nodes, m->n_edges, def.eps, def.kappa, def.gtol);

    /* 1. The whole run, flow + shapes t = 0..T + curvature + regression, one core. */
    if (PART("whole")) {
        printf("whole run t = 0..%d (flow, %d shapes, curvature, regression, tau fit; "
               "median of %d):\n",
               T, T + 1, R);
        whole_stats st;
        double spread;
        rc = whole_median(m, &def, T, R, &st, &spread);
        if (!rc)
            print_whole("newton", &st, spread);
        if (!rc && lbfgs) {
            vm_shape_params p = def;
            p.minimizer = VM_MIN_LBFGS;
            rc = whole_median(m, &p, T, R, &st, &spread);
            if (!rc)
                print_whole("lbfgs", &st, spread);
        }
    }

    /* 2. Newton's variants on the same whole run. */
    if (!rc && PART("variants")) {
        printf("Newton variants, whole run t = 0..%d (median of %d):\n", T, R);
        struct {
            const char *label;
            vm_factor_kind factor;
            int reuse, extrapolate;
        } variants[] = {{"supernodal pcg (default)", VM_FACTOR_SUPERNODAL, 2, def.extrapolate},
                        {"supernodal pcg, no predictor", VM_FACTOR_SUPERNODAL, 2,
                         !def.extrapolate},
                        {"supernodal chord", VM_FACTOR_SUPERNODAL, 1, def.extrapolate},
                        {"supernodal refactor", VM_FACTOR_SUPERNODAL, 0, def.extrapolate},
                        {"simplicial pcg", VM_FACTOR_SIMPLICIAL, 2, def.extrapolate}};
        for (size_t k = 0; k < sizeof variants / sizeof variants[0] && !rc; k++) {
            vm_shape_params p = def;
            p.factor = variants[k].factor;
            p.reuse_factor = variants[k].reuse;
            p.extrapolate = variants[k].extrapolate;
            whole_stats st;
            double spread;
            rc = whole_median(m, &p, T, R, &st, &spread);
            if (!rc) {
                printf("  %s:\n", variants[k].label);
                print_whole("", &st, spread);
            }
        }
    }

    /* 3. Accuracy against a tight reference, cold start at t = 10 and t = 25. */
    if (!rc && PART("accuracy")) {
        const double tpts[2] = {10, 25};
        const double gtols[4] = {1e-4, 1e-6, 1e-8, 1e-10};
        double *Kref = malloc(sizeof(double) * m->n_nodes);
        double *K = malloc(sizeof(double) * m->n_nodes);
        for (int ti = 0; ti < 2 && !rc; ti++) {
            vm_shape_params p = def;
            p.gtol = 1e-11;
            vm_shape_report ref, r;
            double sec;
            rc = cold_solve(m, &p, tpts[ti], Kref, &ref, &sec);
            if (rc)
                break;
            double Kscale = 0;
            for (int v = 0; v < m->n_nodes; v++)
                Kscale = fmax(Kscale, fabs(Kref[v]));
            printf("accuracy at t = %g (cold start; reference: newton gtol 1e-11, |g| %.2g, "
                   "E %.12g, max|K| %.3g):\n",
                   tpts[ti], ref.grad_inf, ref.energy, Kscale);
            for (int mi = 0; mi < 2 && !rc; mi++)
                for (int gi = 0; gi < 4 && !rc; gi++) {
                    p = def;
                    p.minimizer = mi ? VM_MIN_LBFGS : VM_MIN_NEWTON;
                    p.gtol = gtols[gi];
                    double *sv = malloc(sizeof(double) * R);
                    for (int rr = 0; rr < R && !rc; rr++)
                        rc = cold_solve(m, &p, tpts[ti], K, &r, &sv[rr]);
                    if (!rc) {
                        double dK = 0;
                        for (int v = 0; v < m->n_nodes; v++)
                            dK = fmax(dK, fabs(K[v] - Kref[v]));
                        printf("  %-6s gtol %.0e: %s |K - Kref|_inf %.3e (rel %.2e)  |E - Eref| "
                               "%.3e  iterations %5d  factorisations %3d  median time %8.2f "
                               "ms\n",
                               vm_minimizer_name(p.minimizer), p.gtol,
                               r.converged ? "converged    " : "NOT converged", dK, dK / Kscale,
                               fabs(r.energy - ref.energy), r.iterations, r.n_factorizations,
                               1e3 * median(sv, R));
                        fflush(stdout);
                    }
                    free(sv);
                }
        }
        free(Kref);
        free(K);
    }
    vm_mesh_destroy(m);

    /* 4. A larger mesh, same design and flow: time per output time of a warm series, and
     * peak memory. */
    if (!rc && PART("big") && !quick) {
        vm_mesh *big = NULL;
        if (vm_mesh_create(101, 43, &big, &err) != VM_OK) {
            fprintf(stderr, "bench shape: %s\n", err.message);
            return 1;
        }
        whole_stats st;
        rc = whole_run(big, &def, TB, &st, NULL, NULL);
        struct rusage ru;
        getrusage(RUSAGE_SELF, &ru);
        if (!rc)
            printf("mesh 101 x 43 (%d nodes), whole run t = 0..%d: %.2f s; per time point "
                   "median %.3f s, max %.3f s; iterations per time median %.0f max %.0f; %d "
                   "factorisations (%.1f ms each); unconverged %d; peak RSS of this process "
                   "%.1f MB\n",
                   big->n_nodes, TB, st.seconds, st.time_median, st.time_max, st.it_median,
                   st.it_max, st.factorizations,
                   st.factorizations ? 1e3 * st.factor_seconds / st.factorizations : 0.0,
                   st.not_converged, ru.ru_maxrss / 1024.0);
        vm_mesh_destroy(big);
    }
#undef PART
    return rc;
}
