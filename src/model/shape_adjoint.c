/* Exact derivatives of the equilibrium shape with respect to the rest lengths, by the
 * implicit function theorem (the adjoint of vm_shape_relax), and the chain through the rest
 * lengths' dependence on the fluid.
 *
 * At an equilibrium g(x*, rho) = grad_x E = 0. Along a smooth branch H dx* = -(dg/drho) drho,
 * so for J(x*(rho)): dJ/drho_e = -a . dg/drho_e with H a = dJ/dx. Only the stretch term
 * depends on rho: g_j = eps (L_e - rho_e) u_e at node j and -that at node k, so
 * dg/drho_e = -eps u_e at j, +eps u_e at k, and dJ/drho_e = eps u_e . (a_j - a_k).
 *
 * H is singular along the six rigid motions (exactly for the translations, to O(|g|) for the
 * rotations), and dJ/dx has no component along them when J is rigid-invariant; the system is
 * solved on their orthogonal complement, with the right side projected onto it. Method:
 * CHOLMOD factors M = H + mu I once, mu tiny (1e-10 of the modulus, raised above the
 * rotations' curvature -q.Hq, which is O(|g|), so that M is positive definite at a stable
 * equilibrium); then CG on P H P a = P b with the preconditioner P M^{-1} P. On the
 * complement the preconditioned operator has eigenvalues lambda / (lambda + mu) ~ 1 - mu /
 * lambda, so CG needs a handful of iterations; what the factor's near-singular rigid
 * directions amplify in M^{-1} is projected away. CG is restarted on the recomputed residual
 * (iterative refinement) until that residual meets the tolerance or stops falling, so the
 * accuracy is the true residual's, not the factor's. */
#include "clock.h"
#include "serial.h"
#include "shape_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Shift of the preconditioner H + mu I relative to the larger modulus. */
#define ADJ_MU_REL 1e-10
/* Above this shift (relative), a failed factorisation means H has an eigenvalue below
 * -ADJ_MU_MAX_REL: an unstable equilibrium. */
#define ADJ_MU_MAX_REL 1e-6
/* Margin over the rotations' curvature (they are near, not exact, eigenvectors). */
#define ADJ_ROT_MARGIN 2.0
/* Target of the relative residual |P(b - H a)| / |P b|, and the level above which the result
 * is reported as not converged. */
#define ADJ_RTOL 1e-12
#define ADJ_RTOL_ACCEPT 1e-8
#define ADJ_CG_MAX 200
#define ADJ_PASSES 4

struct vm_adjoint_ws {
    vm_hessian *H;
    int n_extra;                  /* with contact: the size of Newton's pattern H copies */
    cholmod_common cc;
    int cc_started;
    cholmod_factor *L;
    cholmod_dense *B, *X, *Y, *E; /* right side, solution and cholmod_solve2's workspace */
    int have;                     /* L holds H + mu I at xf, restf */
    double mu;
    double *xf, *restf;
    double *Q;                    /* 6 x n orthonormal rigid basis at x */
    int nq;
    double *b, *a, *r, *z, *d, *q, *g;
    vm_shape_adjoint_report rep;
};

/* The sheet's energy alone, s->model without its optional terms: this workspace's Hessian
 * has the mesh's pattern, and vm_shape_adjoint refuses the contact term (vm_shape_lowest_mode
 * tests the sheet's Hessian, without the barrier's). */
static vm_energy_model sheet_model(const vm_shape *s)
{
    vm_energy_model m = s->model;
    m.terms = NULL;
    m.n_terms = 0;
    return m;
}

static vm_status adj_cholmod_failure(struct vm_adjoint_ws *w, const char *what, vm_error *err)
{
    return vm_error_set(err, w->cc.status == CHOLMOD_OUT_OF_MEMORY ? VM_ERR_NOMEM : VM_ERR_SOLVER,
                        "shape adjoint: CHOLMOD %s failed (Common->status = %d)", what,
                        w->cc.status);
}

