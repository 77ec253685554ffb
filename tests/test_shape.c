/* Shape minimisers: known minima (a spring chain, a rhombus of two triangles, uniform
 * growth), Newton from an indefinite buckled start (monotone energy, gtol reached), Newton
 * and L-BFGS agreeing, bit-identical results for one seed (serial and from two OpenMP
 * threads), Newton steps free of rigid motion, the solver's work counters, the L-BFGS
 * pre-phase, one symbolic analysis per mesh, honest non-convergence, a conformal growth
 * field of constant curvature, and bad or extreme input. */
#include "veinmorph/analysis.h"
#include "veinmorph/shape.h"
#include "model/shape_internal.h"
#include "vmtest.h"

#include <omp.h>
#include <stdlib.h>
#include <string.h>

static double max_edge_error(const vm_mesh *m, const double *x, const double *rest)
{
    double worst = 0;
    for (int e = 0; e < m->n_edges; e++) {
        const double *a = x + 3 * m->edges[2 * e], *b = x + 3 * m->edges[2 * e + 1];
        const double L = sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                              (a[2] - b[2]) * (a[2] - b[2]));
        worst = fmax(worst, fabs(L - rest[e]));
    }
    return worst;
}

/* w = exp(-d / ell), d the flat distance from the source: a fluid front near the source. */
static void source_field(const vm_mesh *m, double ell, double *w)
{
    const double *s = m->xy + 2 * m->source;
    for (int v = 0; v < m->n_nodes; v++)
        w[v] = exp(-hypot(m->xy[2 * v] - s[0], m->xy[2 * v + 1] - s[1]) / ell);
}

static void test_chain(void)
{
    /* half_rows = 0: a single row, a chain of springs with no faces. Minimum: every spring
     * at its rest length, energy 0. */
    vm_mesh *m = NULL;
    vm_mesh_create(8, 0, &m, NULL);
    CHECK(m && m->n_edges == 7 && m->n_hinges == 0, "chain mesh");
    double rest[7] = {0.5, 1.7, 1.0, 2.0, 0.8, 1.3, 1.1};
    vm_shape_params p = vm_shape_params_default();
    vm_shape *s = NULL;
    vm_error err;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
    CHECK(vm_shape_set_rest(s, rest, &err) == VM_OK, "%s", err.message);
    vm_shape_report r;
    vm_status st = vm_shape_relax(s, &r, &err);
    CHECK(st == VM_OK && r.converged, "chain: status %d, %s", st, err.message);
    CHECK(r.energy < 1e-16, "chain energy %g", r.energy);
    CHECK(max_edge_error(m, vm_shape_positions(s), rest) < 1e-8, "chain lengths off by %g",
          max_edge_error(m, vm_shape_positions(s), rest));
    vm_shape_destroy(s);
    vm_mesh_destroy(m);
}

static void test_rhombus(void)
{
    /* Two triangles with consistent rest lengths of a flat rhombus: the minimum is that
     * rhombus, flat (bend 0) and at rest (stretch 0), from a folded start. */
    vm_mesh *m = NULL;
    vm_mesh_create(2, 1, &m, NULL);
    double rest[5];
    for (int e = 0; e < m->n_edges; e++)
        rest[e] = 1.4;
    /* Residual energy ~ |g|^2 / (2 lambda): a tight gtol makes "zero energy" checkable. */
    vm_shape_params p = vm_shape_params_default();
    p.gtol = 1e-12;
    vm_shape *s = NULL;
    vm_error err;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
    vm_shape_set_rest(s, rest, NULL);
    double x[12];
    memcpy(x, vm_shape_positions(s), sizeof x);
    x[3 * m->hinges[3] + 2] = 0.6; /* fold one tip up */
    vm_shape_set_positions(s, x, NULL);
    vm_shape_report r;
    vm_status st = vm_shape_relax(s, &r, &err);
    CHECK(st == VM_OK && r.converged, "rhombus: %s", err.message);
    CHECK(r.energy_bend < 1e-16 && r.energy_stretch < 1e-16, "rhombus: bend %g stretch %g",
          r.energy_bend, r.energy_stretch);
    CHECK(max_edge_error(m, vm_shape_positions(s), rest) < 1e-8, "rhombus lengths");
    vm_shape_destroy(s);
    vm_mesh_destroy(m);
}

