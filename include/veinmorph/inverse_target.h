/* Inverse design, targets: K* on the mesh nodes at one or more times, with weights, from
 * values, a preset field, a result file or a CSV file, and the relative error against it.
 * Part of veinmorph/inverse.h, which includes every inverse-design header. */
#ifndef VEINMORPH_INVERSE_TARGET_H
#define VEINMORPH_INVERSE_TARGET_H

#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

/* ---------- targets ---------- */

#define VM_TARGET_MAX_TIMES 16

typedef enum vm_target_preset {
    VM_PRESET_BOWL,       /* K* = +amplitude on every interior node */
    VM_PRESET_SADDLE,     /* K* = -amplitude */
    VM_PRESET_ALTERNATING /* K* = amplitude cos(2 pi periods (x - x_min) / (x_max - x_min)):
                             changes sign along the midline (and is constant across it) */
} vm_target_preset;

/* "bowl", "saddle", "alternating"; NULL for an unknown value. */
VM_API const char *vm_target_preset_name(vm_target_preset preset);
VM_API vm_status vm_target_preset_from_name(const char *name, vm_target_preset *out);

typedef struct vm_target {
    int n_nodes, n_times;
    double times[VM_TARGET_MAX_TIMES];   /* increasing, > 0 */
    double weights[VM_TARGET_MAX_TIMES]; /* >= 0, sum > 0 */
    double norm[VM_TARGET_MAX_TIMES];    /* ||K*_j|| over interior nodes, > 0 */
    double *K;                /* n_times x n_nodes; boundary entries are set to 0 */
    unsigned char *interior;  /* n_nodes: 1 for the nodes the objective sums over */
} vm_target;

/* A target from values (n_times x mesh->n_nodes, row-major, copied). weights may be NULL
 * (all 1). Fails with a message on: n_times outside 1..VM_TARGET_MAX_TIMES, times not
 * increasing or not > 0, a negative or non-finite weight or all weights 0, a non-finite
 * value (naming node and time), a field that is zero on every interior node. */
VM_API vm_status vm_target_create(const vm_mesh *mesh, int n_times, const double *times,
                                  const double *weights, const double *K, vm_target **out,
                                  vm_error *err);

/* A preset field at every given time (the same field at each). amplitude != 0, finite;
 * periods (alternating only) > 0. */
VM_API vm_status vm_target_from_preset(const vm_mesh *mesh, vm_target_preset preset,
                                       double amplitude, double periods, int n_times,
                                       const double *times, const double *weights,
                                       vm_target **out, vm_error *err);

/* From a result file: `dataset` (T x N, e.g. /shape/gaussian_curvature), the rows whose
 * /flow/time equals each requested time (to 1e-9 relative). The file's node count, and its
 * /mesh/lattice when present, must match `mesh`. */
VM_API vm_status vm_target_read_h5(const vm_mesh *mesh, const char *file, const char *dataset,
                                   int n_times, const double *times, const double *weights,
                                   vm_target **out, vm_error *err);

/* From a CSV file of per-node values: one row (used at every time) or one row per time. */
VM_API vm_status vm_target_read_csv(const vm_mesh *mesh, const char *file, int n_times,
                                    const double *times, const double *weights,
                                    vm_target **out, vm_error *err);

VM_API void vm_target_destroy(vm_target *target);

/* ||K - K*_j|| / ||K*_j|| over the interior nodes, for K with n_nodes entries. */
VM_API double vm_target_relative_error(const vm_target *target, int j, const double *K);

#endif