void vm_adjoint_free(vm_shape *s)
{
    struct vm_adjoint_ws *w = s ? s->adj : NULL;
    if (!w)
        return;
    if (w->cc_started) {
        cholmod_free_factor(&w->L, &w->cc);
        cholmod_free_dense(&w->B, &w->cc);
        cholmod_free_dense(&w->X, &w->cc);
        cholmod_free_dense(&w->Y, &w->cc);
        cholmod_free_dense(&w->E, &w->cc);
        cholmod_finish(&w->cc);
    }
    vm_hessian_destroy(w->H);
    free(w->xf);
    free(w->restf);
    free(w->Q);
    free(w->b);
    free(w->a);
    free(w->r);
    free(w->z);
    free(w->d);
    free(w->q);
    free(w->g);
    free(w);
    s->adj = NULL;
}

/* The workspace: its own Hessian values and CHOLMOD state, with the minimiser's symbolic
 * analysis copied when there is one (Newton), else a fresh one with the same settings. */
static vm_status adj_init(vm_shape *s, vm_error *err)
{
    const size_t n = (size_t)s->n;
    struct vm_adjoint_ws *w = calloc(1, sizeof *w);
    if (!w)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for the shape adjoint");
    s->adj = w;
    /* With contact, Newton's pattern (the mesh's and the contact pairs it has met), whose
     * values vm_shape_lowest_mode copies. */
    w->n_extra = s->contact ? s->n_extra : 0;
    vm_status st = w->n_extra ? vm_hessian_create_extra(s->mesh, s->extra, s->n_extra, &w->H, err)
                              : vm_hessian_create(s->mesh, &w->H, err);
    if (st != VM_OK)
        return st;
    w->xf = malloc(sizeof(double) * n);
    w->restf = malloc(sizeof(double) * (size_t)s->mesh->n_edges);
    w->Q = malloc(sizeof(double) * 6 * n);
    w->b = malloc(sizeof(double) * n);
    w->a = malloc(sizeof(double) * n);
    w->r = malloc(sizeof(double) * n);
    w->z = malloc(sizeof(double) * n);
    w->d = malloc(sizeof(double) * n);
    w->q = malloc(sizeof(double) * n);
    w->g = malloc(sizeof(double) * n);
    if (!w->xf || !w->restf || !w->Q || !w->b || !w->a || !w->r || !w->z || !w->d || !w->q ||
        !w->g)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for the shape adjoint");
    if (!cholmod_start(&w->cc))
        return vm_error_set(err, VM_ERR_SOLVER, "shape adjoint: cholmod_start failed");
    w->cc_started = 1;
    /* As in the Newton solver (newton.c): silent, LL' always (a negative pivot must be
     * reported), the same factor kind, ordering and supernode amalgamation. */
    w->cc.print = 0;
    w->cc.error_handler = NULL;
    w->cc.final_ll = 1;
    w->cc.supernodal = s->p.factor == VM_FACTOR_SIMPLICIAL    ? CHOLMOD_SIMPLICIAL
                       : s->p.factor == VM_FACTOR_SUPERNODAL ? CHOLMOD_SUPERNODAL
                                                              : CHOLMOD_AUTO;
    w->cc.nmethods = 1;
    w->cc.method[0].ordering = CHOLMOD_NESDIS;
    w->cc.postorder = 1;
    w->cc.nrelax[0] = 12; /* newton.c's coarser supernodes */
    w->cc.nrelax[1] = 48;
    w->cc.nrelax[2] = 128;
    if (s->L) {
        w->L = cholmod_copy_factor(s->L, &w->cc);
    } else {
        cholmod_sparse *A = vm_hessian_matrix(w->H);
        /* METIS keeps global state: one ordering at a time (see newton.c). */
#pragma omp critical(vm_cholmod_analyze)
        w->L = cholmod_analyze(A, &w->cc);
    }
    if (!w->L || w->cc.status < 0)
        return adj_cholmod_failure(w, s->L ? "copy_factor" : "analyze", err);
    w->B = cholmod_allocate_dense(n, 1, n, CHOLMOD_REAL, &w->cc);
    if (!w->B || w->cc.status < 0)
        return adj_cholmod_failure(w, "allocate_dense", err);
    return VM_OK;
}

