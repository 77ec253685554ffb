/* `veinmorph bench shape`: figures for the shape solvers, printed to stdout.
 *
 * - time series: relax the sheet at t = 1..T in turn (warm starts), with curvature and
 *   regression at every time; total wall time (median over repeats), Newton iterations and
 *   factorisations per time point, time per factorisation;
 * - accuracy against a tightly converged reference at two times, for each minimiser and a
 *   range of gtol: error of the curvature field, energy error, iterations, median time;
 * - CHOLMOD simplicial vs supernodal on the same series;
 * - a larger mesh (midline 101, half_rows 43): time per solve and peak RSS.
 *
 * The fluid field comes from one function, bench_fluid(); it is a synthetic front
 * w = exp(-d / ell(t)) spreading from the source until the flow module lands, when it
 * becomes the fork_c flow solution. */
#include "veinmorph/analysis.h"
#include "veinmorph/shape.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

int vm_cli_bench_shape(int argc, char **argv);

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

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

/* The one place the fluid comes from. Synthetic: a front spreading from the source,
 * ell(t) = 1 + t / 2 lattice units. Swap in the flow module's w(t) here. */
static vm_status bench_fluid(const vm_mesh *m, double t, double *w, vm_error *err)
{
    (void)err;
    const double ell = 1.0 + 0.5 * t;
    const double *s = m->xy + 2 * m->source;
    for (int v = 0; v < m->n_nodes; v++)
        w[v] = exp(-hypot(m->xy[2 * v] - s[0], m->xy[2 * v + 1] - s[1]) / ell);
    return VM_OK;
}

typedef struct series_stats {
    double seconds;          /* whole series: shapes + curvature + regression */
    double factor_seconds;
    int factorizations, iterations, reused, cg, not_converged;
    double it_median, it_max, fac_median, fac_max;
    double r_last;
} series_stats;

static int run_series(const vm_mesh *m, const vm_shape_params *p, int T, series_stats *out)
{
    vm_shape *s = NULL;
    vm_error err;
    double *w = malloc(sizeof(double) * m->n_nodes), *K = malloc(sizeof(double) * m->n_nodes);
    double *work = malloc(sizeof(double) * 2 * m->n_nodes);
    double *its = malloc(sizeof(double) * T), *facs = malloc(sizeof(double) * T);
    memset(out, 0, sizeof *out);
    const vm_surface surf = vm_surface_from_mesh(m);
    const double t0 = now();
    int rc = 0;
    if (vm_shape_create(m, p, &s, &err) != VM_OK) {
        fprintf(stderr, "bench shape: %s\n", err.message);
        rc = 1;
        goto done;
    }
    for (int t = 1; t <= T; t++) {
        vm_shape_report r;
        bench_fluid(m, t, w, NULL);
        vm_shape_set_fluid(s, w, NULL);
        const vm_status st = vm_shape_relax(s, &r, &err);
        if (st < 0) {
            fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
            rc = 1;
            goto done;
        }
        out->not_converged += !r.converged;
        its[t - 1] = r.iterations;
        facs[t - 1] = r.n_factorizations;
        out->iterations += r.iterations;
        out->factorizations += r.n_factorizations;
        out->reused += r.n_reused;
        out->cg += r.cg_iterations;
        out->factor_seconds += r.factor_seconds;
        vm_regression reg;
        if (vm_gaussian_curvature(&surf, vm_shape_positions(s), K, NULL, &err) != VM_OK ||
            vm_regression_fit(w, K, m->boundary, m->n_nodes, work, &reg, &err) < 0) {
            fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
            rc = 1;
            goto done;
        }
        out->r_last = reg.r;
    }
    out->seconds = now() - t0;
    out->it_max = 0;
    out->fac_max = 0;
    for (int t = 0; t < T; t++) {
        out->it_max = fmax(out->it_max, its[t]);
        out->fac_max = fmax(out->fac_max, facs[t]);
    }
    out->it_median = median(its, T);
    out->fac_median = median(facs, T);
done:
    vm_shape_destroy(s);
    free(w);
    free(K);
    free(work);
    free(its);
    free(facs);
    return rc;
}

static void print_series(const char *label, const series_stats *st, int T)
{
    printf("  %-26s total %7.3f s  (%.1f ms/time)  factorisations %4d (%.2f ms each, "
           "%.0f%% of time)  steps %4d (%d reused, %d CG its)  per time: iterations median %.0f max %.0f, "
           "factorisations median %.0f max %.0f  unconverged %d\n",
           label, st->seconds, 1e3 * st->seconds / T, st->factorizations,
           st->factorizations ? 1e3 * st->factor_seconds / st->factorizations : 0.0,
           100.0 * st->factor_seconds / st->seconds, st->iterations, st->reused, st->cg,
           st->it_median,
           st->it_max, st->fac_median, st->fac_max, st->not_converged);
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
    const double t0 = now();
    if (vm_shape_create(m, p, &s, &err) != VM_OK || vm_shape_set_fluid(s, w, &err) != VM_OK ||
        vm_shape_relax(s, rep, &err) < 0) {
        fprintf(stderr, "bench shape: %s\n", err.message);
        rc = 1;
    }
    *seconds = now() - t0;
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
           "[--repeats R] [--quick]\n"
           "  Prints solver figures for the sheet's shape (see the source for what each "
           "part measures).\n");
}

