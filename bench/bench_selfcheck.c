/* Benchmark of the self-intersection check (veinmorph/selfcheck.h) against the shape solve
 * it follows in every run: the fork_c run on the default mesh (M = 37, H = 16, 949 nodes),
 * flow and Newton shapes as `veinmorph run experiments/fork_c.ini` computes them, output
 * times t = 0..T (default 30, which covers fork_c's self-intersecting t = 7..14). At each
 * time: the shape solve's wall time (once, as in a run) and the check's (median of R calls
 * on the same positions). Printed: both medians over the times, their ratio (the check's
 * cost as a fraction of one output time's shape solve; goal <= 5 %), the ratio of the
 * totals, and the noise-free count of exact pair tests per call against all pairs. Times
 * are this thread's CPU time (CLOCK_THREAD_CPUTIME_ID), which other jobs on a loaded
 * machine disturb less than wall time; the wall-time ratio is printed too.
 *   bench_selfcheck [T [R]] */
#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/selfcheck.h"
#include "veinmorph/shape.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "model/clock.h"

static double cpu_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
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

int main(int argc, char **argv)
{
    vm_init();
    const int T = argc > 1 ? atoi(argv[1]) : 30, R = argc > 2 ? atoi(argv[2]) : 21;
    if (T < 1 || R < 1) {
        fprintf(stderr, "usage: bench_selfcheck [T >= 1 [R >= 1]]\n");
        return 2;
    }
    vm_error err;
    vm_mesh *m = NULL;
    vm_design *d = NULL;
    vm_flow *flow = NULL;
    vm_shape *s = NULL;
    vm_selfcheck *w = NULL;
    double *solve = malloc(sizeof(double) * (T + 1)), *check = malloc(sizeof(double) * (T + 1));
    double *wsolve = malloc(sizeof(double) * (T + 1)), *wcheck = malloc(sizeof(double) * (T + 1));
    double *wrep = malloc(sizeof(double) * R);
    double *rep_t = malloc(sizeof(double) * R), *ratio = malloc(sizeof(double) * (T + 1));
    long *tests = malloc(sizeof(long) * (T + 1));
    int rc = 1;
    /* designs/fork_c.ini: spine, major rows 0, +-8, +-16, R0 0.2, ratio 1000. */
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
    const vm_flow_params fp = vm_flow_params_default();
    const vm_shape_params sp = vm_shape_params_default();
    if (!solve || !check || !rep_t || !ratio || !tests || !wsolve || !wcheck || !wrep) {
        fprintf(stderr, "bench selfcheck: out of memory\n");
        goto done;
    }
    if (vm_mesh_create(37, 16, &m, &err) != VM_OK || vm_design_build(m, &dp, &d, &err) != VM_OK ||
        vm_flow_create(m, d->resistance, &fp, &flow, &err) != VM_OK ||
        vm_shape_create(m, &sp, &s, &err) != VM_OK || vm_selfcheck_create(m, &w, &err) != VM_OK) {
        fprintf(stderr, "bench selfcheck: %s\n", err.message);
        goto done;
    }
    const double all = (double)m->n_edges * m->n_faces + 0.5 * (double)m->n_edges * m->n_edges +
                       (double)m->n_nodes * m->n_faces;
    printf("self-intersection check on the fork_c run, mesh 37 x 16 (%d nodes, %d edges, %d "
           "faces), t = 0..%d, %d calls per time\n",
           m->n_nodes, m->n_edges, m->n_faces, T, R);
    printf("%5s %11s %11s %8s %11s %10s %9s\n", "t", "solve cpu ms", "check cpu ms", "ratio",
           "crossings", "min_gap", "tests");
    double sum_solve = 0, sum_check = 0;
    for (int t = 0; t <= T; t++) {
        if (vm_flow_advance(flow, t, &err) != VM_OK ||
            vm_shape_set_fluid(s, vm_flow_relative_fluid(flow), &err) != VM_OK) {
            fprintf(stderr, "bench selfcheck: t = %d: %s\n", t, err.message);
            goto done;
        }
        double t0 = cpu_seconds(), w0 = vm_clock_seconds();
        vm_shape_report sr;
        if (vm_shape_relax(s, &sr, &err) < 0) {
            fprintf(stderr, "bench selfcheck: t = %d: %s\n", t, err.message);
            goto done;
        }
        solve[t] = cpu_seconds() - t0;
        wsolve[t] = vm_clock_seconds() - w0;
        vm_selfcheck_report r;
        for (int k = 0; k < R; k++) {
            t0 = cpu_seconds();
            w0 = vm_clock_seconds();
            if (vm_selfcheck_eval(w, vm_shape_positions(s), NULL, &r, &err) != VM_OK) {
                fprintf(stderr, "bench selfcheck: t = %d: %s\n", t, err.message);
                goto done;
            }
            rep_t[k] = cpu_seconds() - t0;
            wrep[k] = vm_clock_seconds() - w0;
        }
        check[t] = median(rep_t, R);
        wcheck[t] = median(wrep, R);
        ratio[t] = check[t] / solve[t];
        tests[t] = r.n_tests;
        sum_solve += solve[t];
        sum_check += check[t];
        printf("%5d %11.2f %11.3f %7.2f%% %11d %10.4f %9ld\n", t, 1e3 * solve[t], 1e3 * check[t],
               100 * ratio[t], r.crossings, r.min_gap, r.n_tests);
    }
    double tmax = 0;
    long tsum = 0;
    for (int t = 0; t <= T; t++) {
        tsum += tests[t];
        if (tests[t] > tmax)
            tmax = (double)tests[t];
    }
    const double med_check = median(check, T + 1), med_solve = median(solve, T + 1);
    printf("median per output time (CPU): check %.3f ms, shape solve %.2f ms: check = %.2f%% of "
           "a solve (goal <= 5%%)\n",
           1e3 * med_check, 1e3 * med_solve, 100 * med_check / med_solve);
    const double wmc = median(wcheck, T + 1), wms = median(wsolve, T + 1);
    printf("median per output time (wall): check %.3f ms, shape solve %.2f ms: %.2f%%\n",
           1e3 * wmc, 1e3 * wms, 100 * wmc / wms);
    printf("totals over t = 0..%d: check %.1f ms, shape solves %.1f ms (%.2f%%); median of the "
           "per-time ratios %.2f%%\n",
           T, 1e3 * sum_check, 1e3 * sum_solve, 100 * sum_check / sum_solve,
           100 * median(ratio, T + 1));
    printf("exact pair tests per call: mean %.0f, max %.0f, against %.0f pairs (%.2f%%)\n",
           (double)tsum / (T + 1), tmax, all, 100 * tmax / all);
    rc = 0;
done:
    vm_selfcheck_destroy(w);
    vm_shape_destroy(s);
    vm_flow_destroy(flow);
    vm_design_destroy(d);
    vm_mesh_destroy(m);
    free(solve);
    free(check);
    free(rep_t);
    free(ratio);
    free(tests);
    free(wsolve);
    free(wcheck);
    free(wrep);
    return rc;
}
