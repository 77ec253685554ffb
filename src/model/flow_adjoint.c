/* Exact sensitivity of a linear functional of the relative fluid to every edge conductance,
 * by the adjoint of the linear network (see flow.h and docs/flow-integrators.md).
 *
 * With L = sum_e g_e b_e b_e^T + (1/Rp) e_s e_s^T (b_e = e_a - e_b), A = I + Rc L and
 * M = (1/C) L A^{-1}, v = V - Pp obeys dv/dt = -M v. Since I - Rc L A^{-1} = A^{-1},
 * dM/dg_e = (1/C) A^{-1} b_e b_e^T A^{-1}, and for J = sum_j lambda_j . w(t_j)
 *
 *   dJ/dg_e = -(1/C) int_0^{t_K} (b_e^T A^{-1} mu(s)) (b_e^T A^{-1} v(s)) ds,
 *   mu(s)   = sum_{j : t_j >= s} exp(-(t_j - s) M) lambda_j / Pp,
 *
 * the product of the edge's pressure drop in the forward flow (A^{-1} v = P - Pp) and in the
 * adjoint one. v(0) does not depend on g for either initial condition (L 1 = e_s / Rp), so
 * there is no start term (there is one for 1/Rp with the zero-pressure start). The adjoint
 * is swept backwards once, from t_K to 0, jumping by lambda_j / Pp at each t_j; the forward
 * states at the quadrature nodes are stored.
 *
 * Both propagations are Chebyshev series of exp(-tau M) in Y = I - (2/rho) M, as the
 * chebyshev integrator (same coefficients, same tail bound), streamed: the basis vectors
 * T_k(Y) x are not kept, each is added into every node it serves as it is made, and the
 * solve A^{-1} T_k(Y) x the recurrence needs anyway gives the pressures for free. The time
 * integral is composite Gauss-Legendre on each interval (t_{j-1}, t_j): the integrand is a
 * sum of exp(alpha s) with |alpha| < rho (rho bounds M's spectrum), so the panel length and
 * the number of points follow from an a-priori bound (gl_log_bound). */
#include "flow_internal.h"

#include <gsl/gsl_errno.h>
#include <gsl/gsl_integration.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Gauss-Legendre points per panel, at most; and the a-priori relative error of one panel
 * on one exponential mode pair (see gl_log_bound). */
#define VM_ADJ_MAX_POINTS 16
#define VM_ADJ_QUAD_TOL 1e-14
/* Chebyshev degree of one window of the streamed series. */
#define VM_ADJ_CHEB_CAP 1024
/* Coefficients one window may hold (all its points' series), in doubles (16 MB): a longer
 * run restarts the series at the window's last point. */
#define VM_ADJ_TAB_BUDGET 2000000
/* Quadrature nodes times nodes of the mesh (the stored forward states), at most. */
#define VM_ADJ_MAX_STORE 1.0e8

/* Log of the bound on the relative error of p-point Gauss-Legendre on one panel of length
 * h for f(s) = exp(alpha s), x = |alpha| h: the remainder h^{2p+1} (p!)^4 / ((2p+1)
 * ((2p)!)^3) f^{(2p)}(xi) is at most x^{2p} (p!)^4 / ((2p+1) ((2p)!)^3) h max|f|, and
 * h max|f| <= (1 + x) int |f| over the panel. */
static double gl_log_bound(int p, double x)
{
    if (x <= 0)
        return -INFINITY;
    return log1p(x) + 2.0 * p * log(x) + 4.0 * lgamma(p + 1.0) - log(2.0 * p + 1.0) -
           3.0 * lgamma(2.0 * p + 1.0);
}

typedef struct adj_work {
    vm_flow *f;
    int n, kmax;
    double z_rate, kappa_rc, tail_tol, tau_max;
    double *coef;         /* kmax + 1: scratch for one point's coefficients */
    double *tab;          /* coefficients of a window's points, concatenated */
    size_t tab_len, tab_cap;
    int *deg;             /* per window point: degree */
    size_t *off;          /* per window point: offset in tab */
    int pts_cap;
    double *start, *tkm, *tk, *tkp, *u, *lu, *xacc;
} adj_work;

