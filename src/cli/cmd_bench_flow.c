/* `veinmorph bench flow`: error-versus-time figures for the flow integrators, printed to
 * stdout and written to a CSV (analysis/plot_flow_bench.py plots it).
 *
 * - accuracy: for a uniform (R = 0.2) and a hierarchical (fork_c) design on the paper's mesh,
 *   every integrator over a range of dt: max |w - w_exact| over the integer times 0..T and
 *   the median wall time (create + factorisations + all outputs) over repeats;
 * - scaling: meshes up to midline 201, half_rows 87 (27,519 nodes), t = 0..T with bdf2
 *   and the default chebyshev: wall time, solves, peak RSS, and bdf2's error against
 *   chebyshev;
 * - sensitivity: the adjoint gradient vm_flow_sensitivity on fork_c against one forward run to
 *   the same time (create + every integer output), for one target time, ten, and every output
 *   time: median wall times, their ratio, the solves of each, and a central-difference check
 *   of the gradient along one random direction.
 * Quote the ratios: the machine is shared, absolute times move with its load. */
#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"

#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include "cli/cli.h"
#include "model/clock.h"

int vm_cli_bench_flow(int argc, char **argv);

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double peak_rss_mb(void)
{
    struct rusage u;
    getrusage(RUSAGE_SELF, &u);
    return u.ru_maxrss / 1024.0; /* Linux: kilobytes */
}

typedef struct run_result {
    double seconds, max_err;
    long solves, matvecs;
    int ok;
} run_result;

/* One run t = 0..T; when ref is given (T+1 rows of n), the max error against it; when keep
 * is given, w at every output is stored there. */
static run_result run_once(const vm_mesh *m, const double *r, const vm_flow_params *p, int T,
                           const double *ref, double *keep)
{
    run_result out = {0};
    vm_flow *f = NULL;
    vm_error err;
    const int n = m->n_nodes;
    const double t0 = vm_clock_seconds();
    if (vm_flow_create(m, r, p, &f, &err) != VM_OK) {
        fprintf(stderr, "bench flow: %s\n", err.message);
        return out;
    }
    double worst = 0;
    for (int j = 0; j <= T; j++) {
        if (vm_flow_advance(f, j * p->output_every, &err) != VM_OK) {
            fprintf(stderr, "bench flow: %s\n", err.message);
            vm_flow_destroy(f);
            return out;
        }
        const double *w = vm_flow_relative_fluid(f);
        if (ref)
            for (int i = 0; i < n; i++)
                worst = fmax(worst, fabs(w[i] - ref[(size_t)j * n + i]));
        if (keep)
            memcpy(keep + (size_t)j * n, w, sizeof(double) * (size_t)n);
    }
    out.seconds = vm_clock_seconds() - t0;
    vm_flow_work(f, &out.solves, &out.matvecs);
    vm_flow_destroy(f);
    out.max_err = worst;
    out.ok = 1;
    return out;
}

static run_result run_median(const vm_mesh *m, const double *r, const vm_flow_params *p, int T,
                             const double *ref, int repeats)
{
    double times[64];
    run_result res = {0};
    if (repeats > 64)
        repeats = 64;
    for (int k = 0; k < repeats; k++) {
        res = run_once(m, r, p, T, ref, NULL);
        if (!res.ok)
            return res;
        times[k] = res.seconds;
    }
    qsort(times, (size_t)repeats, sizeof *times, cmp_double);
    res.seconds = repeats % 2 ? times[repeats / 2]
                              : 0.5 * (times[repeats / 2 - 1] + times[repeats / 2]);
    return res;
}

