/* Internal pieces of the inverse design shared by its source files: the HDF5 trial log and
 * the inverse-design file reader. */
#ifndef VM_INVERSE_INTERNAL_H
#define VM_INVERSE_INTERNAL_H

#include <hdf5.h>

#include "veinmorph/inverse_run.h"

/* ---------- trial log ---------- */

/* The group /trials of a design file: one row per finished evaluation in extendible,
 * chunked datasets (start, eval, params, mask, cost, n_major, objective, error, slope,
 * intercept, r, converged, cached, wall, elapsed). `eval` is written last, so its length
 * is the number of complete rows; the file is flushed after every row, so a killed search
 * leaves every finished trial readable. Not thread-safe: callers serialise (the search
 * calls its trial hook in one critical section). */
typedef struct vm_trial_log vm_trial_log;

/* Creates /trials under `loc` (fails if it exists), or with `resume` = 1 opens it, checks
 * that its shapes match (dim, n_edges, n_times) and trims every dataset to the complete
 * rows (resume = 2: read-only, n_edges unchecked, nothing trimmed).
 * `file` is flushed after each append. */
vm_status vm_trial_log_open(hid_t loc, hid_t file, int dim, int n_edges, int n_times,
                            int resume, vm_trial_log **out, vm_error *err);
vm_status vm_trial_log_append(vm_trial_log *log, const vm_trial *trial, vm_error *err);
long vm_trial_log_rows(const vm_trial_log *log);
void vm_trial_log_close(vm_trial_log *log);

/* Reads the complete rows of /trials under loc into a replay (arrays allocated, freed by
 * vm_replay_free). */
vm_status vm_trial_log_read(hid_t loc, int dim, int n_times, vm_replay *out, vm_error *err);
void vm_replay_free(vm_replay *replay);

#endif