static vm_status work_alloc(adj_work *w, vm_flow *f, vm_error *err)
{
    memset(w, 0, sizeof *w);
    w->f = f;
    w->n = f->n;
    w->kmax = VM_ADJ_CHEB_CAP + VM_CHEB_GUARD;
    const double C = f->p.C, Rc = f->p.Rc, lg = f->lambda_g;
    /* As the chebyshev integrator: spectrum of M in [0, rho], Y = I - (2/rho) M. */
    const double rho = lg / (C * (1.0 + Rc * lg));
    w->z_rate = rho / 2.0;
    w->kappa_rc = 2.0 / (rho * C);
    w->tail_tol = 1e-13 / sqrt((double)f->n);
    const size_t n = (size_t)f->n;
    w->coef = malloc(sizeof(double) * (size_t)(w->kmax + 1));
    w->start = malloc(sizeof(double) * n);
    w->tkm = malloc(sizeof(double) * n);
    w->tk = malloc(sizeof(double) * n);
    w->tkp = malloc(sizeof(double) * n);
    w->u = malloc(sizeof(double) * n);
    w->lu = malloc(sizeof(double) * n);
    w->xacc = malloc(sizeof(double) * n);
    if (!w->coef || !w->start || !w->tkm || !w->tk || !w->tkp || !w->u || !w->lu || !w->xacc)
        return vm_error_set(err, VM_ERR_NOMEM, "flow sensitivity: out of memory (%d nodes)",
                            f->n);
    /* Longest window: the largest z whose series fits in VM_ADJ_CHEB_CAP terms. */
    vm_status s;
    double lo = 0, hi = 1;
    while (vm_flow_cheb_coefficients(hi, w->kmax, w->tail_tol, w->coef, err, &s) >= 0 && !s)
        hi *= 2;
    if (s)
        return s;
    for (int it = 0; it < 60; it++) {
        const double mid = 0.5 * (lo + hi);
        const int m = vm_flow_cheb_coefficients(mid, w->kmax, w->tail_tol, w->coef, err, &s);
        if (s)
            return s;
        if (m >= 0)
            lo = mid;
        else
            hi = mid;
    }
    w->tau_max = lo / w->z_rate;
    return VM_OK;
}

static void work_free(adj_work *w)
{
    free(w->coef);
    free(w->tab);
    free(w->deg);
    free(w->off);
    free(w->start);
    free(w->tkm);
    free(w->tk);
    free(w->tkp);
    free(w->u);
    free(w->lu);
    free(w->xacc);
}

/* Appends the coefficients of one point at offset tau from the window start; returns its
 * degree, or -1 when the window cannot reach it (or, with `budget`, when the window's table
 * is full and already has a point). */
static int window_add(adj_work *w, int slot, double tau, int budget, vm_error *err,
                      vm_status *s)
{
    const int m = vm_flow_cheb_coefficients(tau * w->z_rate, w->kmax, w->tail_tol, w->coef, err, s);
    if (*s || m < 0)
        return -1;
    if (budget && slot > 0 && w->tab_len + (size_t)m + 1 > VM_ADJ_TAB_BUDGET)
        return -1;
    if (slot >= w->pts_cap) {
        const int cap = w->pts_cap ? 2 * w->pts_cap : 64;
        int *deg = realloc(w->deg, sizeof(int) * (size_t)cap);
        if (deg)
            w->deg = deg;
        size_t *off = realloc(w->off, sizeof(size_t) * (size_t)cap);
        if (off)
            w->off = off;
        if (!deg || !off) {
            *s = vm_error_set(err, VM_ERR_NOMEM, "flow sensitivity: out of memory");
            return -1;
        }
        w->pts_cap = cap;
    }
    if (w->tab_len + (size_t)m + 1 > w->tab_cap) {
        size_t cap = w->tab_cap ? 2 * w->tab_cap : 4096;
        while (cap < w->tab_len + (size_t)m + 1)
            cap *= 2;
        double *tab = realloc(w->tab, sizeof(double) * cap);
        if (!tab) {
            *s = vm_error_set(err, VM_ERR_NOMEM, "flow sensitivity: out of memory");
            return -1;
        }
        w->tab = tab;
        w->tab_cap = cap;
    }
    w->deg[slot] = m;
    w->off[slot] = w->tab_len;
    for (int k = 0; k <= m; k++)
        w->tab[w->tab_len + (size_t)k] = (k == 0 ? 1.0 : 2.0) * w->coef[k];
    w->tab_len += (size_t)m + 1;
    return m;
}

