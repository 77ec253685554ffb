/* Benchmark of the inverse design (prints figures; never fails on timing):
 *   1. one candidate evaluation for a target at t = 25 on the default mesh (median of
 *      repeats, one core);
 *   2. evaluations per second of the multistart on 1 and 2 threads (cache off, same work);
 *   3. recovery: a fork design's K at one time as the target, searched from starts that do
 *      not contain it, in the family and the segments spaces; and the presets.
 * usage: bench_inverse [--quick]   (--quick: small mesh for part 1, small budgets) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "veinmorph/design.h"
#include "veinmorph/inverse_forward.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_d(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* K (and w) of design d at time t on mesh m. */
static vm_target *target_of(const vm_mesh *m, const vm_forward_model *model, const vm_design *d,
                            double t, double *seconds)
{
    const int N = m->n_nodes;
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    for (int v = 0; v < N; v++)
        K[v] = 1;
    vm_target *probe = NULL, *out = NULL;
    vm_target_create(m, 1, &t, NULL, K, &probe, NULL);
    void *work = NULL;
    vm_error err;
    if (model->create(model->config, m, probe, &work, &err) != VM_OK) {
        fprintf(stderr, "bench: %s\n", err.message);
        exit(1);
    }
    vm_forward_out fo = {.K = K, .w = w};
    const double t0 = now();
    if (model->eval(work, d, &fo, &err) != VM_OK) {
        fprintf(stderr, "bench: %s\n", err.message);
        exit(1);
    }
    if (seconds)
        *seconds = now() - t0;
    vm_target_create(m, 1, &t, NULL, K, &out, NULL);
    model->destroy(work);
    vm_target_destroy(probe);
    free(K);
    free(w);
    return out;
}

static vm_design *fork_design(const vm_mesh *m, int n_rows, const int *rows)
{
    vm_design_params dp;
    vm_design_params_default(&dp);
    dp.family = VM_FAMILY_FORK;
    dp.n_rows = n_rows;
    memcpy(dp.rows, rows, sizeof(int) * (size_t)n_rows);
    vm_design *d = NULL;
    vm_design_build(m, &dp, &d, NULL);
    return d;
}

static void search_row(const char *label, const vm_mesh *m, const vm_target *t,
                       const vm_forward_model *model, vm_space_kind kind, vm_family fam,
                       const char *alg, int starts, int evals, double max_time, int threads)
{
    vm_space_params sp;
    vm_space_params_default(&sp);
    sp.kind = kind;
    sp.family = fam;
    sp.n_segments = 4;
    vm_space *space = NULL;
    vm_error err;
    if (vm_space_create(m, &sp, &space, &err) != VM_OK) {
        fprintf(stderr, "bench: %s\n", err.message);
        exit(1);
    }
    vm_search_params p;
    vm_search_params_default(&p);
    snprintf(p.algorithm, sizeof p.algorithm, "%s", alg);
    p.n_starts = starts;
    p.max_evals = evals;
    p.max_time = max_time;
    p.n_threads = threads;
    p.seed = 5;
    vm_search_summary s;
    const vm_status st = vm_search(space, t, model, &p, NULL, &s, &err);
    printf("| %-26s | %-8s | %-11s | %8.4f | %5ld (%4ld fwd, %4ld hits) | %7.1f s |%s\n", label,
           kind == VM_SPACE_FAMILY ? vm_family_name(fam) : "segments", alg, s.best_objective,
           s.n_evals, s.n_forward, s.n_cache_hits, s.wall,
           st == VM_WARN_STOPPED ? " time limit" : "");
    fflush(stdout);
    vm_space_destroy(space);
}

