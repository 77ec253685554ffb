/* Adjoint sensitivity of the flow (vm_flow_sensitivity): against a closed-form modal
 * reference (dense eigendecomposition, exact time integrals), against central finite
 * differences of the real forward flow (chebyshev and exact) on single edges and random
 * directions, on a small mesh and on the paper's mesh with fork_c; invariants (mirror
 * symmetry, superposition over target times, the scaling identity of L, independence of the
 * forward integrator, the flow's state untouched); and refused input. */
#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"
#include "model/flow_internal.h"
#include "vmtest.h"

#include <gsl/gsl_eigen.h>
#include <gsl/gsl_blas.h>
#include <gsl/gsl_linalg.h>
#include <stdlib.h>
#include <string.h>

/* ---- helpers -------------------------------------------------------------------- */

static unsigned long long rng_state = 88172645463325252ULL;

static double urand(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) * (1.0 / 9007199254740992.0);
}

static double nrand(void)
{
    const double u = urand() + 1e-300, v = urand();
    return sqrt(-2 * log(u)) * cos(6.283185307179586 * v);
}

/* Log-normal resistances around R0 with log-spread sigma. */
static double *lognormal_r(const vm_mesh *m, double R0, double sigma)
{
    double *r = malloc(sizeof(double) * (size_t)m->n_edges);
    for (int e = 0; e < m->n_edges; e++)
        r[e] = R0 * exp(sigma * nrand());
    return r;
}

static double *random_lambda(int n_times, int n)
{
    double *l = malloc(sizeof(double) * (size_t)n_times * (size_t)n);
    for (int k = 0; k < n_times * n; k++)
        l[k] = nrand();
    return l;
}

static vm_flow_params params(vm_integrator integ, vm_initial initial)
{
    vm_flow_params p = vm_flow_params_default();
    p.integrator = integ;
    p.initial = initial;
    return p;
}

/* J = sum_j lambda_j . w(t_j) by the forward flow; NAN on failure. */
static double objective(const vm_mesh *m, const double *r, const vm_flow_params *p,
                        int n_times, const double *times, const double *lambda)
{
    vm_flow *f = NULL;
    vm_error err;
    if (vm_flow_create(m, r, p, &f, &err) != VM_OK) {
        CHECK(0, "create: %s", err.message);
        return NAN;
    }
    double J = 0;
    for (int j = 0; j < n_times; j++) {
        if (vm_flow_advance(f, times[j], &err) != VM_OK) {
            CHECK(0, "advance: %s", err.message);
            vm_flow_destroy(f);
            return NAN;
        }
        const double *w = vm_flow_relative_fluid(f);
        for (int i = 0; i < m->n_nodes; i++)
            J += lambda[(size_t)j * m->n_nodes + i] * w[i];
    }
    vm_flow_destroy(f);
    return J;
}

/* dJ/dg by the adjoint; returns a new array (NULL on failure). */
static double *adjoint(const vm_mesh *m, const double *r, const vm_flow_params *p, int n_times,
                       const double *times, const double *lambda)
{
    vm_flow *f = NULL;
    vm_error err;
    if (vm_flow_create(m, r, p, &f, &err) != VM_OK) {
        CHECK(0, "create: %s", err.message);
        return NULL;
    }
    double *g = malloc(sizeof(double) * (size_t)m->n_edges);
    vm_status s = vm_flow_sensitivity(f, m, n_times, times, lambda, g, &err);
    CHECK(s == VM_OK, "sensitivity: %s", err.message);
    vm_flow_destroy(f);
    if (s) {
        free(g);
        return NULL;
    }
    return g;
}

/* Derivative of J along the relative conductance direction dir (g_e -> g_e (1 + eps dir_e)
 * at eps = 0), i.e. sum_e g_e dir_e dJ/dg_e, by central differences D(h) extrapolated once
 * (Richardson): (4 D(h/2) - D(h)) / 3 has truncation error O(h^4) (~1e-12 at h = 2e-3)
 * and noise ~1.5 delta / h, delta the forward error in J. A plain central difference at
 * h = 1e-4 has ~1e-8 truncation but noise 5 delta / h, which the zero-pressure start (its
 * source spike Rc/Rp = 1000 multiplies the forward's error) makes ~1e-6 of small terms. */
