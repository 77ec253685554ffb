/* Inverse design, search spaces: continuous parameters -> a design on the lattice (a
 * major-edge mask for the family and segments spaces, per-edge resistances for the edges
 * space), each at the conserved vein cost.
 * Part of veinmorph/inverse.h, which includes every inverse-design header. */
#ifndef VEINMORPH_INVERSE_SPACE_H
#define VEINMORPH_INVERSE_SPACE_H

#include "veinmorph/design.h"
#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

/* ---------- search spaces ---------- */

typedef enum vm_space_kind {
    VM_SPACE_FAMILY,   /* fork, leaf or loop generator with continuous parameters */
    VM_SPACE_SEGMENTS, /* n straight major-vein segments, each start, direction and length */
    VM_SPACE_EDGES     /* one continuous variable per mesh edge: the log of its conductance,
                          normalised to the vein cost (differentiable: gradient algorithms) */
} vm_space_kind;

/* How major veins that do not reach the source are handled. */
typedef enum vm_connect {
    VM_CONNECT_PATH, /* each piece is joined to the source's network by a shortest lattice path
                        (those edges become major too): every candidate is a valid design */
    VM_CONNECT_NONE  /* left as drawn (vm_design_from_mask accepts floating veins) */
} vm_connect;

VM_API const char *vm_space_kind_name(vm_space_kind kind);
VM_API vm_status vm_space_kind_from_name(const char *name, vm_space_kind *out);
VM_API const char *vm_connect_name(vm_connect connect);
VM_API vm_status vm_connect_from_name(const char *name, vm_connect *out);

#define VM_SPACE_MAX_SEGMENTS 16
/* Largest dimension of the mask spaces (family, segments); the edges space has one
 * parameter per mesh edge, whatever the mesh. */
#define VM_SPACE_MAX_DIM 72

typedef struct vm_space_params {
    vm_space_kind kind;
    vm_family family;   /* VM_FAMILY_FORK, _LEAF or _LOOP for VM_SPACE_FAMILY */
    int n_segments;     /* 1 .. VM_SPACE_MAX_SEGMENTS for VM_SPACE_SEGMENTS */
    vm_connect connect;
    double R0;          /* cost reference (paper 0.2) */
    double ratio;       /* R_min / R_maj when the ratio is not searched (paper 1000) */
    /* When ratio_lo < ratio_hi, the ratio is searched too, as a parameter named "ratio"
     * (log-uniform between the two). */
    double ratio_lo, ratio_hi;
} vm_space_params;

/* family space, fork, connect = path, R0 = 0.2, ratio = 1000 (not searched), 4 segments. */
VM_API void vm_space_params_default(vm_space_params *params);

/* A search space on one mesh: read-only after creation and the bound settings, so threads
 * may share it. Parameters (names as the [bounds] section of an inverse-design file uses):
 *   fork:  row_spacing [1, H+1], row_offset [0, 1) (fraction of the spacing),
 *          row_extent [0, 1] (rows reach |k| <= extent * H); the left-boundary spine is major.
 *   leaf:  spacing [1, M-1] (columns between branches), offset [0, 1) (fraction of spacing),
 *          angle [30, 150] degrees from the midline (60 is the lattice's up-right direction;
 *          the lower branch mirrors it), length [0, 1] (fraction of the way to the boundary);
 *          the midline is major.
 *   loop:  leaf's four plus row_spacing [1, H+1], row_offset [0, 1).
 *   segments: for each segment s = 1..n: x_s [x range of the sheet], y_s [y range],
 *          angle_s [-180, 180] degrees, length_s [0, M - 1] (lattice units).
 *   edges: log_g_e for every mesh edge e (0-based, mesh edge order), allowed [-20, 20],
 *          bounds [-ln(ratio)/2, ln(ratio)/2] by default, so that every two-level layout at
 *          the design's ratio lies in the box; "log_g" (no suffix) names them all. The map
 *          is continuous: sqrt(g_e) = c exp(x_e/2) / sum_k exp(x_k/2) with
 *          c = n_edges / sqrt(R0), so the vein cost sum_e 1/sqrt(R_e) = n_edges / sqrt(R0)
 *          holds at every point, and x = 0 is the uniform network R_e = R0. Adding a
 *          constant to every x_e changes nothing. The ratio is not searched here.
 *   ratio: as above, when searched.
 * In the mask spaces, real-valued parameters are mapped onto the lattice by rounding
 * (counts, rows, columns) and by drawing straight lines onto lattice edges, so many
 * parameter values give one mask. */
