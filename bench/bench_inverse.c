/* Benchmark of the inverse design (prints figures; never fails on timing):
 *   1. one candidate evaluation for a target at t = 25 on the default mesh (median of
 *      repeats, one core);
 *   2. evaluations per second of the multistart on 1 and 2 threads (cache off, same work),
 *      on the 15x6 mesh and on the default mesh;
 *   3. recovery: a fork design's K at one time as the target, searched from starts that do
 *      not contain it, in the family and the segments spaces; and the presets (mesh 15x6);
 *   4. with --recovery-default-mesh, instead of 1-3: the same on the default mesh (37 x 16),
 *      letters fork_b and fork_d at t = 10 with the budget (600 s on 2 threads per
 *      row), the presets 300 s per row: 64 minutes in all when measured (docs/inverse.md).
 * usage: bench_inverse [--quick] [--recovery-default-mesh [--letter-seconds S]
 *                      [--preset-seconds S]]
 *   (--quick: small mesh for part 1, small budgets) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/design.h"
#include "veinmorph/inverse_forward.h"
#include "model/clock.h"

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
    const double t0 = vm_clock_seconds();
    if (model->eval(work, d, &fo, &err) != VM_OK) {
        fprintf(stderr, "bench: %s\n", err.message);
        exit(1);
    }
    if (seconds)
        *seconds = vm_clock_seconds() - t0;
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

/* When the search first reached a relative error <= 5 % (the goal). */
typedef struct first_hit {
    long n;          /* trials so far */
    long n_at;       /* trials when first <= 0.05; 0 = never */
    double t_at;     /* seconds then */
} first_hit;

static vm_status on_trial(void *user, const vm_trial *t, vm_error *err)
{
    (void)err;
    first_hit *h = user;
    h->n++;
    if (!h->n_at && t->res->objective <= 0.05) {
        h->n_at = h->n;
        h->t_at = t->elapsed;
    }
    return VM_OK;
}

/* 1 when some start point of the search maps onto the target's own mask. */
static int start_is_target(const vm_space *space, const vm_search_params *p,
                           const unsigned char *target_mask)
{
    if (!target_mask)
        return 0;
    const vm_mesh *m = vm_space_mesh(space);
    vm_space_work *w = NULL;
    vm_space_work_create(space, &w, NULL);
    unsigned char *mask = malloc((size_t)m->n_edges);
    double x[VM_SPACE_MAX_DIM], ratio;
    int hit = 0;
    for (int s = 0; s < p->n_starts; s++) {
        vm_search_start_point(space, p, s, x);
        vm_space_mask(space, w, x, mask, &ratio);
        int same = 1;
        for (int e = 0; e < m->n_edges && same; e++)
            same = (mask[e] != 0) == (target_mask[e] != 0);
        hit |= same;
    }
    free(mask);
    vm_space_work_destroy(w);
    return hit;
}

static void search_row(const char *label, const vm_mesh *m, const vm_target *t,
                       const vm_forward_model *model, vm_space_kind kind, vm_family fam,
                       const char *alg, int starts, int evals, double max_time, int threads,
                       const unsigned char *target_mask)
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
    first_hit fh = {0, 0, 0};
    const vm_search_hooks hooks = {.trial = on_trial, .user = &fh};
    /* A recovery must not begin at the answer: take the first seed from 5 on whose start
     * points all miss the target's mask (every row names its seed). */
    while (start_is_target(space, &p, target_mask))
        p.seed++;
    const vm_status st = vm_search(space, t, model, &p, &hooks, &s, &err);
    char first[48] = "never";
    if (fh.n_at)
        snprintf(first, sizeof first, "%ld evals, %.1f s", fh.n_at, fh.t_at);
    printf("| %-18s | %-8s | %-10s | %4lu | %8.4f | %5ld (%4ld fwd, %4ld hits) | %7.1f s | %-17s "
           "|%s\n",
           label, kind == VM_SPACE_FAMILY ? vm_family_name(fam) : "segments", alg, p.seed,
           s.best_objective, s.n_evals, s.n_forward, s.n_cache_hits, s.wall, first,
           st == VM_WARN_STOPPED ? " time limit" : "");
    fflush(stdout);
    vm_search_summary_free(&s);
    vm_space_destroy(space);
}