static double central(const vm_mesh *m, const double *r, const vm_flow_params *p, int n_times,
                      const double *times, const double *lambda, const double *dir, double h)
{
    const int ne = m->n_edges;
    double *rp = malloc(sizeof(double) * (size_t)ne), *rm = malloc(sizeof(double) * (size_t)ne);
    for (int e = 0; e < ne; e++) {
        rp[e] = r[e] / (1 + h * dir[e]);
        rm[e] = r[e] / (1 - h * dir[e]);
    }
    const double Jp = objective(m, rp, p, n_times, times, lambda);
    const double Jm = objective(m, rm, p, n_times, times, lambda);
    free(rp);
    free(rm);
    return (Jp - Jm) / (2 * h);
}

static double fd_direction(const vm_mesh *m, const double *r, const vm_flow_params *p,
                           int n_times, const double *times, const double *lambda,
                           const double *dir, double h)
{
    return (4 * central(m, r, p, n_times, times, lambda, dir, h / 2) -
            central(m, r, p, n_times, times, lambda, dir, h)) / 3;
}

/* max(w, x) that keeps a NAN (fmax would drop it, and a NAN must fail a check). */
static double worse(double w, double x)
{
    return isnan(w) || isnan(x) ? NAN : fmax(w, x);
}

static double max_abs(const double *x, int n)
{
    double b = 0;
    for (int i = 0; i < n; i++)
        b = worse(b, fabs(x[i]));
    return b;
}

/* Indices of the k edges with the largest |g_e dJ/dg_e|. */
static void top_edges(const double *grad, const double *r, int ne, int k, int *out)
{
    for (int j = 0; j < k; j++) {
        int best = -1;
        for (int e = 0; e < ne; e++) {
            int taken = 0;
            for (int i = 0; i < j; i++)
                taken |= out[i] == e;
            if (!taken && (best < 0 || fabs(grad[e] / r[e]) > fabs(grad[best] / r[best])))
                best = e;
        }
        out[j] = best;
    }
}

/* FD checks on k single edges (largest sensitivities) and n_dir random directions;
 * returns the worst relative disagreement. */
static double fd_check(const vm_mesh *m, const double *r, const vm_flow_params *p, int n_times,
                       const double *times, const double *lambda, const double *grad, int k,
                       int n_dir, const char *label)
{
    const int ne = m->n_edges;
    const double h = 2e-3; /* relative step on the conductance, see fd_direction */
    double worst = 0;
    double *dir = calloc((size_t)ne, sizeof(double));
    int edges[16];
    top_edges(grad, r, ne, k, edges);
    for (int j = 0; j < k; j++) {
        const int e = edges[j];
        memset(dir, 0, sizeof(double) * (size_t)ne);
        dir[e] = 1;
        const double fd = fd_direction(m, r, p, n_times, times, lambda, dir, h);
        const double an = grad[e] / r[e]; /* g_e dJ/dg_e */
        const double rel = fabs(fd - an) / fabs(an);
        worst = worse(worst, rel);
        CHECK(rel <= 1e-6, "%s edge %d: adjoint %.12e, FD %.12e, rel %.2e", label, e, an, fd,
              rel);
    }
    for (int d = 0; d < n_dir; d++) {
        double an = 0;
        for (int e = 0; e < ne; e++) {
            dir[e] = nrand();
            an += dir[e] * grad[e] / r[e];
        }
        const double fd = fd_direction(m, r, p, n_times, times, lambda, dir, h);
        const double rel = fabs(fd - an) / fabs(an);
        worst = worse(worst, rel);
        CHECK(rel <= 1e-6, "%s direction %d: adjoint %.12e, FD %.12e, rel %.2e", label, d, an,
              fd, rel);
    }
    free(dir);
    return worst;
}

/* Closed-form dJ/dg from the eigendecomposition L = Q diag(l) Q^T: with alpha_i =
 * 1/(1 + Rc l_i), mu_i = l_i alpha_i / C, c = Q^T v(0), d_j = Q^T lambda_j / Pp,
 * dJ/dg_e = -(1/C) sum_j sum_{i,k} beta_ei beta_ek alpha_i c_i alpha_k d_jk phi_ik(t_j),
 * beta_ei = Q_ai - Q_bi, phi_ik(t) = int_0^t e^{-mu_i s - mu_k (t - s)} ds. */