static void test_buckling_newton(const vm_mesh *m)
{
    double *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w);
    vm_shape_params p = vm_shape_params_default();
    vm_shape *s = NULL;
    vm_error err;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
    CHECK(vm_shape_set_fluid(s, w, &err) == VM_OK, "%s", err.message);

    /* The start is indefinite: a negative diagonal entry of H means a direction of negative
     * curvature (compressed springs push sideways). */
    vm_hessian *H = NULL;
    vm_hessian_create(m, &H, NULL);
    const vm_energy_model em = vm_energy_model_uniform(m, vm_shape_rest(s), p.eps, p.kappa);
    vm_energy_model_hessian(&em, vm_shape_positions(s), H, NULL, NULL);
    double min_diag = HUGE_VAL;
    for (int i = 0; i < 3 * m->n_nodes; i++)
        min_diag = fmin(min_diag, vm_hessian_entry(H, i, i));
    CHECK(min_diag < -0.5, "start not indefinite: min diag %g", min_diag);
    vm_hessian_destroy(H);

    CHECK(vm_shape_start(s, &err) == VM_OK, "%s", err.message);
    vm_shape_report r;
    vm_shape_get_report(s, &r);
    double E = r.energy;
    int monotone = 1, it = 0;
    vm_status st = VM_OK;
    while (vm_shape_test(s) != VM_OK && it++ < p.max_iter) {
        st = vm_shape_iterate(s, &err);
        if (st != VM_OK)
            break;
        vm_shape_get_report(s, &r);
        /* Decrease up to the rounding of E, which the line search allows at the end. */
        if (r.energy > E * (1 + 1e-13))
            monotone = 0;
        E = r.energy;
    }
    vm_shape_get_report(s, &r);
    CHECK(st == VM_OK && vm_shape_test(s) == VM_OK, "buckling: did not converge: %s",
          err.message);
    CHECK(monotone, "buckling: energy rose during Newton");
    CHECK(r.grad_inf <= p.gtol, "buckling: |g| %g", r.grad_inf);
    CHECK(r.max_shift > 0.5, "buckling: the shift never had to handle negative curvature (%g)",
          r.max_shift);
    const double *x = vm_shape_positions(s);
    double zmin = HUGE_VAL, zmax = -HUGE_VAL;
    for (int v = 0; v < m->n_nodes; v++) {
        zmin = fmin(zmin, x[3 * v + 2]);
        zmax = fmax(zmax, x[3 * v + 2]);
    }
    CHECK(zmax - zmin > 0.1, "buckling: the sheet stayed flat (z range %g)", zmax - zmin);
    CHECK(r.energy_bend > 0 && r.energy_stretch > 0, "buckling: parts %g %g", r.energy_bend,
          r.energy_stretch);

    /* A warm start from the converged shape after a small change of w converges with a few
     * factorisations (the cold start above needs tens). */
    for (int v = 0; v < m->n_nodes; v++)
        w[v] = fmin(1.0, w[v] * 1.02);
    vm_shape_set_fluid(s, w, NULL);
    st = vm_shape_relax(s, &r, &err);
    CHECK(st == VM_OK && r.converged, "warm start: %s", err.message);
    CHECK(r.n_factorizations <= 8, "warm start: %d factorisations, %d steps",
          r.n_factorizations, r.iterations);
    vm_shape_destroy(s);
    free(w);
}

/* The predictor: on a smooth series the third solve starts from 2 x_2 - x_1 and lands on the
 * same minimum as without it; setting positions switches it off. */
static void test_extrapolation(const vm_mesh *m)
{
    double *w0 = malloc(sizeof(double) * m->n_nodes), *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w0);
    double E[2][4];
    int extrap[4] = {0, 0, 0, 0};
    for (int k = 0; k < 2; k++) {
        vm_shape_params p = vm_shape_params_default();
        p.extrapolate = k;
        vm_shape *s = NULL;
        vm_shape_create(m, &p, &s, NULL);
        for (int t = 0; t < 4; t++) {
            for (int v = 0; v < m->n_nodes; v++)
                w[v] = w0[v] * (1 + 0.03 * t);
            vm_shape_set_fluid(s, w, NULL);
            vm_shape_report r;
            vm_error err;
            CHECK(vm_shape_relax(s, &r, &err) == VM_OK, "series t %d: %s", t, err.message);
            E[k][t] = r.energy;
            if (k)
                extrap[t] = r.extrapolated;
        }
        vm_shape_set_positions(s, vm_shape_positions(s), NULL);
        vm_shape_report r;
        vm_shape_relax(s, &r, NULL);
        CHECK(!r.extrapolated, "extrapolated after set_positions");
        vm_shape_destroy(s);
    }
    CHECK(!extrap[0] && !extrap[1] && extrap[2] && extrap[3], "predictor used at %d %d %d %d",
          extrap[0], extrap[1], extrap[2], extrap[3]);
    for (int t = 0; t < 4; t++)
        CHECK_NEAR(E[1][t], E[0][t], 1e-10 * E[0][t]);
    free(w0);
    free(w);
}

/* The report's work counters against what the solver must have done: one Hessian assembly
 * per Newton step (PCG steps included), at least one solve per CG iteration and per step
 * taken with a fresh factorisation and at most one more per PCG start and factorisation,
 * and an energy evaluation for the start and every accepted step (the pre-phase's too), over
 * a cold buckling solve and warm ones that take PCG steps. */
static void test_counters(const vm_mesh *m)
{
    double *w0 = malloc(sizeof(double) * m->n_nodes), *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w0);
    vm_shape_params p = vm_shape_params_default();
    vm_shape *s = NULL;
    vm_error err;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
    int pcg = 0;
    for (int t = 0; t < 5; t++) {
        for (int v = 0; v < m->n_nodes; v++)
            w[v] = w0[v] * (1 + 0.2 * t);
        vm_shape_set_fluid(s, w, NULL);
        vm_shape_report r;
        CHECK(vm_shape_relax(s, &r, &err) == VM_OK && r.converged, "t %d: %s", t, err.message);
        CHECK(r.n_hessians == r.iterations, "t %d: %d Hessians for %d steps", t, r.n_hessians,
              r.iterations);
        const int fresh = r.iterations - r.n_reused;
        CHECK(r.n_solves >= r.cg_iterations + fresh &&
                  r.n_solves <= r.cg_iterations + r.iterations + r.n_factorizations,
              "t %d: %d solves for %d CG iterations, %d steps (%d PCG), %d factorisations", t,
              r.n_solves, r.cg_iterations, r.iterations, r.n_reused, r.n_factorizations);
        CHECK(r.n_energy >= 1 + r.iterations + r.pre_evals,
              "t %d: %d energy evaluations for %d steps and %d pre-phase evaluations", t,
              r.n_energy, r.iterations, r.pre_evals);
        pcg += r.n_reused > 0 && r.cg_iterations > 0;
    }
    CHECK(pcg > 0, "no solve of the series took a PCG step");
    vm_shape_destroy(s);
    free(w0);
    free(w);
}

/* The stability test's factor becomes Newton's held factor: after every converged, stable
 * solve of a series Newton holds a copy of the test's factor (H at the converged shape), and
 * a small change of the fluid is then solved by PCG steps with it and no factorisation. The
 * converged shapes equal, to the tolerance (energies to 1e-10, edge lengths to 1e-7), those of
 * a twin workspace that forgets its held factor after each solve and so factors fresh in
 * each. */