/* x(tau) = exp(-tau M) x0 at the offsets tau[0] <= ... <= tau[nq-1] (>= 0): writes
 * A^{-1} x(tau_q) to out + q n, and, when x_end is not NULL, x(tau_end) to x_end
 * (tau_end >= tau[nq-1]). x0 may alias x_end. Windows restart as the chebyshev
 * integrator's do, at the latest point reached: when the series would need more than
 * VM_ADJ_CHEB_CAP terms, or the window's coefficients more than VM_ADJ_TAB_BUDGET. */
static vm_status propagate(adj_work *w, const double *x0, int nq, const double *tau,
                           double *out, double tau_end, double *x_end, vm_error *err)
{
    const int n = w->n;
    vm_flow *f = w->f;
    vm_status s = VM_OK;
    memcpy(w->start, x0, sizeof(double) * (size_t)n);
    memset(out, 0, sizeof(double) * (size_t)nq * (size_t)n);
    double t0 = 0;
    int q = 0, need_end = x_end != NULL;
    while (q < nq || need_end) {
        /* Points of this window: nodes q .. j-1, then one row (slot j - q) whose state x
         * is wanted: the end, or the restart point. */
        w->tab_len = 0;
        int j = q;
        for (; j < nq; j++) {
            const int m = window_add(w, j - q, tau[j] - t0, 1, err, &s);
            if (s)
                return s;
            if (m < 0)
                break;
        }
        const int nw = j - q;
        int x_row = -1, is_end = 0;
        double t_next = t0;
        if (j == nq && need_end) {
            const int m = window_add(w, nw, tau_end - t0, 0, err, &s);
            if (s)
                return s;
            if (m >= 0) {
                x_row = nw;
                is_end = 1;
            }
        }
        if (!is_end && (j < nq || need_end)) {
            /* Restart at the last node reached, or as far as a window goes. */
            t_next = nw > 0 ? tau[j - 1] : t0 + w->tau_max;
            const int m = window_add(w, nw, t_next - t0, 0, err, &s);
            if (s)
                return s;
            if (m < 0)
                return vm_error_set(err, VM_ERR_INTERNAL, "flow sensitivity: chebyshev "
                                    "window exceeded (tau = %g)", t_next - t0);
            x_row = nw;
        }
        int mw = 0;
        for (int r = 0; r < nw + (x_row >= 0); r++)
            if (w->deg[r] > mw)
                mw = w->deg[r];
        if (x_row >= 0)
            memset(w->xacc, 0, sizeof(double) * (size_t)n);
        /* Three-term recurrence T_{k+1} = 2 Y T_k - T_{k-1}, Y x = x - kappa Rc L A^{-1} x;
         * u = A^{-1} T_k serves both the recurrence and the pressures. */
        memcpy(w->tk, w->start, sizeof(double) * (size_t)n);
        for (int k = 0; k <= mw; k++) {
            if ((s = vm_flow_solve(f, f->fa, w->tk, w->u, err)))
                return s;
            for (int r = 0; r < nw; r++)
                if (w->deg[r] >= k) {
                    const double c = w->tab[w->off[r] + (size_t)k];
                    double *o = out + (size_t)(q + r) * (size_t)n;
                    for (int i = 0; i < n; i++)
                        o[i] += c * w->u[i];
                }
            if (x_row >= 0 && w->deg[x_row] >= k) {
                const double c = w->tab[w->off[x_row] + (size_t)k];
                for (int i = 0; i < n; i++)
                    w->xacc[i] += c * w->tk[i];
            }
            if (k == mw)
                break;
            vm_flow_matvec(f, w->u, w->lu);
            if (k == 0) {
                for (int i = 0; i < n; i++)
                    w->tkp[i] = w->tk[i] - w->kappa_rc * w->lu[i];
            } else {
                for (int i = 0; i < n; i++)
                    w->tkp[i] = 2 * (w->tk[i] - w->kappa_rc * w->lu[i]) - w->tkm[i];
            }
            double *tmp = w->tkm;
            w->tkm = w->tk;
            w->tk = w->tkp;
            w->tkp = tmp;
        }
        q = j;
        if (is_end) {
            memcpy(x_end, w->xacc, sizeof(double) * (size_t)n);
            need_end = 0;
        } else if (x_row >= 0) {
            memcpy(w->start, w->xacc, sizeof(double) * (size_t)n);
            t0 = t_next;
        }
    }
    return VM_OK;
}

