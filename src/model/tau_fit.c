/* Time-constant fit y(t) = a - B exp(-t / tau) (docs/model.md §2, "Time constant").
 *
 * For a fixed rate k = 1/tau the model is linear in (a, B), so a coarse scan over log k
 * with the linear least-squares (a, B) at each k gives a start inside the basin; GSL's
 * trust-region solver (gsl_multifit_nlinear) then refines (a, B, k) jointly. */
#include "veinmorph/flow.h"
#include "model/init.h"

#include <gsl/gsl_errno.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>
#include <math.h>
#include <stddef.h>

typedef struct fit_data {
    const double *t, *y;
    int n;
} fit_data;

static int fit_f(const gsl_vector *x, void *data, gsl_vector *r)
{
    const fit_data *d = data;
    const double a = gsl_vector_get(x, 0), B = gsl_vector_get(x, 1), k = gsl_vector_get(x, 2);
    for (int i = 0; i < d->n; i++)
        gsl_vector_set(r, (size_t)i, a - B * exp(-k * d->t[i]) - d->y[i]);
    return GSL_SUCCESS;
}

static int fit_df(const gsl_vector *x, void *data, gsl_matrix *J)
{
    const fit_data *d = data;
    const double B = gsl_vector_get(x, 1), k = gsl_vector_get(x, 2);
    for (int i = 0; i < d->n; i++) {
        const double e = exp(-k * d->t[i]);
        gsl_matrix_set(J, (size_t)i, 0, 1.0);
        gsl_matrix_set(J, (size_t)i, 1, -e);
        gsl_matrix_set(J, (size_t)i, 2, B * d->t[i] * e);
    }
    return GSL_SUCCESS;
}

/* Linear least squares for (a, B) at rate k; returns the sum of squared residuals. */
static double linear_ab(const double *t, const double *y, int n, double k, double *a, double *B)
{
    double s1 = n, se = 0, see = 0, sy = 0, sey = 0;
    for (int i = 0; i < n; i++) {
        const double e = exp(-k * t[i]);
        se += e;
        see += e * e;
        sy += y[i];
        sey += e * y[i];
    }
    /* y = a + b e with b = -B: normal equations. */
    const double det = s1 * see - se * se;
    if (!(fabs(det) > 0)) {
        *a = sy / n;
        *B = 0;
    } else {
        *a = (see * sy - se * sey) / det;
        *B = -(s1 * sey - se * sy) / det;
    }
    double ss = 0;
    for (int i = 0; i < n; i++) {
        const double r = *a - *B * exp(-k * t[i]) - y[i];
        ss += r * r;
    }
    return ss;
}

vm_status vm_fit_tau(const double *t, const double *y, int n, vm_tau_fit *out, vm_error *err)
{
    const vm_status init = vm_require_init("vm_fit_tau", err);
    if (init != VM_OK)
        return init;
    if (!t || !y || !out || n < 4)
        return vm_error_set(err, VM_ERR_INVALID, "tau fit: needs at least 4 points (got %d)", n);
    for (int i = 0; i < n; i++)
        if (!isfinite(t[i]) || !isfinite(y[i]) || (i > 0 && !(t[i] > t[i - 1])))
            return vm_error_set(err, VM_ERR_INVALID,
                                "tau fit: point %d (t = %g, y = %g) is not finite or t does "
                                "not increase",
                                i, t[i], y[i]);
    const double span = t[n - 1] - t[0];
    /* Scan tau from span/1000 to 1000 span, log-spaced. */
    double best_k = 1.0 / span, best_ss = INFINITY, a0 = 0, B0 = 0;
    for (int j = 0; j <= 120; j++) {
        const double tau = span * pow(10.0, -3.0 + 6.0 * j / 120.0);
        double a, B;
        const double ss = linear_ab(t, y, n, 1.0 / tau, &a, &B);
        if (ss < best_ss) {
            best_ss = ss;
            best_k = 1.0 / tau;
            a0 = a;
            B0 = B;
        }
    }
    if (B0 == 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "tau fit: the series shows no exponential approach (constant?)");

    vm_status s = VM_OK;
    fit_data d = {t, y, n};
    gsl_multifit_nlinear_fdf fdf = {0};
    fdf.f = fit_f;
    fdf.df = fit_df;
    fdf.n = (size_t)n;
    fdf.p = 3;
    fdf.params = &d;
    gsl_multifit_nlinear_parameters par = gsl_multifit_nlinear_default_parameters();
    gsl_multifit_nlinear_workspace *w =
        gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &par, (size_t)n, 3);
    gsl_vector *x = gsl_vector_alloc(3);
    if (!w || !x) {
        s = vm_error_set(err, VM_ERR_NOMEM, "tau fit: out of memory (%d points)", n);
        goto done;
    }
    gsl_vector_set(x, 0, a0);
    gsl_vector_set(x, 1, B0);
    gsl_vector_set(x, 2, best_k);
    int gs = gsl_multifit_nlinear_init(x, &fdf, w);
    int info = 0;
    if (!gs)
        gs = gsl_multifit_nlinear_driver(200, 1e-12, 1e-12, 1e-12, NULL, NULL, &info, w);
    const gsl_vector *xs = gsl_multifit_nlinear_position(w);
    const gsl_vector *r = gsl_multifit_nlinear_residual(w);
    double ss = 0;
    for (int i = 0; i < n; i++)
        ss += gsl_vector_get(r, (size_t)i) * gsl_vector_get(r, (size_t)i);
    out->a = gsl_vector_get(xs, 0);
    out->B = gsl_vector_get(xs, 1);
    out->tau = 1.0 / gsl_vector_get(xs, 2);
    out->residual = sqrt(ss / n);
    out->n = n;
    if (gs == GSL_EMAXITER || gs == GSL_ENOPROG)
        s = vm_error_set(err, VM_WARN_NOT_CONVERGED, "tau fit: %s after %zu iterations "
                         "(tau = %g)", gsl_strerror(gs), gsl_multifit_nlinear_niter(w), out->tau);
    else if (gs)
        s = vm_error_set(err, VM_ERR_NUMERIC, "tau fit: %s", gsl_strerror(gs));
    else if (!(gsl_vector_get(xs, 2) > 0) || !isfinite(out->tau))
        s = vm_error_set(err, VM_ERR_NUMERIC, "tau fit: rate %g is not positive",
                         gsl_vector_get(xs, 2));
done:
    if (w)
        gsl_multifit_nlinear_free(w);
    gsl_vector_free(x);
    return s;
}