static void test_held_factor(const vm_mesh *m)
{
    double *w0 = malloc(sizeof(double) * m->n_nodes), *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w0);
    vm_shape_params p = vm_shape_params_default();
    vm_shape *s[2] = {NULL, NULL};
    vm_error err;
    for (int k = 0; k < 2; k++)
        CHECK(vm_shape_create(m, &p, &s[k], &err) == VM_OK, "%s", err.message);
    int small_steps = 0;
    for (int t = 0; t < 8; t++) {
        /* t = 0..5 a growing front, t = 6, 7 changes of 1e-4 and 2e-4 */
        const double f = t <= 5 ? 1 + 0.2 * t : t == 6 ? 2.0001 : 1.9999;
        for (int v = 0; v < m->n_nodes; v++)
            w[v] = w0[v] * f;
        vm_shape_report r[2];
        for (int k = 0; k < 2; k++) {
            vm_shape_set_fluid(s[k], w, NULL);
            CHECK(vm_shape_relax(s[k], &r[k], &err) == VM_OK && r[k].converged &&
                      r[k].stable == 1,
                  "t %d (%s): %s", t, k ? "fresh" : "held", err.message);
        }
        const cholmod_factor *F = vm_adjoint_held_factor(s[0]);
        CHECK(F && s[0]->have_factor && s[0]->L->xsize == F->xsize &&
                  memcmp(s[0]->L->x, F->x, sizeof(double) * F->xsize) == 0,
              "t %d: Newton does not hold the stability test's factor", t);
        s[1]->have_factor = 0; /* the twin factors fresh in its next solve */
        CHECK(fabs(r[0].energy - r[1].energy) <= 1e-10 * r[1].energy, "t %d: energy %.15g vs %.15g",
              t, r[0].energy, r[1].energy);
        /* The shapes up to a rigid motion (which the paths may place differently): every
         * edge's length. */
        const double *x0 = vm_shape_positions(s[0]), *x1 = vm_shape_positions(s[1]);
        double dl = 0;
        for (int e = 0; e < m->n_edges; e++) {
            const int a = m->edges[2 * e], b = m->edges[2 * e + 1];
            dl = fmax(dl, fabs(hypot(hypot(x0[3 * a] - x0[3 * b], x0[3 * a + 1] - x0[3 * b + 1]),
                                     x0[3 * a + 2] - x0[3 * b + 2]) -
                               hypot(hypot(x1[3 * a] - x1[3 * b], x1[3 * a + 1] - x1[3 * b + 1]),
                                     x1[3 * a + 2] - x1[3 * b + 2])));
        }
        CHECK(dl < 1e-7, "t %d: edge lengths differ by %g from the fresh-factor twin", t, dl);
        if (t >= 6 && r[0].iterations > 0) {
            CHECK(r[0].n_factorizations == 0 && r[0].n_reused == r[0].iterations,
                  "t %d: a change of 1e-4 took %d factorisations (%d of %d steps with the held "
                  "factor)",
                  t, r[0].n_factorizations, r[0].n_reused, r[0].iterations);
            CHECK(r[1].n_factorizations > 0, "t %d: the twin held a factor", t);
            small_steps++;
        }
    }
    CHECK(small_steps >= 1, "no small step took a Newton step");
    for (int k = 0; k < 2; k++)
        vm_shape_destroy(s[k]);
    free(w0);
    free(w);
}

static void centroid(const vm_mesh *m, const double *x, double c[3])
{
    c[0] = c[1] = c[2] = 0;
    for (int v = 0; v < m->n_nodes; v++)
        for (int a = 0; a < 3; a++)
            c[a] += x[3 * v + a] / m->n_nodes;
}

/* Newton's steps are projected off the rigid motions: each step has zero net translation,
 * so the centroid stays where the start put it through a cold buckling solve (tens of
 * steps, shifts from 1e-10 to ~1) and a warm one. Without the projection a held factor
 * turns rounding into rigid jumps of size |g| |dx| / mu, and the centroid wanders. */
static void test_rigid_projection(const vm_mesh *m)
{
    double *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w);
    vm_shape_params p = vm_shape_params_default();
    vm_shape *s = NULL;
    vm_error err;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
    double c0[3], c1[3];
    centroid(m, vm_shape_positions(s), c0);
    for (int k = 0; k < 2; k++) {
        for (int v = 0; v < m->n_nodes; v++)
            w[v] *= 1.0 + 0.05 * k;
        vm_shape_set_fluid(s, w, NULL);
        vm_shape_report r;
        CHECK(vm_shape_relax(s, &r, &err) == VM_OK && r.converged, "solve %d: %s", k,
              err.message);
        CHECK(k || r.iterations > 10, "the cold solve took only %d steps", r.iterations);
        centroid(m, vm_shape_positions(s), c1);
        for (int a = 0; a < 3; a++)
            CHECK(fabs(c1[a] - c0[a]) < 1e-12 * m->midline, "solve %d: centroid moved by %g in %d",
                  k, c1[a] - c0[a], a);
    }
    vm_shape_destroy(s);
    free(w);
}

