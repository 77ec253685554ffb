/* Does the sheet pass through itself? A shape with self-intersections is no shape a real
 * sheet can take (the sheet's energy has no contact term, so a minimiser may return one);
 * this module finds them, and the closest approach of the sheet to itself, from the
 * positions alone. It never changes them.
 *
 * Elements are the mesh's triangles (faces), their edges and their corners (nodes). Two
 * elements are NON-ADJACENT when they share no node. Only non-adjacent pairs count:
 * - a SELF-INTERSECTION is an edge that crosses a non-adjacent triangle: its two end points
 *   lie strictly on opposite sides of the triangle's plane and the line through them meets
 *   the closed triangle. Each (edge, triangle) pair counts once. An edge crossing a triangle
 *   that shares one of its nodes (a locally inverted fold) does not count: such a pair is
 *   adjacent.
 * - the GAP is the smallest distance over non-adjacent (node, triangle) and (edge, edge)
 *   pairs, and 0 when there is a self-intersection. For two disjoint triangles this is
 *   their distance, so min_gap is the distance between the closest two non-adjacent
 *   triangles. On a flat or gently curved unit lattice it is sqrt(3)/2 (times the local
 *   edge length): a node and the triangle across its opposite edge. Far smaller values mean
 *   the sheet folds back onto itself.
 *
 * Degenerate cases are decided the same way every time, without robust predicates:
 * - an edge lying in the triangle's plane or ending on it does not cross it; it touches it,
 *   and its distance (0 when it meets the triangle) enters the gap. "On the plane" means
 *   within 1e-12 R of it, R the longest of the triangle's sides and of the distances from
 *   its first corner to the edge's end points: rounding noise in the orientation of a
 *   coplanar pair (a flat sheet turned in space) must not read as a crossing;
 * - the line test computes each triangle side's orientation with the side's end points in
 *   one fixed order (lexicographic by coordinates), so the two triangles that share a side
 *   see the same number with opposite signs: an edge that pierces the sheet near a shared
 *   side or corner is never missed by both; it counts twice only when it passes exactly
 *   through the side (closed triangles) or when the two triangles are bent so that it
 *   meets both;
 * - a triangle of zero area is crossed by nothing; distances to it are those to its sides.
 *
 * The search: pairs of triangles that share a node or have nodes joined by an edge (local
 * pairs, the ones that set the gap of a sheet without folds) are listed once per mesh and
 * measured from the lists; a bounding-volume hierarchy of the triangles (built once per
 * mesh from the flat sheet, its boxes refitted to the positions at every call) is walked
 * against itself for the other pairs, which only a fold brings close. A call costs about
 * O(elements log elements) instead of O(edges x triangles): on the default 949-node mesh
 * some 1.6e4 exact tests instead of 1e7. The result does not depend on the order of the
 * search: bounds drop a pair only when, with a margin for rounding, it cannot set the gap,
 * and of equal distances the pair with the smallest (kind, gap_a, gap_b) is reported (of
 * crossings, the smallest (edge, face)). The workspace holds every array the search
 * needs; it is built once per mesh and a call allocates nothing. One workspace per
 * thread. */
#ifndef VEINMORPH_SELFCHECK_H
#define VEINMORPH_SELFCHECK_H

#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

/* The pair that sets min_gap. */
typedef enum vm_gap_kind {
    VM_GAP_NONE = 0,           /* no non-adjacent pair: a mesh without two such elements */
    VM_GAP_POINT_TRIANGLE = 1, /* gap_a a node, gap_b a face */
    VM_GAP_EDGE_EDGE = 2,      /* gap_a, gap_b edges */
    VM_GAP_CROSSING = 3        /* gap_a an edge crossing face gap_b (the smallest such pair) */
} vm_gap_kind;

typedef struct vm_selfcheck_report {
    int crossings;      /* self-intersections: non-adjacent (edge, triangle) crossings */
    double min_gap;     /* smallest non-adjacent distance (0 when crossings > 0); +inf when
                           the mesh has no non-adjacent pair */
    vm_gap_kind gap_kind;
    int gap_a, gap_b;   /* the pair that sets min_gap (see vm_gap_kind; of equal ones the
                           smallest), -1 for none */
    long n_tests;       /* exact pair tests made (crossing tests and distances): the cost,
                           against n_edges x n_faces for all pairs */
} vm_selfcheck_report;

typedef struct vm_selfcheck vm_selfcheck;

/* Builds the workspace for `mesh` (which must outlive it). */
VM_API vm_status vm_selfcheck_create(const vm_mesh *mesh, vm_selfcheck **out, vm_error *err);
VM_API void vm_selfcheck_destroy(vm_selfcheck *w);

/* Checks positions x (3 n_nodes, node-major as everywhere) and writes *rep. When `involved`
 * is not NULL (n_faces bytes) it is set to 1 for every triangle crossed by a non-adjacent
 * edge and every triangle holding such an edge, 0 elsewhere. VM_ERR_NUMERIC when a
 * position is not finite (naming the node); VM_ERR_INVALID for NULL arguments. */
VM_API vm_status vm_selfcheck_eval(vm_selfcheck *w, const double *x, unsigned char *involved,
                                   vm_selfcheck_report *rep, vm_error *err);

/* One-off check of a plain positions array: builds a workspace, checks, frees it. For
 * callers that check once; a loop should keep a workspace. */
VM_API vm_status vm_self_intersections(const vm_mesh *mesh, const double *x,
                                       vm_selfcheck_report *rep, vm_error *err);

/* ---------- the geometric tests (3 doubles per point) ---------- */

/* 1 when segment [p, q] crosses triangle (a, b, c) under the rules above, else 0. */
VM_API int vm_segment_crosses_triangle(const double *p, const double *q, const double *a,
                                       const double *b, const double *c);
/* Distance from point p to the closed triangle (a, b, c). */
VM_API double vm_point_triangle_distance(const double *p, const double *a, const double *b,
                                         const double *c);
/* Distance between the closed segments [p0, p1] and [q0, q1]. */
VM_API double vm_segment_distance(const double *p0, const double *p1, const double *q0,
                                  const double *q1);

#endif