static double *modal_reference(const vm_mesh *m, const double *r, const vm_flow_params *p,
                               int n_times, const double *times, const double *lambda)
{
    const int n = m->n_nodes, ne = m->n_edges;
    gsl_matrix *L = gsl_matrix_calloc((size_t)n, (size_t)n);
    gsl_matrix *Q = gsl_matrix_alloc((size_t)n, (size_t)n);
    gsl_vector *lam = gsl_vector_alloc((size_t)n);
    gsl_eigen_symmv_workspace *ws = gsl_eigen_symmv_alloc((size_t)n);
    for (int e = 0; e < ne; e++) {
        const int a = m->edges[2 * e], b = m->edges[2 * e + 1];
        const double g = 1 / r[e];
        *gsl_matrix_ptr(L, (size_t)a, (size_t)a) += g;
        *gsl_matrix_ptr(L, (size_t)b, (size_t)b) += g;
        *gsl_matrix_ptr(L, (size_t)a, (size_t)b) -= g;
        *gsl_matrix_ptr(L, (size_t)b, (size_t)a) -= g;
    }
    *gsl_matrix_ptr(L, (size_t)m->source, (size_t)m->source) += 1 / p->Rp;
    gsl_eigen_symmv(L, lam, Q, ws);
    double *alpha = malloc(sizeof(double) * (size_t)n), *mu = malloc(sizeof(double) * (size_t)n);
    double *c = calloc((size_t)n, sizeof(double)), *d = malloc(sizeof(double) * (size_t)n);
    double *G = malloc(sizeof(double) * (size_t)n * (size_t)n);
    double *beta = malloc(sizeof(double) * (size_t)n);
    double *grad = calloc((size_t)ne, sizeof(double));
    /* v(0) = -Pp 1 (empty) or -Pp (1 + Rc L 1) = -Pp (1 + (Rc/Rp) e_s) (zero pressure). */
    for (int i = 0; i < n; i++) {
        const double l = gsl_vector_get(lam, (size_t)i);
        alpha[i] = 1 / (1 + p->Rc * l);
        mu[i] = l * alpha[i] / p->C;
        for (int a = 0; a < n; a++) {
            double v0 = -p->Pp;
            if (p->initial == VM_INITIAL_ZERO_PRESSURE && a == m->source)
                v0 -= p->Pp * p->Rc / p->Rp;
            c[i] += gsl_matrix_get(Q, (size_t)a, (size_t)i) * v0;
        }
    }
    for (int j = 0; j < n_times; j++) {
        const double t = times[j];
        for (int k = 0; k < n; k++) {
            d[k] = 0;
            for (int a = 0; a < n; a++)
                d[k] += gsl_matrix_get(Q, (size_t)a, (size_t)k) * lambda[(size_t)j * n + a] / p->Pp;
        }
        for (int i = 0; i < n; i++)
            for (int k = 0; k < n; k++) {
                /* phi is symmetric in (i, k): with lo <= hi the rates,
                 * phi = e^{-lo t} t (1 - e^{-x}) / x, x = (hi - lo) t >= 0, no overflow. */
                const double lo = fmin(mu[i], mu[k]), x = fabs(mu[i] - mu[k]) * t;
                const double ratio = x < 1e-12 ? 1 - x / 2 : -expm1(-x) / x;
                const double phi = exp(-lo * t) * t * ratio;
                G[(size_t)i * n + k] = alpha[i] * c[i] * alpha[k] * d[k] * phi;
            }
        for (int e = 0; e < ne; e++) {
            const int a = m->edges[2 * e], b = m->edges[2 * e + 1];
            for (int i = 0; i < n; i++)
                beta[i] = gsl_matrix_get(Q, (size_t)a, (size_t)i) -
                          gsl_matrix_get(Q, (size_t)b, (size_t)i);
            double sum = 0;
            for (int i = 0; i < n; i++) {
                double row = 0;
                for (int k = 0; k < n; k++)
                    row += G[(size_t)i * n + k] * beta[k];
                sum += beta[i] * row;
            }
            grad[e] += -sum / p->C;
        }
    }
    gsl_matrix_free(L);
    gsl_matrix_free(Q);
    gsl_vector_free(lam);
    gsl_eigen_symmv_free(ws);
    free(alpha);
    free(mu);
    free(c);
    free(d);
    free(G);
    free(beta);
    return grad;
}

/* ---- tests ---------------------------------------------------------------------- */

/* Small mesh, log-normal field: the adjoint against the modal closed form (every edge),
 * against FD of the chebyshev and of the exact forward flow, for both initial conditions. */
