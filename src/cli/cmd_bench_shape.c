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
 *   a warm series and peak RSS;
 * - the exact gradient's cost along the same path (--only adjoint): at each output time
 *   t = 1..T, the Newton solve from the previous time's shape against vm_shape_adjoint at
 *   the converged shape for J = c . K (c random on the interior) and the curvature's
 *   vector-Jacobian product; median times, their ratio, and the noise-free counts
 *   (factorisations, CG iterations) with the adjoint's residual;
 * - the contact barrier's cost (--only contact): the whole run with contact = none and
 *   with contact = barrier alternately, wall and CPU time, solver counts, and the output
 *   times that cross themselves;
 * - the energy kernels' unit costs (--only kernels, also in the default set): energy, energy
 *   and gradient, Hessian assembly and H v at the converged shape of t = min(T, 30), with
 *   H's trace and the energy to 17 digits (bench/bench_kernels runs the same measurement on
 *   a result file against any build of the shared library, for a side-by-side comparison).
 *
 * The fluid is the fork_c flow solution from the flow module (design by vm_design_build
 * with designs/fork_c.ini's parameters, flow defaults as in experiments/default.ini). */
#include "veinmorph/analysis.h"
#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/selfcheck.h"
#include "veinmorph/shape.h"

#include <getopt.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/resource.h>
#include "cli/cli.h"
#include "cli/kernel_costs.h"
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
    int solves, hessians, energies;
    int test_factorizations, shortcuts; /* the stability tests' factorisations and shortcuts */
    double it_median, it_max;
    double time_median, time_max; /* wall seconds per output time t >= 1: flow + shape +
                                     analysis */
    double tau;
    /* --only contact: CPU seconds of the process, output times that cross themselves and
     * that have pairs within the contact gap, contact pattern analyses, steps cut by the
     * collision check. */
    double cpu_seconds;
    int crossing_times, crossings, contact_times, analyses, step_cuts;
} whole_stats;

/* --only contact: whole_run counts self-intersections at every output time. */
static int check_self;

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
    const clock_t c_start = clock();
    vm_selfcheck *sc = NULL;
    if (check_self && vm_selfcheck_create(m, &sc, &err) != VM_OK) {
        fprintf(stderr, "bench shape: %s\n", err.message);
        rc = 1;
        goto done;
    }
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
        out->solves += r.n_solves;
        out->hessians += r.n_hessians;
        out->energies += r.n_energy;
        out->test_factorizations += r.stability_factorizations;
        out->shortcuts += r.stability_shortcut;
        out->factor_seconds += r.factor_seconds;
        out->analyses += r.n_analyses;
        out->step_cuts += r.n_step_cut;
        out->contact_times += r.contact_pairs > 0;
        if (sc) {
            vm_selfcheck_report sr;
            if (vm_selfcheck_eval(sc, vm_shape_positions(s), NULL, &sr, &err) != VM_OK) {
                fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
                rc = 1;
                goto done;
            }
            out->crossing_times += sr.crossings > 0;
            out->crossings += sr.crossings;
        }
        if (per_time)
            printf("    t %3d: iterations %3d  factorisations %3d  PCG steps %3d (%4d CG its)  "
                   "max shift %.3g  predictor %d  L-BFGS pre-phase %3d evals  solves %3d  "
                   "Hessians %3d  energies %4d  test factorisations %d  E %.15g\n",
                   t, r.iterations, r.n_factorizations, r.n_reused, r.cg_iterations,
                   r.max_shift, r.extrapolated, r.pre_evals, r.n_solves, r.n_hessians,
                   r.n_energy, r.stability_factorizations, r.energy);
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
    out->cpu_seconds = (double)(clock() - c_start) / CLOCKS_PER_SEC;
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
    vm_selfcheck_destroy(sc);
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
           "PCG steps %d (%d CG its)  L-BFGS pre-phase %d evals  solves %d  Hessians %d  "
           "energies %d  stability tests: %d factorisations, %d shortcuts  unconverged %d  "
           "tau %.3f\n",
           label, st->seconds, spread, st->flow_seconds, st->shape_seconds, st->analysis_seconds,
           st->iterations, st->it_median, st->it_max, st->factorizations,
           st->factorizations ? 1e3 * st->factor_seconds / st->factorizations : 0.0, st->reused,
           st->cg, st->pre_evals, st->solves, st->hessians, st->energies,
           st->test_factorizations, st->shortcuts, st->not_converged, st->tau);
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