static double dot(const double *a, const double *b, int n)
{
    double r = 0;
    for (int i = 0; i < n; i++)
        r += a[i] * b[i];
    return r;
}

/* Orthonormal basis of the infinitesimal rigid motions at x (translations, rotations about
 * the centroid), by modified Gram-Schmidt, dropping a dependent one; returns its size. */
static int rigid_basis(const double *x, int n, double *Q)
{
    const int N = n / 3;
    double c[3] = {0, 0, 0};
    for (int v = 0; v < N; v++)
        for (int k = 0; k < 3; k++)
            c[k] += x[3 * v + k] / N;
    int m = 0;
    for (int k = 0; k < 6; k++) {
        double *q = Q + (size_t)m * n;
        for (int v = 0; v < N; v++) {
            const double r[3] = {x[3 * v] - c[0], x[3 * v + 1] - c[1], x[3 * v + 2] - c[2]};
            if (k < 3) {
                for (int a = 0; a < 3; a++)
                    q[3 * v + a] = a == k;
            } else {
                /* e_{k-3} x r */
                const int i = k - 3, j = (i + 1) % 3, l = (i + 2) % 3;
                q[3 * v + i] = 0;
                q[3 * v + j] = -r[l];
                q[3 * v + l] = r[j];
            }
        }
        const double n0 = dot(q, q, n);
        for (int j = 0; j < m; j++) {
            const double *qj = Q + (size_t)j * n;
            const double dd = dot(qj, q, n);
            for (int i = 0; i < n; i++)
                q[i] -= dd * qj[i];
        }
        const double nq = dot(q, q, n);
        if (!(nq > 1e-20 * n0))
            continue;
        const double inv = 1.0 / sqrt(nq);
        for (int i = 0; i < n; i++)
            q[i] *= inv;
        m++;
    }
    return m;
}

static void project(const struct vm_adjoint_ws *w, int n, double *v)
{
    for (int j = 0; j < w->nq; j++) {
        const double *q = w->Q + (size_t)j * n;
        const double dd = dot(q, v, n);
        for (int i = 0; i < n; i++)
            v[i] -= dd * q[i];
    }
}

/* z = P M^{-1} r, the solve serial as Newton's (serial.h): with an OpenMP BLAS and two
 * threads available (a lone run with OMP_NUM_THREADS unset) the solve's sums were split
 * differently, and the escape's mode, so the shape after an escape, differed in the last
 * bits from the one-thread run. */
static vm_status precondition(struct vm_adjoint_ws *w, int n, const double *r, double *z,
                              vm_error *err)
{
    memcpy(w->B->x, r, sizeof(double) * (size_t)n);
    /* One thread for CHOLMOD and the BLAS under it, as newton.c's solves (serial.h): left
     * to itself an OpenMP BLAS splits this small solve over every core. */
    const vm_serial one = vm_serial_enter();
    const int ok =
        cholmod_solve2(CHOLMOD_A, w->L, w->B, NULL, &w->X, NULL, &w->Y, &w->E, &w->cc);
    vm_serial_leave(one);
    if (!ok || w->cc.status < 0)
        return adj_cholmod_failure(w, "solve", err);
    memcpy(z, w->X->x, sizeof(double) * (size_t)n);
    project(w, n, z);
    return VM_OK;
}

/* Factors H + mu I at the current positions, mu from ADJ_MU_REL up past the rotations'
 * curvature, growing tenfold on a failure up to ADJ_MU_MAX_REL. */