static void test_small(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(6, 3, &m, NULL);
    const int n = m->n_nodes, ne = m->n_edges;
    double *r = lognormal_r(m, 0.2, 1.0);
    const double times[] = {2.0, 7.5, 30.0};
    const int nt = 3;
    double *lambda = random_lambda(nt, n);
    for (int init = 0; init < 2; init++) {
        const vm_initial initial = init ? VM_INITIAL_ZERO_PRESSURE : VM_INITIAL_EMPTY;
        vm_flow_params pc = params(VM_INTEGRATOR_CHEBYSHEV, initial);
        vm_flow_params pe = params(VM_INTEGRATOR_EXACT, initial);
        double *grad = adjoint(m, r, &pc, nt, times, lambda);
        double *ref = modal_reference(m, r, &pc, nt, times, lambda);
        if (!grad || !ref) {
            free(grad);
            free(ref);
            continue;
        }
        const double scale = max_abs(ref, ne);
        double worst = 0;
        for (int e = 0; e < ne; e++)
            worst = worse(worst, fabs(grad[e] - ref[e]));
        printf("small %s: max |adjoint - modal| / max |modal| = %.2e (scale %.3e)\n",
               vm_initial_name(initial), worst / scale, scale);
        CHECK(worst <= 1e-10 * scale, "%s: adjoint vs modal %.3e (scale %.3e)",
              vm_initial_name(initial), worst, scale);
        double wc = fd_check(m, r, &pc, nt, times, lambda, grad, 5, 3, "small chebyshev");
        double we = fd_check(m, r, &pe, nt, times, lambda, grad, 5, 3, "small exact");
        printf("small %s: worst relative FD disagreement: chebyshev %.2e, exact %.2e\n",
               vm_initial_name(initial), wc, we);
        free(grad);
        free(ref);
    }
    /* dJ/dR against FD in R directly (the resistance helper). */
    {
        vm_flow_params pc = params(VM_INTEGRATOR_CHEBYSHEV, VM_INITIAL_EMPTY);
        vm_flow *f = NULL;
        vm_error err;
        CHECK(vm_flow_create(m, r, &pc, &f, &err) == VM_OK, "%s", err.message);
        double *gR = malloc(sizeof(double) * (size_t)ne), *gg = malloc(sizeof(double) * (size_t)ne);
        CHECK(vm_flow_sensitivity_resistance(f, m, nt, times, lambda, gR, &err) == VM_OK, "%s",
              err.message);
        CHECK(vm_flow_sensitivity(f, m, nt, times, lambda, gg, &err) == VM_OK, "%s", err.message);
        double worst = 0;
        for (int e = 0; e < ne; e++)
            worst = worse(worst, fabs(gR[e] + gg[e] / (r[e] * r[e])) / fabs(gg[e] / (r[e] * r[e])));
        CHECK(worst <= 1e-14, "dJ/dR = -dJ/dg / R^2: worst relative %.2e", worst);
        int e;
        top_edges(gg, r, ne, 1, &e);
        double *rp = malloc(sizeof(double) * (size_t)ne), *rm = malloc(sizeof(double) * (size_t)ne);
        memcpy(rp, r, sizeof(double) * (size_t)ne);
        memcpy(rm, r, sizeof(double) * (size_t)ne);
        const double h = 1e-5 * r[e];
        rp[e] += h;
        rm[e] -= h;
        const double fd = (objective(m, rp, &pc, nt, times, lambda) -
                           objective(m, rm, &pc, nt, times, lambda)) / (2 * h);
        CHECK(fabs(fd - gR[e]) <= 1e-6 * fabs(gR[e]), "dJ/dR edge %d: %.12e vs FD %.12e", e,
              gR[e], fd);
        free(rp);
        free(rm);
        free(gR);
        free(gg);
        vm_flow_destroy(f);
    }
    free(r);
    free(lambda);
    vm_mesh_destroy(m);
}

/* Against the modal closed form where the layout differs: a target at every unit time (one
 * short panel per interval, few points, one adjoint restart per target), and a stiff
 * network (C Rc = 1e-4, rho t ~ 3e4 while the slowest mode still matters) whose Chebyshev
 * series restart windows (beyond 1024 terms, and beyond the coefficient budget). */
