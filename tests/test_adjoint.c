/* Exact derivatives for the per-edge inverse design: the curvature's vector-Jacobian product
 * (vm_gaussian_curvature_vjp) and the equilibrium's adjoint (vm_shape_adjoint,
 * vm_rest_lengths_vjp), against central finite differences; the rigid-motion invariants; the
 * solve's residual; the minimisers left bit-identical by an adjoint call; and the refusals
 * (not an equilibrium, an unstable equilibrium as the dense spectrum shows, bad input). */
#include "veinmorph/analysis.h"
#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/selfcheck.h"
#include "veinmorph/shape.h"
#include "model/shape_internal.h"
#include "vmtest.h"

#include <gsl/gsl_eigen.h>
#include <gsl/gsl_sort_vector.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* splitmix64 uniform in [-1, 1): the test's own generator, the same on every platform. */
static double urand(uint64_t *state)
{
    uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return 2.0 * ((double)(z >> 11) * 0x1.0p-53) - 1.0;
}

static double dotn(const double *a, const double *b, int n)
{
    double r = 0;
    for (int i = 0; i < n; i++)
        r += a[i] * b[i];
    return r;
}

/* J = c . K(x). */
static double curvature_objective(const vm_surface *surf, const double *x, const double *c,
                                  double *K)
{
    vm_error err;
    if (vm_gaussian_curvature(surf, x, K, NULL, &err) != VM_OK) {
        fprintf(stderr, "curvature: %s\n", err.message);
        return NAN;
    }
    return dotn(c, K, surf->n_nodes);
}

/* Random weights on the interior nodes (boundary K is 0 anyway). */
static void random_weights(const vm_mesh *m, uint64_t *st, double *c)
{
    for (int v = 0; v < m->n_nodes; v++)
        c[v] = m->boundary[v] ? 0.0 : urand(st);
}

/* ---------- the curvature's vector-Jacobian product ---------- */

/* dJ/dx of J = c . K against central differences along random directions and single
 * coordinates, and orthogonal to the six rigid motions. */
static void check_curvature_vjp(const char *label, const vm_mesh *m, const double *x,
                                uint64_t seed)
{
    const int N = m->n_nodes, n = 3 * N;
    const vm_surface surf = vm_surface_from_mesh(m);
    double *c = malloc(sizeof(double) * N), *K = malloc(sizeof(double) * N);
    double *g = malloc(sizeof(double) * n), *xp = malloc(sizeof(double) * n);
    double *dir = malloc(sizeof(double) * n);
    uint64_t st = seed;
    random_weights(m, &st, c);
    vm_error err;
    CHECK(vm_gaussian_curvature_vjp(&surf, x, c, g, &err) == VM_OK, "%s: %s", label,
          err.message);
    const double gnorm = sqrt(dotn(g, g, n));
    CHECK(gnorm > 0, "%s: zero gradient", label);

    /* Central differences, step 1e-5 (K is smooth, O(1) per unit length on these shapes:
     * truncation ~1e-10, rounding ~1e-16 / 1e-5 relative to J's terms). */
    const double h = 1e-5;
    double worst = 0;
    for (int k = 0; k < 4; k++) {
        for (int i = 0; i < n; i++)
            dir[i] = urand(&st);
        for (int i = 0; i < n; i++)
            xp[i] = x[i] + h * dir[i];
        const double Jp = curvature_objective(&surf, xp, c, K);
        for (int i = 0; i < n; i++)
            xp[i] = x[i] - h * dir[i];
        const double Jm = curvature_objective(&surf, xp, c, K);
        const double fd = (Jp - Jm) / (2 * h), an = dotn(g, dir, n);
        worst = fmax(worst, fabs(fd - an) / fabs(an));
        CHECK(fabs(fd - an) <= 1e-6 * fabs(an), "%s: direction %d: fd %.12g, analytic %.12g",
              label, k, fd, an);
    }
    /* Single coordinates: the largest components of g and a few random ones. */
    int imax = 0;
    for (int i = 0; i < n; i++)
        if (fabs(g[i]) > fabs(g[imax]))
            imax = i;
    const int picks[4] = {imax, (int)((urand(&st) + 1) / 2 * n) % n,
                          (int)((urand(&st) + 1) / 2 * n) % n, 3 * (N / 2) + 2};
    for (int k = 0; k < 4; k++) {
        const int i = picks[k];
        memcpy(xp, x, sizeof(double) * n);
        xp[i] = x[i] + h;
        const double Jp = curvature_objective(&surf, xp, c, K);
        xp[i] = x[i] - h;
        const double Jm = curvature_objective(&surf, xp, c, K);
        const double fd = (Jp - Jm) / (2 * h);
        /* Relative to the component, or to the gradient's typical component for a tiny one
         * (then the difference's rounding, ~1e-16 |J| / h, is the floor). */
        const double scale = fmax(fabs(g[i]), 1e-3 * gnorm / sqrt((double)n));
        CHECK(fabs(fd - g[i]) <= 1e-6 * scale,
              "%s: coordinate %d (node %d): fd %.12g, analytic %.12g", label, i, i / 3, fd, g[i]);
    }
    /* Rigid invariance: g . t = 0 for the translations and the infinitesimal rotations
     * e_k x (x - anything), to rounding. */
    double worst_rigid = 0;
    for (int k = 0; k < 6; k++) {
        for (int v = 0; v < N; v++)
            for (int a = 0; a < 3; a++) {
                const double *r = x + 3 * v;
                double t;
                if (k < 3)
                    t = a == k;
                else {
                    const int i = k - 3, j = (i + 1) % 3, l = (i + 2) % 3;
                    t = a == i ? 0.0 : a == j ? -r[l] : r[j];
                }
                dir[3 * v + a] = t;
            }
        const double rel = fabs(dotn(g, dir, n)) / (gnorm * sqrt(dotn(dir, dir, n)));
        worst_rigid = fmax(worst_rigid, rel);
        CHECK(rel <= 1e-12, "%s: rigid motion %d: g . t / (|g| |t|) = %.3g", label, k, rel);
    }
    printf("  curvature vjp, %s: |dJ/dx| %.3g, worst relative FD error (directions) %.2e, "
           "worst rigid component %.2e\n",
           label, gnorm, worst, worst_rigid);
    free(c);
    free(K);
    free(g);
    free(xp);
    free(dir);
}