typedef struct vm_space vm_space;

VM_API vm_status vm_space_create(const vm_mesh *mesh, const vm_space_params *params,
                                 vm_space **out, vm_error *err);
VM_API void vm_space_destroy(vm_space *space);

VM_API int vm_space_dim(const vm_space *space);
/* Name of parameter j ("spacing", "x_2", ...); NULL outside 0 .. dim-1. */
VM_API const char *vm_space_param_name(const vm_space *space, int j);
/* Current bounds (dim entries each; caller's arrays). */
VM_API void vm_space_bounds(const vm_space *space, double *lo, double *hi);
/* Current bounds of parameter j (0 .. dim-1). */
VM_API void vm_space_param_bounds(const vm_space *space, int j, double *lo, double *hi);
/* Narrows the bounds of the parameters called `name`; for segments, "x" (no suffix) sets
 * every x_s. Fails on an unknown name, non-finite or lo > hi, or bounds outside the
 * parameter's allowed range (the message gives it). lo == hi fixes the parameter. */
VM_API vm_status vm_space_set_bounds(vm_space *space, const char *name, double lo, double hi,
                                     vm_error *err);
VM_API const vm_mesh *vm_space_mesh(const vm_space *space);
VM_API const vm_space_params *vm_space_get_params(const vm_space *space);

/* Per-thread scratch of the mapping (queues for drawing and connecting). */
typedef struct vm_space_work vm_space_work;
VM_API vm_status vm_space_work_create(const vm_space *space, vm_space_work **out,
                                      vm_error *err);
VM_API void vm_space_work_destroy(vm_space_work *work);

/* Maps the parameters x (dim values, clamped to the bounds) to a major-edge mask
 * (n_edges, caller's) and the ratio to use. Never allocates. For the edges space the mask
 * marks the edges whose x_e lies above the middle of its bounds (a two-level reading of a
 * continuous layout; with connect = path, pieces cut off from the source are joined to it by
 * shortest lattice paths, so the mask is a valid two-level design), and the ratio is the
 * design's. */
VM_API void vm_space_mask(const vm_space *space, vm_space_work *work, const double *x,
                          unsigned char *mask, double *ratio);

/* The design of x: vm_space_mask then vm_design_from_mask with the space's R0; for the edges
 * space the per-edge resistances of vm_space_resistance (major: as vm_space_mask marks). */
VM_API vm_status vm_space_design(const vm_space *space, vm_space_work *work, const double *x,
                                 vm_design **out, vm_error *err);
/* The same for a mask and ratio that vm_space_mask already made of x (the search has them
 * for its cache and log), so the mapping is not done twice. */
VM_API vm_status vm_space_design_masked(const vm_space *space, const double *x,
                                        const unsigned char *mask, double ratio,
                                        vm_design **out, vm_error *err);

/* 1 when the space maps parameters to resistances differentiably (edges), 0 for the mask
 * spaces, whose map is piecewise constant. */
VM_API int vm_space_differentiable(const vm_space *space);

/* Edges space only: the resistance of every edge (n_edges, caller's) for x (clamped to the
 * bounds), and the chain rule back through that map: dJ_dx (dim) from dJ_dR (n_edges), at the
 * same x. With q_k = exp(x_k/2) / sum exp(x/2): dJ/dx_k = q_k sum_e R_e dJ/dR_e - R_k dJ/dR_k
 * (zero for a parameter pinned at a bound by the clamp). */
VM_API void vm_space_resistance(const vm_space *space, const double *x, double *R);
VM_API void vm_space_resistance_vjp(const vm_space *space, const double *x, const double *dJ_dR,
                                    double *dJ_dx);

/* Draws the straight segment from (x0, y0) along `angle` (degrees) for `length` onto lattice
 * edges: the sequence of nearest lattice nodes along it, consecutive ones joined by an edge.
 * Stops at the sheet's edge. Marks the edges in mask; returns how many it marked. */
VM_API int vm_lattice_draw_segment(const vm_mesh *mesh, double x0, double y0, double angle,
                                   double length, unsigned char *mask);

#endif
