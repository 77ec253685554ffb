/* A contact barrier for the sheet (the start of [mechanics] contact = barrier; NOT yet wired
 * into the minimisers: Newton's Hessian pattern is fixed per mesh and contact pairs join
 * nodes outside it, see the note at the end).
 *
 * Pairs are those of veinmorph/selfcheck.h: a node and a triangle, or two edges, that share
 * no node. For a pair at squared distance s below s_hat = contact_gap^2 the energy is
 *     kappa_c b(s),   b(s) = -(s - s_hat)^2 ln(s / s_hat)   (0 for s >= s_hat),
 * which is C2 at s_hat (b, b' and b'' vanish there) and grows without bound as s -> 0, so a
 * minimiser that starts without contact never lets two elements meet. The squared distance
 * of a pair is the one of its closest-point type: point-point, point-line (a side or edge
 * interior), point-plane (the triangle's interior), or line-line (two edge interiors); its
 * exact gradient and Hessian come from second-order forward differentiation of that
 * formula over the pair's 12 coordinates. Across the boundary between two types the
 * distance is C1, its Hessian is not continuous; nearly parallel edges (where the line-line
 * formula degenerates) are taken by their point-line type.
 *
 * Integration still to do: an energy term summing the pairs that vm_selfcheck finds within
 * contact_gap; Newton needs those node pairs in its Hessian (a pattern that changes with the
 * contact set: CHOLMOD must re-analyse, or the pattern must hold the candidates); the line
 * search must cap its step with vm_contact_step_bound. */
#ifndef VEINMORPH_CONTACT_H
#define VEINMORPH_CONTACT_H

#include "veinmorph/status.h"

typedef enum vm_contact_kind {
    VM_CONTACT_POINT_TRIANGLE, /* x = (p, a, b, c) */
    VM_CONTACT_EDGE_EDGE       /* x = (p0, p1, q0, q1) */
} vm_contact_kind;

/* b(s) for s_hat > 0 (and b'(s), b''(s) into db, d2b when not NULL); +inf for s <= 0. */
VM_API double vm_contact_barrier(double s, double s_hat, double *db, double *d2b);

/* Energy kappa_c b(d^2) of one pair (x: 12 coordinates, the four points in the order
 * above), its gradient g (12) and Hessian H (12 x 12, row-major), each optional (NULL).
 * Returns 0 with zero g and H beyond the gap. VM_ERR_INVALID for gap <= 0 or kappa_c < 0;
 * VM_ERR_NUMERIC when the elements touch (d = 0: the barrier is infinite). */
VM_API vm_status vm_contact_pair(vm_contact_kind kind, const double *x, double contact_gap,
                                 double kappa_c, double *energy, double *g, double *H,
                                 vm_error *err);

/* Largest step alpha (at most 1) along direction p (3 n_nodes) that keeps every pair at
 * least (1 - fraction) gap apart, 0 < fraction < 1, gap the current smallest distance
 * (vm_selfcheck's min_gap): a point of an element moves by at most the largest node
 * displacement, so two elements approach by at most 2 alpha max_v |p_v|. */
VM_API double vm_contact_step_bound(const double *p, int n_nodes, double gap, double fraction);

#endif