/* The flat lattice, bumped and jittered: a smooth cap of height 1.5 plus random offsets. */
static void bumped_sheet(const vm_mesh *m, double *x)
{
    uint64_t st = 7;
    double cx = 0, cy = 0;
    for (int v = 0; v < m->n_nodes; v++) {
        cx += m->xy[2 * v] / m->n_nodes;
        cy += m->xy[2 * v + 1] / m->n_nodes;
    }
    for (int v = 0; v < m->n_nodes; v++) {
        const double dx = m->xy[2 * v] - cx, dy = m->xy[2 * v + 1] - cy;
        x[3 * v] = m->xy[2 * v] + 0.1 * urand(&st);
        x[3 * v + 1] = m->xy[2 * v + 1] + 0.1 * urand(&st);
        x[3 * v + 2] = 1.5 * exp(-(dx * dx + dy * dy) / 8.0) + 0.1 * urand(&st);
    }
}

/* w = A exp(-d / ell), d the flat distance from the source (a fluid front near it). */
static void source_field(const vm_mesh *m, double A, double ell, double *w)
{
    const double *s = m->xy + 2 * m->source;
    for (int v = 0; v < m->n_nodes; v++)
        w[v] = A * exp(-hypot(m->xy[2 * v] - s[0], m->xy[2 * v + 1] - s[1]) / ell);
}

static void test_curvature_vjp(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    const int N = m->n_nodes;
    double *x = malloc(sizeof(double) * 3 * N);
    bumped_sheet(m, x);
    check_curvature_vjp("bumped sheet 11 x 4", m, x, 11);

    /* A buckled sheet: the minimiser's shape for a growth field near the source. */
    double *w = malloc(sizeof(double) * N);
    source_field(m, 2.0, 5.0, w);
    vm_shape_params p = vm_shape_params_default();
    vm_shape *s = NULL;
    vm_error err;
    vm_shape_report r;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK && vm_shape_set_fluid(s, w, &err) == VM_OK &&
              vm_shape_relax(s, &r, &err) == VM_OK,
          "buckled sheet: %s", err.message);
    double zr = 0;
    for (int v = 0; v < N; v++)
        zr = fmax(zr, fabs(vm_shape_positions(s)[3 * v + 2]));
    CHECK(zr > 0.1, "the sheet did not buckle (|z| <= %g)", zr);
    check_curvature_vjp("buckled sheet 11 x 4", m, vm_shape_positions(s), 12);

    /* Seeds on boundary nodes only: K is 0 there whatever x is, so dJ/dx = 0. */
    const vm_surface surf = vm_surface_from_mesh(m);
    double *c = calloc(N, sizeof(double)), *g = malloc(sizeof(double) * 3 * N);
    for (int v = 0; v < N; v++)
        c[v] = m->boundary[v] ? 1.0 + v : 0.0;
    CHECK(vm_gaussian_curvature_vjp(&surf, x, c, g, &err) == VM_OK, "%s", err.message);
    double gmax = 0;
    for (int i = 0; i < 3 * N; i++)
        gmax = fmax(gmax, fabs(g[i]));
    CHECK(gmax == 0.0, "boundary seeds gave |dJ/dx| %g", gmax);

    /* Bad input. */
    CHECK(vm_gaussian_curvature_vjp(NULL, x, c, g, &err) == VM_ERR_INVALID, "NULL surface");
    CHECK(vm_gaussian_curvature_vjp(&surf, x, NULL, g, &err) == VM_ERR_INVALID, "NULL dJ/dK");
    int v_in = -1;
    for (int v = 0; v < N && v_in < 0; v++)
        if (!m->boundary[v])
            v_in = v;
    for (int v = 0; v < N; v++)
        c[v] = v == v_in;
    c[v_in] = NAN;
    CHECK(vm_gaussian_curvature_vjp(&surf, x, c, g, &err) == VM_ERR_NUMERIC, "NaN seed");
    c[v_in] = 1.0;
    /* Collapse a face at v_in: move one neighbour onto v_in. */
    const int *f = m->faces + 3 * m->node_faces[m->node_face_ptr[v_in]];
    const int nb = f[0] != v_in ? f[0] : f[1];
    memcpy(x + 3 * nb, x + 3 * v_in, sizeof(double) * 3);
    CHECK(vm_gaussian_curvature_vjp(&surf, x, c, g, &err) == VM_ERR_NUMERIC,
          "a zero-area face: no error");

    vm_shape_destroy(s);
    free(x);
    free(w);
    free(c);
    free(g);
    vm_mesh_destroy(m);
}

/* ---------- the equilibrium's adjoint ---------- */

/* J(rest) = c . K(x*(rest)), x* re-solved from x0 to gtol 1e-11 in a fresh Newton
 * workspace, then polished by up to 3 more Newton steps to the rounding floor of the
 * gradient. Why: the difference quotient's noise is a . g_left / h (a the adjoint, |a| up to
 * ~1e2 here), which at |g| ~ 1e-11 and h = 1e-5 reaches 1e-3 relative; and a workspace that
 * has solved before starts its shift from the last solve's, which leaves Newton converging
 * only linearly along the softest bending modes (measured: |g| halving per step at 1e-12).
 * A fresh workspace starts at the floor shift (exact Newton). *g_worst collects the largest
 * |g|_inf left. */
static double g_worst;

static double solved_objective(const vm_mesh *m, const double *x0, const double *rest,
                               const double *c, double *K, int *ok)
{
    vm_error err;
    vm_shape_report r;
    vm_shape_params p = vm_shape_params_default();
    p.gtol = 1e-11;
    vm_shape *s = NULL;
    const vm_surface surf = vm_surface_from_mesh(m);
    if (vm_shape_create(m, &p, &s, &err) != VM_OK || vm_shape_set_positions(s, x0, &err) != VM_OK ||
        vm_shape_set_rest(s, rest, &err) != VM_OK || vm_shape_relax(s, &r, &err) != VM_OK ||
        !r.converged) {
        fprintf(stderr, "re-solve: %s\n", err.message);
        vm_shape_destroy(s);
        *ok = 0;
        return NAN;
    }
    for (int k = 0; k < 3 && r.grad_inf > 1e-14; k++) {
        const vm_status q = vm_shape_iterate(s, &err);
        vm_shape_get_report(s, &r);
        if (q != VM_OK)
            break;
    }
    g_worst = fmax(g_worst, r.grad_inf);
    const double J = curvature_objective(&surf, vm_shape_positions(s), c, K);
    vm_shape_destroy(s);
    return J;
}