static void test_newton_vs_lbfgs(const vm_mesh *m)
{
    double *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w);
    vm_shape_report rn, rl;
    vm_error err;
    vm_shape_params p = vm_shape_params_default();
    vm_shape *sn = NULL, *sl = NULL;
    vm_shape_create(m, &p, &sn, NULL);
    p.minimizer = VM_MIN_LBFGS;
    CHECK(vm_shape_create(m, &p, &sl, &err) == VM_OK, "%s", err.message);
    vm_shape_set_fluid(sn, w, NULL);
    vm_shape_set_fluid(sl, w, NULL);
    vm_status a = vm_shape_relax(sn, &rn, &err);
    CHECK(a == VM_OK, "newton: %s", err.message);
    vm_status b = vm_shape_relax(sl, &rl, &err);
    CHECK(b == VM_OK && rl.converged, "lbfgs: status %d, %s", b, err.message);
    CHECK(rl.grad_inf <= p.gtol, "lbfgs reports converged with |g| %g", rl.grad_inf);
    CHECK_NEAR(rl.energy, rn.energy, 1e-10 * rn.energy);
    /* The same shape up to a rigid motion: compare the curvature fields. At |g| <= 1e-8 the
     * soft bending modes leave position differences of order |g| / lambda_min, so the fields
     * agree to ~5e-5 relative (measured), not to rounding. */
    vm_surface surf = vm_surface_from_mesh(m);
    double *Kn = malloc(sizeof(double) * m->n_nodes), *Kl = malloc(sizeof(double) * m->n_nodes);
    vm_gaussian_curvature(&surf, vm_shape_positions(sn), Kn, NULL, NULL);
    vm_gaussian_curvature(&surf, vm_shape_positions(sl), Kl, NULL, NULL);
    double dK = 0, Kmax = 0;
    for (int v = 0; v < m->n_nodes; v++) {
        dK = fmax(dK, fabs(Kn[v] - Kl[v]));
        Kmax = fmax(Kmax, fabs(Kn[v]));
    }
    CHECK(dK <= 1e-3 * Kmax && Kmax > 1e-4, "Newton and L-BFGS shapes differ: dK %g of %g", dK,
          Kmax);
    vm_shape_destroy(sn);
    vm_shape_destroy(sl);
    free(Kn);
    free(Kl);
    free(w);
}

/* One full solve from the seeded start; positions copied to out. */
static vm_status solve_once(const vm_mesh *m, const double *w, unsigned long long seed,
                            double *out)
{
    vm_shape_params p = vm_shape_params_default();
    p.seed = seed;
    vm_shape *s = NULL;
    vm_status st = vm_shape_create(m, &p, &s, NULL);
    if (st == VM_OK)
        st = vm_shape_set_fluid(s, w, NULL);
    if (st == VM_OK)
        st = vm_shape_relax(s, NULL, NULL);
    if (s)
        memcpy(out, vm_shape_positions(s), sizeof(double) * 3 * (size_t)m->n_nodes);
    vm_shape_destroy(s);
    return st;
}

static void test_reproducible(const vm_mesh *m)
{
    const size_t n = 3 * (size_t)m->n_nodes;
    double *w = malloc(sizeof(double) * m->n_nodes);
    double *a = malloc(sizeof(double) * n), *b = malloc(sizeof(double) * n);
    double *c = malloc(sizeof(double) * n), *t[2];
    t[0] = malloc(sizeof(double) * n);
    t[1] = malloc(sizeof(double) * n);
    source_field(m, 5.0, w);
    CHECK(solve_once(m, w, 7, a) == VM_OK, "solve a");
    CHECK(solve_once(m, w, 7, b) == VM_OK, "solve b");
    CHECK(memcmp(a, b, sizeof(double) * n) == 0, "same seed, different positions");
    CHECK(solve_once(m, w, 8, c) == VM_OK, "solve c");
    CHECK(memcmp(a, c, sizeof(double) * n) != 0, "the seed has no effect");
    vm_status st[2] = {VM_ERR_INTERNAL, VM_ERR_INTERNAL};
#pragma omp parallel for num_threads(2)
    for (int k = 0; k < 2; k++)
        st[k] = solve_once(m, w, 7, t[k]);
    CHECK(st[0] == VM_OK && st[1] == VM_OK, "threaded solves: %d %d", st[0], st[1]);
    CHECK(memcmp(a, t[0], sizeof(double) * n) == 0 && memcmp(a, t[1], sizeof(double) * n) == 0,
          "threaded solves differ from the serial one");
    free(w);
    free(a);
    free(b);
    free(c);
    free(t[0]);
    free(t[1]);
}

static void test_uniform_growth(const vm_mesh *m)
{
    double *w = malloc(sizeof(double) * m->n_nodes), *K = malloc(sizeof(double) * m->n_nodes);
    for (int v = 0; v < m->n_nodes; v++)
        w[v] = 0.5;
    /* Residual energy ~ |g|^2 / (2 lambda): a tight gtol makes "zero energy" checkable. */
    vm_shape_params p = vm_shape_params_default();
    p.gtol = 1e-12;
    vm_shape *s = NULL;
    vm_error err;
    vm_shape_create(m, &p, &s, NULL);
    vm_shape_set_fluid(s, w, NULL);
    vm_shape_report r;
    CHECK(vm_shape_relax(s, &r, &err) == VM_OK && r.converged, "uniform: %s", err.message);
    /* Each hinge's 1 - n_a . n_b carries a rounding error of a few DBL_EPSILON. */
    CHECK(r.energy_stretch < 1e-16 && r.energy_bend < 1e-15 * p.kappa * m->n_hinges,
          "uniform: stretch %g bend %g",
          r.energy_stretch, r.energy_bend);
    CHECK(max_edge_error(m, vm_shape_positions(s), vm_shape_rest(s)) < 1e-8,
          "uniform: edges not at 1.5");
    CHECK_NEAR(vm_shape_rest(s)[0], 1.5, 1e-15);
    vm_surface surf = vm_surface_from_mesh(m);
    vm_gaussian_curvature(&surf, vm_shape_positions(s), K, NULL, NULL);
    double Kmax = 0;
    for (int v = 0; v < m->n_nodes; v++)
        Kmax = fmax(Kmax, fabs(K[v]));
    CHECK(Kmax < 1e-7, "uniform growth left curvature %g", Kmax);
    vm_shape_destroy(s);
    free(w);
    free(K);
}

static void test_not_converged(const vm_mesh *m)
{
    double *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w);
    for (int k = 0; k < 2; k++) {
        vm_shape_params p = vm_shape_params_default();
        p.minimizer = k ? VM_MIN_LBFGS : VM_MIN_NEWTON;
        p.max_iter = 2;
        p.max_eval = 10;
        vm_shape *s = NULL;
        vm_error err;
        vm_shape_create(m, &p, &s, NULL);
        vm_shape_set_fluid(s, w, NULL);
        vm_shape_report r;
        vm_error_clear(&err);
        const vm_status st = vm_shape_relax(s, &r, &err);
        CHECK(st == VM_WARN_NOT_CONVERGED && !r.converged && r.grad_inf > p.gtol,
              "%s with a tiny budget: status %d converged %d", vm_minimizer_name(p.minimizer),
              st, r.converged);
        CHECK(strstr(err.message, "did not converge") != NULL, "message: %s", err.message);
        vm_shape_destroy(s);
    }
    free(w);
}