static vm_status factor_at(vm_shape *s, vm_error *err)
{
    struct vm_adjoint_ws *w = s->adj;
    const int n = s->n;
    w->have = 0;
    const vm_energy_model sheet = sheet_model(s);
    vm_status st = vm_energy_model_hessian(&sheet, s->x, w->H, NULL, err);
    if (st != VM_OK)
        return st;
    const double scale = fmax(s->p.eps, s->p.kappa);
    double curv = 0;
    for (int k = 3; k < w->nq; k++) {
        const double *q = w->Q + (size_t)k * n;
        vm_hessian_mult(w->H, q, w->q);
        curv = fmax(curv, -dot(q, w->q, n));
    }
    double mu = fmax(ADJ_MU_REL * scale, ADJ_ROT_MARGIN * curv);
    cholmod_sparse *A = vm_hessian_matrix(w->H);
    for (;;) {
        double beta[2] = {mu, 0.0};
        const double t0 = vm_clock_seconds();
        const int ok = vm_newton_factorize(A, beta, w->L, &w->cc);
        w->rep.factor_seconds += vm_clock_seconds() - t0;
        w->rep.n_factorizations++;
        if (!ok || w->cc.status < 0)
            return adj_cholmod_failure(w, "factorize", err);
        if (w->cc.status != CHOLMOD_NOT_POSDEF)
            break;
        if (mu >= ADJ_MU_MAX_REL * scale)
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "shape adjoint: the Hessian at the equilibrium has an eigenvalue "
                                "below -%.3g (H + mu I is not positive definite at mu = %.3g; "
                                "the rotations' curvature is %.3g): the shape is not a stable "
                                "equilibrium, and its derivative is not one the sheet follows",
                                mu, mu, curv);
        mu = fmin(10.0 * mu, ADJ_MU_MAX_REL * scale);
    }
    w->mu = mu;
    memcpy(w->xf, s->x, sizeof(double) * (size_t)n);
    memcpy(w->restf, s->rest, sizeof(double) * (size_t)s->mesh->n_edges);
    w->have = 1;
    return VM_OK;
}

const cholmod_factor *vm_adjoint_held_factor(const vm_shape *s)
{
    const struct vm_adjoint_ws *w = s ? s->adj : NULL;
    if (!w || !w->have || memcmp(w->xf, s->x, sizeof(double) * (size_t)s->n) != 0 ||
        memcmp(w->restf, s->rest, sizeof(double) * (size_t)s->mesh->n_edges) != 0)
        return NULL;
    return w->L;
}

/* Shift past which vm_shape_lowest_mode stops looking for a positive definite H + mu I,
 * relative to the larger modulus: far beyond any negative curvature of a sane shape. */
#define MODE_MU_MAX_REL 1e4
/* Geometric bisections of the shift between the last failure and the first success, so that
 * inverse iteration's contraction (lambda_1 + mu) / (lambda_2 + mu) is small. */
#define MODE_BISECT 3