int vm_cli_bench_shape(int argc, char **argv)
{
    int M = 37, H = 16, T = 100, R = 3, quick = 0;
    for (int a = 1; a < argc; a++) {
        if (strcmp(argv[a], "--midline") == 0 && a + 1 < argc)
            M = atoi(argv[++a]);
        else if (strcmp(argv[a], "--half-rows") == 0 && a + 1 < argc)
            H = atoi(argv[++a]);
        else if (strcmp(argv[a], "--times") == 0 && a + 1 < argc)
            T = atoi(argv[++a]);
        else if (strcmp(argv[a], "--repeats") == 0 && a + 1 < argc)
            R = atoi(argv[++a]);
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
    }
    if (T < 1 || R < 1) {
        fprintf(stderr, "bench shape: --times and --repeats must be >= 1\n");
        return 2;
    }
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create(M, H, &m, &err) != VM_OK) {
        fprintf(stderr, "bench shape: %s\n", err.message);
        return 1;
    }
    int rc = 0;
    const vm_shape_params def = vm_shape_params_default();
    printf("bench shape: mesh %d x %d (%d nodes, %d edges), fluid: synthetic front "
           "exp(-d/(1+t/2)), eps %g kappa %g, gtol %g\n",
           M, H, m->n_nodes, m->n_edges, def.eps, def.kappa, def.gtol);

    /* 1. Time series, t = 1..T, warm starts, curvature and regression at every time. */
    printf("time series t = 1..%d (median of %d repeats of the total):\n", T, R);
    struct {
        const char *label;
        vm_factor_kind factor;
        int reuse;
    } variants[] = {{"newton supernodal pcg", VM_FACTOR_SUPERNODAL, 2},
                    {"newton supernodal chord", VM_FACTOR_SUPERNODAL, 1},
                    {"newton supernodal refactor", VM_FACTOR_SUPERNODAL, 0},
                    {"newton simplicial pcg", VM_FACTOR_SIMPLICIAL, 2}};
    for (size_t k = 0; k < sizeof variants / sizeof variants[0]; k++) {
        vm_shape_params p = def;
        p.factor = variants[k].factor;
        p.reuse_factor = variants[k].reuse;
        double *times = malloc(sizeof(double) * R);
        series_stats st = {0};
        for (int r = 0; r < R && !rc; r++) {
            rc = run_series(m, &p, T, &st);
            times[r] = st.seconds;
        }
        if (!rc) {
            st.seconds = median(times, R);
            print_series(variants[k].label, &st, T);
        }
        free(times);
    }

    /* 2. Accuracy against a tight reference, cold start at t = 10 and t = 25. */
    const double tpts[2] = {10, 25};
    const double gtols[4] = {1e-4, 1e-6, 1e-8, 1e-10};
    double *Kref = malloc(sizeof(double) * m->n_nodes), *K = malloc(sizeof(double) * m->n_nodes);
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
        printf("accuracy at t = %g (cold start; reference: newton gtol 1e-11, |g| %.2g, E %.12g, "
               "max|K| %.3g):\n",
               tpts[ti], ref.grad_inf, ref.energy, Kscale);
        for (int mi = 0; mi < 2; mi++)
            for (int gi = 0; gi < 4; gi++) {
                p = def;
                p.minimizer = mi ? VM_MIN_LBFGS : VM_MIN_NEWTON;
                p.gtol = gtols[gi];
                double *sv = malloc(sizeof(double) * R);
                for (int rr = 0; rr < R && !rc; rr++)
                    rc = cold_solve(m, &p, tpts[ti], K, &r, &sv[rr]);
                if (rc) {
                    free(sv);
                    break;
                }
                double dK = 0;
                for (int v = 0; v < m->n_nodes; v++)
                    dK = fmax(dK, fabs(K[v] - Kref[v]));
                printf("  %-6s gtol %.0e: %s |K - Kref|_inf %.3e (rel %.2e)  |E - Eref| %.3e  "
                       "iterations %5d  factorisations %3d  median time %8.2f ms\n",
                       vm_minimizer_name(p.minimizer), p.gtol,
                       r.converged ? "converged    " : "NOT converged", dK, dK / Kscale,
                       fabs(r.energy - ref.energy), r.iterations, r.n_factorizations,
                       1e3 * median(sv, R));
                fflush(stdout);
                free(sv);
            }
    }
    free(Kref);
    free(K);
    vm_mesh_destroy(m);

    /* 3. A larger mesh: time per cold solve and peak memory. */
    if (!rc && !quick) {
        vm_mesh *big = NULL;
        if (vm_mesh_create(101, 43, &big, &err) != VM_OK) {
            fprintf(stderr, "bench shape: %s\n", err.message);
            return 1;
        }
        vm_shape_report r;
        double sec;
        rc = cold_solve(big, &def, 10, NULL, &r, &sec);
        struct rusage ru;
        getrusage(RUSAGE_SELF, &ru);
        if (!rc)
            printf("mesh 101 x 43 (%d nodes): cold solve at t = 10: %.2f s, %d iterations, %d "
                   "factorisations (%.1f ms each), %s; peak RSS of this process %.1f MB\n",
                   big->n_nodes, sec, r.iterations, r.n_factorizations,
                   r.n_factorizations ? 1e3 * r.factor_seconds / r.n_factorizations : 0.0,
                   r.converged ? "converged" : "NOT converged", ru.ru_maxrss / 1024.0);
        vm_mesh_destroy(big);
    }
    return rc;
}