/* Part 3 on the 15 x 6 mesh (short budgets: the mesh is small). */
static void recovery_small(const vm_forward_model *model, int quick)
{
    vm_mesh *m = NULL;
    vm_mesh_create(15, 6, &m, NULL);
    const int E = quick ? 20 : 60;
    const double TL = quick ? 60 : 300;
    printf("\nrecovery on mesh 15x6, target t = 10, 2 threads, 2 starts, %d evaluations each\n", E);
    printf("| target             | space    | algorithm  | seed | error    | evaluations           "
           "      | wall      | first <= 5%%       |\n");
    vm_design *d = fork_design(m, 2, (int[]){0, 4});
    vm_target *t = target_of(m, model, d, 10, NULL);
    search_row("fork rows 0,+-4", m, t, model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "GN_CRS2_LM", 2,
               E, TL, 2, d->major);
    search_row("fork rows 0,+-4", m, t, model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "LN_SBPLX", 2, E,
               TL, 2, d->major);
    search_row("fork rows 0,+-4", m, t, model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM", 2,
               E, TL, 2, NULL);
    vm_design_destroy(d);
    vm_target_destroy(t);
    d = fork_design(m, 1, (int[]){3});
    t = target_of(m, model, d, 10, NULL);
    search_row("fork rows +-3", m, t, model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "GN_CRS2_LM", 2, E,
               TL, 2, d->major);
    search_row("fork rows +-3", m, t, model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM", 2, E,
               TL, 2, NULL);
    vm_target_destroy(t);
    vm_design_destroy(d);
    const double t10 = 10;
    const char *names[3] = {"bowl 0.01", "saddle 0.01", "alternating 0.01"};
    for (int pr = 0; pr < 3; pr++) {
        vm_target_from_preset(m, (vm_target_preset)pr, 0.01, 1.5, 1, &t10, NULL, &t, NULL);
        search_row(names[pr], m, t, model, VM_SPACE_FAMILY, VM_FAMILY_LEAF, "GN_CRS2_LM", 2, E,
                   TL, 2, NULL);
        search_row(names[pr], m, t, model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM", 2, E,
                   TL, 2, NULL);
        vm_target_destroy(t);
    }
    vm_mesh_destroy(m);
}

/* Part 4: the default mesh. The lettered designs fork_b (rows 0 4 8 12 16) and fork_d (rows
 * 4 12) at t = 10, which the fork space reproduces exactly (test_inverse checks it), and the
 * presets. The letters get the full budget, 600 s on 2 threads, in the fork space and
 * in the segments space; the presets get `preset_seconds` each. 8 starts of at most 1000
 * evaluations: the fork space holds only ~150 distinct masks on this mesh, so most
 * evaluations are cache hits, and a start whose population has collapsed ends at its budget
 * and hands the thread to the next start. */
static void recovery_default(const vm_forward_model *model, double letter_seconds,
                             double preset_seconds)
{
    vm_mesh *m = NULL;
    vm_mesh_create(37, 16, &m, NULL);
    const int S = 8, E = 1000;
    printf("\nrecovery on the default mesh 37x16 (%d nodes), target t = 10, 2 threads, %d starts, "
           "at most %d evaluations each, warm_every 1; letters %.0f s, presets %.0f s\n",
           m->n_nodes, S, E, letter_seconds, preset_seconds);
    printf("| target             | space    | algorithm  | seed | error    | evaluations           "
           "      | wall      | first <= 5%%       |\n");
    fflush(stdout);
    struct {
        const char *label;
        int n_rows, rows[5];
    } letters[2] = {{"fork_b t=10", 5, {0, 4, 8, 12, 16}}, {"fork_d t=10", 2, {4, 12}}};
    for (int l = 0; l < 2; l++) {
        vm_design *d = fork_design(m, letters[l].n_rows, letters[l].rows);
        vm_target *t = target_of(m, model, d, 10, NULL);
        search_row(letters[l].label, m, t, model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "GN_CRS2_LM",
                   S, E, letter_seconds, 2, d->major);
        search_row(letters[l].label, m, t, model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM",
                   S, E, letter_seconds, 2, NULL);
        vm_target_destroy(t);
        vm_design_destroy(d);
    }
    const double t10 = 10;
    const char *names[3] = {"bowl 0.01", "saddle 0.01", "alternating 0.01"};
    for (int pr = 0; pr < 3; pr++) {
        vm_target *t = NULL;
        vm_target_from_preset(m, (vm_target_preset)pr, 0.01, 1.5, 1, &t10, NULL, &t, NULL);
        search_row(names[pr], m, t, model, VM_SPACE_FAMILY, VM_FAMILY_FORK, "GN_CRS2_LM", S, E,
                   preset_seconds, 2, NULL);
        search_row(names[pr], m, t, model, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, "GN_CRS2_LM", S, E,
                   preset_seconds, 2, NULL);
        vm_target_destroy(t);
    }
    vm_mesh_destroy(m);
}

