/* The self-check's tree walked for candidate pairs (contact.c), not public API. */
#ifndef VM_SELFCHECK_INTERNAL_H
#define VM_SELFCHECK_INTERNAL_H

#include "veinmorph/selfcheck.h"

/* One candidate: kind VM_GAP_POINT_TRIANGLE (a a node, b a face) or VM_GAP_EDGE_EDGE (a < b
 * edges). */
typedef void (*vm_candidate_fn)(void *data, vm_gap_kind kind, int a, int b);
/* Nonzero when no element pair of faces f and g can be a candidate (the caller's rule):
 * the walk then skips them. */
typedef int (*vm_face_skip_fn)(void *data, int f, int g);

/* Calls cb once for every (node, face) and (edge, edge) pair sharing no node whose boxes
 * come within r of each other along every axis: a superset of the pairs within distance r.
 * With x2 (not NULL) the boxes hold the elements at x and at x2, so every pair that comes
 * within r anywhere on the straight step from x to x2 is among them. Finite positions
 * only (the caller's check). VM_ERR_INVALID for NULL arguments or r < 0. */
vm_status vm_selfcheck_candidates(vm_selfcheck *w, const double *x, const double *x2, double r,
                                  vm_candidate_fn cb, vm_face_skip_fn skip, void *data);

#endif