static vm_status check_input(const vm_flow *f, const vm_mesh *mesh, int n_times,
                             const double *times, const double *lambda, const double *grad,
                             vm_error *err)
{
    if (!f || !mesh || !times || !lambda || !grad)
        return vm_error_set(err, VM_ERR_INVALID, "flow sensitivity: flow, mesh, times, lambda "
                            "or grad is NULL");
    if (mesh->n_nodes != f->n || mesh->source != f->source ||
        f->lp[f->n] != 2 * mesh->n_edges + f->n)
        return vm_error_set(err, VM_ERR_INVALID,
                            "flow sensitivity: the mesh (%d nodes, %d edges) is not the one "
                            "the flow was built on (%d nodes)",
                            mesh->n_nodes, mesh->n_edges, f->n);
    if (n_times < 1)
        return vm_error_set(err, VM_ERR_INVALID, "flow sensitivity: n_times = %d: needs at "
                            "least one target time", n_times);
    for (int j = 0; j < n_times; j++) {
        if (!(isfinite(times[j]) && times[j] > 0))
            return vm_error_set(err, VM_ERR_INVALID, "flow sensitivity: times[%d] = %g: must "
                                "be positive and finite", j, times[j]);
        if (j > 0 && !(times[j] > times[j - 1]))
            return vm_error_set(err, VM_ERR_INVALID, "flow sensitivity: times[%d] = %g after "
                                "times[%d] = %g: times must be strictly increasing",
                                j, times[j], j - 1, times[j - 1]);
    }
    for (size_t k = 0; k < (size_t)n_times * (size_t)f->n; k++)
        if (!isfinite(lambda[k]))
            return vm_error_set(err, VM_ERR_INVALID, "flow sensitivity: lambda[%zu] (time %zu, "
                                "node %zu) = %g: must be finite",
                                k, k / (size_t)f->n, k % (size_t)f->n, lambda[k]);
    return VM_OK;
}

/* Composite Gauss-Legendre layout over (t_{j-1}, t_j), j = 1..K: panel count and points per
 * panel per interval. Returns the total node count, or -1 when it exceeds the limit. */
static long quad_layout(double rho, int n_times, const double *times, int *n_pan, int *n_pt)
{
    const double log_tol = log(VM_ADJ_QUAD_TOL);
    /* Longest panel (in x = rho h) the largest rule covers. */
    double lo = 0, hi = 1;
    while (gl_log_bound(VM_ADJ_MAX_POINTS, hi) <= log_tol)
        hi *= 2;
    for (int it = 0; it < 60; it++) {
        const double mid = 0.5 * (lo + hi);
        if (gl_log_bound(VM_ADJ_MAX_POINTS, mid) <= log_tol)
            lo = mid;
        else
            hi = mid;
    }
    long total = 0;
    for (int j = 0; j < n_times; j++) {
        const double x = rho * (times[j] - (j ? times[j - 1] : 0.0));
        const double panels = fmax(1.0, ceil(x / lo));
        if (panels > 1e7)
            return -1;
        n_pan[j] = (int)panels;
        const double xp = x / panels;
        int p = 1;
        while (p < VM_ADJ_MAX_POINTS && gl_log_bound(p, xp) > log_tol)
            p++;
        n_pt[j] = p;
        total += (long)n_pan[j] * p;
        if (total > 100000000L)
            return -1;
    }
    return total;
}