/* The adjoint's cost beside the solve it differentiates, along the default run's path. */
static int adjoint_bench(const vm_mesh *m, const vm_shape_params *p, int T)
{
    const int N = m->n_nodes, n = 3 * N;
    vm_flow *flow = NULL;
    vm_shape *s = NULL;
    vm_error err;
    const vm_surface surf = vm_surface_from_mesh(m);
    double *c = malloc(sizeof(double) * N), *gx = malloc(sizeof(double) * n);
    double *gr = malloc(sizeof(double) * m->n_edges);
    double *ts = malloc(sizeof(double) * (T + 1)), *ta = malloc(sizeof(double) * (T + 1));
    double *tv = malloc(sizeof(double) * (T + 1)), *ratio = malloc(sizeof(double) * (T + 1));
    double *tf = malloc(sizeof(double) * (T + 1)), *tsf = malloc(sizeof(double) * (T + 1));
    double *nfs = malloc(sizeof(double) * (T + 1));
    int rc = 0, nf_solve = 0, nf_adj = 0, cg = 0, n_adj = 0;
    double res_max = 0, first_call = 0;
    uint64_t state = 12345;
    for (int v = 0; v < N; v++) {
        uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        c[v] = m->boundary[v] ? 0.0 : (double)((z ^ (z >> 31)) >> 11) * 0x1.0p-53 - 0.5;
    }
    if (!c || !gx || !gr || !ts || !ta || !tv || !ratio || !tf || !tsf || !nfs || fork_c_flow(m, &flow, &err) != VM_OK ||
        vm_shape_create(m, p, &s, &err) != VM_OK) {
        fprintf(stderr, "bench shape: %s\n", c && gx && gr ? err.message : "out of memory");
        rc = 1;
        goto done;
    }
    for (int t = 0; t <= T; t++) {
        vm_shape_report r;
        if (vm_flow_advance(flow, t, &err) != VM_OK ||
            vm_shape_set_fluid(s, vm_flow_relative_fluid(flow), &err) != VM_OK) {
            fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
            rc = 1;
            goto done;
        }
        double t0 = vm_clock_seconds();
        const vm_status st = vm_shape_relax(s, &r, &err);
        const double solve = vm_clock_seconds() - t0;
        if (st < 0) {
            fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
            rc = 1;
            goto done;
        }
        if (t == 0)
            continue; /* the flat sheet */
        t0 = vm_clock_seconds();
        if (vm_gaussian_curvature_vjp(&surf, vm_shape_positions(s), c, gx, &err) != VM_OK) {
            fprintf(stderr, "bench shape: t = %d: %s\n", t, err.message);
            rc = 1;
            goto done;
        }
        const double vjp = vm_clock_seconds() - t0;
        t0 = vm_clock_seconds();
        const vm_status sa = vm_shape_adjoint(s, gx, gr, &err);
        const double adj = vm_clock_seconds() - t0;
        if (sa != VM_OK) {
            printf("  t = %3d: adjoint refused (%s)\n", t, err.message);
            continue;
        }
        vm_shape_adjoint_report ar;
        vm_shape_adjoint_get_report(s, &ar);
        if (n_adj == 0)
            first_call = adj;
        ts[n_adj] = solve;
        ta[n_adj] = adj;
        tv[n_adj] = vjp;
        ratio[n_adj] = adj / solve;
        tf[n_adj] = ar.factor_seconds;
        nfs[n_adj] = r.n_factorizations;
        tsf[n_adj] = r.n_factorizations ? r.factor_seconds / r.n_factorizations : 0.0;
        n_adj++;
        nf_solve += r.n_factorizations;
        nf_adj += ar.n_factorizations;
        cg += ar.cg_iterations;
        res_max = fmax(res_max, ar.residual);
    }
    if (n_adj > 0) {
        printf("adjoint along the path t = 1..%d (%d shapes; J = c . K, c random; gtol %g):\n"
               "  newton solve from the previous shape: median %.2f ms; factorisations per "
               "solve: mean %.2f, median %.0f\n"
               "  vm_shape_adjoint: median %.2f ms (first call, with the workspace set-up, %.2f "
               "ms); %.2f factorisations and %.2f CG iterations per call; largest relative "
               "residual %.2e\n"
               "  factorisation: median %.2f ms in the adjoint, %.2f ms in the solves\n"
               "  curvature vjp: median %.3f ms\n"
               "  ratio adjoint / solve: median %.2f (of the medians %.2f)\n",
               T, n_adj, p->gtol, 1e3 * median(ts, n_adj), (double)nf_solve / n_adj,
               median(nfs, n_adj), 1e3 * median(ta, n_adj), 1e3 * first_call, (double)nf_adj / n_adj,
               (double)cg / n_adj, res_max, 1e3 * median(tf, n_adj), 1e3 * median(tsf, n_adj),
               1e3 * median(tv, n_adj), median(ratio, n_adj),
               median(ta, n_adj) / median(ts, n_adj));
    }
done:
    vm_shape_destroy(s);
    vm_flow_destroy(flow);
    free(c);
    free(gx);
    free(gr);
    free(ts);
    free(ta);
    free(tv);
    free(ratio);
    free(tf);
    free(tsf);
    free(nfs);
    return rc;
}