/* The whole map rest -> x* -> J = c . K(x*) at the shape's current (converged) state: the
 * adjoint gradient against central differences of re-solved shapes, along random
 * directions and single edges. The shape is left at its state on entry. */
static void check_adjoint(const char *label, vm_shape *s, const vm_mesh *m, uint64_t seed,
                          double h, int n_dirs, int n_edges)
{
    const int N = m->n_nodes, n = 3 * N, E = m->n_edges;
    const vm_surface surf = vm_surface_from_mesh(m);
    double *x0 = malloc(sizeof(double) * n), *rest0 = malloc(sizeof(double) * E);
    double *c = malloc(sizeof(double) * N), *K = malloc(sizeof(double) * N);
    double *gx = malloc(sizeof(double) * n), *gr = malloc(sizeof(double) * E);
    double *rp = malloc(sizeof(double) * E), *dir = malloc(sizeof(double) * E);
    memcpy(x0, vm_shape_positions(s), sizeof(double) * n);
    memcpy(rest0, vm_shape_rest(s), sizeof(double) * E);
    uint64_t st = seed;
    random_weights(m, &st, c);
    vm_error err;
    CHECK(vm_gaussian_curvature_vjp(&surf, x0, c, gx, &err) == VM_OK, "%s: %s", label,
          err.message);
    vm_status sa = vm_shape_adjoint(s, gx, gr, &err);
    CHECK(sa == VM_OK, "%s: adjoint: %s", label, err.message);
    vm_shape_adjoint_report ar;
    vm_shape_adjoint_get_report(s, &ar);
    CHECK(ar.residual <= 1e-10, "%s: adjoint residual %.3g", label, ar.residual);
    CHECK(ar.rigid_removed <= 1e-10, "%s: dJ/dx had a rigid part %.3g", label,
          ar.rigid_removed);
    /* A factorisation here, or the one of the solve's stability test at this very state
     * (params.escape), reused. */
    vm_shape_report sr;
    vm_shape_get_report(s, &sr);
    CHECK(ar.n_factorizations >= 1 || sr.stability_factorizations >= 1, "%s: no factorisation",
          label);
    const double gnorm = sqrt(dotn(gr, gr, E));
    CHECK(gnorm > 0, "%s: zero gradient", label);

    /* A second call at the same state reuses the factor and gives the same numbers. */
    double *gr2 = malloc(sizeof(double) * E);
    CHECK(vm_shape_adjoint(s, gx, gr2, &err) == VM_OK, "%s: second call: %s", label,
          err.message);
    vm_shape_adjoint_report ar2;
    vm_shape_adjoint_get_report(s, &ar2);
    CHECK(ar2.n_factorizations == 0, "%s: second call refactored", label);
    CHECK(memcmp(gr, gr2, sizeof(double) * E) == 0, "%s: second call differs", label);
    free(gr2);

    int ok = 1;
    double worst = 0;
    g_worst = 0;
    for (int k = 0; k < n_dirs && ok; k++) {
        for (int e = 0; e < E; e++)
            dir[e] = urand(&st);
        for (int e = 0; e < E; e++)
            rp[e] = rest0[e] + h * dir[e];
        const double Jp = solved_objective(m, x0, rp, c, K, &ok);
        for (int e = 0; e < E; e++)
            rp[e] = rest0[e] - h * dir[e];
        const double Jm = solved_objective(m, x0, rp, c, K, &ok);
        const double fd = (Jp - Jm) / (2 * h), an = dotn(gr, dir, E);
        worst = fmax(worst, fabs(fd - an) / fabs(an));
        CHECK(ok && fabs(fd - an) <= 1e-6 * fabs(an),
              "%s: direction %d: fd %.12g, adjoint %.12g, rel %.3g", label, k, fd, an,
              fabs(fd - an) / fabs(an));
    }
    /* Single edges: the most sensitive one, then random ones. */
    int emax = 0;
    for (int e = 0; e < E; e++)
        if (fabs(gr[e]) > fabs(gr[emax]))
            emax = e;
    double worst_edge = 0;
    for (int k = 0; k < n_edges && ok; k++) {
        const int e = k == 0 ? emax : (int)((urand(&st) + 1) / 2 * E) % E;
        memcpy(rp, rest0, sizeof(double) * E);
        rp[e] = rest0[e] + h;
        const double Jp = solved_objective(m, x0, rp, c, K, &ok);
        rp[e] = rest0[e] - h;
        const double Jm = solved_objective(m, x0, rp, c, K, &ok);
        const double fd = (Jp - Jm) / (2 * h);
        const double rel = fabs(fd - gr[e]) / fabs(gr[e]);
        worst_edge = fmax(worst_edge, rel);
        CHECK(ok && rel <= 1e-6, "%s: edge %d: fd %.12g, adjoint %.12g, rel %.3g", label, e,
              fd, gr[e], rel);
    }
    printf("  adjoint, %s: %d CG its, %d refinements, residual %.2e, shift %.2e, |g| %.2e; "
           "worst relative FD error: directions %.2e, edges %.2e (step %g, re-solves to |g| <= "
           "%.1e)\n",
           label, ar.cg_iterations, ar.refinements, ar.residual, ar.shift, ar.grad_inf, worst,
           worst_edge, h, g_worst);
    /* Back to the state on entry. */
    vm_shape_set_positions(s, x0, NULL);
    vm_shape_set_rest(s, rest0, NULL);
    free(x0);
    free(rest0);
    free(c);
    free(K);
    free(gx);
    free(gr);
    free(rp);
    free(dir);
}