vm_status vm_flow_sensitivity_full(vm_flow *f, const vm_mesh *mesh, int n_times,
                                   const double *times, const double *lambda, double *grad,
                                   double *grad_source, vm_error *err)
{
    vm_status s = check_input(f, mesh, n_times, times, lambda, grad, err);
    if (s)
        return s;
    const int n = f->n, ne = mesh->n_edges;
    const double Pp = f->p.Pp, C = f->p.C;
    adj_work w;
    int *n_pan = NULL, *n_pt = NULL;
    long *first = NULL;
    double *s_node = NULL, *w_node = NULL, *tau = NULL, *fwd = NULL, *adj = NULL, *state = NULL;
    gsl_integration_glfixed_table *gl[VM_ADJ_MAX_POINTS + 1] = {0};
    if ((s = work_alloc(&w, f, err)))
        goto done;
    const double rho = 2.0 * w.z_rate;

    n_pan = malloc(sizeof(int) * (size_t)n_times);
    n_pt = malloc(sizeof(int) * (size_t)n_times);
    first = malloc(sizeof(long) * (size_t)(n_times + 1));
    if (!n_pan || !n_pt || !first) {
        s = vm_error_set(err, VM_ERR_NOMEM, "flow sensitivity: out of memory");
        goto done;
    }
    const long nq = quad_layout(rho, n_times, times, n_pan, n_pt);
    if (nq < 0 || (double)nq * n > VM_ADJ_MAX_STORE) {
        s = vm_error_set(err, VM_ERR_INVALID,
                         "flow sensitivity: t = %g is %.3g times the fastest decay time of "
                         "this network (C Rc = %g): the quadrature would store more than "
                         "%.0e values",
                         times[n_times - 1], rho * times[n_times - 1], C * f->p.Rc,
                         VM_ADJ_MAX_STORE);
        goto done;
    }

    /* Nodes in increasing time; first[j] is interval j's first node. */
    s_node = malloc(sizeof(double) * (size_t)nq);
    w_node = malloc(sizeof(double) * (size_t)nq);
    tau = malloc(sizeof(double) * (size_t)nq);
    fwd = malloc(sizeof(double) * (size_t)nq * (size_t)n);
    state = malloc(sizeof(double) * (size_t)n);
    if (!s_node || !w_node || !tau || !fwd || !state) {
        s = vm_error_set(err, VM_ERR_NOMEM, "flow sensitivity: out of memory (%ld quadrature "
                         "nodes x %d nodes)", nq, n);
        goto done;
    }
    long q = 0, max_int = 0;
    for (int j = 0; j < n_times; j++) {
        const int p = n_pt[j];
        if (!gl[p] && !(gl[p] = gsl_integration_glfixed_table_alloc((size_t)p))) {
            s = vm_error_set(err, VM_ERR_NOMEM, "flow sensitivity: out of memory (Gauss-"
                             "Legendre table of %d points)", p);
            goto done;
        }
        first[j] = q;
        const double a = j ? times[j - 1] : 0.0, h = (times[j] - a) / n_pan[j];
        for (int k = 0; k < n_pan[j]; k++) {
            const double pa = a + k * h, pb = k + 1 == n_pan[j] ? times[j] : a + (k + 1) * h;
            /* GSL lists the points symmetric pairs first: sort each panel's into order. */
            const long q0 = q;
            for (int i = 0; i < p; i++, q++) {
                double xi, wi;
                const int gs = gsl_integration_glfixed_point(pa, pb, (size_t)i, &xi, &wi, gl[p]);
                if (gs) {
                    s = vm_error_set(err, VM_ERR_INTERNAL, "flow sensitivity: Gauss-Legendre "
                                     "point %d of %d failed: %s", i, p, gsl_strerror(gs));
                    goto done;
                }
                long r = q;
                while (r > q0 && s_node[r - 1] > xi) {
                    s_node[r] = s_node[r - 1];
                    w_node[r] = w_node[r - 1];
                    r--;
                }
                s_node[r] = xi;
                w_node[r] = wi;
            }
        }
        if (q - first[j] > max_int)
            max_int = q - first[j];
    }
    first[n_times] = q;

    /* Forward: v(0) as vm_flow_create sets it (independent of g, see the top). */
    for (int i = 0; i < n; i++)
        state[i] = -Pp;
    if (f->p.initial == VM_INITIAL_ZERO_PRESSURE) {
        vm_flow_matvec(f, state, w.u);
        for (int i = 0; i < n; i++)
            state[i] += f->p.Rc * w.u[i];
    }
    if ((s = propagate(&w, state, (int)nq, s_node, fwd, 0, NULL, err)))
        goto done;

    /* Adjoint, swept backwards: on (t_{j-1}, t_j], mu(s) = exp(-(t_j - s) M) mu(t_j), with
     * mu(t_j) = lambda_j / Pp + (what later targets propagated back to t_j). */
    adj = malloc(sizeof(double) * (size_t)max_int * (size_t)n);
    if (!adj) {
        s = vm_error_set(err, VM_ERR_NOMEM, "flow sensitivity: out of memory");
        goto done;
    }
    for (int e = 0; e < ne; e++)
        grad[e] = 0;
    double src = 0;
    for (int i = 0; i < n; i++)
        state[i] = 0;
    for (int j = n_times - 1; j >= 0; j--) {
        const double *lj = lambda + (size_t)j * (size_t)n;
        for (int i = 0; i < n; i++)
            state[i] += lj[i] / Pp;
        const long q0 = first[j], q1 = first[j + 1];
        const int m = (int)(q1 - q0);
        for (int r = 0; r < m; r++)
            tau[r] = times[j] - s_node[q1 - 1 - r];
        const double len = times[j] - (j ? times[j - 1] : 0.0);
        /* mu(0) is needed only for the zero-pressure start's dependence on Rp. */
        const int want_start = grad_source && f->p.initial == VM_INITIAL_ZERO_PRESSURE;
        if ((s = propagate(&w, state, m, tau, adj, len, j || want_start ? state : NULL, err)))
            goto done;
        for (int r = 0; r < m; r++) {
            const long qq = q1 - 1 - r;
            const double wq = w_node[qq];
            const double *a = fwd + (size_t)qq * (size_t)n, *b = adj + (size_t)r * (size_t)n;
            for (int e = 0; e < ne; e++) {
                const int ea = mesh->edges[2 * e], eb = mesh->edges[2 * e + 1];
                grad[e] += wq * (a[ea] - a[eb]) * (b[ea] - b[eb]);
            }
            /* The source resistor: b = e_s in the same formula, g = 1/Rp. */
            src += wq * a[f->source] * b[f->source];
        }
    }
    for (int e = 0; e < ne; e++)
        grad[e] *= -1.0 / C;
    if (grad_source) {
        *grad_source = -src / C;
        /* zero_pressure: v(0) = -Pp (1 + (Rc/Rp) e_s) moves with 1/Rp by -Pp Rc e_s, which
         * changes J by mu(0) . dv(0) (state now holds mu(0)). */
        if (f->p.initial == VM_INITIAL_ZERO_PRESSURE)
            *grad_source -= Pp * f->p.Rc * state[f->source];
    }
done:
    for (int p = 0; p <= VM_ADJ_MAX_POINTS; p++)
        if (gl[p])
            gsl_integration_glfixed_table_free(gl[p]);
    work_free(&w);
    free(n_pan);
    free(n_pt);
    free(first);
    free(s_node);
    free(w_node);
    free(tau);
    free(fwd);
    free(adj);
    free(state);
    return s;
}