/* --only kernels: the energy kernels' unit costs (src/cli/kernel_costs.c) at the converged
 * shape of output time min(T, 30) of the fork_c path. */
static int kernels_part(const vm_mesh *m, const vm_shape_params *p, int T)
{
    const int Tk = T < 30 ? T : 30;
    vm_flow *flow = NULL;
    vm_shape *s = NULL;
    vm_hessian *h = NULL;
    vm_error err;
    int rc = 0;
    if (fork_c_flow(m, &flow, &err) != VM_OK || vm_shape_create(m, p, &s, &err) != VM_OK ||
        vm_hessian_create(m, &h, &err) != VM_OK)
        rc = 1;
    for (int t = 0; t <= Tk && !rc; t++) {
        vm_shape_report r;
        if (vm_flow_advance(flow, t, &err) != VM_OK)
            rc = 1;
        else {
            vm_shape_set_fluid(s, vm_flow_relative_fluid(flow), NULL);
            rc = vm_shape_relax(s, &r, &err) < 0;
        }
    }
    vm_kernel_costs costs;
    const vm_energy_model model = vm_energy_model_uniform(m, s ? vm_shape_rest(s) : NULL, p->eps,
                                                          p->kappa);
    if (!rc) {
        printf("energy kernels at the shape of t = %d (thread CPU per call, least of 7 rounds; "
               "bench/bench_kernels compares two builds):\n",
               Tk);
        rc = vm_cli_kernel_costs(&model, vm_shape_positions(s), h, 7, &costs, &err) != VM_OK;
        if (!rc)
            vm_cli_print_kernel_costs(stdout, &costs);
    }
    if (rc)
        fprintf(stderr, "bench shape: kernels: %s\n", err.message);
    vm_hessian_destroy(h);
    vm_shape_destroy(s);
    vm_flow_destroy(flow);
    return rc;
}