int main(int argc, char **argv)
{
    vm_init();
    int quick = 0, default_mesh = 0;
    double letter_seconds = 600, preset_seconds = 300;
    for (int a = 1; a < argc; a++) {
        if (!strcmp(argv[a], "--quick"))
            quick = 1;
        else if (!strcmp(argv[a], "--recovery-default-mesh"))
            default_mesh = 1;
        else if (!strcmp(argv[a], "--letter-seconds") && a + 1 < argc)
            letter_seconds = atof(argv[++a]);
        else if (!strcmp(argv[a], "--preset-seconds") && a + 1 < argc)
            preset_seconds = atof(argv[++a]);
        else {
            fprintf(stderr, "usage: bench_inverse [--quick] [--recovery-default-mesh "
                            "[--letter-seconds S] [--preset-seconds S]]\n");
            return 2;
        }
    }
    vm_forward_config fc = {.flow = vm_flow_params_default(),
                            .shape = vm_shape_params_default(),
                            .output_every = 1,
                            .warm_every = 1};
    const vm_forward_model model = vm_forward_real(&fc);
    if (default_mesh) {
        recovery_default(&model, letter_seconds, preset_seconds);
        return 0;
    }

    /* 1. One evaluation at t = 25 on the default mesh. */
    {
        vm_mesh *m = NULL;
        vm_mesh_create(quick ? 15 : 37, quick ? 6 : 16, &m, NULL);
        vm_design *d = fork_design(m, 3, (int[]){0, 8, 16});
        double s[3];
        const int R = 3;
        for (int r = 0; r < R; r++)
            vm_target_destroy(target_of(m, &model, d, 25, &s[r]));
        qsort(s, (size_t)R, sizeof s[0], cmp_d);
        printf("one evaluation, target t = 25, mesh %dx%d (%d nodes), fork c, 26 shape "
               "solves: median %.3f s over %d (goal <= 0.3 s)\n",
               m->midline, m->half_rows, m->n_nodes, s[R / 2], R);
        fflush(stdout);
        vm_design_destroy(d);
        vm_mesh_destroy(m);
    }

    /* 2. Scaling of the multistart: the same starts and budgets, cache off, on the small
     * mesh (many short evaluations) and on the default mesh (few long ones). */
    for (int big = 0; big <= (quick ? 0 : 1); big++) {
        vm_mesh *m = NULL;
        vm_mesh_create(big ? 37 : 15, big ? 16 : 6, &m, NULL);
        vm_design *d = fork_design(m, 2, (int[]){0, 4});
        vm_target *t = target_of(m, &model, d, 10, NULL);
        vm_space_params sp;
        vm_space_params_default(&sp);
        sp.kind = VM_SPACE_SEGMENTS;
        vm_space *space = NULL;
        vm_space_create(m, &sp, &space, NULL);
        vm_search_params p;
        vm_search_params_default(&p);
        p.n_starts = 4;
        p.max_evals = quick ? 4 : big ? 3 : 10;
        p.cache_size = 0;
        p.xtol_rel = 0;
        double eps[2];
        for (int j = 1; j <= 2; j++) {
            p.n_threads = j;
            vm_search_summary s;
            vm_search(space, t, &model, &p, NULL, &s, NULL);
            eps[j - 1] = s.evals_per_second;
            vm_search_summary_free(&s);
            printf("multistart on %d thread%s (mesh %dx%d, t = 10, 4 starts): %ld evaluations "
                   "in %.2f s, %.3f evaluations/s\n",
                   j, j > 1 ? "s" : "", m->midline, m->half_rows, s.n_forward, s.wall,
                   s.evals_per_second);
        }
        printf("speed-up 2 threads / 1 thread on %dx%d: %.2fx (goal >= 1.8x; the machine is "
               "shared)\n",
               m->midline, m->half_rows, eps[1] / eps[0]);
        fflush(stdout);
        vm_space_destroy(space);
        vm_target_destroy(t);
        vm_design_destroy(d);
        vm_mesh_destroy(m);
    }

    /* 3. Recovery on the small mesh. */
    recovery_small(&model, quick);
    return 0;
}
