/* Time steppers of the flow network. All advance v = V - Pp under dv/dt = -M v with
 * M = (1/C) L (I + Rc L)^{-1} (see flow.h); multiplying a step by I + Rc L turns every
 * implicit step into one solve with a constant SPD matrix I + alpha L, factored once.
 *
 * - euler:          v += -(dt/C) L (I + Rc L)^{-1} v           (the paper's scheme on P)
 * - backward_euler: (I + (Rc + dt/C) L) v' = (I + Rc L) v
 * - crank_nicolson: (I + (Rc + dt/2C) L) v' = (I + (Rc - dt/2C) L) v
 * - bdf2:           (I + (Rc + 2dt/3C) L) v' = (I + Rc L) (4 v - v_prev) / 3, BE start
 * - exact:          v(t) = Q exp(-mu t) Q^T v(0), L = Q diag(lambda) Q^T,
 *                   mu = lambda / (C (1 + Rc lambda))
 * - chebyshev:      exp(-tau M) = exp(-z (I - Y)) = sum_k eps_k e^{-z} I_k(z) T_k(Y), with
 *                   Y = I - kappa Rc L (I + Rc L)^{-1} (spectrum in [-1, 1] by the
 *                   Gershgorin bound), z = tau * z_rate. The basis T_k(Y) v(t_start) is
 *                   built once per window and serves every output time in it.
 * See docs/flow-integrators.md for the choice and the measurements. */
#include "flow_internal.h"

#include <gsl/gsl_eigen.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_sf_bessel.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Largest mesh the exact integrator takes: its dense eigenvectors need 8 n^2 bytes
 * (4000 nodes: 128 MB) and O(n^3) time. */
#define VM_EXACT_MAX_NODES 4000
/* Memory for the Chebyshev basis, in doubles (32 MB); sets m_cap = budget / n. */
#define VM_CHEB_BUDGET 4000000.0
#define VM_CHEB_MIN_TERMS 32
#define VM_CHEB_MAX_TERMS 1024
#define VM_CHEB_MAX_SOLVES_PER_OUTPUT 4096.0

/* ---- exact ---------------------------------------------------------------------- */

static vm_status setup_exact(vm_flow *f, vm_error *err)
{
    const int n = f->n;
    if (n > VM_EXACT_MAX_NODES)
        return vm_error_set(err, VM_ERR_INVALID,
                            "flow: integrator exact needs a dense eigendecomposition; %d nodes "
                            "is above its limit of %d (8 n^2 bytes, O(n^3) time). Use "
                            "integrator = chebyshev, which is exact to ~1e-12",
                            n, VM_EXACT_MAX_NODES);
    vm_status s = VM_OK;
    gsl_matrix *a = gsl_matrix_calloc((size_t)n, (size_t)n);
    gsl_matrix *q = gsl_matrix_alloc((size_t)n, (size_t)n);
    gsl_vector *lam = gsl_vector_alloc((size_t)n);
    gsl_eigen_symmv_workspace *ws = gsl_eigen_symmv_alloc((size_t)n);
    f->q = malloc(sizeof(double) * (size_t)n * (size_t)n);
    f->lambda = malloc(sizeof(double) * (size_t)n);
    f->mu = malloc(sizeof(double) * (size_t)n);
    f->c = malloc(sizeof(double) * (size_t)n);
    f->ework_exact = malloc(sizeof(double) * (size_t)n);
    if (!a || !q || !lam || !ws || !f->q || !f->lambda || !f->mu || !f->c || !f->ework_exact) {
        s = vm_error_set(err, VM_ERR_NOMEM, "flow: out of memory for the exact integrator "
                         "(%d nodes)", n);
        goto done;
    }
    for (int r = 0; r < n; r++)
        for (int p = f->lp[r]; p < f->lp[r + 1]; p++)
            gsl_matrix_set(a, (size_t)r, (size_t)f->li[p], f->lx[p]);
    int gs = gsl_eigen_symmv(a, lam, q, ws);
    if (gs) {
        s = vm_error_set(err, VM_ERR_SOLVER, "flow: eigendecomposition failed: %s",
                         gsl_strerror(gs));
        goto done;
    }
    /* Row-major copy of Q (column j = eigenvector j), then c = Q^T v(0). */
    for (int r = 0; r < n; r++)
        for (int j = 0; j < n; j++)
            f->q[(size_t)r * n + j] = gsl_matrix_get(q, (size_t)r, (size_t)j);
    for (int j = 0; j < n; j++) {
        const double l = gsl_vector_get(lam, (size_t)j);
        f->lambda[j] = l;
        f->mu[j] = l / (f->p.C * (1.0 + f->p.Rc * l));
        f->c[j] = 0;
    }
    for (int r = 0; r < n; r++) {
        const double vr = f->v[r];
        const double *row = f->q + (size_t)r * n;
        for (int j = 0; j < n; j++)
            f->c[j] += row[j] * vr;
    }
done:
    gsl_matrix_free(a);
    gsl_matrix_free(q);
    gsl_vector_free(lam);
    if (ws)
        gsl_eigen_symmv_free(ws);
    return s;
}