static void test_modal_layouts(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(5, 2, &m, NULL);
    const int n = m->n_nodes, ne = m->n_edges;
    double *r = lognormal_r(m, 0.2, 1.0);
    double times[40];
    for (int j = 0; j < 40; j++)
        times[j] = j + 1;
    double *lambda = random_lambda(40, n);
    for (int stiff = 0; stiff < 2; stiff++) {
        vm_flow_params p = params(VM_INTEGRATOR_CHEBYSHEV, VM_INITIAL_EMPTY);
        int nt = 40;
        const double *tt = times;
        const double stiff_times[] = {10.0, 35.0};
        if (stiff) {
            p.C = 1;
            p.Rc = 1e-4;
            p.integrator = VM_INTEGRATOR_BDF2; /* chebyshev refuses this network */
            p.dt = 0.01;
            nt = 2;
            tt = stiff_times;
        }
        double *grad = adjoint(m, r, &p, nt, tt, lambda);
        double *ref = modal_reference(m, r, &p, nt, tt, lambda);
        if (grad && ref) {
            const double scale = max_abs(ref, ne);
            double worst = 0;
            for (int e = 0; e < ne; e++)
                worst = worse(worst, fabs(grad[e] - ref[e]));
            printf("%s: max |adjoint - modal| / max |modal| = %.2e (scale %.3e)\n",
                   stiff ? "stiff, 2 targets" : "40 unit-spaced targets", worst / scale, scale);
            CHECK(worst <= 1e-10 * scale, "%s: adjoint vs modal %.3e (scale %.3e)",
                  stiff ? "stiff" : "unit targets", worst, scale);
        }
        free(grad);
        free(ref);
    }
    free(r);
    free(lambda);
    vm_mesh_destroy(m);
}

/* The paper's mesh with fork_c (designs/fork_c.ini: spine, rows 0 8 16, ratio 1000) and a
 * log-normal field: FD of the chebyshev forward on single edges and random directions. */
static void test_default_mesh(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(37, 16, &m, NULL);
    const int n = m->n_nodes;
    vm_design_params dp;
    vm_design_params_default(&dp);
    dp.family = VM_FAMILY_FORK;
    dp.spine = 1;
    dp.n_rows = 3;
    dp.rows[0] = 0;
    dp.rows[1] = 8;
    dp.rows[2] = 16;
    vm_design *d = NULL;
    vm_error err;
    CHECK(vm_design_build(m, &dp, &d, &err) == VM_OK, "%s", err.message);
    const double times[] = {10.0, 40.0, 100.0};
    const int nt = 3;
    double *lambda = random_lambda(nt, n);
    vm_flow_params pc = params(VM_INTEGRATOR_CHEBYSHEV, VM_INITIAL_EMPTY);
    if (d) {
        double *grad = adjoint(m, d->resistance, &pc, nt, times, lambda);
        if (grad) {
            double w = fd_check(m, d->resistance, &pc, nt, times, lambda, grad, 4, 2, "fork_c");
            printf("fork_c (949 nodes): worst relative FD disagreement %.2e\n", w);
        }
        free(grad);
    }
    double *r = lognormal_r(m, 0.2, 1.5);
    double *grad = adjoint(m, r, &pc, nt, times, lambda);
    if (grad) {
        double w = fd_check(m, r, &pc, nt, times, lambda, grad, 3, 2, "lognormal");
        printf("log-normal (949 nodes): worst relative FD disagreement %.2e\n", w);
    }
    free(grad);
    free(r);
    free(lambda);
    vm_design_destroy(d);
    vm_mesh_destroy(m);
}

/* Invariants: a mirror-symmetric network and objective give a mirror-symmetric gradient;
 * several target times give the sum of single-time gradients (the backward sweep with
 * jumps against separate adjoints); the gradient does not depend on the integrator the flow
 * was built with, nor on where the flow is in time, and leaves its state alone. */
