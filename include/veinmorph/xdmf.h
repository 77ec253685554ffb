/* XDMF index of a result file, so ParaView opens a run directly.
 *
 * The .xmf file holds no numbers of its own: it is a temporal collection with one Grid per
 * output time whose Topology, Geometry and node Attributes point into the HDF5 result file
 * (docs/file-format.md) at row j of the T x N (x 3) per-time datasets. The reference to
 * the .h5 file is written relative to the .xmf file's folder (the bare file name when both
 * sit side by side), so the pair can be moved together.
 *
 * No one file serves every reader: the row selection is written in one of two forms
 * (docs/file-format.md, "XDMF"), checked with ParaView 5.11's readers in tests/. */
#ifndef VEINMORPH_XDMF_H
#define VEINMORPH_XDMF_H

#include "veinmorph/status.h"

/* How a row of a per-time dataset is selected. */
typedef enum vm_xdmf_form {
    /* XDMF 3: an HDF DataItem "file:path|start:stride:count:dims". Read by ParaView's Xdmf3
     * readers, the ones it picks for a .xmf file (Xdmf3ReaderS/T); not by XDMF 2 readers. */
    VM_XDMF_FORM_XDMF3 = 0,
    /* XDMF 2: a HyperSlab DataItem. Read by ParaView's legacy XDMF reader (XDMFReader) and
     * other XDMF 2 readers; ParaView's Xdmf3 readers read no point or array from it. */
    VM_XDMF_FORM_XDMF2 = 1,
} vm_xdmf_form;

/* Writes (truncating) `xmf_path`, indexing the run in `h5_path` at `group` ("" for a run
 * at the file's root, "/fork_c" or "fork_c" for a sweep case), in `form`.
 *
 * n_nodes, n_faces: rows of <group>/mesh/xy and <group>/mesh/faces (F x 3 int32).
 * n_times >= 1: output times indexed, the first n_times rows of the per-time datasets;
 * times: their values (length n_times, finite; written as each Grid's Time), borrowed.
 * has_positions: per time, Geometry XYZ from row j of <group>/shape/positions (T x N x 3);
 *   otherwise Geometry XY from <group>/mesh/xy, the same for every time.
 * has_curvature: node Attribute gaussian_curvature from <group>/shape/gaussian_curvature.
 * has_fluid: node Attribute relative_fluid from <group>/flow/relative_fluid.
 * The caller vouches that those datasets exist with exactly n_times rows (their declared
 * first dimension); this writer does not open the HDF5 file, so it may run before the file
 * is complete. vm_xdmf_write_result reads the counts from the file instead.
 *
 * Returns VM_OK, VM_ERR_INVALID (bad counts, times or names; message says which) or
 * VM_ERR_IO (cannot write xmf_path; message names the path and the reason). */
VM_API vm_status vm_xdmf_write(const char *xmf_path, const char *h5_path, const char *group,
                               vm_xdmf_form form, int n_nodes, int n_faces, int n_times,
                               const double *times, int has_positions, int has_curvature,
                               int has_fluid, vm_error *err);

/* Indexes the run at `group` of the existing result file `h5_path`: node, face and time
 * counts and which fields exist are read from the file (a flow-only run gets the flat
 * geometry; a partial run is indexed up to the last time every stored field holds). On
 * success *n_times (may be NULL) is the number of times indexed. Fails with VM_ERR_IO
 * when the file does not open, VM_ERR_INVALID for a missing group, VM_ERR_PARSE when the
 * group is not a run (a sweep file's root) or holds no output time. */
VM_API vm_status vm_xdmf_write_result(const char *xmf_path, const char *h5_path,
                                      const char *group, vm_xdmf_form form, int *n_times,
                                      vm_error *err);

/* The path of `target` relative to the folder `from_dir` (both absolute or both relative
 * to the same working folder, '/'-separated), written into out (size out_size). Purely
 * lexical after removing "." and "x/.." steps. Returns VM_OK, or VM_ERR_INVALID when out
 * is too small or the paths cannot be related (one absolute, one not). Exposed for tests. */
VM_API vm_status vm_xdmf_relative_path(const char *target, const char *from_dir, char *out,
                                       size_t out_size, vm_error *err);

#endif