static vm_status advance_exact(vm_flow *f, double t, vm_error *err)
{
    (void)err;
    const int n = f->n;
    for (int j = 0; j < n; j++)
        f->ework_exact[j] = f->c[j] * exp(-f->mu[j] * t);
    for (int r = 0; r < n; r++) {
        const double *row = f->q + (size_t)r * n;
        double s = 0;
        for (int j = 0; j < n; j++)
            s += row[j] * f->ework_exact[j];
        f->v[r] = s;
    }
    f->t = t;
    return VM_OK;
}

/* ---- chebyshev ------------------------------------------------------------------ */

/* Fills c[0..kmax] with e^{-z} I_k(z) and returns the number of terms m (degree) needed
 * for a tail 2 sum_{k>m} c_k below tail_tol, or -1 when that needs more than
 * kmax - VM_CHEB_GUARD terms. Shared with the sensitivity (flow_adjoint.c). */
int vm_flow_cheb_coefficients(double z, int kmax, double tail_tol, double *c, vm_error *err,
                              vm_status *s)
{
    *s = VM_OK;
    if (z == 0) {
        c[0] = 1;
        for (int k = 1; k <= kmax; k++)
            c[k] = 0;
        return 0;
    }
    /* GSL recurs downward from kmax: a start value that underflows zeroes the whole array,
     * so stop where the bound e^{-z} I_k(z) <= (z/2)^k / k! e^{z^2 / (4 (k+1)) - z} drops
     * below 1e-40 (still far from underflow, far below any tolerance). */
    int keff = 1;
    while (keff < kmax && keff * log(z / 2) - lgamma(keff + 1.0) + z * z / (4.0 * (keff + 1)) - z >
                              log(1e-40))
        keff++;
    for (int k = keff + 1; k <= kmax; k++)
        c[k] = 0;
    int gs = gsl_sf_bessel_In_scaled_array(0, keff, z, c);
    if (gs && gs != GSL_EUNDRFLW) {
        *s = vm_error_set(err, VM_ERR_NUMERIC, "flow: Bessel coefficients failed at z = %g: %s",
                          z, gsl_strerror(gs));
        return -1;
    }
    double tail = 0;
    for (int k = kmax; k > 0; k--) {
        tail += 2 * c[k];
        if (tail > tail_tol)
            return k <= kmax - VM_CHEB_GUARD ? k : -1;
    }
    return 0;
}

/* Fills f->bessel[0..m_cap+GUARD] with e^{-z} I_k(z) and returns the number of terms m
 * (degree) needed for a tail 2 sum_{k>m} below tail_tol, or -1 when m_cap is too few. */