static void test_invariants(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(8, 4, &m, NULL);
    const int n = m->n_nodes, ne = m->n_edges;
    vm_error err;
    /* Mirror k -> -k: symmetric resistances (by the mirror edge) and lambda. */
    int *mirror_node = malloc(sizeof(int) * (size_t)n);
    int *mirror_edge = malloc(sizeof(int) * (size_t)ne);
    for (int v = 0; v < n; v++)
        mirror_node[v] = vm_mesh_node(m, -m->lattice[2 * v], m->lattice[2 * v + 1]);
    for (int e = 0; e < ne; e++)
        mirror_edge[e] =
            vm_mesh_edge(m, mirror_node[m->edges[2 * e]], mirror_node[m->edges[2 * e + 1]]);
    double *r = lognormal_r(m, 0.2, 0.8);
    for (int e = 0; e < ne; e++)
        if (mirror_edge[e] > e)
            r[mirror_edge[e]] = r[e];
    const double times[] = {1.5, 6.0, 25.0};
    double *lambda = random_lambda(3, n);
    for (int j = 0; j < 3; j++)
        for (int v = 0; v < n; v++)
            if (mirror_node[v] > v)
                lambda[j * n + mirror_node[v]] = lambda[j * n + v];
    vm_flow_params pc = params(VM_INTEGRATOR_CHEBYSHEV, VM_INITIAL_EMPTY);
    double *grad = adjoint(m, r, &pc, 3, times, lambda);
    if (grad) {
        const double scale = max_abs(grad, ne);
        double worst = 0;
        for (int e = 0; e < ne; e++)
            worst = worse(worst, fabs(grad[e] - grad[mirror_edge[e]]));
        printf("mirror symmetry: max |grad - mirrored| / max |grad| = %.2e\n", worst / scale);
        CHECK(worst <= 1e-12 * scale, "mirror symmetry: %.3e (scale %.3e)", worst, scale);

        /* Superposition: one sweep over three times = three single-time adjoints. */
        double *sum = calloc((size_t)ne, sizeof(double));
        for (int j = 0; j < 3; j++) {
            double *gj = adjoint(m, r, &pc, 1, times + j, lambda + (size_t)j * n);
            if (gj)
                for (int e = 0; e < ne; e++)
                    sum[e] += gj[e];
            free(gj);
        }
        worst = 0;
        for (int e = 0; e < ne; e++)
            worst = worse(worst, fabs(grad[e] - sum[e]));
        printf("superposition: max |sweep - sum of single-time| / max |grad| = %.2e\n",
               worst / scale);
        CHECK(worst <= 1e-11 * scale, "superposition over times: %.3e (scale %.3e)", worst,
              scale);
        free(sum);

        /* A bdf2 flow advanced to t = 3 gives the same gradient and keeps its state. */
        vm_flow_params pb = params(VM_INTEGRATOR_BDF2, VM_INITIAL_EMPTY);
        pb.dt = 0.1;
        vm_flow *f = NULL;
        CHECK(vm_flow_create(m, r, &pb, &f, &err) == VM_OK, "%s", err.message);
        if (f) {
            CHECK(vm_flow_advance(f, 3.0, &err) == VM_OK, "%s", err.message);
            double *w_before = malloc(sizeof(double) * (size_t)n);
            memcpy(w_before, vm_flow_relative_fluid(f), sizeof(double) * (size_t)n);
            double *gb = malloc(sizeof(double) * (size_t)ne);
            CHECK(vm_flow_sensitivity(f, m, 3, times, lambda, gb, &err) == VM_OK, "%s",
                  err.message);
            worst = 0;
            for (int e = 0; e < ne; e++)
                worst = worse(worst, fabs(grad[e] - gb[e]));
            printf("bdf2 flow at t = 3 vs fresh chebyshev flow: %.2e\n", worst / scale);
            CHECK(worst <= 1e-13 * scale, "bdf2 flow vs chebyshev flow: %.3e (scale %.3e)",
                  worst, scale);
            CHECK(vm_flow_time(f) == 3.0, "time moved to %g", vm_flow_time(f));
            CHECK(memcmp(w_before, vm_flow_relative_fluid(f), sizeof(double) * (size_t)n) == 0,
                  "the flow's w changed");
            /* And it still advances as a fresh flow does. */
            vm_flow *g = NULL;
            CHECK(vm_flow_create(m, r, &pb, &g, &err) == VM_OK, "%s", err.message);
            if (g) {
                CHECK(vm_flow_advance(f, 5.0, &err) == VM_OK, "%s", err.message);
                CHECK(vm_flow_advance(g, 3.0, &err) == VM_OK, "%s", err.message);
                CHECK(vm_flow_advance(g, 5.0, &err) == VM_OK, "%s", err.message);
                CHECK(memcmp(vm_flow_relative_fluid(f), vm_flow_relative_fluid(g),
                             sizeof(double) * (size_t)n) == 0,
                      "advance after the sensitivity differs from a fresh flow's");
            }
            vm_flow_destroy(g);
            free(w_before);
            free(gb);
        }
        vm_flow_destroy(f);
    }
    free(grad);
    free(r);
    free(lambda);
    free(mirror_node);
    free(mirror_edge);
    vm_mesh_destroy(m);
}