static vm_design *make_design(const vm_mesh *m, int fork)
{
    vm_design_params dp;
    vm_design_params_default(&dp);
    if (fork) {
        dp.family = VM_FAMILY_FORK;
        dp.spine = 1;
        dp.n_rows = 3;
        dp.rows[0] = 0;
        dp.rows[1] = 8;
        dp.rows[2] = 16;
    } else {
        dp.family = VM_FAMILY_UNIFORM;
        dp.R = dp.R0 = 0.2;
    }
    vm_design *d = NULL;
    vm_error err;
    if (vm_design_build(m, &dp, &d, &err) != VM_OK)
        fprintf(stderr, "bench flow: design: %s\n", err.message);
    return d;
}

/* J = sum_j lambda_j . w(t_j) along one run (create + outputs at 1..T, targets every
 * `every`); optionally times the run and leaves the flow in *keep (else destroys it). */
static int objective_run(const vm_mesh *m, const double *r, int T, int every,
                         const double *lambda, double *J, double *seconds, vm_flow **keep)
{
    vm_flow_params p = vm_flow_params_default();
    vm_flow *f = NULL;
    vm_error err;
    const int n = m->n_nodes;
    const double t0 = vm_clock_seconds();
    if (vm_flow_create(m, r, &p, &f, &err) != VM_OK) {
        fprintf(stderr, "bench flow: %s\n", err.message);
        return 0;
    }
    double sum = 0;
    for (int t = 1, j = 0; t <= T; t++) {
        if (vm_flow_advance(f, t, &err) != VM_OK) {
            fprintf(stderr, "bench flow: %s\n", err.message);
            vm_flow_destroy(f);
            return 0;
        }
        if (t % every == 0) {
            const double *w = vm_flow_relative_fluid(f);
            for (int i = 0; i < n; i++)
                sum += lambda[(size_t)j * n + i] * w[i];
            j++;
        }
    }
    if (seconds)
        *seconds = vm_clock_seconds() - t0;
    *J = sum;
    if (keep)
        *keep = f;
    else
        vm_flow_destroy(f);
    return 1;
}

static double median_of(double *x, int n)
{
    qsort(x, (size_t)n, sizeof *x, cmp_double);
    return n % 2 ? x[n / 2] : 0.5 * (x[n / 2 - 1] + x[n / 2]);
}

/* One line of the sensitivity section: targets every `every` up to T. */
static int bench_sensitivity(const vm_mesh *m, const vm_design *d, int T, int every,
                             int repeats, FILE *csv)
{
    const int n = m->n_nodes, ne = m->n_edges, nt = T / every;
    double *lambda = malloc(sizeof(double) * (size_t)nt * (size_t)n);
    double *times = malloc(sizeof(double) * (size_t)nt);
    double *grad = malloc(sizeof(double) * (size_t)ne);
    double *dir = malloc(sizeof(double) * (size_t)ne);
    double *rp = malloc(sizeof(double) * (size_t)ne), *rm = malloc(sizeof(double) * (size_t)ne);
    double tf[64], ts[64];
    int ok = lambda && times && grad && dir && rp && rm;
    unsigned long long x = 12345;
    for (int k = 0; ok && k < nt * n; k++) {
        x = x * 6364136223846793005ULL + 1442695040888963407ULL;
        lambda[k] = (double)(x >> 11) / 9007199254740992.0 - 0.5;
    }
    for (int j = 0; ok && j < nt; j++)
        times[j] = (j + 1) * every;
    if (repeats > 64)
        repeats = 64;
    long fwd_solves = 0, sens_solves = 0;
    for (int k = 0; ok && k < repeats; k++) {
        vm_flow *f = NULL;
        double J;
        ok = objective_run(m, d->resistance, T, every, lambda, &J, &tf[k], &f);
        if (!ok)
            break;
        long s0, s1;
        vm_flow_work(f, &s0, NULL);
        vm_error err;
        const double t0 = vm_clock_seconds();
        if (vm_flow_sensitivity(f, m, nt, times, lambda, grad, &err) != VM_OK) {
            fprintf(stderr, "bench flow: %s\n", err.message);
            ok = 0;
        }
        ts[k] = vm_clock_seconds() - t0;
        vm_flow_work(f, &s1, NULL);
        fwd_solves = s0;
        sens_solves = s1 - s0;
        vm_flow_destroy(f);
    }
    /* Central difference along a random relative direction (step 1e-4). */
    double an = 0, Jp = 0, Jm = 0;
    for (int e = 0; ok && e < ne; e++) {
        x = x * 6364136223846793005ULL + 1442695040888963407ULL;
        dir[e] = (double)(x >> 11) / 9007199254740992.0 - 0.5;
        rp[e] = d->resistance[e] / (1 + 1e-4 * dir[e]);
        rm[e] = d->resistance[e] / (1 - 1e-4 * dir[e]);
        an += dir[e] * grad[e] / d->resistance[e];
    }
    if (ok)
        ok = objective_run(m, rp, T, every, lambda, &Jp, NULL, NULL) &&
             objective_run(m, rm, T, every, lambda, &Jm, NULL, NULL);
    if (ok) {
        const double fd = (Jp - Jm) / 2e-4, rel = fabs(fd - an) / fabs(an);
        const double mf = median_of(tf, repeats), ms = median_of(ts, repeats);
        printf("%8d %8d %12.3f %12.3f %8.2f %10ld %10ld %10.1e\n", n, nt, 1e3 * mf, 1e3 * ms,
               ms / mf, fwd_solves, sens_solves, rel);
        fprintf(csv, "sensitivity,fork_c,%d,chebyshev,%d,%.6e,%.6e,%ld,%ld,%.1f\n", n, nt, rel,
                ms, sens_solves, fwd_solves, peak_rss_mb());
    }
    free(lambda);
    free(times);
    free(grad);
    free(dir);
    free(rp);
    free(rm);
    return ok;
}