static int cheb_terms(vm_flow *f, double z, vm_error *err, vm_status *s)
{
    return vm_flow_cheb_coefficients(z, f->m_cap + VM_CHEB_GUARD, f->tail_tol, f->bessel, err,
                                     s);
}

/* Appends basis vectors up to T_m(Y) v_start. */
static vm_status cheb_extend(vm_flow *f, int m, vm_error *err)
{
    const int n = f->n;
    while (f->m_built < m) {
        const int k = f->m_built; /* have 0..k, build k+1 */
        const double *bk = f->basis + (size_t)k * n;
        double *next = f->basis + (size_t)(k + 1) * n;
        /* Y x = x - kappa Rc L (I + Rc L)^{-1} x: the form without cancellation when
         * Rc L is small (stiff, tiny Rc). */
        vm_status s = vm_flow_solve(f, f->fa, bk, f->tmp, err);
        if (s)
            return s;
        vm_flow_matvec(f, f->tmp, f->tmp2);
        if (k == 0) {
            for (int i = 0; i < n; i++)
                next[i] = bk[i] - f->kappa_rc * f->tmp2[i];
        } else {
            const double *bkm = f->basis + (size_t)(k - 1) * n;
            for (int i = 0; i < n; i++)
                next[i] = 2 * (bk[i] - f->kappa_rc * f->tmp2[i]) - bkm[i];
        }
        f->m_built = k + 1;
    }
    return VM_OK;
}

static vm_status cheb_eval(vm_flow *f, double t, vm_error *err)
{
    const int n = f->n;
    vm_status s;
    const double tau = t - f->t_start;
    const int m = cheb_terms(f, tau * f->z_rate, err, &s);
    if (s)
        return s;
    if (m < 0)
        return vm_error_set(err, VM_ERR_INTERNAL, "flow: chebyshev window exceeded (tau = %g, "
                            "tau_max = %g)", tau, f->tau_max);
    if ((s = cheb_extend(f, m, err)))
        return s;
    for (int i = 0; i < n; i++)
        f->v[i] = 0;
    for (int k = 0; k <= m; k++) {
        const double ck = (k == 0 ? 1.0 : 2.0) * f->bessel[k];
        const double *bk = f->basis + (size_t)k * n;
        for (int i = 0; i < n; i++)
            f->v[i] += ck * bk[i];
    }
    f->t = t;
    return VM_OK;
}

static void cheb_restart(vm_flow *f)
{
    memcpy(f->basis, f->v, sizeof(double) * (size_t)f->n);
    f->m_built = 0;
    f->t_start = f->t;
}