static void test_adjoint_small(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    const int N = m->n_nodes;
    double *w = malloc(sizeof(double) * N);
    source_field(m, 2.0, 5.0, w);
    vm_shape_params p = vm_shape_params_default();
    p.gtol = 1e-11;
    vm_shape *s = NULL;
    vm_error err;
    vm_shape_report r;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK && vm_shape_set_fluid(s, w, &err) == VM_OK &&
              vm_shape_relax(s, &r, &err) == VM_OK,
          "small: %s", err.message);
    check_adjoint("buckled 11 x 4", s, m, 21, 1e-5, 4, 4);

    /* The same with L-BFGS as the workspace's minimiser: no Newton factor to copy. The
     * adjoint's own analysis must give the same gradient to the solve's accuracy. */
    vm_shape_params pl = p;
    pl.minimizer = VM_MIN_LBFGS;
    pl.gtol = 1e-8;
    vm_shape *sl = NULL;
    CHECK(vm_shape_create(m, &pl, &sl, &err) == VM_OK, "%s", err.message);
    CHECK(vm_shape_set_positions(sl, vm_shape_positions(s), &err) == VM_OK &&
              vm_shape_set_rest(sl, vm_shape_rest(s), &err) == VM_OK,
          "%s", err.message);
    const vm_surface surf = vm_surface_from_mesh(m);
    double *c = malloc(sizeof(double) * N), *gx = malloc(sizeof(double) * 3 * N);
    double *g1 = malloc(sizeof(double) * m->n_edges), *g2 = malloc(sizeof(double) * m->n_edges);
    uint64_t st = 5;
    random_weights(m, &st, c);
    vm_gaussian_curvature_vjp(&surf, vm_shape_positions(s), c, gx, NULL);
    CHECK(vm_shape_adjoint(s, gx, g1, &err) == VM_OK, "%s", err.message);
    CHECK(vm_shape_adjoint(sl, gx, g2, &err) == VM_OK, "lbfgs workspace: %s", err.message);
    double d = 0, gn = 0;
    for (int e = 0; e < m->n_edges; e++) {
        d = fmax(d, fabs(g1[e] - g2[e]));
        gn = fmax(gn, fabs(g1[e]));
    }
    CHECK(d <= 1e-9 * gn, "newton and lbfgs workspaces: |diff| %g of %g", d, gn);

    /* A rigid part of dJ/dx is projected away: adding a translation and a rotation to the
     * seed changes nothing but rounding. */
    const double *x = vm_shape_positions(s);
    for (int v = 0; v < N; v++) {
        gx[3 * v] += 0.3;
        gx[3 * v + 1] += -0.2 * x[3 * v + 2];
        gx[3 * v + 2] += 0.2 * x[3 * v + 1];
    }
    CHECK(vm_shape_adjoint(s, gx, g2, &err) == VM_OK, "%s", err.message);
    vm_shape_adjoint_report ar;
    vm_shape_adjoint_get_report(s, &ar);
    CHECK(ar.rigid_removed > 0.1, "the rigid part was not seen (%g)", ar.rigid_removed);
    d = 0;
    for (int e = 0; e < m->n_edges; e++)
        d = fmax(d, fabs(g1[e] - g2[e]));
    CHECK(d <= 1e-9 * gn, "rigid seed changed the gradient by %g of %g", d, gn);

    /* vm_rest_lengths_vjp is the transpose of w -> rest (linear): <dJ/dw, dw> = <dJ/drest,
     * drest> for drest = rest(w + dw) - rest(w). */
    double *dw = malloc(sizeof(double) * N), *r0 = malloc(sizeof(double) * m->n_edges);
    double *r1 = malloc(sizeof(double) * m->n_edges), *gw = malloc(sizeof(double) * N);
    for (int v = 0; v < N; v++)
        dw[v] = urand(&st);
    const double mm = 0.7;
    vm_rest_lengths(m, w, 1.0, mm, r0, NULL);
    for (int v = 0; v < N; v++)
        dw[v] += w[v];
    vm_rest_lengths(m, dw, 1.0, mm, r1, NULL);
    for (int v = 0; v < N; v++)
        dw[v] -= w[v];
    vm_rest_lengths_vjp(m, mm, g1, gw);
    double lhs = dotn(gw, dw, N), rhs = 0;
    for (int e = 0; e < m->n_edges; e++)
        rhs += g1[e] * (r1[e] - r0[e]);
    CHECK_NEAR(lhs, rhs, 1e-12 * (fabs(lhs) + fabs(rhs)));

    /* Refusals: positions that are not an equilibrium of the rest lengths, NULL, NaN. */
    double *rr = malloc(sizeof(double) * m->n_edges);
    memcpy(rr, vm_shape_rest(s), sizeof(double) * m->n_edges);
    rr[3] *= 1.01;
    vm_shape_set_rest(s, rr, NULL);
    CHECK(vm_shape_adjoint(s, gx, g2, &err) == VM_ERR_INVALID, "off equilibrium: accepted");
    CHECK(strstr(err.message, "relax") != NULL, "message: %s", err.message);
    CHECK(vm_shape_adjoint(s, NULL, g2, &err) == VM_ERR_INVALID, "NULL dJ/dx");
    gx[5] = NAN;
    CHECK(vm_shape_adjoint(s, gx, g2, &err) == VM_ERR_NUMERIC, "NaN dJ/dx");

    vm_shape_destroy(s);
    vm_shape_destroy(sl);
    free(w);
    free(c);
    free(gx);
    free(g1);
    free(g2);
    free(dw);
    free(r0);
    free(r1);
    free(gw);
    free(rr);
    vm_mesh_destroy(m);
}

/* The eigenvalues of the Hessian at the shape's state, ascending (dense: small meshes). */
static void hessian_spectrum(const vm_mesh *m, const vm_shape *s, const vm_shape_params *p,
                             double *ev_out)
{
    const int n = 3 * m->n_nodes;
    vm_hessian *H = NULL;
    vm_hessian_create(m, &H, NULL);
    const vm_energy_model em = vm_energy_model_uniform(m, vm_shape_rest(s), p->eps, p->kappa);
    vm_energy_model_hessian(&em, vm_shape_positions(s), H, NULL, NULL);
    gsl_matrix *A = gsl_matrix_alloc(n, n);
    gsl_vector *ev = gsl_vector_alloc(n);
    gsl_eigen_symm_workspace *ws = gsl_eigen_symm_alloc(n);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            gsl_matrix_set(A, i, j, vm_hessian_entry(H, i, j));
    gsl_eigen_symm(A, ev, ws);
    gsl_sort_vector(ev);
    for (int i = 0; i < n; i++)
        ev_out[i] = gsl_vector_get(ev, i);
    gsl_eigen_symm_free(ws);
    gsl_vector_free(ev);
    gsl_matrix_free(A);
    vm_hessian_destroy(H);
}

/* Stable and unstable equilibria, told apart by the dense spectrum. Newton alone (no L-BFGS
 * pre-phase), following w = 0.3 t exp(-d / 5) for t = 1..4 on the 11 x 4 sheet, converges
 * at t = 4 to a nearly flat saddle (the sheet has not buckled yet, the flat state has lost
 * stability: one eigenvalue ~ -8e-4 besides the six rigid zeros); the adjoint must refuse it
 * (and accept t = 1..3, whose Hessians are positive semidefinite). The cold solve at
 * w = 2 exp(-d / 5) buckles to a stable shape, which the adjoint accepts. */