/* Scaling identity. Scaling every conductance of L (edges and 1/Rp) by c, with Rc fixed,
 * gives dM/dc = M A^{-1}; as A^{-1} commutes with M, the adjoint integrand of that direction,
 * mu(s) . M A^{-1} v(s) = lambda/Pp . e^{-t M} M A^{-1} v(0), does not depend on s, so
 *   sum_e g_e dJ/dg_e + (1/Rp) dJ/d(1/Rp) = sum_j t_j lambda_j . A^{-1} v'(t_j) / Pp
 * exactly (empty start), with A^{-1} v' = -(1/C) A^{-1} L (P - Pp) from the forward flow.
 * Also dJ/d(1/Rp) against central differences in Rp, for both starts. */
static void test_scaling_identity(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(6, 3, &m, NULL);
    const int n = m->n_nodes, ne = m->n_edges;
    double *r = lognormal_r(m, 0.2, 1.0);
    const double times[] = {2.0, 7.5, 30.0};
    const int nt = 3;
    double *lambda = random_lambda(nt, n);
    vm_error err;
    for (int init = 0; init < 2; init++) {
        vm_flow_params p = params(VM_INTEGRATOR_CHEBYSHEV,
                                  init ? VM_INITIAL_ZERO_PRESSURE : VM_INITIAL_EMPTY);
        vm_flow *f = NULL;
        CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_OK, "%s", err.message);
        if (!f)
            continue;
        double *grad = malloc(sizeof(double) * (size_t)ne), gsrc = NAN;
        CHECK(vm_flow_sensitivity_full(f, m, nt, times, lambda, grad, &gsrc, &err) == VM_OK,
              "%s", err.message);
        if (!init) {
            /* Dense L and A = I + Rc L. */
            gsl_matrix *L = gsl_matrix_calloc((size_t)n, (size_t)n);
            gsl_matrix *A = gsl_matrix_alloc((size_t)n, (size_t)n);
            for (int e = 0; e < ne; e++) {
                const size_t a = (size_t)m->edges[2 * e], b = (size_t)m->edges[2 * e + 1];
                const double g = 1 / r[e];
                *gsl_matrix_ptr(L, a, a) += g;
                *gsl_matrix_ptr(L, b, b) += g;
                *gsl_matrix_ptr(L, a, b) -= g;
                *gsl_matrix_ptr(L, b, a) -= g;
            }
            *gsl_matrix_ptr(L, (size_t)m->source, (size_t)m->source) += 1 / p.Rp;
            for (int i = 0; i < n; i++)
                for (int k = 0; k < n; k++)
                    gsl_matrix_set(A, (size_t)i, (size_t)k,
                                   (i == k) + p.Rc * gsl_matrix_get(L, (size_t)i, (size_t)k));
            CHECK(gsl_linalg_cholesky_decomp1(A) == 0, "Cholesky of A");
            gsl_vector *u = gsl_vector_alloc((size_t)n), *y = gsl_vector_alloc((size_t)n);
            double rhs = 0, lhs = (1 / p.Rp) * gsrc, mag = fabs(lhs);
            for (int e = 0; e < ne; e++) {
                lhs += grad[e] / r[e];
                mag += fabs(grad[e] / r[e]);
            }
            for (int j = 0; j < nt; j++) {
                CHECK(vm_flow_advance(f, times[j], &err) == VM_OK, "%s", err.message);
                const double *P = vm_flow_pressure(f);
                for (int i = 0; i < n; i++)
                    gsl_vector_set(u, (size_t)i, P[i] - p.Pp);
                gsl_blas_dgemv(CblasNoTrans, 1.0, L, u, 0.0, y);
                gsl_linalg_cholesky_svx(A, y);
                for (int i = 0; i < n; i++)
                    rhs += times[j] * lambda[(size_t)j * n + i] *
                           (-gsl_vector_get(y, (size_t)i) / p.C) / p.Pp;
            }
            printf("scaling identity: sum g dJ/dg + (1/Rp) dJ/d(1/Rp) = %.15e, t lambda . dP/dt "
                   "/ Pp = %.15e (sum of |terms| %.3e)\n", lhs, rhs, mag);
            CHECK(fabs(lhs - rhs) <= 1e-11 * mag, "scaling identity: %.15e vs %.15e", lhs, rhs);
            gsl_matrix_free(L);
            gsl_matrix_free(A);
            gsl_vector_free(u);
            gsl_vector_free(y);
        }
        /* dJ/d(1/Rp) by central differences: 1/Rp -> (1 +- h)/Rp. */
        const double h = 1e-4;
        vm_flow_params pp = p, pm = p;
        pp.Rp = p.Rp / (1 + h);
        pm.Rp = p.Rp / (1 - h);
        const double fd = (objective(m, r, &pp, nt, times, lambda) -
                           objective(m, r, &pm, nt, times, lambda)) / (2 * h);
        const double an = gsrc / p.Rp;
        CHECK(fabs(fd - an) <= 1e-6 * fabs(an), "%s: (1/Rp) dJ/d(1/Rp) %.12e vs FD %.12e",
              vm_initial_name(p.initial), an, fd);
        printf("%s: (1/Rp) dJ/d(1/Rp) = %.10e, FD relative disagreement %.2e\n",
               vm_initial_name(p.initial), an, fabs(fd - an) / fabs(an));
        free(grad);
        vm_flow_destroy(f);
    }
    free(r);
    free(lambda);
    vm_mesh_destroy(m);
}

