/* The contact barrier of [mechanics] contact = barrier (docs/model.md §8).
 *
 * Pairs are a node and a triangle, or two edges, as in veinmorph/selfcheck.h, but the
 * barrier acts only on pairs where no node of one element equals or is joined by a mesh
 * edge to a node of the other. The sheet's thickness h = 0.8655 is about the lattice
 * spacing: on the flat lattice a node and the triangle across its opposite edge are
 * sqrt(3)/2 = 0.866 apart, so a barrier on every pair that shares no node would press
 * lattice neighbours apart wherever the sheet is compressed by 0.06 %. Without those pairs
 * the closest pair of the flat sheet is sqrt(3) rho0 apart; a gap must stay below it
 * (vm_contact_create checks). For a pair at squared distance s below s_hat =
 * contact_gap^2 the energy is
 *     kappa_c b(s),   b(s) = -(s - s_hat)^2 ln(s / s_hat)   (0 for s >= s_hat),
 * which is C2 at s_hat (b, b' and b'' vanish there) and grows without bound as s -> 0, so a
 * minimiser whose steps never jump over a contact (vm_contact_step) never lets two
 * elements meet. The squared distance of a pair is the one of its closest-point type:
 * point-point, point-line (a side or edge interior), point-plane (the triangle's interior),
 * or line-line (two edge interiors); its exact gradient and Hessian come from second-order
 * forward differentiation of that formula over the pair's 12 coordinates. Across the
 * boundary between two types the distance is C1, its Hessian is not continuous; nearly
 * parallel edges (where the line-line formula degenerates) are taken by their point-line
 * type.
 *
 * Candidate pairs come from the self-check's bounding-volume tree, refitted to the
 * positions at every call. */
#ifndef VEINMORPH_CONTACT_H
#define VEINMORPH_CONTACT_H

#include "veinmorph/mesh.h"
#include "veinmorph/shape.h"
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

/* ---------- the contact term over a mesh ---------- */

typedef struct vm_contact vm_contact;

/* Builds the term for `mesh` (which must outlive it): gap contact_gap > 0, stiffness
 * kappa_c > 0. VM_ERR_INVALID, naming the bound, when the gap is not below the smallest
 * distance between elements the barrier acts on in the flat sheet scaled by rho0. */
VM_API vm_status vm_contact_create(const vm_mesh *mesh, double rho0, double contact_gap,
                                   double kappa_c, vm_contact **out, vm_error *err);
VM_API void vm_contact_destroy(vm_contact *c);
/* That smallest flat distance (sqrt(3) rho0 on the lattice). */
VM_API double vm_contact_flat_distance(const vm_contact *c);

/* The barrier energy at positions x (3 n_nodes) into *energy; when grad is not NULL its
 * gradient is ADDED to grad; *active (may be NULL) the number of pairs within the gap.
 * VM_ERR_NUMERIC when two elements touch. */
VM_API vm_status vm_contact_energy(vm_contact *c, const double *x, double *energy, double *grad,
                                   int *active, vm_error *err);
/* The smallest distance at x between two elements the barrier acts on, when it is below
 * the gap; +inf otherwise. */
VM_API vm_status vm_contact_min_distance(vm_contact *c, const double *x, double *d,
                                         vm_error *err);
/* Adds the barrier's Hessian at x to H's values (after the sheet's). When a pair within the
 * gap joins nodes outside H's pattern nothing is added and *missing counts those node pairs:
 * the caller builds a larger pattern (vm_contact_pattern_pairs) and calls again. */
VM_API vm_status vm_contact_hessian(vm_contact *c, const double *x, vm_hessian *H, int *missing,
                                    vm_error *err);
/* The node pairs (p < q, sorted, no repeats; *n of them in *pairs, owned by c until its next
 * call) that the barrier's Hessian joins for every pair closer than r at x. */
VM_API vm_status vm_contact_pattern_pairs(vm_contact *c, const double *x, double r,
                                          const int **pairs, int *n, vm_error *err);
/* The barrier as an optional term of an energy model (vm_energy_model.terms): its energy
 * goes to vm_energy_parts.contact, its Hessian's node pairs outside the pattern are
 * reported as missing, and its pattern_pairs are those within two gaps of x. c must
 * outlive the model. */
VM_API vm_energy_term vm_contact_term(vm_contact *c);
/* The pairs within the gap at the last energy evaluated through vm_contact_term (0 before
 * the first, and after an evaluation that failed). */
VM_API int vm_contact_active(const vm_contact *c);
/* The largest tau in [0, 1] such that no two elements the barrier acts on meet anywhere on
 * the straight step from x to x + tau p (a continuous collision check): conservative
 * advancement per candidate pair, each advance keeping 10 % of the distance, with the
 * approach speed bounded by the nodes' motions relative to one node of the pair. */
VM_API vm_status vm_contact_step(vm_contact *c, const double *x, const double *p, double *tau,
                                 vm_error *err);

#endif