static void test_adjoint_stability(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    const int N = m->n_nodes, n = 3 * N;
    double *w = malloc(sizeof(double) * N), *ev = malloc(sizeof(double) * n);
    double *gx = malloc(sizeof(double) * n), *gr = malloc(sizeof(double) * m->n_edges);
    double *c = malloc(sizeof(double) * N);
    uint64_t seed = 3;
    random_weights(m, &seed, c);
    const vm_surface surf = vm_surface_from_mesh(m);
    vm_shape_params p = vm_shape_params_default();
    p.pre_gtol = 0; /* Newton alone: the L-BFGS pre-phase would leave the saddle (the point) */
    p.escape = 0;   /* and so would the saddle escape (test_escape) */
    vm_shape *s = NULL;
    vm_error err;
    vm_shape_create(m, &p, &s, NULL);
    for (int t = 1; t <= 4; t++) {
        source_field(m, 0.3 * t, 5.0, w);
        vm_shape_report r;
        vm_shape_set_fluid(s, w, NULL);
        CHECK(vm_shape_relax(s, &r, &err) == VM_OK, "t = %d: %s", t, err.message);
        hessian_spectrum(m, s, &p, ev);
        vm_gaussian_curvature_vjp(&surf, vm_shape_positions(s), c, gx, NULL);
        const vm_status st = vm_shape_adjoint(s, gx, gr, &err);
        if (t < 4) {
            CHECK(ev[0] > -1e-9 && ev[6] > 1e-4, "t = %d: spectrum %g, %g", t, ev[0], ev[6]);
            CHECK(st == VM_OK, "t = %d: stable shape refused: %s", t, err.message);
        } else {
            CHECK(ev[0] < -1e-4 && ev[1] > -1e-9, "t = 4: not the saddle: spectrum %g, %g",
                  ev[0], ev[1]);
            CHECK(st == VM_ERR_NUMERIC, "t = 4: saddle (eigenvalue %g) accepted", ev[0]);
            CHECK(strstr(err.message, "stable") != NULL, "message: %s", err.message);
        }
    }
    vm_shape_destroy(s);
    s = NULL;
    source_field(m, 2.0, 5.0, w);
    vm_shape_create(m, &p, &s, NULL);
    vm_shape_set_fluid(s, w, NULL);
    CHECK(vm_shape_relax(s, NULL, &err) == VM_OK, "%s", err.message);
    hessian_spectrum(m, s, &p, ev);
    CHECK(ev[0] > -1e-9 && ev[6] > 1e-4, "buckled: spectrum %g, %g", ev[0], ev[6]);
    vm_gaussian_curvature_vjp(&surf, vm_shape_positions(s), c, gx, NULL);
    CHECK(vm_shape_adjoint(s, gx, gr, &err) == VM_OK, "buckled: %s", err.message);
    vm_shape_destroy(s);
    free(w);
    free(ev);
    free(gx);
    free(gr);
    free(c);
    vm_mesh_destroy(m);
}

static double max_abs_z(const vm_mesh *m, const double *x)
{
    double z = 0;
    for (int v = 0; v < m->n_nodes; v++)
        z = fmax(z, fabs(x[3 * v + 2]));
    return z;
}

/* The saddle escape (vm_shape_params.escape). Two constructions on the 11 x 4 sheet where
 * Newton alone converges to a flat saddle: (a) an exactly flat start (perturbation 0) under
 * the compressive growth w = 1.2 exp(-d / 5), where z = 0 is invariant under Newton's steps;
 * (b) the path w = 0.3 t exp(-d / 5), t = 1..4, of test_adjoint_stability, whose t = 4 shape
 * is a nearly flat saddle. With the escape each returns a buckled shape of lower energy
 * whose Hessian is positive semidefinite (dense spectrum: nothing below -1e-9, the seventh
 * eigenvalue above 1e-4), reports the escape, and the adjoint accepts it, reusing the
 * stability test's factor. The stable shapes of t = 1..3 are bit-identical with and without
 * the escape (the test changes nothing there). Also the lowest mode alone at the saddle: the
 * eigenvalue inverse iteration gives equals the dense spectrum's lowest off the rigid
 * motions. */