int main(int argc, char **argv)
{
    const int quick = argc > 1 && strcmp(argv[1], "--quick") == 0;
    vm_forward_config fc = {.flow = vm_flow_params_default(),
                            .shape = vm_shape_params_default(),
                            .output_every = 1,
                            .warm_every = 1};
    const vm_forward_model model = vm_forward_real(&fc);

    /* 1. One evaluation at t = 25 on the default mesh. */
    {
        vm_mesh *m = NULL;
        vm_mesh_create(quick ? 15 : 37, quick ? 6 : 16, &m, NULL);
        vm_design *d = fork_design(m, 3, (int[]){0, 8, 16});
        double s[3];
        const int R = quick ? 3 : 2;
        for (int r = 0; r < R; r++)
            vm_target_destroy(target_of(m, &model, d, 25, &s[r]));
        qsort(s, (size_t)R, sizeof s[0], cmp_d);
        printf("one evaluation, target t = 25, mesh %dx%d (%d nodes), fork c, 26 shape "
               "solves: median %.3f s over %d (goal <= 0.3 s)\n",
               m->midline, m->half_rows, m->n_nodes, s[R / 2], R);
        vm_design_destroy(d);
        vm_mesh_destroy(m);
    }

    vm_mesh *m = NULL;
    vm_mesh_create(15, 6, &m, NULL);
    vm_design *d = fork_design(m, 2, (int[]){0, 4});
    vm_target *t = target_of(m, &model, d, 10, NULL);

    /* 2. Scaling of the multistart: the same starts and budgets, cache off. */
    {
        vm_space_params sp;
        vm_space_params_default(&sp);
        sp.kind = VM_SPACE_SEGMENTS;
        vm_space *space = NULL;
        vm_space_create(m, &sp, &space, NULL);
        vm_search_params p;
        vm_search_params_default(&p);
        p.n_starts = 4;
        p.max_evals = quick ? 4 : 10;
        p.cache_size = 0;
        p.xtol_rel = 0;
        double eps[2];
        for (int j = 1; j <= 2; j++) {
            p.n_threads = j;
            vm_search_summary s;
            vm_search(space, t, &model, &p, NULL, &s, NULL);
            eps[j - 1] = s.evals_per_second;
            printf("multistart on %d thread%s: %ld evaluations in %.2f s, %.2f evaluations/s\n",
                   j, j > 1 ? "s" : "", s.n_forward, s.wall, s.evals_per_second);
        }
        printf("speed-up 2 threads / 1 thread: %.2fx (goal >= 1.8x; the machine is shared)\n",
               eps[1] / eps[0]);
        vm_space_destroy(space);
    }

    /* 3. Recovery. */
    printf("\nrecovery on mesh 15x6, target t = 10, 2 threads\n");
    printf("| target                     | space    | algorithm   | error    | evaluations "
           "                | wall      |\n");
    const int E = quick ? 20 : 60;
    const double TL = quick ? 60 : 300;
    search_row("fork rows 0,+-4", m, t, &model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "GN_CRS2_LM", 2,
               E, TL, 2);
    search_row("fork rows 0,+-4", m, t, &model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "LN_SBPLX", 2,
               E, TL, 2);
    search_row("fork rows 0,+-4", m, t, &model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM",
               2, E, TL, 2);
    vm_design_destroy(d);
    vm_target_destroy(t);
    d = fork_design(m, 1, (int[]){3});
    t = target_of(m, &model, d, 10, NULL);
    search_row("fork rows +-3", m, t, &model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "GN_CRS2_LM", 2,
               E, TL, 2);
    search_row("fork rows +-3", m, t, &model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM", 2,
               E, TL, 2);
    vm_target_destroy(t);
    const double t10 = 10;
    const char *names[3] = {"bowl 0.01", "saddle 0.01", "alternating 0.01"};
    for (int pr = 0; pr < 3; pr++) {
        vm_target_from_preset(m, (vm_target_preset)pr, 0.01, 1.5, 1, &t10, NULL, &t, NULL);
        search_row(names[pr], m, t, &model, VM_SPACE_FAMILY, VM_FAMILY_LEAF, "GN_CRS2_LM", 2, E,
                   TL, 2);
        search_row(names[pr], m, t, &model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM", 2,
                   E, TL, 2);
        vm_target_destroy(t);
    }
    vm_design_destroy(d);
    vm_mesh_destroy(m);
    return 0;
}
