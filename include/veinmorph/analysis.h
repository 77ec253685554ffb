/* Measuring a shape (docs/model.md §5): Gaussian curvature by angle deficit, and the linear
 * regression of curvature on relative fluid content.
 *
 * The curvature works on any triangle mesh described by a vm_surface (plain arrays, owned
 * by the caller), so it can be checked on spheres and cylinders as well as on the sheet. */
#ifndef VEINMORPH_ANALYSIS_H
#define VEINMORPH_ANALYSIS_H

#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

/* A triangle mesh: faces (n_faces x 3 node indices), the faces incident to each node in CSR
 * form (node_faces[node_face_ptr[v] .. node_face_ptr[v+1])), and boundary flags (n_nodes; may
 * be NULL for a closed surface). All arrays are borrowed. */
typedef struct vm_surface {
    int n_nodes, n_faces;
    const int *faces;
    const int *node_face_ptr, *node_faces;
    const unsigned char *boundary;
} vm_surface;

/* A view of the sheet's mesh as a surface (borrows the mesh's arrays). */
VM_API vm_surface vm_surface_from_mesh(const vm_mesh *mesh);

/* Gaussian curvature K_i = (2 pi - sum of the angles at node i) / A_i, A_i one third of the
 * areas of the faces at i, for positions x (3 n_nodes). Boundary nodes get K = 0. Writes K
 * (n_nodes) and, when area is not NULL, A_i (n_nodes; for every node). Units: 1/length^2.
 * VM_ERR_NUMERIC when an interior node has zero area or a position is not finite. */
VM_API vm_status vm_gaussian_curvature(const vm_surface *surf, const double *x, double *K,
                                       double *area, vm_error *err);

/* The vector-Jacobian product of vm_gaussian_curvature: for an objective J(K) with dJ_dK
 * (n_nodes) given, writes dJ_dx[3 v + c] = sum_i dJ_dK[i] dK_i / dx_{v,c} (3 n_nodes), from the
 * analytic derivatives of the angles and areas (O(faces), nothing allocated). Boundary nodes
 * (K = 0 whatever x is) contribute nothing, nor do nodes with dJ_dK = 0. Because K does not
 * change under rigid motions, dJ_dx is orthogonal to them up to rounding. VM_ERR_NUMERIC when
 * a contributing node has zero area or a face of zero area (no derivative) or dJ_dK is not
 * finite. */
VM_API vm_status vm_gaussian_curvature_vjp(const vm_surface *surf, const double *x,
                                           const double *dJ_dK, double *dJ_dx, vm_error *err);

/* Least-squares line K = slope * w + intercept and Pearson r over n points. */
typedef struct vm_regression {
    double slope, intercept, r;
    int n; /* points used */
} vm_regression;

/* Fits K on w over the nodes with skip[v] == 0 (skip may be NULL: all nodes; pass the mesh's
 * boundary flags to leave boundary nodes out, as docs/model.md §5 asks). work holds 2 n doubles
 * (may be NULL: then it is allocated and freed here). r is NaN when K or w does not vary
 * (the correlation is undefined); slope and intercept need w to vary (VM_ERR_NUMERIC
 * otherwise). Fewer than 3 points: VM_ERR_INVALID. */
VM_API vm_status vm_regression_fit(const double *w, const double *K, const unsigned char *skip,
                                   int n, double *work, vm_regression *out, vm_error *err);

#endif