/* Deterministic start vector of the inverse iteration: splitmix64 noise in [-1, 1). */
static void mode_start(double *v, int n)
{
    unsigned long long st = 0x243f6a8885a308d3ULL;
    for (int i = 0; i < n; i++) {
        unsigned long long z = (st += 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        z ^= z >> 31;
        v[i] = 2.0 * ((double)(z >> 11) * 0x1.0p-53) - 1.0;
    }
}

vm_status vm_shape_lowest_mode(vm_shape *s, int max_iter, double tol, int skip_definite,
                               double *vec, vm_shape_mode_report *rep, vm_error *err)
{
    if (!s || !rep)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_lowest_mode: NULL argument");
    memset(rep, 0, sizeof *rep);
    rep->lambda = NAN;
    const int n = s->n;
    vm_status st;
    /* With contact the Hessian is Newton's, the barrier's included (vm_newton_hessian grows
     * its pattern when a pair within the gap needs it); this workspace follows that pattern. */
    if (s->contact && (st = vm_newton_hessian(s, err)) != VM_OK)
        return st;
    if (s->adj && s->contact && s->adj->n_extra != s->n_extra)
        vm_adjoint_free(s);
    if (!s->adj && (st = adj_init(s, err)) != VM_OK) {
        vm_adjoint_free(s);
        return st;
    }
    struct vm_adjoint_ws *w = s->adj;
    const double scale = fmax(s->p.eps, s->p.kappa);
    w->have = 0;
    w->nq = rigid_basis(s->x, n, w->Q);
    if (s->contact) {
        const cholmod_sparse *Hn = vm_hessian_matrix(s->H);
        cholmod_sparse *Hw = vm_hessian_matrix(w->H);
        const size_t nnz = (size_t)((const int *)Hn->p)[n];
        if (nnz != (size_t)((const int *)Hw->p)[n])
            return vm_error_set(err, VM_ERR_INTERNAL,
                                "lowest mode: the contact Hessian pattern does not match");
        memcpy(Hw->x, Hn->x, sizeof(double) * nnz);
    } else {
        const vm_energy_model sheet = sheet_model(s);
        if ((st = vm_energy_model_hessian(&sheet, s->x, w->H, NULL, err)) != VM_OK)
            return st;
    }
    double curv = 0;
    for (int k = 3; k < w->nq; k++) {
        const double *q = w->Q + (size_t)k * n;
        vm_hessian_mult(w->H, q, w->q);
        curv = fmax(curv, -dot(q, w->q, n));
    }
    /* The shifts factor_at tries, then tenfold on: while mu <= ADJ_MU_MAX_REL the factor is
     * the one vm_shape_adjoint would make here, and it is kept for that call. */
    double mu = fmax(ADJ_MU_REL * scale, ADJ_ROT_MARGIN * curv), mu_fail = 0;
    cholmod_sparse *A = vm_hessian_matrix(w->H);
    int pd = 0;
    for (;;) {
        double beta[2] = {mu, 0.0};
        const int ok = vm_newton_factorize(A, beta, w->L, &w->cc);
        rep->n_factorizations++;
        if (!ok || w->cc.status < 0)
            return adj_cholmod_failure(w, "factorize", err);
        if (w->cc.status != CHOLMOD_NOT_POSDEF) {
            pd = 1;
            rep->definite = rep->n_factorizations == 1;
            break;
        }
        mu_fail = mu;
        if (mu >= MODE_MU_MAX_REL * scale)
            break;
        mu = mu < ADJ_MU_MAX_REL * scale ? fmin(10.0 * mu, ADJ_MU_MAX_REL * scale) : 10.0 * mu;
    }
    if (!pd)
        return vm_error_set(err, VM_ERR_NUMERIC,
                            "lowest mode: H + mu I is not positive definite at mu = %.3g",
                            mu);
    rep->stable = !(mu > ADJ_MU_MAX_REL * scale);
    if (rep->stable) {
        w->mu = mu;
        memcpy(w->xf, s->x, sizeof(double) * (size_t)n);
        memcpy(w->restf, s->rest, sizeof(double) * (size_t)s->mesh->n_edges);
        w->have = 1;
    } else {
        /* Bring the shift down towards -lambda_min: lambda_min lies in (-mu, -mu_fail]. */
        for (int b = 0; b < MODE_BISECT; b++) {
            const double mid = sqrt(mu * mu_fail);
            double beta[2] = {mid, 0.0};
            const int ok = vm_newton_factorize(A, beta, w->L, &w->cc);
            rep->n_factorizations++;
            if (!ok || w->cc.status < 0)
                return adj_cholmod_failure(w, "factorize", err);
            if (w->cc.status == CHOLMOD_NOT_POSDEF) {
                mu_fail = mid;
            } else {
                mu = mid;
            }
        }
        /* The factor must hold H + mu I at the last successful shift. */
        double beta[2] = {mu, 0.0};
        const int ok = vm_newton_factorize(A, beta, w->L, &w->cc);
        rep->n_factorizations++;
        if (!ok || w->cc.status < 0 || w->cc.status == CHOLMOD_NOT_POSDEF)
            return adj_cholmod_failure(w, "factorize", err);
    }
    rep->shift = mu;
    if (skip_definite && rep->definite)
        return VM_OK;
    /* Inverse iteration on P (H + mu I)^{-1} P: converges to the lowest eigenvector of H off
     * the rigid motions, at the rate (lambda_1 + mu) / (lambda_2 + mu). */
    double *v = w->a, *z = w->z;
    mode_start(v, n);
    project(w, n, v);
    double nv = sqrt(dot(v, v, n));
    for (int i = 0; i < n; i++)
        v[i] /= nv;
    double lambda = NAN, res = INFINITY;
    for (int it = 0; it < max_iter; it++) {
        if ((st = precondition(w, n, v, z, err)) != VM_OK)
            return st;
        nv = sqrt(dot(z, z, n));
        if (!(nv > 0) || !isfinite(nv))
            return vm_error_set(err, VM_ERR_NUMERIC, "lowest mode: inverse iteration broke down");
        for (int i = 0; i < n; i++)
            v[i] = z[i] / nv;
        vm_hessian_mult(w->H, v, w->q);
        project(w, n, w->q);
        lambda = dot(v, w->q, n);
        double r2 = 0;
        for (int i = 0; i < n; i++) {
            const double ri = w->q[i] - lambda * v[i];
            r2 += ri * ri;
        }
        res = sqrt(r2);
        rep->iterations = it + 1;
        if (res <= tol * fmax(fabs(lambda), ADJ_MU_MAX_REL * scale))
            break;
    }
    rep->lambda = lambda;
    rep->residual = res;
    if (vec)
        memcpy(vec, v, sizeof(double) * (size_t)n);
    return VM_OK;
}

/* True residual r = P (b - H a); returns |r|_2. */
static double residual(struct vm_adjoint_ws *w, int n)
{
    vm_hessian_mult(w->H, w->a, w->q);
    for (int i = 0; i < n; i++)
        w->r[i] = w->b[i] - w->q[i];
    project(w, n, w->r);
    return sqrt(dot(w->r, w->r, n));
}

/* One preconditioned CG pass on P H P da = r (r = the current residual), adding da to a, to
 * |r_k| <= tol or ADJ_CG_MAX iterations. Non-positive curvature: VM_ERR_NUMERIC. */
static vm_status cg_pass(struct vm_adjoint_ws *w, int n, double tol, vm_error *err)
{
    double *r = w->r, *z = w->z, *d = w->d, *q = w->q, *a = w->a;
    vm_status st = precondition(w, n, r, z, err);
    if (st != VM_OK)
        return st;
    memcpy(d, z, sizeof(double) * (size_t)n);
    double rz = dot(r, z, n);
    for (int k = 0; k < ADJ_CG_MAX; k++) {
        vm_hessian_mult(w->H, d, q);
        project(w, n, q);
        const double dq = dot(d, q, n);
        if (!(dq > 0))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "shape adjoint: the Hessian has non-positive curvature %.3g "
                                "along a direction off the rigid motions (CG iteration %d): the "
                                "shape is not a stable equilibrium",
                                dq / dot(d, d, n), w->rep.cg_iterations + 1);
        const double alpha = rz / dq;
        for (int i = 0; i < n; i++) {
            a[i] += alpha * d[i];
            r[i] -= alpha * q[i];
        }
        w->rep.cg_iterations++;
        if (sqrt(dot(r, r, n)) <= tol)
            return VM_OK;
        st = precondition(w, n, r, z, err);
        if (st != VM_OK)
            return st;
        const double rz1 = dot(r, z, n);
        const double beta = rz1 / rz;
        rz = rz1;
        for (int i = 0; i < n; i++)
            d[i] = z[i] + beta * d[i];
    }
    return VM_OK;
}

