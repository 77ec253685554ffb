/* The run pipeline's internal entry: write one run into an open HDF5 location (the file's
 * root for `veinmorph run`, a group per case for a sweep). */
#ifndef VM_PIPELINE_RUN_INTERNAL_H
#define VM_PIPELINE_RUN_INTERNAL_H

#include <hdf5.h>

#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"
#include "veinmorph/run.h"
#include "veinmorph/shape.h"
#include "pipeline/sink.h"

/* Everything that can fail before anything is written: mesh, design, flow or prescribed
 * field, shape workspace. Opaque; built by vm_run_prepare, consumed by vm_run_execute. */
typedef struct vm_run_state vm_run_state;

vm_status vm_run_prepare(const vm_scene *scene, vm_run_state **out, vm_error *err);

/* Runs a prepared scene and hands what it computes to slot `c` of `sink` (sink.h):
 * begin_case, put_time per output time, put_summary, end_case (complete only when the run
 * finished). Makes no HDF5 call itself. */
vm_status vm_run_execute_sink(vm_run_state *state, vm_sink *sink, int c,
                              const vm_run_hooks *hooks, vm_run_summary *summary, vm_error *err);

/* vm_run_execute_sink into an HDF5 sink of one case under `loc`: sets the `complete`
 * attribute of `loc` to 0 first and to 1 at the end. `flush_file` (may be < 0) is flushed
 * after output times so a killed run leaves readable data. */
vm_status vm_run_execute(vm_run_state *state, hid_t loc, hid_t flush_file,
                         const vm_run_hooks *hooks, vm_run_summary *summary, vm_error *err);

void vm_run_state_destroy(vm_run_state *state);

/* Writes the /mesh group (docs/file-format.md) under loc (the caller holds the HDF5 lock).
 * In sink_h5.c. */
vm_status vm_run_write_mesh(const vm_mesh *mesh, hid_t loc, vm_error *err);

/* Writes units and description attributes on every dataset of a run or a sweep's /summary
 * found under loc (docs/file-format.md); datasets that are absent are skipped. May be
 * called again (it replaces). The table is in describe.c. */
vm_status vm_run_describe(hid_t loc, vm_error *err);

#endif