static void usage(void)
{
    printf("usage: veinmorph bench shape [--midline M] [--half-rows H] [--times T] "
           "[--repeats R] [--big-times TB] "
           "[--only whole|kernels|variants|accuracy|big|adjoint|contact] [--no-lbfgs] "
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
    enum { O_MIDLINE = 256, O_HALF, O_TIMES, O_REPEATS, O_BIG, O_ONLY, O_FACTOR, O_REUSE,
           O_EXTRA, O_NO_LBFGS, O_QUICK, O_PRE_GTOL, O_PER_TIME };
    static const struct option longopts[] = {
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {"midline", required_argument, NULL, O_MIDLINE},
        {"half-rows", required_argument, NULL, O_HALF},
        {"times", required_argument, NULL, O_TIMES},
        {"repeats", required_argument, NULL, O_REPEATS},
        {"big-times", required_argument, NULL, O_BIG},
        {"only", required_argument, NULL, O_ONLY},
        {"factor", required_argument, NULL, O_FACTOR},
        {"reuse", required_argument, NULL, O_REUSE},
        {"extrapolate", required_argument, NULL, O_EXTRA},
        {"no-lbfgs", no_argument, NULL, O_NO_LBFGS},
        {"quick", no_argument, NULL, O_QUICK},
        {"pre-gtol", required_argument, NULL, O_PRE_GTOL},
        {"per-time", no_argument, NULL, O_PER_TIME},
        {NULL, 0, NULL, 0},
    };
    const char *cmd = "bench shape";
    int c, code = VM_CLI_PARSED;
    vm_cli_getopt_begin();
    while (code == VM_CLI_PARSED && (c = vm_cli_next_option(cmd, argc, argv, ":hV", longopts)) != -1) {
        switch (c) {
        case 'h':
            usage();
            return VM_EXIT_OK;
        case 'V':
            return vm_cli_version();
        case O_MIDLINE: code = vm_cli_int(cmd, "--midline", optarg, 2, 100000, &M); break;
        case O_HALF: code = vm_cli_int(cmd, "--half-rows", optarg, 0, 100000, &H); break;
        case O_TIMES: code = vm_cli_int(cmd, "--times", optarg, 1, 1000000, &T); break;
        case O_REPEATS: code = vm_cli_int(cmd, "--repeats", optarg, 1, 1000, &R); break;
        case O_BIG: code = vm_cli_int(cmd, "--big-times", optarg, 1, 1000000, &TB); break;
        case O_ONLY:
            only = optarg;
            if (strcmp(only, "whole") != 0 && strcmp(only, "variants") != 0 &&
                strcmp(only, "accuracy") != 0 && strcmp(only, "big") != 0 &&
                strcmp(only, "adjoint") != 0 && strcmp(only, "contact") != 0 &&
                strcmp(only, "kernels") != 0)
                code = vm_cli_usage(cmd, "--only %s: unknown part (allowed: whole, kernels, "
                                    "variants, accuracy, big, adjoint, contact)", only);
            break;
        case O_FACTOR:
            if (strcmp(optarg, "simplicial") == 0)
                def.factor = VM_FACTOR_SIMPLICIAL;
            else if (strcmp(optarg, "supernodal") == 0)
                def.factor = VM_FACTOR_SUPERNODAL;
            else if (strcmp(optarg, "auto") == 0)
                def.factor = VM_FACTOR_AUTO;
            else
                code = vm_cli_usage(cmd, "--factor %s: unknown (allowed: supernodal, "
                                    "simplicial, auto)", optarg);
            break;
        case O_REUSE: code = vm_cli_int(cmd, "--reuse", optarg, 0, 2, &def.reuse_factor); break;
        case O_EXTRA:
            code = vm_cli_int(cmd, "--extrapolate", optarg, 0, 1, &def.extrapolate);
            break;
        case O_NO_LBFGS: lbfgs = 0; break;
        case O_QUICK: quick = 1; break;
        case O_PER_TIME: per_time = 1; break;
        case O_PRE_GTOL: {
            char *end = NULL;
            const double v = strtod(optarg, &end);
            if (!end || *end || end == optarg || !(v >= 0) || !isfinite(v))
                code = vm_cli_usage(cmd, "--pre-gtol %s: expected a number >= 0 (0: no "
                                    "L-BFGS pre-phase)", optarg);
            else
                def.pre_gtol = v;
            break;
        }
        default: return VM_EXIT_USAGE;
        }
    }
    if (code != VM_CLI_PARSED)
        return code;
    if (optind < argc)
        return vm_cli_usage(cmd, "takes no operand (got %s; see --help)", argv[optind]);
    if (H >= M)
        return vm_cli_usage(cmd, "--half-rows %d: must be below --midline %d", H, M);
    if (quick) {
        T = T < 20 ? T : 20;
        R = 1;
        TB = TB < 3 ? TB : 3;
    }
    if (T < 1 || R < 1 || TB < 1) {
        fprintf(stderr, "bench shape: --times, --repeats and --big-times must be >= 1\n");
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

    /* The contact barrier's cost (issue 12): the whole run with contact = none and with
     * contact = barrier, alternately R times (side by side on a loaded machine), wall and
     * CPU time, the solver counts, and the crossings at every output time. Only asked
     * for: --only contact. */
    if (only && strcmp(only, "contact") == 0) {
        check_self = 1;
        printf("contact = none against contact = barrier (gap h = %.4f), whole run t = 0..%d, "
               "%d runs each, alternately:\n",
               vm_shape_thickness(def.eps, def.kappa), T, R);
        for (int k = 0; k < R && !rc; k++)
            for (int b = 0; b < 2 && !rc; b++) {
                vm_shape_params p = def;
                p.contact = b ? VM_CONTACT_BARRIER : VM_CONTACT_NONE;
                whole_stats st;
                rc = whole_run(m, &p, T, &st, NULL, NULL);
                if (rc)
                    break;
                printf("  %-7s run %d: wall %.3f s  CPU %.3f s  shapes %.3f s  iterations %d  "
                       "factorisations %d  PCG steps %d  pre-phase evals %d  unconverged %d  "
                       "times crossing %d (%d crossings)  times in contact %d  pattern "
                       "analyses %d  steps cut %d\n",
                       b ? "barrier" : "none", k + 1, st.seconds, st.cpu_seconds,
                       st.shape_seconds, st.iterations, st.factorizations, st.reused,
                       st.pre_evals, st.not_converged, st.crossing_times, st.crossings,
                       st.contact_times, st.analyses, st.step_cuts);
                fflush(stdout);
            }
        vm_mesh_destroy(m);
        return rc;
    }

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

    if (!rc && PART("kernels"))
        rc = kernels_part(m, &def, T);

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

    /* 4. The exact gradient's cost beside the solves, along the same path. */
    if (!rc && PART("adjoint"))
        rc = adjoint_bench(m, &def, T);
    vm_mesh_destroy(m);

    /* 5. A larger mesh, same design and flow: time per output time of a warm series, and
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