static const char usage[] =
    "usage: veinmorph bench flow [--csv PATH] [--repeats N] [--t-end T] [--no-scaling]\n"
    "                            [--scaling-only] [--sensitivity-only]\n"
    "Every flow integrator over a range of dt on uniform (R = 0.2) and fork_c: max |w - w_exact|\n"
    "over t = 0..T and median wall time; then mesh scaling up to 27,519 nodes; then the cost of\n"
    "the adjoint gradient vm_flow_sensitivity against one forward run.\n"
    "Defaults: --csv flow_bench.csv --repeats 5 --t-end 100. Run on one core:\n"
    "OMP_NUM_THREADS=1.\n";

int vm_cli_bench_flow(int argc, char **argv)
{
    const char *csv_path = "flow_bench.csv";
    int repeats = 5, T = 100, scaling = 1, accuracy = 1, sensitivity = 1;
    enum { O_CSV = 256, O_REPEATS, O_T_END, O_NO_SCALING, O_SCALING_ONLY, O_SENSITIVITY_ONLY };
    static const struct option longopts[] = {
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {"csv", required_argument, NULL, O_CSV},
        {"repeats", required_argument, NULL, O_REPEATS},
        {"t-end", required_argument, NULL, O_T_END},
        {"no-scaling", no_argument, NULL, O_NO_SCALING},
        {"scaling-only", no_argument, NULL, O_SCALING_ONLY},
        {"sensitivity-only", no_argument, NULL, O_SENSITIVITY_ONLY},
        {NULL, 0, NULL, 0},
    };
    const char *cmd = "bench flow";
    int c, code = VM_CLI_PARSED;
    vm_cli_getopt_begin();
    while (code == VM_CLI_PARSED && (c = vm_cli_next_option(cmd, argc, argv, ":hV", longopts)) != -1) {
        switch (c) {
        case 'h':
            fputs(usage, stdout);
            return VM_EXIT_OK;
        case 'V':
            return vm_cli_version();
        case O_CSV:
            code = vm_cli_output_name(cmd, "--csv", optarg);
            csv_path = optarg;
            break;
        case O_REPEATS: code = vm_cli_int(cmd, "--repeats", optarg, 1, 1000, &repeats); break;
        case O_T_END: code = vm_cli_int(cmd, "--t-end", optarg, 1, 1000000, &T); break;
        case O_NO_SCALING: scaling = 0; break;
        case O_SCALING_ONLY: accuracy = sensitivity = 0; break;
        case O_SENSITIVITY_ONLY: accuracy = scaling = 0; break;
        default: return VM_EXIT_USAGE;
        }
    }
    if (code != VM_CLI_PARSED)
        return code;
    if (optind < argc)
        return vm_cli_usage(cmd, "takes no operand (got %s; see --help)", argv[optind]);
    FILE *csv = fopen(csv_path, "w");
    if (!csv) {
        fprintf(stderr, "bench flow: cannot write '%s'\n", csv_path);
        return 1;
    }
    fprintf(csv, "section,design,n_nodes,integrator,dt,max_err,median_s,solves,matvecs,"
                 "peak_rss_mb\n");
    int rc = 0;
    vm_mesh *m = NULL;
    vm_mesh_create(37, 16, &m, NULL);
    const int n = m->n_nodes;

    if (accuracy) {
        printf("accuracy: max |w - w_exact| over t = 0..%d, median of %d runs (create + all "
               "outputs)\n",
               T, repeats);
        printf("%-8s %-15s %8s %12s %12s %8s\n", "design", "integrator", "dt", "max_err",
               "median_ms", "solves");
        const double dts[] = {0.5, 0.2, 0.1, 0.05, 0.02, 0.01};
        const int n_dt = (int)(sizeof dts / sizeof *dts);
        double *ref = malloc(sizeof(double) * (size_t)(T + 1) * (size_t)n);
        for (int fork = 0; fork < 2 && !rc; fork++) {
            const char *dname = fork ? "fork_c" : "uniform";
            vm_design *d = make_design(m, fork);
            if (!d) {
                rc = 1;
                break;
            }
            vm_flow_params p = vm_flow_params_default();
            p.integrator = VM_INTEGRATOR_EXACT;
            run_result ex = run_once(m, d->resistance, &p, T, NULL, ref);
            if (!ex.ok) {
                rc = 1;
                vm_design_destroy(d);
                break;
            }
            ex = run_median(m, d->resistance, &p, T, ref, repeats < 3 ? repeats : 3);
            const vm_integrator order[] = {VM_INTEGRATOR_CHEBYSHEV, VM_INTEGRATOR_EXACT,
                                           VM_INTEGRATOR_EULER, VM_INTEGRATOR_BACKWARD_EULER,
                                           VM_INTEGRATOR_CRANK_NICOLSON, VM_INTEGRATOR_BDF2};
            for (int q = 0; q < 6; q++) {
                const int fixed = order[q] != VM_INTEGRATOR_CHEBYSHEV &&
                                  order[q] != VM_INTEGRATOR_EXACT;
                for (int k = 0; k < (fixed ? n_dt : 1); k++) {
                    p = vm_flow_params_default();
                    p.integrator = order[q];
                    if (fixed)
                        p.dt = dts[k]; /* chebyshev and exact do not use dt */
                    run_result res = order[q] == VM_INTEGRATOR_EXACT
                                         ? ex
                                         : run_median(m, d->resistance, &p, T, ref, repeats);
                    if (!res.ok) {
                        rc = 1;
                        continue;
                    }
                    char dtbuf[32];
                    snprintf(dtbuf, sizeof dtbuf, fixed ? "%g" : "-", dts[k]);
                    printf("%-8s %-15s %8s %12.3e %12.3f %8ld\n", dname,
                           vm_integrator_name(order[q]), dtbuf, res.max_err, 1e3 * res.seconds,
                           res.solves);
                    fprintf(csv, "accuracy,%s,%d,%s,%g,%.6e,%.6e,%ld,%ld,%.1f\n", dname, n,
                            vm_integrator_name(order[q]), fixed ? dts[k] : 0.0, res.max_err,
                            res.seconds, res.solves, res.matvecs, peak_rss_mb());
                }
            }
            vm_design_destroy(d);
        }
        free(ref);
    }
    vm_mesh_destroy(m);
    m = NULL;

    if (scaling && !rc) {
        printf("\nscaling: uniform R = 0.2, t = 0..%d; bdf2 dt = 0.05 error against chebyshev; "
               "peak RSS of the process so far\n",
               T);
        printf("%8s %-10s %12s %12s %8s %10s\n", "n_nodes", "integrator", "max_err",
               "seconds", "solves", "rss_MB");
        const int sizes[][2] = {{37, 16}, {71, 30}, {101, 43}, {141, 61}, {201, 87}};
        for (int s = 0; s < 5 && !rc; s++) {
            vm_mesh_create(sizes[s][0], sizes[s][1], &m, NULL);
            const int nn = m->n_nodes;
            double *r = malloc(sizeof(double) * (size_t)m->n_edges);
            double *ref = malloc(sizeof(double) * (size_t)(T + 1) * (size_t)nn);
            for (int e = 0; e < m->n_edges; e++)
                r[e] = 0.2;
            vm_flow_params p = vm_flow_params_default();
            run_result c = run_once(m, r, &p, T, NULL, ref);
            const int reps = nn > 5000 ? 3 : repeats;
            if (c.ok)
                c = run_median(m, r, &p, T, ref, reps);
            p.integrator = VM_INTEGRATOR_BDF2;
            p.dt = 0.05;
            run_result b = run_median(m, r, &p, T, ref, nn > 5000 ? 1 : reps);
            if (!c.ok || !b.ok)
                rc = 1;
            const double rss = peak_rss_mb();
            printf("%8d %-10s %12s %12.4f %8ld %10.1f\n", nn, "chebyshev", "(ref)", c.seconds,
                   c.solves, rss);
            printf("%8d %-10s %12.3e %12.4f %8ld %10.1f\n", nn, "bdf2", b.max_err, b.seconds,
                   b.solves, rss);
            fprintf(csv, "scaling,uniform,%d,chebyshev,0,0,%.6e,%ld,%ld,%.1f\n", nn, c.seconds,
                    c.solves, c.matvecs, rss);
            fprintf(csv, "scaling,uniform,%d,bdf2,0.05,%.6e,%.6e,%ld,%ld,%.1f\n", nn, b.max_err,
                    b.seconds, b.solves, b.matvecs, rss);
            free(r);
            free(ref);
            vm_mesh_destroy(m);
            m = NULL;
        }
    }
    if (sensitivity && !rc) {
        printf("\nsensitivity: fork_c, t = 1..%d, J = sum of lambda_j . w over the targets; "
               "forward = create + every integer output; median of %d; fd_rel = central "
               "difference (step 1e-4) along one random direction\n",
               T, repeats);
        printf("%8s %8s %12s %12s %8s %10s %10s %10s\n", "n_nodes", "targets", "forward_ms",
               "sens_ms", "ratio", "fwd_solves", "sens_solv", "fd_rel");
        const int sizes[][2] = {{37, 16}, {101, 43}};
        for (int sz = 0; sz < 2 && !rc; sz++) {
            vm_mesh_create(sizes[sz][0], sizes[sz][1], &m, NULL);
            vm_design *d = make_design(m, 1);
            const int every[] = {T, T >= 10 ? T / 10 : 1, 1};
            for (int k = 0; k < 3 && d && !rc; k++)
                if (!bench_sensitivity(m, d, T, every[k], sz ? (repeats < 3 ? repeats : 3)
                                                             : repeats, csv))
                    rc = 1;
            if (!d)
                rc = 1;
            vm_design_destroy(d);
            vm_mesh_destroy(m);
            m = NULL;
        }
    }
    fclose(csv);
    if (!rc)
        printf("\nwrote %s\n", csv_path);
    return rc;
}