static int cmp_double(const void *pa, const void *pb)
{
    const double a = *(const double *)pa, b = *(const double *)pb;
    return (a > b) - (a < b);
}

/* Growth with a metric of constant curvature. Rest lengths from the conformal factor
 * lambda(r) = c / (1 + K0 r^2 / 4) at edge midpoints (r from the sheet's centre), with
 * c = 1 + K0 R^2 / 4 so that lambda >= 1 (the sheet only grows). The metric lambda^2 |dx|^2
 * has curvature -Laplacian(ln lambda) / lambda^2 = K0 / c^2, which is the target. A thin
 * sheet (kappa = 1e-3, h = 0.09) relaxes to a spherical cap; measured at nodes at least 3
 * rings from the boundary (169 of 331), median and mean K within 1% of the target. */
static void test_constant_curvature_growth(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(21, 10, &m, NULL);
    const int N = m->n_nodes;
    double cx = 0, cy = 0, R2 = 0;
    for (int v = 0; v < N; v++) {
        cx += m->xy[2 * v] / N;
        cy += m->xy[2 * v + 1] / N;
    }
    for (int v = 0; v < N; v++)
        R2 = fmax(R2, pow(m->xy[2 * v] - cx, 2) + pow(m->xy[2 * v + 1] - cy, 2));
    const double K0 = 1.0 / 400.0, c = 1 + K0 * R2 / 4, Kt = K0 / (c * c);
    double *rest = malloc(sizeof(double) * m->n_edges), *K = malloc(sizeof(double) * N);
    double *sel = malloc(sizeof(double) * N);
    for (int e = 0; e < m->n_edges; e++) {
        const double *a = m->xy + 2 * m->edges[2 * e], *b = m->xy + 2 * m->edges[2 * e + 1];
        const double mx = 0.5 * (a[0] + b[0]) - cx, my = 0.5 * (a[1] + b[1]) - cy;
        rest[e] = c / (1 + K0 * (mx * mx + my * my) / 4);
    }
    vm_shape_params p = vm_shape_params_default();
    p.kappa = 1e-3;
    vm_shape *s = NULL;
    vm_error err;
    vm_shape_create(m, &p, &s, NULL);
    CHECK(vm_shape_set_rest(s, rest, &err) == VM_OK, "%s", err.message);
    vm_shape_report r;
    CHECK(vm_shape_relax(s, &r, &err) == VM_OK && r.converged, "growth: %s", err.message);
    vm_surface surf = vm_surface_from_mesh(m);
    vm_gaussian_curvature(&surf, vm_shape_positions(s), K, NULL, NULL);
    /* Ring distance from the boundary by relaxation over the adjacency. */
    int *ring = malloc(sizeof(int) * N);
    for (int v = 0; v < N; v++)
        ring[v] = m->boundary[v] ? 0 : N;
    for (int changed = 1; changed;) {
        changed = 0;
        for (int v = 0; v < N; v++)
            for (int q = m->adj_ptr[v]; q < m->adj_ptr[v + 1]; q++)
                if (ring[m->adj[q]] + 1 < ring[v]) {
                    ring[v] = ring[m->adj[q]] + 1;
                    changed = 1;
                }
    }
    int n = 0;
    double mean = 0;
    for (int v = 0; v < N; v++)
        if (ring[v] >= 3) {
            sel[n++] = K[v] / Kt;
            mean += K[v] / Kt;
        }
    mean /= n;
    qsort(sel, (size_t)n, sizeof *sel, cmp_double);
    const double med = sel[n / 2];
    printf("constant-curvature growth: K/K_target over %d nodes >= 3 rings in: median %.4f, "
           "mean %.4f, range [%.4f, %.4f]\n",
           n, med, mean, sel[0], sel[n - 1]);
    CHECK(n > 100, "too few nodes (%d)", n);
    CHECK(fabs(med - 1) < 0.1 && fabs(mean - 1) < 0.1, "K/K_target median %g mean %g", med,
          mean);
    vm_shape_destroy(s);
    free(rest);
    free(K);
    free(sel);
    free(ring);
    vm_mesh_destroy(m);
}

/* True when the report's convergence claim holds on an independent evaluation. */
static int honest(const vm_mesh *m, const vm_shape *s, const vm_shape_params *p,
                  const vm_shape_report *r)
{
    double *g = malloc(sizeof(double) * 3 * m->n_nodes);
    vm_energy_parts e;
    const vm_energy_model em = vm_energy_model_uniform(m, vm_shape_rest(s), p->eps, p->kappa);
    vm_energy_model_eval(&em, vm_shape_positions(s), &e, g, NULL);
    double gi = 0;
    for (int i = 0; i < 3 * m->n_nodes; i++)
        gi = fmax(gi, fabs(g[i]));
    free(g);
    return (r->converged == (gi <= p->gtol)) && fabs(e.total - r->energy) <= 1e-12 * e.total;
}