static vm_status setup_chebyshev(vm_flow *f, vm_error *err)
{
    const int n = f->n;
    const double C = f->p.C, Rc = f->p.Rc, lg = f->lambda_g;
    double cap = VM_CHEB_BUDGET / n;
    if (cap > VM_CHEB_MAX_TERMS)
        cap = VM_CHEB_MAX_TERMS;
    if (cap < VM_CHEB_MIN_TERMS)
        cap = VM_CHEB_MIN_TERMS;
    f->m_cap = (int)cap;
    /* Spectrum of M in [0, rho], rho = lg / (C (1 + Rc lg)); Y = I - (2/rho) M maps it to
     * [-1, 1]. M = (1/C) L (I + Rc L)^{-1}, so kappa Rc = 2 / (rho C). */
    const double rho = lg / (C * (1.0 + Rc * lg));
    f->kappa_rc = 2.0 / (rho * C);
    f->z_rate = rho / 2.0;
    /* Truncation error in the 2-norm is at most tail * |v_start|_2 <= tail sqrt(n) |v|_inf. */
    f->tail_tol = 1e-13 / sqrt((double)n);
    f->basis = malloc(sizeof(double) * (size_t)(f->m_cap + 1) * (size_t)n);
    f->bessel = malloc(sizeof(double) * (size_t)(f->m_cap + VM_CHEB_GUARD + 1));
    if (!f->basis || !f->bessel)
        return vm_error_set(err, VM_ERR_NOMEM, "flow: out of memory for the chebyshev basis "
                            "(%d x %d)", f->m_cap + 1, n);
    /* Longest window: the largest z whose series fits in m_cap terms (bisection). */
    vm_status s;
    double lo = 0, hi = 1;
    while (cheb_terms(f, hi, err, &s) >= 0 && !s)
        hi *= 2;
    if (s)
        return s;
    for (int it = 0; it < 60; it++) {
        const double mid = 0.5 * (lo + hi);
        const int m = cheb_terms(f, mid, err, &s);
        if (s)
            return s;
        if (m >= 0)
            lo = mid;
        else
            hi = mid;
    }
    f->tau_max = lo / f->z_rate;
    /* A network whose fastest rate rho is huge against the output spacing (tiny C Rc)
     * would need thousands of solves per output: say so instead of crawling. */
    const double solves_per_output = f->m_cap * f->p.output_every / f->tau_max;
    if (solves_per_output > VM_CHEB_MAX_SOLVES_PER_OUTPUT)
        return vm_error_set(err, VM_ERR_INVALID,
                            "flow: the network is too stiff for integrator chebyshev: its "
                            "fastest decay rate %.3g (C Rc = %.3g) needs about %.0f solves per "
                            "output step of %g. Use integrator = bdf2 (L-stable) with dt "
                            "about output_every / 100, or exact on a small mesh",
                            rho, C * Rc, solves_per_output, f->p.output_every);
    cheb_restart(f);
    return VM_OK;
}

static vm_status advance_chebyshev(vm_flow *f, double t, vm_error *err)
{
    vm_status s;
    while (t - f->t_start > f->tau_max) {
        /* Restart the window at the latest state; when that is the window's start, first
         * go as far as the window reaches. */
        if (f->t > f->t_start) {
            cheb_restart(f);
            continue;
        }
        if ((s = cheb_eval(f, f->t_start + f->tau_max, err)))
            return s;
        cheb_restart(f);
    }
    return cheb_eval(f, t, err);
}

/* ---- fixed step ----------------------------------------------------------------- */

/* rhs = (I + alpha L) x */
static void apply_shifted(vm_flow *f, double alpha, const double *x, double *rhs)
{
    vm_flow_matvec(f, x, rhs);
    for (int i = 0; i < f->n; i++)
        rhs[i] = x[i] + alpha * rhs[i];
}

static vm_status step_euler(vm_flow *f, vm_error *err)
{
    const double dt = f->p.dt, C = f->p.C;
    const int n = f->n;
    vm_status s = vm_flow_solve(f, f->fa, f->v, f->tmp, err);
    if (s)
        return s;
    vm_flow_matvec(f, f->tmp, f->tmp2);
    for (int i = 0; i < n; i++)
        f->v[i] -= dt / C * f->tmp2[i];
    return VM_OK;
}

static vm_status step_backward_euler(vm_flow *f, vm_error *err)
{
    apply_shifted(f, f->p.Rc, f->v, f->tmp);
    return vm_flow_solve(f, f->fk, f->tmp, f->v, err);
}

static vm_status step_crank_nicolson(vm_flow *f, vm_error *err)
{
    const double dt = f->p.dt, C = f->p.C, Rc = f->p.Rc;
    apply_shifted(f, Rc - dt / (2 * C), f->v, f->tmp);
    return vm_flow_solve(f, f->fk, f->tmp, f->v, err);
}

static vm_status step_bdf2(vm_flow *f, vm_error *err)
{
    const double Rc = f->p.Rc;
    const int n = f->n;
    if (f->step == 0) {
        memcpy(f->v_prev, f->v, sizeof(double) * (size_t)n);
        apply_shifted(f, Rc, f->v, f->tmp);
        return vm_flow_solve(f, f->fk1, f->tmp, f->v, err);
    }
    for (int i = 0; i < n; i++) {
        const double vi = f->v[i];
        f->tmp2[i] = (4 * vi - f->v_prev[i]) / 3;
        f->v_prev[i] = vi;
    }
    apply_shifted(f, Rc, f->tmp2, f->tmp);
    return vm_flow_solve(f, f->fk, f->tmp, f->v, err);
}

