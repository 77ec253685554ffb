/* Vein designs: which edges are major veins, and the resistance of every edge under the
 * conserved vein cost sum_e 1/sqrt(R_e) = E / sqrt(R0) (docs/model.md §3).
 *
 * Designs name nodes by lattice coordinates (k, i), so a design reads the same on any mesh
 * that contains it. A design is plain data after vm_design_build; the arrays belong to it. */
#ifndef VEINMORPH_DESIGN_H
#define VEINMORPH_DESIGN_H

#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

typedef enum vm_family {
    VM_FAMILY_UNIFORM,  /* no major veins, every R_e = R */
    VM_FAMILY_FORK,     /* optional left-boundary spine plus major rows at |k| in rows[] */
    VM_FAMILY_LEAF,     /* major midline; from columns s, 2s, ... veins run up-right and
                           down-right along the 60-degree lattice directions */
    VM_FAMILY_LOOP,     /* leaf plus major rows at |k| in rows[] */
    VM_FAMILY_EXPLICIT  /* major edges listed by lattice coordinates, or per-edge R */
} vm_family;

#define VM_DESIGN_MAX_ROWS 256

/* One edge named by the lattice coordinates of its two ends. */
typedef struct vm_lattice_edge {
    int k0, i0, k1, i1;
} vm_lattice_edge;

typedef struct vm_design_params {
    vm_family family;
    double R0;        /* uniform reference resistance that fixes the cost (paper: 0.2) */
    double ratio;     /* R_min / R_maj (paper: 1000) */
    double R;         /* uniform only: the resistance of every edge (also sets R0) */
    int spine;        /* fork: 1 makes the left boundary (k, 0) a major vein */
    int n_rows;       /* fork, loop: number of entries in rows[] */
    int rows[VM_DESIGN_MAX_ROWS]; /* |k| of major rows; each names rows +k and -k */
    int spacing;      /* leaf, loop: s, the column spacing of secondary veins */
    /* explicit: major edges (owned by the caller, copied by vm_design_build) ... */
    int n_major_edges;
    const vm_lattice_edge *major_edges;
    /* ... or, instead, one resistance per mesh edge in mesh edge order (caller-owned).
     * When given, the cost rule is not applied: R0 and ratio are reported as given. */
    const double *edge_resistance;
} vm_design_params;

/* Paper defaults: uniform family, R0 = R = 0.2, ratio = 1000, no rows, spacing 4. */
VM_API void vm_design_params_default(vm_design_params *params);

typedef struct vm_design {
    int n_edges;
    int n_major;
    double *resistance;     /* n_edges */
    unsigned char *major;   /* n_edges: 1 for a major vein */
    double R0, ratio, R_min, R_maj;
    double cost;            /* sum_e 1/sqrt(R_e) */
} vm_design;

/* Builds the design's per-edge resistances on `mesh`. Fails with a message when a named
 * edge is not on the mesh, a value is out of range, or the major veins are not connected
 * to the source. On failure *out is NULL. */
VM_API vm_status vm_design_build(const vm_mesh *mesh, const vm_design_params *params,
                                 vm_design **out, vm_error *err);

/* Builds a two-level design from a major-edge mask (n_edges entries, nonzero = major) under
 * the cost rule with R0 and ratio. The building block of every generator and of the
 * inverse design. */
VM_API vm_status vm_design_from_mask(const vm_mesh *mesh, const unsigned char *major,
                                     double R0, double ratio, vm_design **out, vm_error *err);

/* Frees the design; accepts NULL. */
VM_API void vm_design_destroy(vm_design *design);

/* "uniform", "fork", ...; NULL for an unknown value. */
VM_API const char *vm_family_name(vm_family family);
/* Parses a family name; returns VM_ERR_INVALID for an unknown name. */
VM_API vm_status vm_family_from_name(const char *name, vm_family *family);

#endif
