/* The vector-Jacobian product of the angle-deficit Gaussian curvature (curvature.c): for an
 * objective J(K(x)) with dJ/dK given, dJ/dx = sum_i dJ/dK_i dK_i/dx, analytically.
 *
 * At an interior node v, K_v = (2 pi - sum_f theta_f) / A_v with A_v = sum_f |u_f x w_f| / 6,
 * u = x_a - x_v and w = x_b - x_v the edges of face f from v. So
 *   dK_v = -(1/A_v) sum_f dtheta_f - (K_v / A_v) dA_v.
 * With theta = atan2(s, c), s = |u x w|, c = u . w and n = (u x w) / s the unit normal:
 *   ds = du . (w x n) + dw . (n x u),   dc = du . w + dw . u,
 *   dtheta = (c ds - s dc) / (s^2 + c^2),   s^2 + c^2 = |u|^2 |w|^2,
 * and dA_v picks up ds / 6 from each face. The corner v moves both u and w, so it gets minus
 * the sum of the two. Boundary nodes have K = 0 whatever x is: no contribution. One pass over
 * the node-face incidences (3 per face), twice per node: O(faces). */
#include "veinmorph/analysis.h"

#include <math.h>
#include <string.h>

static inline void cross3(const double *a, const double *b, double *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

/* The two other corners of face f (3 node indices) seen from node v, in the order the
 * curvature uses (the angle and area do not depend on it, the derivative neither). */
static inline void corners(const int *f, int v, int *a, int *b)
{
    const int j = f[0] == v ? 1 : f[1] == v ? 2 : 0;
    *a = f[j];
    *b = f[(j + 1) % 3];
}

vm_status vm_gaussian_curvature_vjp(const vm_surface *surf, const double *x, const double *dJ_dK,
                                    double *dJ_dx, vm_error *err)
{
    if (!surf || !x || !dJ_dK || !dJ_dx || !surf->faces || !surf->node_face_ptr ||
        !surf->node_faces)
        return vm_error_set(err, VM_ERR_INVALID, "vm_gaussian_curvature_vjp: NULL argument");
    const double two_pi = 6.28318530717958647692;
    memset(dJ_dx, 0, sizeof(double) * 3 * (size_t)(surf->n_nodes > 0 ? surf->n_nodes : 0));
    for (int v = 0; v < surf->n_nodes; v++) {
        if (surf->boundary && surf->boundary[v])
            continue;
        if (!isfinite(dJ_dK[v]))
            return vm_error_set(err, VM_ERR_NUMERIC, "dJ/dK[%d] = %g is not finite", v,
                                dJ_dK[v]);
        if (dJ_dK[v] == 0.0)
            continue; /* no contribution; skipping keeps sparse seeds cheap */
        const double *pv = x + 3 * v;
        const int t0 = surf->node_face_ptr[v], t1 = surf->node_face_ptr[v + 1];
        /* K_v and A_v exactly as vm_gaussian_curvature computes them. */
        double angles = 0, a3 = 0;
        for (int t = t0; t < t1; t++) {
            int ia, ib;
            corners(surf->faces + 3 * surf->node_faces[t], v, &ia, &ib);
            const double *pa = x + 3 * ia, *pb = x + 3 * ib;
            const double u[3] = {pa[0] - pv[0], pa[1] - pv[1], pa[2] - pv[2]};
            const double w[3] = {pb[0] - pv[0], pb[1] - pv[1], pb[2] - pv[2]};
            double c[3];
            cross3(u, w, c);
            const double cn = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
            angles += atan2(cn, u[0] * w[0] + u[1] * w[1] + u[2] * w[2]);
            a3 += cn / 6.0;
        }
        if (!(a3 > 0) || !isfinite(angles))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "node %d: area %g, angle sum %g; curvature undefined (collapsed "
                                "or non-finite faces)",
                                v, a3, angles);
        const double K = (two_pi - angles) / a3;
        /* dJ/dtheta_f and dJ/ds_f (through the area) for every face at v. */
        const double c_theta = -dJ_dK[v] / a3, c_s = -dJ_dK[v] * K / (6.0 * a3);
        for (int t = t0; t < t1; t++) {
            int ia, ib;
            corners(surf->faces + 3 * surf->node_faces[t], v, &ia, &ib);
            const double *pa = x + 3 * ia, *pb = x + 3 * ib;
            const double u[3] = {pa[0] - pv[0], pa[1] - pv[1], pa[2] - pv[2]};
            const double w[3] = {pb[0] - pv[0], pb[1] - pv[1], pb[2] - pv[2]};
            double nrm[3];
            cross3(u, w, nrm);
            const double s = sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
            if (!(s > 0))
                return vm_error_set(err, VM_ERR_NUMERIC,
                                    "node %d: face %d has zero area; the curvature has no "
                                    "derivative there",
                                    v, surf->node_faces[t]);
            for (int k = 0; k < 3; k++)
                nrm[k] /= s;
            const double c = u[0] * w[0] + u[1] * w[1] + u[2] * w[2];
            const double r2 = s * s + c * c;
            double ds_du[3], ds_dw[3];
            cross3(w, nrm, ds_du);
            cross3(nrm, u, ds_dw);
            /* dJ/ds and dJ/dc of this face: dJ/dtheta dtheta/ds + dJ/ds (area). */
            const double js = c_theta * c / r2 + c_s, jc = -c_theta * s / r2;
            double *ga = dJ_dx + 3 * ia, *gb = dJ_dx + 3 * ib, *gv = dJ_dx + 3 * v;
            for (int k = 0; k < 3; k++) {
                const double gu = js * ds_du[k] + jc * w[k];
                const double gw = js * ds_dw[k] + jc * u[k];
                ga[k] += gu;
                gb[k] += gw;
                gv[k] -= gu + gw;
            }
        }
    }
    return VM_OK;
}
