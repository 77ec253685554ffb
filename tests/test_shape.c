/* Shape minimisers: known minima (a spring chain, a rhombus of two triangles, uniform
 * growth), Newton from an indefinite buckled start (monotone energy, gtol reached), Newton
 * and L-BFGS agreeing, bit-identical results for one seed (serial and from two OpenMP
 * threads), honest non-convergence, a conformal growth field of constant curvature, and bad
 * or extreme input. */
#include "veinmorph/analysis.h"
#include "veinmorph/shape.h"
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
    vm_hessian_eval(H, vm_shape_positions(s), vm_shape_rest(s), p.eps, p.kappa, NULL);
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
}

int main(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(15, 7, &m, NULL);
    test_names();
    test_chain();
    test_rhombus();
    test_buckling_newton(m);
    test_newton_vs_lbfgs(m);
    test_reproducible(m);
    test_uniform_growth(m);
    test_not_converged(m);
    vm_mesh_destroy(m);
    return vm_test_summary("shape");
}