static void test_extremes(const vm_mesh *m)
{
    double *w = malloc(sizeof(double) * m->n_nodes);
    double *x = malloc(sizeof(double) * 3 * m->n_nodes);
    source_field(m, 5.0, w);
    vm_error err;
    vm_shape_report r;
    struct {
        const char *label;
        double eps, kappa, m;
    } cases[] = {{"kappa = 0", 1, 0, 1}, {"kappa = 1e3", 1, 1e3, 1}, {"eps = 1e-8", 1e-8, 0.093636, 1}};
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        vm_shape_params p = vm_shape_params_default();
        p.eps = cases[k].eps;
        p.kappa = cases[k].kappa;
        p.m = cases[k].m;
        vm_shape *s = NULL;
        CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s: %s", cases[k].label, err.message);
        vm_shape_set_fluid(s, w, NULL);
        vm_shape_report r0;
        vm_shape_start(s, NULL);
        vm_shape_get_report(s, &r0);
        const vm_status st = vm_shape_relax(s, &r, &err);
        CHECK(st == VM_OK && r.converged, "%s: status %d: %s", cases[k].label, st, err.message);
        CHECK(honest(m, s, &p, &r), "%s: report disagrees with the state", cases[k].label);
        CHECK(r.energy < r0.energy, "%s: energy %g not below the start %g", cases[k].label,
              r.energy, r0.energy);
        if (cases[k].kappa == 0)
            /* Without bending a spring net this sparse can realise the grown metric. */
            CHECK(r.energy < 1e-12, "kappa = 0: energy %g", r.energy);
        if (cases[k].kappa > 100)
            /* Bending so stiff the sheet stays all but flat: the perturbation is ironed out,
             * the misfit is taken up in-plane. */
            CHECK(r.energy_bend < 1e-6 * r.energy_stretch, "kappa = 1e3: bend %g stretch %g",
                  r.energy_bend, r.energy_stretch);
        vm_shape_destroy(s);
    }

    /* Tenfold growth (m = 10: rest lengths up to 11). Reached as in a time series, in ten
     * warm-started steps, Newton converges, and L-BFGS on the same ramp finds the same
     * minimum. Straight from the flat sheet, Newton may get stuck near a collapsed face
     * (measured: it does, at E = 317) and L-BFGS lands in a crumpled local minimum
     * (E = 2.04 against 0.113): there the test asks only for an honest report. */
    {
        double *wk = malloc(sizeof(double) * m->n_nodes), E[2];
        for (int meth = 0; meth < 2; meth++) {
            vm_shape_params p = vm_shape_params_default();
            p.m = 10;
            p.minimizer = meth ? VM_MIN_LBFGS : VM_MIN_NEWTON;
            vm_shape *s = NULL;
            vm_shape_create(m, &p, &s, NULL);
            vm_status st = VM_OK;
            for (int k = 1; k <= 10 && st == VM_OK; k++) {
                for (int v = 0; v < m->n_nodes; v++)
                    wk[v] = w[v] * k / 10.0;
                vm_shape_set_fluid(s, wk, NULL);
                st = vm_shape_relax(s, &r, &err);
            }
            CHECK(st == VM_OK && r.converged, "m = 10 ramp, %s: %s",
                  vm_minimizer_name(p.minimizer), err.message);
            CHECK(honest(m, s, &p, &r), "m = 10 ramp: report disagrees with the state");
            E[meth] = r.energy;
            vm_shape_reset(s);
            st = vm_shape_relax(s, &r, &err);
            CHECK(honest(m, s, &p, &r), "m = 10 direct: report disagrees with the state");
            CHECK((st == VM_OK && r.converged) ||
                      (st == VM_WARN_NOT_CONVERGED && !r.converged && err.message[0]),
                  "m = 10 direct, %s: status %d converged %d", vm_minimizer_name(p.minimizer),
                  st, r.converged);
            vm_shape_destroy(s);
        }
        CHECK_NEAR(E[1], E[0], 1e-8 * E[0]);
        free(wk);
    }

    /* Inverted triangles in the start: an interior node pushed across its neighbours. With
     * w = 0 the sheet must untangle back to the flat sheet at rest. */
    {
        vm_shape_params p = vm_shape_params_default();
        vm_shape *s = NULL;
        vm_shape_create(m, &p, &s, NULL);
        memcpy(x, vm_shape_positions(s), sizeof(double) * 3 * m->n_nodes);
        const int v = vm_mesh_node(m, 0, 7);
        x[3 * v] += 1.6;
        x[3 * v + 1] += 0.3;
        CHECK(vm_shape_set_positions(s, x, &err) == VM_OK, "%s", err.message);
        const vm_status st = vm_shape_relax(s, &r, &err);
        CHECK(st == VM_OK && r.converged && r.energy < 1e-12,
              "inverted start: status %d energy %g: %s", st, r.energy, err.message);
        CHECK(honest(m, s, &p, &r), "inverted start: report disagrees with the state");
        vm_shape_destroy(s);
    }

    /* Input the solver must refuse, with a reason. */
    {
        vm_shape_params p = vm_shape_params_default();
        vm_shape *s = NULL;
        vm_shape_create(m, &p, &s, NULL);
        w[10] = NAN;
        CHECK(vm_shape_set_fluid(s, w, &err) == VM_ERR_NUMERIC && strstr(err.message, "w[10]"),
              "NaN in w: %s", err.message);
        w[10] = 0.5;
        w[11] = INFINITY;
        CHECK(vm_shape_set_fluid(s, w, &err) == VM_ERR_NUMERIC, "inf in w accepted");
        w[11] = -3; /* rest length rho0 + m (w_a + w_b)/2 < 0 */
        CHECK(vm_shape_set_fluid(s, w, &err) == VM_ERR_INVALID && strstr(err.message, "> 0"),
              "negative rest length: %s", err.message);
        memcpy(x, vm_shape_positions(s), sizeof(double) * 3 * m->n_nodes);
        x[7] = NAN;
        CHECK(vm_shape_set_positions(s, x, &err) == VM_ERR_NUMERIC, "NaN position accepted");
        /* All nodes on one point: the energy has no gradient; relax says so. */
        for (int i = 0; i < 3 * m->n_nodes; i++)
            x[i] = 0;
        vm_shape_set_positions(s, x, NULL);
        CHECK(vm_shape_relax(s, &r, &err) == VM_ERR_NUMERIC && strstr(err.message, "zero length"),
              "collapsed start: %s", err.message);
        vm_shape_destroy(s);
        const struct {
            const char *what;
            double eps, kappa, rho0, gtol, pert;
        } bad[] = {{"eps", 0, 0.1, 1, 1e-8, 1e-3},      {"kappa", 1, -1, 1, 1e-8, 1e-3},
                   {"rho0", 1, 0.1, 0, 1e-8, 1e-3},     {"gtol", 1, 0.1, 1, 0, 1e-3},
                   {"perturbation", 1, 0.1, 1, 1e-8, NAN}};
        for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
            p = vm_shape_params_default();
            p.eps = bad[k].eps;
            p.kappa = bad[k].kappa;
            p.rho0 = bad[k].rho0;
            p.gtol = bad[k].gtol;
            p.perturbation = bad[k].pert;
            s = NULL;
            CHECK(vm_shape_create(m, &p, &s, &err) == VM_ERR_INVALID && !s &&
                      strstr(err.message, bad[k].what),
                  "bad %s accepted or unclear: %s", bad[k].what, err.message);
        }
        vm_shape_destroy(NULL);
    }
    free(w);
    free(x);
}