static void test_escape(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    const int N = m->n_nodes, n = 3 * N;
    double *w = malloc(sizeof(double) * N), *ev = malloc(sizeof(double) * n);
    double *gx = malloc(sizeof(double) * n), *gr = malloc(sizeof(double) * m->n_edges);
    double *c = malloc(sizeof(double) * N);
    uint64_t seed = 3;
    random_weights(m, &seed, c);
    const vm_surface surf = vm_surface_from_mesh(m);
    vm_error err;
    for (int cs = 0; cs < 2; cs++) {
        vm_shape_params p = vm_shape_params_default();
        p.pre_gtol = 0;
        if (cs == 0)
            p.perturbation = 0;
        vm_shape *off = NULL, *on = NULL;
        p.escape = 0;
        vm_shape_create(m, &p, &off, NULL);
        p.escape = 1;
        vm_shape_create(m, &p, &on, NULL);
        const int t0 = cs == 0 ? 4 : 1;
        for (int t = t0; t <= 4; t++) {
            if (cs == 0)
                source_field(m, 1.2, 5.0, w);
            else
                source_field(m, 0.3 * t, 5.0, w);
            vm_shape_report r0, r1;
            vm_shape_set_fluid(off, w, NULL);
            vm_shape_set_fluid(on, w, NULL);
            CHECK(vm_shape_relax(off, &r0, &err) == VM_OK, "case %d t = %d: %s", cs, t,
                  err.message);
            CHECK(vm_shape_relax(on, &r1, &err) == VM_OK, "case %d t = %d: %s", cs, t,
                  err.message);
            CHECK(r1.converged, "case %d t = %d: escape solve not converged", cs, t);
            /* The stability test runs whatever escape says. */
            CHECK(r0.stable == (t < 4) && r0.unstable == (t == 4) && r1.stable == 1 &&
                      !r1.unstable,
                  "case %d t = %d: stable %d (escape off), %d (on)", cs, t, r0.stable,
                  r1.stable);
            if (t < 4) {
                CHECK(r1.escapes == 0 && !r1.unstable, "case %d t = %d: %d escapes", cs, t,
                      r1.escapes);
                CHECK(memcmp(vm_shape_positions(off), vm_shape_positions(on),
                             sizeof(double) * n) == 0,
                      "case %d t = %d: a stable shape changed with the escape on", cs, t);
                continue;
            }
            /* Without the escape: the saddle. */
            hessian_spectrum(m, off, &p, ev);
            const double z0 = max_abs_z(m, vm_shape_positions(off));
            CHECK(ev[0] < -1e-4, "case %d: Newton alone did not stop at a saddle (lowest "
                                 "eigenvalue %g, max |z| %g)",
                  cs, ev[0], z0);
            /* The escape-off solve reports the saddle's eigenvalue (inverse iteration to
             * the test's 1e-3). */
            CHECK(r0.lowest_eigenvalue < 0 &&
                      fabs(r0.lowest_eigenvalue - ev[0]) <= 1e-2 * fabs(ev[0]),
                  "case %d: reported lowest eigenvalue %.6g, dense spectrum %.6g", cs,
                  r0.lowest_eigenvalue, ev[0]);
            vm_shape_mode_report mr;
            CHECK(vm_shape_lowest_mode(off, 500, 1e-8, 0, NULL, &mr, &err) == VM_OK, "%s",
                  err.message);
            CHECK(!mr.stable && !mr.definite &&
                      fabs(mr.lambda - ev[0]) <= 1e-6 * fabs(ev[0]),
                  "case %d: lowest mode %.10g (stable %d), dense spectrum %.10g", cs,
                  mr.lambda, mr.stable, ev[0]);
            printf("escape case %d: saddle E = %.10g, max |z| = %.3g, lowest eigenvalue %.4g "
                   "(inverse iteration %.10g in %d iterations)\n",
                   cs, r0.energy, z0, ev[0], mr.lambda, mr.iterations);
            /* With it: a buckled minimum below the saddle. */
            hessian_spectrum(m, on, &p, ev);
            const double z1 = max_abs_z(m, vm_shape_positions(on));
            printf("escape case %d: escaped %d time(s), E = %.10g, max |z| = %.3g, spectrum "
                   "%.3g .. %.3g, seventh %.3g; %d Newton iterations, %d + %d "
                   "factorisations\n",
                   cs, r1.escapes, r1.energy, z1, ev[0], ev[5], ev[6], r1.iterations,
                   r1.n_factorizations, r1.stability_factorizations);
            CHECK(r1.escapes >= 1 && !r1.unstable, "case %d: escapes %d, unstable %d", cs,
                  r1.escapes, r1.unstable);
            CHECK(r1.energy < r0.energy - 1e-6 * fabs(r0.energy),
                  "case %d: energy %.12g not below the saddle's %.12g", cs, r1.energy,
                  r0.energy);
            CHECK(ev[0] > -1e-9 && ev[6] > 1e-4, "case %d: escaped shape's spectrum %g, %g",
                  cs, ev[0], ev[6]);
            CHECK(z1 > 10 * z0 + 1e-2, "case %d: not buckled (max |z| %g, saddle %g)", cs, z1,
                  z0);
            vm_gaussian_curvature_vjp(&surf, vm_shape_positions(on), c, gx, NULL);
            CHECK(vm_shape_adjoint(on, gx, gr, &err) == VM_OK, "case %d: adjoint: %s", cs,
                  err.message);
            vm_shape_adjoint_report ar;
            vm_shape_adjoint_get_report(on, &ar);
            CHECK(ar.n_factorizations == 0,
                  "case %d: the adjoint refactored (%d) instead of reusing the test's factor",
                  cs, ar.n_factorizations);
        }
        vm_shape_destroy(off);
        vm_shape_destroy(on);
    }
    vm_shape_params bad = vm_shape_params_default();
    bad.escape = 2;
    vm_shape *s = NULL;
    CHECK(vm_shape_create(m, &bad, &s, &err) == VM_ERR_INVALID && strstr(err.message, "escape"),
          "escape = 2 accepted");
    free(w);
    free(ev);
    free(gx);
    free(gr);
    free(c);
    vm_mesh_destroy(m);
}

/* An adjoint call between two solves leaves the minimiser's path bit-identical: two
 * workspaces follow the same growth, one calls vm_shape_adjoint after each solve. */
static void test_minimiser_untouched(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    const int N = m->n_nodes;
    double *w = malloc(sizeof(double) * N), *gx = malloc(sizeof(double) * 3 * N);
    double *gr = malloc(sizeof(double) * m->n_edges), *c = malloc(sizeof(double) * N);
    uint64_t seed = 9;
    random_weights(m, &seed, c);
    const vm_surface surf = vm_surface_from_mesh(m);
    vm_shape_params p = vm_shape_params_default();
    vm_shape *a = NULL, *b = NULL;
    vm_shape_create(m, &p, &a, NULL);
    vm_shape_create(m, &p, &b, NULL);
    int same = 1, factored = 0;
    for (int t = 1; t <= 4; t++) {
        source_field(m, 0.5 * t, 5.0, w);
        vm_shape_report ra, rb;
        vm_shape_set_fluid(a, w, NULL);
        vm_shape_set_fluid(b, w, NULL);
        vm_shape_relax(a, &ra, NULL);
        vm_shape_relax(b, &rb, NULL);
        same &= memcmp(vm_shape_positions(a), vm_shape_positions(b), sizeof(double) * 3 * N) == 0;
        same &= ra.iterations == rb.iterations && ra.n_factorizations == rb.n_factorizations;
        vm_gaussian_curvature_vjp(&surf, vm_shape_positions(b), c, gx, NULL);
        /* Stable or not (then it fails after its factorisations), the call must not
         * matter to the next solve. */
        vm_shape_adjoint(b, gx, gr, NULL);
        vm_shape_adjoint_report ar;
        vm_shape_adjoint_get_report(b, &ar);
        /* The stability test of every converged solve factors in the adjoint's workspace
         * and leaves a stable factor for the adjoint: between them, at least one per time. */
        factored += ar.n_factorizations + rb.stability_factorizations;
    }
    CHECK(same, "an adjoint call changed the next solve");
    CHECK(factored >= 4, "only %d adjoint and stability-test factorisations", factored);
    vm_shape_destroy(a);
    vm_shape_destroy(b);
    free(w);
    free(gx);
    free(gr);
    free(c);
    vm_mesh_destroy(m);
}

/* The default mesh at a buckled shape on the run's path: the fork_c flow (designs/fork_c.ini:
 * spine, rows 0, +-8, +-16, R0 0.2, ratio 1000; flow defaults), a shape at every integer
 * time t = 0..T from the seeded flat start, as `veinmorph run` does, at gtol 1e-11. */
