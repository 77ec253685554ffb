/* Sweeps: many scenes run in parallel threads into one result file, a group per case laid
 * out like a run, plus a /summary table with one row per case.
 *
 * Each case has its own workspaces and is computed exactly as `veinmorph run` computes it,
 * so the data do not depend on the thread count. */
#ifndef VEINMORPH_SWEEP_H
#define VEINMORPH_SWEEP_H

#include <signal.h>

#include "veinmorph/run.h"
#include "veinmorph/scene.h"
#include "veinmorph/status.h"

/* Told to the driver when a case finishes (called from the worker thread, serialised). */
typedef struct vm_sweep_progress {
    int done, n_cases;             /* cases finished so far, and their count */
    int index;                     /* the case's index in the sweep */
    const char *name;
    vm_status status;              /* VM_OK, or why the case failed */
    const char *message;           /* the failure's message ("" on success) */
    const vm_run_summary *summary;
    double elapsed;                /* wall seconds since the sweep started */
    int resumed;                   /* 1: finished by an earlier run, kept (vm_sweep_resume) */
} vm_sweep_progress;

typedef struct vm_sweep_hooks {
    void (*case_done)(void *user, const vm_sweep_progress *p); /* may be NULL */
    void *user;
    /* When it becomes nonzero, running cases stop after their current output time, no new
     * case starts, and the file is closed valid with complete = 0. */
    volatile sig_atomic_t *stop;
    /* The command that started the sweep, written as the file's command_line attribute
     * (NULL writes ""). Borrowed for the call. */
    const char *command_line;
} vm_sweep_hooks;

/* Runs every case of `sweep` with `threads` threads (>= 1), applying the command line's
 * `n_overrides` --set strings to every case, and writes `out_path`. Every case's scene is
 * loaded before anything runs, so a bad scene fails the sweep before a file exists. A case
 * that fails at run time is recorded in /summary (status, message) and the others go on;
 * the sweep then returns that failure and the file's `complete` stays 0. A case that
 * finishes gets attribute `sweep_summary` on its group (n_outputs, n_shapes, n_converged,
 * tau, peak_r, peak_r_time, peak_slope, peak_intercept, max_abs_K, max_extent,
 * n_self_intersecting, self_intersection_t_first, self_intersection_t_last, min_gap,
 * wall_total)
 * and the file is flushed, for vm_sweep_resume. */
VM_API vm_status vm_sweep_run(const vm_sweep *sweep, const char *const *overrides,
                              int n_overrides, const char *out_path, int threads,
                              const vm_sweep_hooks *hooks, vm_error *err);

/* As vm_sweep_run, continuing the sweep that an earlier vm_sweep_run or vm_sweep_resume
 * left in `out_path` (stopped, killed, or with failed cases): a case whose group says
 * complete = 1 and holds its `sweep_summary` attribute (written, and flushed to disk, when
 * the case finished) is kept as it is; every other case is run again from its start in a
 * fresh group, so its data are those of an uninterrupted sweep. The earlier file is not
 * edited (a killed writer may leave links HDF5 cannot remove): it is moved to
 * OUT.h5.resume-old, its finished cases are copied into a new OUT.h5, and it is removed once
 * they are on disk (put back on a failure before that). Refuses (VM_ERR_INVALID) a
 * file that is not a sweep, has another number of cases, a case this sweep does not make,
 * or other `overrides` (the root attribute `overrides`). A missing file starts the sweep. */
VM_API vm_status vm_sweep_resume(const vm_sweep *sweep, const char *const *overrides,
                                 int n_overrides, const char *out_path, int threads,
                                 const vm_sweep_hooks *hooks, vm_error *err);

#endif