vm_status vm_shape_adjoint(vm_shape *s, const double *dJ_dx, double *dJ_drest, vm_error *err)
{
    if (!s || !dJ_dx || !dJ_drest)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_adjoint: NULL argument");
    if (s->contact)
        return vm_error_set(err, VM_ERR_INVALID,
                            "vm_shape_adjoint: the adjoint does not include the contact term "
                            "(mechanics.contact = barrier); use contact = none");
    const double t_start = vm_clock_seconds();
    const int n = s->n;
    const vm_mesh *mesh = s->mesh;
    for (int i = 0; i < n; i++)
        if (!isfinite(dJ_dx[i]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "shape adjoint: dJ/dx[%d] (node %d, coordinate %d) is %g", i,
                                i / 3, i % 3, dJ_dx[i]);
    vm_status st;
    if (!s->adj && (st = adj_init(s, err)) != VM_OK) {
        vm_adjoint_free(s);
        return st;
    }
    struct vm_adjoint_ws *w = s->adj;
    memset(&w->rep, 0, sizeof w->rep);

    /* The positions must be an equilibrium of the current rest lengths. */
    st = vm_energy_model_eval(&s->model, s->x, NULL, w->g, err);
    if (st != VM_OK)
        return st;
    w->rep.grad_inf = vm_inf_norm(w->g, n);
    if (!(w->rep.grad_inf <= s->p.gtol))
        return vm_error_set(err, VM_ERR_INVALID,
                            "shape adjoint: the positions are not an equilibrium of the rest "
                            "lengths (|grad E|_inf = %.3g > gtol %.3g); relax the shape first",
                            w->rep.grad_inf, s->p.gtol);

    w->nq = rigid_basis(s->x, n, w->Q);
    memcpy(w->b, dJ_dx, sizeof(double) * (size_t)n);
    const double bn0 = sqrt(dot(w->b, w->b, n));
    project(w, n, w->b);
    const double bn = sqrt(dot(w->b, w->b, n));
    w->rep.rigid_removed = bn0 > 0 ? sqrt(fmax(0.0, bn0 * bn0 - bn * bn)) / bn0 : 0.0;

    const int same = w->have && memcmp(w->xf, s->x, sizeof(double) * (size_t)n) == 0 &&
                     memcmp(w->restf, s->rest, sizeof(double) * (size_t)mesh->n_edges) == 0;
    if (!same && (st = factor_at(s, err)) != VM_OK)
        return st;
    w->rep.shift = w->mu;

    memset(w->a, 0, sizeof(double) * (size_t)n);
    double res = 0;
    if (bn > 0) {
        double rn = residual(w, n);
        for (int pass = 0; pass < ADJ_PASSES && rn > ADJ_RTOL * bn; pass++) {
            if ((st = cg_pass(w, n, ADJ_RTOL * bn, err)) != VM_OK)
                return st;
            w->rep.refinements++;
            const double rn1 = residual(w, n);
            const int stalled = !(rn1 < 0.5 * rn);
            rn = rn1;
            if (stalled)
                break;
        }
        res = rn / bn;
        /* a lives on the complement; keep it there exactly. */
        project(w, n, w->a);
    }
    w->rep.residual = res;

    const double eps = s->p.eps;
    for (int e = 0; e < mesh->n_edges; e++) {
        const int j = mesh->edges[2 * e], k = mesh->edges[2 * e + 1];
        const double *xj = s->x + 3 * j, *xk = s->x + 3 * k;
        const double dd[3] = {xj[0] - xk[0], xj[1] - xk[1], xj[2] - xk[2]};
        const double L = sqrt(dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]);
        double t = 0;
        for (int c = 0; c < 3; c++)
            t += dd[c] * (w->a[3 * j + c] - w->a[3 * k + c]);
        dJ_drest[e] = eps * t / L; /* L > 0: the energy evaluation above checked it */
    }
    w->rep.seconds = vm_clock_seconds() - t_start;
    if (!(res <= ADJ_RTOL_ACCEPT))
        return vm_error_set(err, VM_WARN_NOT_CONVERGED,
                            "shape adjoint: relative residual %.3g > %.0e after %d CG "
                            "iterations; the gradient is approximate",
                            res, ADJ_RTOL_ACCEPT, w->rep.cg_iterations);
    return VM_OK;
}

void vm_shape_adjoint_get_report(const vm_shape *s, vm_shape_adjoint_report *rep)
{
    if (!rep)
        return;
    if (s && s->adj)
        *rep = s->adj->rep;
    else
        memset(rep, 0, sizeof *rep);
}

void vm_rest_lengths_vjp(const vm_mesh *mesh, double m, const double *dJ_drest, double *dJ_dw)
{
    if (!mesh || !dJ_drest || !dJ_dw)
        return;
    memset(dJ_dw, 0, sizeof(double) * (size_t)mesh->n_nodes);
    for (int e = 0; e < mesh->n_edges; e++) {
        const double h = 0.5 * m * dJ_drest[e];
        dJ_dw[mesh->edges[2 * e]] += h;
        dJ_dw[mesh->edges[2 * e + 1]] += h;
    }
}
