/* A multistart search spread over processes (MPI: src/cli/mpi.c). Starts are independent
 * and each one's path depends only on (seed, start), so a start may run anywhere: rank 0
 * runs vm_search_driven with a driver whose `serve` runs on one extra thread of the search's
 * team, handing starts to the other ranks and taking back their trials (into the search's
 * own trial hook, so the log is one file) and their results (into the search's per-start
 * table, so the best is chosen exactly as in one process); the other ranks run
 * vm_search_driven with a driver whose `claim` asks rank 0 for a start and whose `finished`
 * sends its result. */
#ifndef VM_INVERSE_SEARCH_DRIVER_H
#define VM_INVERSE_SEARCH_DRIVER_H

#include "veinmorph/inverse_search.h"

/* What one start produced. */
typedef struct vm_start_result {
    int start;
    int code;                 /* NLopt's result; 0 for a start that never ran (stopping) */
    double best_obj;          /* +inf when no verified evaluation */
    int dim;
    const double *best_x;     /* dim parameters */
    vm_eval_result best_res;
    long n_evals, n_forward, n_hits, n_replayed, n_failed, n_restarts;
    int stopped;
} vm_start_result;

/* The search in progress, as rank 0's serving thread sees it. */
typedef struct vm_search_remote vm_search_remote;

/* The next start nobody has run yet, or -1 (none left, or the search is stopping). Shared
 * with the local threads; thread-safe. */
int vm_search_remote_next(vm_search_remote *r);
/* A trial evaluated elsewhere, handed to the search's trial hook in its critical section
 * (a failing hook stops the search, as a local one does). */
void vm_search_remote_trial(vm_search_remote *r, const vm_trial *trial);
/* A start run elsewhere. */
void vm_search_remote_done(vm_search_remote *r, const vm_start_result *res);
int vm_search_remote_dim(const vm_search_remote *r);
int vm_search_remote_n_starts(const vm_search_remote *r);
/* 1 once the search stops (hook stop flag, time limit or a failing trial hook). */
int vm_search_remote_stopping(const vm_search_remote *r);

typedef struct vm_search_driver {
    void *user;
    /* Rank 0: serves the other processes until each has been told there is no start left. */
    void (*serve)(void *user, vm_search_remote *r);
    /* With serve: 1 when this process runs no start itself (it only serves). */
    int serve_only;
    /* A worker: the next start for this thread (0-based within the process), -1 for none. */
    int (*claim)(void *user, int thread);
    /* A worker: a start this thread claimed has finished (or was skipped when stopping). */
    void (*finished)(void *user, int thread, const vm_start_result *res);
    /* Rank 0: the CPU seconds of the whole job so far, this process's and every worker's
     * as last reported, which max_cpu and the summaries' cpu count; NULL: this process's
     * (vm_cpu_seconds). Thread-safe. */
    double (*cpu_seconds)(void *user);
    /* A worker: 1 once rank 0 has said the search is stopping (the job's CPU budget spent,
     * its time limit, a failing log); the worker's threads then stop as at their own time
     * limit. A worker with this hook keeps no CPU budget of its own: the job's is rank 0's
     * to count. Thread-safe. */
    int (*halted)(void *user);
} vm_search_driver;

/* The CPU seconds max_cpu counts: driver->cpu_seconds, or this process's (driver NULL or
 * without it). */
double vm_search_job_cpu(const vm_search_driver *driver);

/* vm_search with the starts spread by `driver` (NULL: as vm_search). */
vm_status vm_search_driven(const vm_space *space, const vm_target *target,
                           const vm_forward_model *model, const vm_search_params *params,
                           const vm_search_hooks *hooks, const vm_search_driver *driver,
                           vm_search_summary *summary, vm_error *err);

/* A whole inverse design (vm_inverse_run, src/inverse/run.c) on rank 0, its search's starts
 * spread by `driver`. */
struct vm_inverse_config;
struct vm_inverse_hooks;
struct vm_inverse_summary;
vm_status vm_inverse_run_driven(const struct vm_inverse_config *cfg, const char *out_path,
                                int n_threads, int resume, const struct vm_inverse_hooks *hooks,
                                const vm_search_driver *driver,
                                struct vm_inverse_summary *summary, vm_error *err);

/* A worker's part of it: the same scene, target, space and forward model built from `cfg`,
 * then only the search, with `hooks` (its trial hook forwards to rank 0) and `driver`; no
 * file is written. */
vm_status vm_inverse_search_worker(const struct vm_inverse_config *cfg, int n_threads,
                                   const vm_search_hooks *hooks, const vm_search_driver *driver,
                                   vm_error *err);

#endif