static void test_adjoint_default(int T)
{
    vm_mesh *m = NULL;
    vm_mesh_create(37, 16, &m, NULL);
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
    vm_design *d = NULL;
    vm_flow *flow = NULL;
    vm_error err;
    CHECK(vm_design_build(m, &dp, &d, &err) == VM_OK, "%s", err.message);
    const vm_flow_params fp = vm_flow_params_default();
    CHECK(vm_flow_create(m, d->resistance, &fp, &flow, &err) == VM_OK, "%s", err.message);
    vm_shape_params p = vm_shape_params_default();
    p.gtol = 1e-11;
    vm_shape *s = NULL;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
    int ok = 1;
    for (int t = 0; t <= T && ok; t++) {
        vm_shape_report r;
        ok = vm_flow_advance(flow, t, &err) == VM_OK &&
             vm_shape_set_fluid(s, vm_flow_relative_fluid(flow), &err) == VM_OK &&
             vm_shape_relax(s, &r, &err) == VM_OK && r.converged;
    }
    CHECK(ok, "fork_c path: %s", err.message);
    double zr = 0;
    for (int v = 0; v < m->n_nodes; v++)
        zr = fmax(zr, fabs(vm_shape_positions(s)[3 * v + 2]));
    CHECK(zr > 0.1, "fork_c at t = %d: not buckled (|z| <= %g)", T, zr);
    if (ok) {
        char label[64];
        snprintf(label, sizeof label, "fork_c 37 x 16, t = %d", T);
        check_adjoint(label, s, m, 31, 1e-5, 3, 3);
    }
    vm_shape_destroy(s);
    vm_flow_destroy(flow);
    vm_design_destroy(d);
    vm_mesh_destroy(m);
}

/* The escape with the other minimiser and with contact, on case (b) of test_escape (the
 * growth path whose t = 4 shape is a nearly flat saddle for Newton alone): with
 * minimizer = lbfgs (supported: the test is inverse iteration in the adjoint's workspace,
 * the escape's new solves L-BFGS's) and with contact = barrier (the mode's step is cut by the
 * collision check, the barrier's Hessian is in the test), the t = 4 shape is a stable
 * converged state below the saddle's energy, and with contact it does not pass through
 * itself and keeps every pair apart. */
static void test_escape_variants(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    const int N = m->n_nodes;
    double *w = malloc(sizeof(double) * N);
    vm_error err;
    double E_saddle = NAN;
    for (int variant = 0; variant < 3; variant++) {
        vm_shape_params p = vm_shape_params_default();
        p.pre_gtol = 0;
        p.escape = variant > 0;
        if (variant == 1)
            p.minimizer = VM_MIN_LBFGS;
        if (variant == 2)
            p.contact = VM_CONTACT_BARRIER;
        vm_shape *s = NULL;
        CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "variant %d: %s", variant,
              err.message);
        if (!s)
            continue;
        vm_shape_report r = {0};
        for (int t = 1; t <= 4; t++) {
            source_field(m, 0.3 * t, 5.0, w);
            vm_shape_set_fluid(s, w, NULL);
            CHECK(vm_shape_relax(s, &r, &err) == VM_OK && r.converged,
                  "variant %d t = %d: %s", variant, t, err.message);
        }
        printf("escape variant %d (%s%s): E = %.10g, stable %d, %d escapes, %d stability "
               "factorisations, lowest eigenvalue %.3g\n",
               variant, vm_minimizer_name(p.minimizer), variant == 2 ? ", contact" : "",
               r.energy, r.stable, r.escapes, r.stability_factorizations, r.lowest_eigenvalue);
        if (variant == 0) {
            CHECK(r.stable == 0 && r.unstable, "the saddle was not flagged");
            E_saddle = r.energy;
        } else {
            CHECK(r.stable == 1 && !r.unstable && r.escapes >= 1,
                  "variant %d: stable %d, escapes %d", variant, r.stable, r.escapes);
            CHECK(r.energy < E_saddle - 1e-6 * fabs(E_saddle),
                  "variant %d: energy %.12g not below the saddle's %.12g", variant, r.energy,
                  E_saddle);
        }
        if (variant == 2) {
            vm_selfcheck_report sr;
            CHECK(vm_self_intersections(m, vm_shape_positions(s), &sr, &err) == VM_OK &&
                      sr.crossings == 0 && sr.min_gap > 0,
                  "contact escape: %d crossings, gap %g", sr.crossings, sr.min_gap);
            CHECK(r.contact_distance > 0, "contact distance %g", r.contact_distance);
        }
        vm_shape_destroy(s);
    }
    free(w);
    vm_mesh_destroy(m);
}

/* The escape's step with contact is bounded (vm_shape_escape_start): a 25 x 5 sheet rolled
 * into a spiral of radius 3 about the y axis, over a turn and a quarter, so the outer turn
 * lies 0.3 outside the inner one (less the chords' sag, 0.04); a step that moves the inner
 * turn 0.45 outwards carries it through the outer turn: edges cross triangles on the way
 * (from 0.6 of the step), though not at its end. The start is cut by the collision
 * check to a tau in (0, 1) before the first crossing, where no element crosses another and
 * the barrier is finite; without contact the whole step is taken. */
