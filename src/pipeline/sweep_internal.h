/* A sweep's case loop as a replaceable driver: vm_sweep_run_driven prepares the file (or
 * the resumed one), the HDF5 sink and the /summary rows, and hands the cases to a driver;
 * the default runs them over an OpenMP loop in this process, the CLI's MPI driver
 * (src/cli/mpi.c) spreads them over ranks. Whatever the driver, the file is laid out
 * as by vm_sweep_run. */
#ifndef VM_PIPELINE_SWEEP_INTERNAL_H
#define VM_PIPELINE_SWEEP_INTERNAL_H

#include <signal.h>

#include "pipeline/sink.h"
#include "veinmorph/sweep.h"

/* One sweep in progress, as a driver sees it. */
typedef struct vm_sweep_job vm_sweep_job;

int vm_sweep_job_n_cases(const vm_sweep_job *job);
/* 1 when case c was finished by an earlier invocation (--resume): it is not run, but the
 * driver still reports it with vm_sweep_job_case_done. */
int vm_sweep_job_resumed(const vm_sweep_job *job, int c);
const vm_scene *vm_sweep_job_scene(const vm_sweep_job *job, int c);
/* The HDF5 sink of the sweep's file, one slot per case. */
vm_sink *vm_sweep_job_sink(vm_sweep_job *job);
/* The stop flag of the sweep's hooks (NULL when none). */
volatile sig_atomic_t *vm_sweep_job_stop(const vm_sweep_job *job);
/* Records case c's outcome for /summary and tells the hooks' case_done. Thread-safe; once
 * per case. For a resumed case status, message and sum are ignored. */
void vm_sweep_job_case_done(vm_sweep_job *job, int c, vm_status status, const char *message,
                            const vm_run_summary *sum);

/* Runs one case of a sweep into slot c of `sink`, exactly as every sweep computes it:
 * nothing when *stop is set (VM_ERR_INTERRUPTED, "not started"), else prepare and execute
 * with `stop` as the run's stop flag. *sum is zero for a case that did not run. */
vm_status vm_sweep_case_run(const vm_scene *scene, vm_sink *sink, int c,
                            volatile sig_atomic_t *stop, vm_run_summary *sum, vm_error *err);

typedef struct vm_sweep_driver {
    /* Runs every case of `job` that is not resumed and reports each (resumed ones too)
     * through vm_sweep_job_case_done. A case it never reports stays "not started". An error
     * here (with err set) still leaves a valid file, complete = 0. */
    vm_status (*run_cases)(void *user, vm_sweep_job *job, int threads, vm_error *err);
    void *user;
} vm_sweep_driver;

/* vm_sweep_run (resume 0) or vm_sweep_resume (resume 1) with the case loop of `driver`
 * (NULL: the OpenMP loop). */
vm_status vm_sweep_run_driven(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                              const char *out_path, int threads, const vm_sweep_hooks *hooks,
                              int resume, const vm_sweep_driver *driver, vm_error *err);

#endif
