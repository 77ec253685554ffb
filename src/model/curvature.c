/* Angle-deficit Gaussian curvature on a triangle mesh, and the regression of curvature on
 * fluid content (docs/model.md §5). */
#include "veinmorph/analysis.h"
#include "model/init.h"

#include <gsl/gsl_errno.h>
#include <gsl/gsl_fit.h>
#include <gsl/gsl_statistics_double.h>
#include <math.h>
#include <stdlib.h>

vm_surface vm_surface_from_mesh(const vm_mesh *mesh)
{
    vm_surface s = {0, 0, NULL, NULL, NULL, NULL};
    if (!mesh)
        return s;
    s.n_nodes = mesh->n_nodes;
    s.n_faces = mesh->n_faces;
    s.faces = mesh->faces;
    s.node_face_ptr = mesh->node_face_ptr;
    s.node_faces = mesh->node_faces;
    s.boundary = mesh->boundary;
    return s;
}

vm_status vm_gaussian_curvature(const vm_surface *surf, const double *x, double *K,
                                double *area, vm_error *err)
{
    if (!surf || !x || !K || !surf->faces || !surf->node_face_ptr || !surf->node_faces)
        return vm_error_set(err, VM_ERR_INVALID, "vm_gaussian_curvature: NULL argument");
    const double two_pi = 6.28318530717958647692;
    for (int v = 0; v < surf->n_nodes; v++) {
        double angles = 0, a3 = 0;
        const double *pv = x + 3 * v;
        for (int t = surf->node_face_ptr[v]; t < surf->node_face_ptr[v + 1]; t++) {
            const int *f = surf->faces + 3 * surf->node_faces[t];
            /* The two other corners, in either order (the angle does not care). */
            const int j = f[0] == v ? 1 : f[1] == v ? 2 : 0;
            const double *pa = x + 3 * f[j], *pb = x + 3 * f[(j + 1) % 3];
            const double u[3] = {pa[0] - pv[0], pa[1] - pv[1], pa[2] - pv[2]};
            const double w[3] = {pb[0] - pv[0], pb[1] - pv[1], pb[2] - pv[2]};
            const double c[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                                 u[0] * w[1] - u[1] * w[0]};
            const double cn = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
            /* atan2 keeps full accuracy for angles near 0 and pi, where acos does not. */
            angles += atan2(cn, u[0] * w[0] + u[1] * w[1] + u[2] * w[2]);
            a3 += cn / 6.0; /* one third of the face area |u x w| / 2 */
        }
        if (area)
            area[v] = a3;
        if (surf->boundary && surf->boundary[v]) {
            K[v] = 0.0;
            continue;
        }
        if (!(a3 > 0) || !isfinite(angles))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "node %d: area %g, angle sum %g; curvature undefined (collapsed "
                                "or non-finite faces)",
                                v, a3, angles);
        K[v] = (two_pi - angles) / a3;
    }
    return VM_OK;
}

vm_status vm_regression_fit(const double *w, const double *K, const unsigned char *skip,
                            int n, double *work, vm_regression *out, vm_error *err)
{
    if (!w || !K || !out || n < 0)
        return vm_error_set(err, VM_ERR_INVALID, "vm_regression_fit: NULL argument");
    const vm_status init = vm_require_init("vm_regression_fit", err);
    if (init != VM_OK)
        return init;
    double *buf = work ? work : malloc(sizeof(double) * 2 * (size_t)(n > 0 ? n : 1));
    if (!buf)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for the regression");
    double *xs = buf, *ys = buf + n;
    int m = 0;
    vm_status st = VM_OK;
    for (int v = 0; v < n; v++) {
        if (skip && skip[v])
            continue;
        if (!isfinite(w[v]) || !isfinite(K[v])) {
            st = vm_error_set(err, VM_ERR_NUMERIC, "regression: node %d has w = %g, K = %g", v,
                              w[v], K[v]);
            goto done;
        }
        xs[m] = w[v];
        ys[m] = K[v];
        m++;
    }
    out->n = m;
    if (m < 3) {
        st = vm_error_set(err, VM_ERR_INVALID, "regression needs at least 3 points, got %d", m);
        goto done;
    }
    double c0, c1, cov00, cov01, cov11, sumsq;
    const int gs = gsl_fit_linear(xs, 1, ys, 1, (size_t)m, &c0, &c1, &cov00, &cov01, &cov11,
                                  &sumsq);
    if (gs != GSL_SUCCESS || !isfinite(c0) || !isfinite(c1)) {
        st = vm_error_set(err, VM_ERR_NUMERIC,
                          "regression of K on w failed (%s): w does not vary over the %d nodes",
                          gsl_strerror(gs), m);
        goto done;
    }
    out->slope = c1;
    out->intercept = c0;
    /* gsl_stats_correlation gives 0/0 = NaN for a constant K: the correlation is undefined. */
    out->r = gsl_stats_correlation(xs, 1, ys, 1, (size_t)m);
done:
    if (!work)
        free(buf);
    return st;
}