static vm_status advance_fixed(vm_flow *f, double t, vm_error *err)
{
    const double dt = f->p.dt;
    const double steps = nearbyint(t / dt);
    if (fabs(steps * dt - t) > 1e-9 * fmax(fabs(t), dt) || steps > 9e15)
        return vm_error_set(err, VM_ERR_INVALID,
                            "flow: t = %.17g is not a whole number of steps dt = %g; choose "
                            "output_every as a multiple of dt",
                            t, dt);
    const long target = (long)steps;
    vm_status s;
    while (f->step < target) {
        if ((s = f->type->step(f, err)))
            return s;
        f->step++;
        /* A blow-up shows as inf/nan long before the output time: stop early. */
        if ((f->step & 1023) == 0 && !isfinite(f->v[f->source])) {
            f->t = f->step * dt;
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "flow: non-finite state at the source at t = %g (integrator "
                                "%s, dt = %g)",
                                f->t, f->type->name, dt);
        }
    }
    f->t = t;
    return VM_OK;
}

/* ---- set-up of the fixed-step integrators ---------------------------------------- */

static vm_status setup_euler(vm_flow *f, vm_error *err)
{
    const vm_flow_params *params = &f->p;
    const double bound = vm_flow_stability_bound(f);
    if (!(params->dt < bound))
        return vm_error_set(err, VM_ERR_UNSTABLE,
                            "flow: explicit euler with dt = %g is unstable on this network: "
                            "it needs dt < %.6g (2 C (1 + Rc lambda) / lambda with lambda = "
                            "%.6g, the Gershgorin bound on L's largest eigenvalue; the safe "
                            "bound 2 C Rc = %.6g). Lower dt or use integrator = bdf2 "
                            "(implicit) or chebyshev (default, exact)",
                            params->dt, bound, f->lambda_g, 2 * params->C * params->Rc);
    return VM_OK;
}

static vm_status setup_backward_euler(vm_flow *f, vm_error *err)
{
    return vm_flow_factor(f, f->p.Rc + f->p.dt / f->p.C, &f->fk, err);
}

static vm_status setup_crank_nicolson(vm_flow *f, vm_error *err)
{
    return vm_flow_factor(f, f->p.Rc + f->p.dt / (2 * f->p.C), &f->fk, err);
}

static vm_status setup_bdf2(vm_flow *f, vm_error *err)
{
    const double dt = f->p.dt, C = f->p.C, Rc = f->p.Rc;
    vm_status s = vm_flow_factor(f, Rc + dt / C, &f->fk1, err);
    return s ? s : vm_flow_factor(f, Rc + 2 * dt / (3 * C), &f->fk, err);
}

/* ---- the method tables ----------------------------------------------------------- */

const vm_flow_integrator_type vm_flow_euler = {"euler", setup_euler, advance_fixed, step_euler};
const vm_flow_integrator_type vm_flow_backward_euler = {"backward_euler", setup_backward_euler,
                                                        advance_fixed, step_backward_euler};
const vm_flow_integrator_type vm_flow_crank_nicolson = {"crank_nicolson", setup_crank_nicolson,
                                                        advance_fixed, step_crank_nicolson};
const vm_flow_integrator_type vm_flow_bdf2 = {"bdf2", setup_bdf2, advance_fixed, step_bdf2};
const vm_flow_integrator_type vm_flow_exact = {"exact", setup_exact, advance_exact, NULL};
const vm_flow_integrator_type vm_flow_chebyshev = {"chebyshev", setup_chebyshev,
                                                   advance_chebyshev, NULL};