static void test_names(void)
{
    vm_minimizer m;
    vm_error err;
    CHECK(vm_minimizer_from_name("lbfgs", &m, NULL) == VM_OK && m == VM_MIN_LBFGS, "lbfgs");
    CHECK(vm_minimizer_from_name("newton", &m, NULL) == VM_OK && m == VM_MIN_NEWTON, "newton");
    CHECK(strcmp(vm_minimizer_name(VM_MIN_LBFGS), "lbfgs") == 0, "name");
    CHECK(vm_minimizer_from_name("bfgs", &m, &err) == VM_ERR_INVALID &&
              strstr(err.message, "newton, lbfgs"),
          "unknown name accepted: %s", err.message);
    /* Every minimiser the parameter table names has a complete method table of that name. */
    int v = 0;
    for (; vm_minimizer_name((vm_minimizer)v); v++) {
        const vm_minimizer_type *t = vm_minimizer_type_of((vm_minimizer)v);
        CHECK(t && strcmp(t->name, vm_minimizer_name((vm_minimizer)v)) == 0 && t->budget_unit &&
                  t->spent && t->budget && t->init && t->free && t->begin && t->iterate,
              "minimizer %d (%s): no complete method table", v, vm_minimizer_name((vm_minimizer)v));
    }
    CHECK(v == 2 && !vm_minimizer_type_of((vm_minimizer)v) &&
              !vm_minimizer_type_of((vm_minimizer)-1),
          "%d minimisers named; a value without a name has a table", v);
}

/* The L-BFGS pre-phase of a Newton solve (params.pre_gtol): from the indefinite, perturbed
 * (not flat) start it runs (pre_evals > 0), hands Newton a start that needs fewer
 * factorisations, and the solve ends at the same minimum as Newton alone, converged to
 * gtol; off (0) it does not run; a start already near stationary skips it, and so does a
 * flat one (the t = 0 shape of a run), bit for bit; a bad value is refused. */
static void test_pre_phase(const vm_mesh *m)
{
    double *w = malloc(sizeof(double) * m->n_nodes);
    source_field(m, 5.0, w);
    vm_shape_report r[2];
    double *x[2] = {NULL, NULL};
    vm_error err;
    for (int k = 0; k < 2; k++) {
        vm_shape_params p = vm_shape_params_default();
        if (k == 1)
            p.pre_gtol = 0;
        vm_shape *s = NULL;
        CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
        if (!s)
            break;
        vm_shape_set_fluid(s, w, NULL);
        const vm_status st = vm_shape_relax(s, &r[k], &err);
        CHECK(st == VM_OK && r[k].converged && r[k].grad_inf <= p.gtol,
              "pre-phase %s: status %d, |g| %g", k ? "off" : "on", st, r[k].grad_inf);
        x[k] = malloc(sizeof(double) * 3 * m->n_nodes);
        memcpy(x[k], vm_shape_positions(s), sizeof(double) * 3 * m->n_nodes);
        if (k == 0) {
            /* The same fluid again from the converged shape: |g| <= gtol, no pre-phase. */
            CHECK(vm_shape_relax(s, &r[1], &err) == VM_OK && r[1].pre_evals == 0 &&
                      r[1].iterations == 0,
                  "converged start: %d pre-phase evaluations, %d iterations", r[1].pre_evals,
                  r[1].iterations);
        }
        vm_shape_destroy(s);
    }
    CHECK(r[0].pre_evals > 0, "pre-phase did not run from the buckling start");
    CHECK(r[1].pre_evals == 0, "pre_gtol = 0 still ran %d evaluations", r[1].pre_evals);
    printf("pre-phase: %d evaluations, %d factorisations, %d iterations; Newton alone %d "
           "factorisations, %d iterations\n",
           r[0].pre_evals, r[0].n_factorizations, r[0].iterations, r[1].n_factorizations,
           r[1].iterations);
    CHECK(r[0].n_factorizations < r[1].n_factorizations,
          "pre-phase: %d factorisations, Newton alone %d", r[0].n_factorizations,
          r[1].n_factorizations);
    /* Same minimum: energies to rounding-level agreement, and K of the two shapes. */
    CHECK(fabs(r[0].energy - r[1].energy) <= 1e-10 * r[1].energy, "energies %.15g vs %.15g",
          r[0].energy, r[1].energy);
    if (x[0] && x[1]) {
        const vm_surface surf = vm_surface_from_mesh(m);
        double *K0 = malloc(sizeof(double) * m->n_nodes);
        double *K1 = malloc(sizeof(double) * m->n_nodes);
        vm_gaussian_curvature(&surf, x[0], K0, NULL, NULL);
        vm_gaussian_curvature(&surf, x[1], K1, NULL, NULL);
        double dK = 0, Kmax = 0;
        for (int v = 0; v < m->n_nodes; v++) {
            dK = fmax(dK, fabs(K0[v] - K1[v]));
            Kmax = fmax(Kmax, fabs(K1[v]));
        }
        /* Two solves to gtol 1e-8 along different paths agree in K to ~1e-5 of its scale
         * (README, accuracy against gtol); another buckled state differs by O(max |K|). */
        CHECK(Kmax > 1e-4 && dK <= 1e-4 * Kmax, "K differs by %g (max |K| %g)", dK, Kmax);
        free(K0);
        free(K1);
    }
    /* As in a run: t = 0 (no fluid) relaxes the seeded sheet flat, then the fluid of t = 1.
     * From that flat start Newton alone runs (the first buckling picks the branch): the
     * same bits as with the pre-phase off. */
    double *xf[2] = {NULL, NULL};
    for (int k = 0; k < 2; k++) {
        vm_shape_params p = vm_shape_params_default();
        p.pre_gtol = k ? 0 : p.pre_gtol;
        vm_shape *s = NULL;
        CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
        if (!s)
            break;
        vm_shape_report r0, r1;
        CHECK(vm_shape_relax(s, &r0, &err) == VM_OK && r0.converged &&
                  r0.energy_bend < 1e-12,
              "t = 0 did not relax flat (bend %g)", r0.energy_bend);
        vm_shape_set_fluid(s, w, NULL);
        CHECK(vm_shape_relax(s, &r1, &err) == VM_OK && r1.converged, "%s", err.message);
        CHECK(r1.pre_evals == 0, "flat start: %d pre-phase evaluations", r1.pre_evals);
        xf[k] = malloc(sizeof(double) * 3 * m->n_nodes);
        memcpy(xf[k], vm_shape_positions(s), sizeof(double) * 3 * m->n_nodes);
        vm_shape_destroy(s);
    }
    CHECK(xf[0] && xf[1] && memcmp(xf[0], xf[1], sizeof(double) * 3 * m->n_nodes) == 0,
          "flat start: the pre-phase setting changed the first buckling");
    free(xf[0]);
    free(xf[1]);

    vm_shape_params bad = vm_shape_params_default();
    vm_shape *s = NULL;
    bad.pre_gtol = -1;
    CHECK(vm_shape_create(m, &bad, &s, &err) == VM_ERR_INVALID && !s &&
              strstr(err.message, "pre_gtol"),
          "pre_gtol = -1 accepted");
    bad.pre_gtol = NAN;
    CHECK(vm_shape_create(m, &bad, &s, &err) == VM_ERR_INVALID && !s,
          "pre_gtol = NaN accepted");
    free(x[0]);
    free(x[1]);
    free(w);
}

