/* Tests of the inverse design with the real forward model (flow + shape + curvature) on a
 * small mesh: evaluations are reproducible, the search gives the same trials on 1 and 2
 * threads, and a recovery: the K field of a lettered-style fork design at one time is the
 * target, the starts do not contain it, and the search must bring the relative error under
 * 5 % within a small budget. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/design.h"
#include "veinmorph/inverse_forward.h"
#include "vmtest.h"

typedef struct rec {
    int n;
    int start[4096], eval[4096];
    double obj[4096];
} rec;

static vm_status record(void *user, const vm_trial *t, vm_error *err)
{
    (void)err;
    rec *r = user;
    if (r->n < 4096) {
        r->start[r->n] = t->start;
        r->eval[r->n] = t->eval;
        r->obj[r->n] = t->res->objective;
        r->n++;
    }
    return VM_OK;
}

/* The objective of (start, eval) in r, or NaN. */
static double find(const rec *r, int s, int e)
{
    for (int j = 0; j < r->n; j++)
        if (r->start[j] == s && r->eval[j] == e)
            return r->obj[j];
    return NAN;
}

int main(void)
{
    vm_init();
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create(11, 4, &m, &err) != VM_OK)
        return 1;
    vm_forward_config fc = {.flow = vm_flow_params_default(),
                            .shape = vm_shape_params_default(),
                            .output_every = 1,
                            .warm_every = 1};
    const vm_forward_model model = vm_forward_real(&fc);

    /* The target: fork with the spine and rows 0, +-4, at t = 8. */
    vm_design_params dp;
    vm_design_params_default(&dp);
    dp.family = VM_FAMILY_FORK;
    dp.n_rows = 2;
    dp.rows[0] = 0;
    dp.rows[1] = 4;
    vm_design *d = NULL;
    CHECK(vm_design_build(m, &dp, &d, &err) == VM_OK, "%s", err.message);
    const double t8 = 8;
    const int N = m->n_nodes;
    double *K = malloc(sizeof(double) * (size_t)N), *K2 = malloc(sizeof(double) * (size_t)N),
           *w = malloc(sizeof(double) * (size_t)N);
    for (int v = 0; v < N; v++)
        K[v] = 1.0;
    vm_target *probe = NULL;
    vm_target_create(m, 1, &t8, NULL, K, &probe, NULL);
    void *work = NULL;
    CHECK(model.create(model.config, m, probe, &work, &err) == VM_OK, "%s", err.message);
    vm_forward_out fo = {.K = K, .w = w}, fo2 = {.K = K2, .w = w};
    CHECK(model.eval(work, d, &fo, &err) == VM_OK, "%s", err.message);
    CHECK(fo.converged && fo.n_solves == 9, "converged %d, %d solves (t = 0..8)", fo.converged,
          fo.n_solves);
    CHECK(model.eval(work, d, &fo2, &err) == VM_OK, "%s", err.message);
    int same = 1;
    for (int v = 0; v < N; v++)
        same &= K[v] == K2[v];
    CHECK(same, "two evaluations of one design differ");
    double kmax = 0;
    for (int v = 0; v < N; v++)
        kmax = fmax(kmax, fabs(K[v]));
    CHECK(kmax > 1e-3, "the sheet did not buckle (max |K| = %g)", kmax);
    model.destroy(work);
    vm_target *target = NULL;
    CHECK(vm_target_create(m, 1, &t8, NULL, K, &target, &err) == VM_OK, "%s", err.message);

    vm_space_params spp;
    vm_space_params_default(&spp);
    spp.family = VM_FAMILY_FORK;
    vm_space *space = NULL;
    CHECK(vm_space_create(m, &spp, &space, &err) == VM_OK, "%s", err.message);

    /* Same trials on 1 and 2 threads. */
    vm_search_params p;
    vm_search_params_default(&p);
    p.n_starts = 2;
    p.max_evals = 5;
    p.seed = 11;
    rec *r1 = calloc(1, sizeof *r1), *r2 = calloc(1, sizeof *r2);
    vm_search_hooks h1 = {.trial = record, .user = r1}, h2 = {.trial = record, .user = r2};
    vm_search_summary s1, s2;
    p.n_threads = 1;
    CHECK(vm_search(space, target, &model, &p, &h1, &s1, &err) == VM_OK, "%s", err.message);
    p.n_threads = 2;
    CHECK(vm_search(space, target, &model, &p, &h2, &s2, &err) == VM_OK, "%s", err.message);
    same = r1->n == r2->n && r1->n == 10;
    for (int j = 0; same && j < r1->n; j++)
        same &= find(r2, r1->start[j], r1->eval[j]) == r1->obj[j];
    CHECK(same, "real model: -j 1 and -j 2 made different trials (%d vs %d)", r1->n, r2->n);

    /* Recovery from starts that do not contain the target. */
    rec *r3 = calloc(1, sizeof *r3);
    vm_search_hooks h3 = {.trial = record, .user = r3};
    vm_search_summary s3;
    p.n_starts = 4;
    p.max_evals = 30;
    p.n_threads = 2;
    /* The lattice mapping makes the objective piecewise constant: a local simplex stalls on
     * a plateau, the controlled random search does not. */
    snprintf(p.algorithm, sizeof p.algorithm, "GN_CRS2_LM");
    if (getenv("VM_ALG"))
        snprintf(p.algorithm, sizeof p.algorithm, "%s", getenv("VM_ALG"));
    if (getenv("VM_EVALS"))
        p.max_evals = atoi(getenv("VM_EVALS"));
    CHECK(vm_search(space, target, &model, &p, &h3, &s3, &err) == VM_OK, "%s", err.message);
    double first_best = INFINITY;
    for (int j = 0; j < r3->n; j++)
        if (r3->eval[j] == 0)
            first_best = fmin(first_best, r3->obj[j]);
    CHECK(first_best > 0.05, "a start began at the answer (error %g)", first_best);
    CHECK(s3.best_objective <= 0.05, "recovery: relative error %g after %ld evaluations",
          s3.best_objective, s3.n_evals);
    printf("recovery (fork rows 0,4 on 11x4, t = 8, %s, 4 starts x %d): error %.3g, "
           "%ld evaluations (%ld forward, %ld cache hits), %.2f s\n",
           p.algorithm, p.max_evals, s3.best_objective, s3.n_evals, s3.n_forward, s3.n_cache_hits, s3.wall);
    vm_search_summary_free(&s1);
    vm_search_summary_free(&s2);
    vm_search_summary_free(&s3);
    free(r1);
    free(r2);
    free(r3);
    vm_space_destroy(space);
    vm_target_destroy(target);
    vm_target_destroy(probe);
    vm_design_destroy(d);
    free(K);
    free(K2);
    free(w);
    vm_mesh_destroy(m);
    return vm_test_summary("inverse_forward");
}