vm_status vm_flow_sensitivity(vm_flow *f, const vm_mesh *mesh, int n_times, const double *times,
                              const double *lambda, double *grad, vm_error *err)
{
    return vm_flow_sensitivity_full(f, mesh, n_times, times, lambda, grad, NULL, err);
}

vm_status vm_flow_sensitivity_resistance(vm_flow *f, const vm_mesh *mesh, int n_times,
                                         const double *times, const double *lambda,
                                         double *grad, vm_error *err)
{
    vm_status s = vm_flow_sensitivity(f, mesh, n_times, times, lambda, grad, err);
    if (s)
        return s;
    /* g_e is minus the off-diagonal entry (a, b) of L, stored as -(1 / R_e) exactly. */
    for (int e = 0; e < mesh->n_edges; e++) {
        const int a = mesh->edges[2 * e], b = mesh->edges[2 * e + 1];
        double g = NAN;
        for (int p = f->lp[a]; p < f->lp[a + 1]; p++)
            if (f->li[p] == b)
                g = -f->lx[p];
        if (!isfinite(g))
            return vm_error_set(err, VM_ERR_INVALID, "flow sensitivity: edge %d (%d-%d) is not "
                                "in the flow's network", e, a, b);
        grad[e] *= -g * g;
    }
    return VM_OK;
}