static void test_bad_input(void)
{
    vm_mesh *m = NULL, *other = NULL;
    vm_mesh_create(5, 2, &m, NULL);
    vm_mesh_create(6, 2, &other, NULL);
    const int n = m->n_nodes, ne = m->n_edges;
    double *r = lognormal_r(m, 0.2, 0.5);
    vm_flow_params pc = params(VM_INTEGRATOR_CHEBYSHEV, VM_INITIAL_EMPTY);
    vm_flow *f = NULL;
    vm_error err;
    CHECK(vm_flow_create(m, r, &pc, &f, &err) == VM_OK, "%s", err.message);
    double *lambda = random_lambda(2, n), *grad = malloc(sizeof(double) * (size_t)ne);
    const double good[] = {1.0, 2.0}, equal[] = {1.0, 1.0}, down[] = {2.0, 1.0},
                 zero[] = {0.0, 1.0}, neg[] = {-1.0, 1.0}, inf[] = {1.0, INFINITY};
    struct {
        const double *t;
        const char *what;
    } cases[] = {{equal, "increasing"}, {down, "increasing"}, {zero, "positive"},
                 {neg, "positive"}, {inf, "positive"}};
    for (size_t k = 0; k < sizeof cases / sizeof *cases; k++) {
        vm_status s = vm_flow_sensitivity(f, m, 2, cases[k].t, lambda, grad, &err);
        CHECK(s == VM_ERR_INVALID && strstr(err.message, cases[k].what),
              "case %zu: status %d, '%s'", k, s, err.message);
    }
    CHECK(vm_flow_sensitivity(NULL, m, 2, good, lambda, grad, &err) == VM_ERR_INVALID, "NULL flow");
    CHECK(vm_flow_sensitivity(f, NULL, 2, good, lambda, grad, &err) == VM_ERR_INVALID, "NULL mesh");
    CHECK(vm_flow_sensitivity(f, m, 2, NULL, lambda, grad, &err) == VM_ERR_INVALID, "NULL times");
    CHECK(vm_flow_sensitivity(f, m, 2, good, NULL, grad, &err) == VM_ERR_INVALID, "NULL lambda");
    CHECK(vm_flow_sensitivity(f, m, 2, good, lambda, NULL, &err) == VM_ERR_INVALID, "NULL grad");
    CHECK(vm_flow_sensitivity(f, m, 0, good, lambda, grad, &err) == VM_ERR_INVALID, "n_times 0");
    vm_status s = vm_flow_sensitivity(f, other, 2, good, lambda, grad, &err);
    CHECK(s == VM_ERR_INVALID && strstr(err.message, "not the one"), "other mesh: %d '%s'", s,
          err.message);
    lambda[n + 3] = NAN;
    s = vm_flow_sensitivity(f, m, 2, good, lambda, grad, &err);
    CHECK(s == VM_ERR_INVALID && strstr(err.message, "finite"), "NaN lambda: %d '%s'", s,
          err.message);
    free(lambda);
    free(grad);
    free(r);
    vm_flow_destroy(f);
    vm_mesh_destroy(m);
    vm_mesh_destroy(other);
}

int main(void)
{
    vm_init();
    test_bad_input();
    test_invariants();
    test_scaling_identity();
    test_small();
    test_modal_layouts();
    test_default_mesh();
    return vm_test_summary("flow_adjoint");
}