static void test_escape_contact_bound(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(25, 2, &m, NULL);
    const int N = m->n_nodes, n = 3 * N;
    double *x0 = malloc(sizeof(double) * n), *step = malloc(sizeof(double) * n);
    double *x = malloc(sizeof(double) * n);
    double xmin = INFINITY, xmax = -INFINITY;
    for (int v = 0; v < N; v++) {
        xmin = fmin(xmin, m->xy[2 * v]);
        xmax = fmax(xmax, m->xy[2 * v]);
    }
    const double r0 = 3.0, d = 0.3, two_pi = 6.283185307179586, th_max = (xmax - xmin) / r0;
    CHECK(th_max > two_pi + 1.0 / r0, "the sheet (%g long) does not overlap itself", xmax - xmin);
    int inner = 0;
    for (int v = 0; v < N; v++) {
        const double th = (m->xy[2 * v] - xmin) / r0, r = r0 + d * th / two_pi;
        x0[3 * v] = r * sin(th);
        x0[3 * v + 1] = m->xy[2 * v + 1];
        x0[3 * v + 2] = r * cos(th);
        const int in = th < th_max - two_pi; /* covered by the outer turn */
        inner += in;
        step[3 * v] = in ? 0.45 * sin(th) : 0.0;
        step[3 * v + 1] = 0.0;
        step[3 * v + 2] = in ? 0.45 * cos(th) : 0.0;
    }
    vm_error err;
    vm_selfcheck_report sr;
    CHECK(vm_self_intersections(m, x0, &sr, &err) == VM_OK && sr.crossings == 0,
          "the spiral itself crosses (%d)", sr.crossings);
    /* The whole step carries the covered patch rigidly outside the outer turn: its end has
     * no crossing, but the straight path to it passes through the sheet. */
    double f_cross = NAN;
    for (int k = 1; k <= 100 && isnan(f_cross); k++) {
        for (int i = 0; i < n; i++)
            x[i] = x0[i] + 0.01 * k * step[i];
        if (vm_self_intersections(m, x, &sr, &err) == VM_OK && sr.crossings > 0)
            f_cross = 0.01 * k;
    }
    CHECK(f_cross > 0 && f_cross < 1, "the straight step does not pass through the sheet");
    for (int i = 0; i < n; i++)
        x[i] = x0[i] + step[i];
    CHECK(vm_self_intersections(m, x, &sr, &err) == VM_OK, "%s", err.message);
    const int through = sr.crossings;
    for (int contact = 0; contact < 2; contact++) {
        vm_shape_params p = vm_shape_params_default();
        p.contact = contact ? VM_CONTACT_BARRIER : VM_CONTACT_NONE;
        vm_shape *s = NULL;
        CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "%s", err.message);
        if (!s)
            continue;
        double tau = -1;
        CHECK(vm_shape_escape_start(s, x0, step, x, &tau, &err) == VM_OK, "%s", err.message);
        CHECK(vm_self_intersections(m, x, &sr, &err) == VM_OK, "%s", err.message);
        printf("escape start on the spiral (%d inner nodes), contact %d: tau = %.4g, "
               "%d crossings (the whole step: %d; its path first crosses at %.2g of it)\n",
               inner, contact, tau, sr.crossings, through, f_cross);
        if (!contact) {
            CHECK(tau == 1.0 && sr.crossings == through, "without contact tau = %g", tau);
        } else {
            CHECK(tau > 0 && tau < f_cross && sr.crossings == 0,
                  "with contact: tau = %g, %d crossings", tau, sr.crossings);
            vm_energy_parts e;
            CHECK(vm_shape_energy(s, x, &e, NULL, NULL, &err) == VM_OK && isfinite(e.contact) &&
                      e.contact > 0,
                  "the barrier at the cut start: %s", err.message);
            double dist = 0;
            CHECK(vm_contact_min_distance(s->contact, x, &dist, &err) == VM_OK && dist > 0,
                  "closest pair %g", dist);
        }
        vm_shape_destroy(s);
    }
    free(x0);
    free(step);
    free(x);
    vm_mesh_destroy(m);
}

/* The stability test's shortcut (vm_newton_known_stable: no factorisation when Newton's last
 * positive definite factorisation H_f + mu_f I bounds every eigenvalue of H from below by
 * -(mu_f + |H - H_f|_inf) >= -1e-9) against the full test (vm_shape_lowest_mode) on the states
 * of test_escape's case (b), t = 1..4. With reuse_factor = 0 (a factorisation every step),
 * gtol = 1e-12 and two more Newton steps at the floor shift after the solve, the last
 * factorisation is of the converged shape, so the shortcut applies on the stable states, and
 * there the full test must say stable; at the saddle it must not apply (the full test says
 * unstable). On the default path, every time a report says the shortcut decided, the full
 * test agrees. */
static void test_stability_shortcut(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    const int N = m->n_nodes;
    double *w = malloc(sizeof(double) * N);
    vm_error err;
    const double bound = 1e-9; /* the stability test's, of the modulus max(eps, kappa) = 1 */
    for (int mode = 0; mode < 2; mode++) {
        vm_shape_params p = vm_shape_params_default();
        p.pre_gtol = 0;
        p.escape = 0;
        if (mode == 0) {
            p.reuse_factor = 0;
            p.gtol = 1e-12;
        }
        vm_shape *s = NULL;
        vm_shape_create(m, &p, &s, NULL);
        int fired = 0;
        for (int t = 1; t <= 4; t++) {
            source_field(m, 0.3 * t, 5.0, w);
            vm_shape_set_fluid(s, w, NULL);
            vm_shape_report r;
            CHECK(vm_shape_relax(s, &r, &err) == VM_OK && r.converged, "t = %d: %s", t,
                  err.message);
            int known = r.stability_shortcut;
            if (mode == 0) {
                /* Newton's converged shift is 1e-8 .. 1e-5 here, above the test's 1e-9:
                 * two more steps at the floor shift (the first factorisation at the
                 * converged shape, the second at the next, 1e-12 away). */
                for (int k = 0; k < 2; k++) {
                    s->mu = s->mu_floor;
                    CHECK(vm_shape_iterate(s, &err) == VM_OK, "t = %d: extra step: %s", t,
                          err.message);
                }
                CHECK(vm_newton_known_stable(s, bound, &known, &err) == VM_OK, "%s",
                      err.message);
            }
            vm_shape_mode_report mr;
            CHECK(vm_shape_lowest_mode(s, 500, 1e-8, 0, NULL, &mr, &err) == VM_OK, "%s",
                  err.message);
            const int full_stable = mr.definite || mr.lambda >= -bound;
            printf("shortcut (reuse %d) t = %d: shortcut %s, full test %s (lowest eigenvalue "
                   "%.4g, definite %d)\n",
                   p.reuse_factor, t, known ? "stable" : "undecided",
                   full_stable ? "stable" : "UNSTABLE", mr.lambda, mr.definite);
            CHECK(!known || full_stable, "t = %d: the shortcut called a saddle stable", t);
            CHECK(full_stable == (t < 4), "t = %d: the full test says %d", t, full_stable);
            if (mode == 0 && t < 4)
                CHECK(known, "t = %d: the shortcut did not apply after a step at the "
                             "factored state", t);
            fired += known;
        }
        if (mode == 0)
            CHECK(fired == 3, "the shortcut applied %d times of 3", fired);
        vm_shape_destroy(s);
    }
    free(w);
    vm_mesh_destroy(m);
}

int main(void)
{
    vm_init();
    test_curvature_vjp();
    test_adjoint_small();
    test_adjoint_stability();
    test_minimiser_untouched();
    test_escape();
    test_escape_variants();
    test_escape_contact_bound();
    test_stability_shortcut();
    test_adjoint_default(6);
    return vm_test_summary("adjoint");
}