/* One symbolic analysis per Hessian pattern and factorisation kind in the process: a second
 * workspace on an identical (separately built) mesh copies it, a different mesh or kind is
 * analysed; the copy gives the same bits as the analysed original. */
static void test_shared_analysis(void)
{
    vm_mesh *a = NULL, *b = NULL, *c = NULL;
    vm_mesh_create(13, 5, &a, NULL); /* sizes no other test here uses */
    vm_mesh_create(13, 5, &b, NULL);
    vm_mesh_create(13, 6, &c, NULL);
    vm_shape_params p = vm_shape_params_default();
    vm_shape *s1 = NULL, *s2 = NULL, *s3 = NULL, *s4 = NULL;
    vm_error err;
    const int n0 = vm_newton_analyses();
    CHECK(vm_shape_create(a, &p, &s1, &err) == VM_OK, "%s", err.message);
    CHECK(vm_newton_analyses() == n0 + 1, "first workspace: %d analyses",
          vm_newton_analyses() - n0);
    CHECK(vm_shape_create(b, &p, &s2, &err) == VM_OK, "%s", err.message);
    CHECK(vm_newton_analyses() == n0 + 1, "identical mesh analysed again");
    CHECK(vm_shape_create(c, &p, &s3, &err) == VM_OK, "%s", err.message);
    CHECK(vm_newton_analyses() == n0 + 2, "a different mesh was not analysed");
    p.factor = VM_FACTOR_SIMPLICIAL;
    CHECK(vm_shape_create(a, &p, &s4, &err) == VM_OK, "%s", err.message);
    CHECK(vm_newton_analyses() == n0 + 3, "another factorisation kind was not analysed");
    if (s1 && s2) {
        double *w = malloc(sizeof(double) * a->n_nodes);
        source_field(a, 4.0, w);
        vm_shape_report r1, r2;
        vm_shape_set_fluid(s1, w, NULL);
        vm_shape_set_fluid(s2, w, NULL);
        CHECK(vm_shape_relax(s1, &r1, &err) == VM_OK && r1.converged, "%s", err.message);
        CHECK(vm_shape_relax(s2, &r2, &err) == VM_OK && r2.converged, "%s", err.message);
        CHECK(r1.n_factorizations > 0 &&
                  memcmp(vm_shape_positions(s1), vm_shape_positions(s2),
                         sizeof(double) * 3 * a->n_nodes) == 0,
              "the copied analysis gives other bits");
        free(w);
    }
    vm_shape_destroy(s1);
    vm_shape_destroy(s2);
    vm_shape_destroy(s3);
    vm_shape_destroy(s4);
    vm_mesh_destroy(a);
    vm_mesh_destroy(b);
    vm_mesh_destroy(c);
}

int main(void)
{
    vm_init();
    vm_mesh *m = NULL;
    vm_mesh_create(15, 7, &m, NULL);
    test_names();
    test_chain();
    test_rhombus();
    test_buckling_newton(m);
    test_pre_phase(m);
    test_shared_analysis();
    test_newton_vs_lbfgs(m);
    test_extrapolation(m);
    test_counters(m);
    test_held_factor(m);
    test_rigid_projection(m);
    test_reproducible(m);
    test_uniform_growth(m);
    test_not_converged(m);
    test_constant_curvature_growth();
    test_extremes(m);
    vm_mesh_destroy(m);
    return vm_test_summary("shape");
}
