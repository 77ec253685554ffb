/* Inverse design, the search: forward models behind one function table, the objective and
 * its gradient, and the NLopt multistart driver.
 * Part of veinmorph/inverse.h, which includes every inverse-design header. */
#ifndef VEINMORPH_INVERSE_SEARCH_H
#define VEINMORPH_INVERSE_SEARCH_H

#include <signal.h>

#include "veinmorph/inverse_space.h"
#include "veinmorph/inverse_target.h"

/* ---------- forward models ---------- */

/* What a forward model returns for one design: K and w at each target time. */
typedef struct vm_forward_out {
    double *K;     /* n_times x n_nodes, filled by the model (caller-owned storage) */
    double *w;     /* n_times x n_nodes relative fluid, same */
    int converged; /* 1 when every shape solve the evaluation made converged */
    int n_solves;  /* shape solves made */
    int verified;  /* 1 when K comes from the full path from t = 0, as `veinmorph run` */
    int branch_jump; /* 1 when a continuation state and the full path disagreed here (the
                        full path's K is the one returned) */
    int self_intersections; /* edge-triangle crossings of the shapes at the target times,
                               summed (0: no shape passes through itself); -1 when not
                               counted */
} vm_forward_out;

/* A forward model: create builds one thread's workspace for a mesh and target times, eval
 * is the one function the search calls, destroy frees the workspace (accepts NULL).
 * `config` is read-only and shared. */
typedef struct vm_forward_model {
    vm_status (*create)(const void *config, const vm_mesh *mesh, const vm_target *target,
                        void **work, vm_error *err);
    vm_status (*eval)(void *work, const vm_design *design, vm_forward_out *out,
                      vm_error *err);
    void (*destroy)(void *work);
    const void *config;
    /* Optional (NULL when the model has no gradient): after a successful eval, the
     * vector-Jacobian product of that evaluation: dJ_dR (n_edges) = sum over the target
     * times and nodes of dJ_dK (n_times x n_nodes) times dK/dR_e. */
    vm_status (*vjp)(void *work, const double *dJ_dK, double *dJ_dR, vm_error *err);
    /* Optional: forget any state carried from one evaluation to the next (continuation);
     * the driver calls it at the beginning of every start. */
    void (*reset)(void *work);
} vm_forward_model;

/* A cheap stand-in for tests of the driver: w_i = exp(-d_i / (length * t)), d_i the
 * shortest-path distance from the source with edge lengths proportional to sqrt(R_e)
 * (a major vein is a fast road), and K = gain * (w - mean w). Deterministic. */
typedef struct vm_mock_config {
    double length; /* > 0 */
    double gain;
} vm_mock_config;
VM_API vm_forward_model vm_forward_mock(const vm_mock_config *config);

/* The real forward model (flow + shape + curvature): veinmorph/inverse_forward.h. */

/* ---------- objective ---------- */

typedef struct vm_eval_result {
    double objective;                       /* sum_j weight_j err_j; +inf on failure */
    double error[VM_TARGET_MAX_TIMES];      /* relative L2 error per target time */
    double slope[VM_TARGET_MAX_TIMES];      /* K = slope w + intercept over interior nodes */
    double intercept[VM_TARGET_MAX_TIMES];
    double r[VM_TARGET_MAX_TIMES];          /* Pearson r */
    double cost;                            /* sum_e 1/sqrt(R_e) of the design */
    int n_major;
    int converged;
    int cached;                             /* 1 when it came from the mask cache */
    double wall;                            /* seconds spent (0 for a cache hit) */
    double grad_norm;                       /* |dJ/dx| (2-norm over the free parameters);
                                               NaN when no gradient was computed */
    int verified;                           /* 1 when K came from the full path */
    int branch_jump;                        /* see vm_forward_out */
    int self_intersections;                 /* see vm_forward_out */
} vm_eval_result;

/* Objective and regression summaries from K and w (n_times x n_nodes). */
VM_API void vm_objective_from_fields(const vm_target *target, const double *K, const double *w,
                                     vm_eval_result *res);

/* The objective's gradient with respect to K (n_times x n_nodes, caller's):
 * weight_j (K_j - K*_j) / (||K_j - K*_j|| ||K*_j||) on interior nodes, 0 elsewhere (and 0 at
 * a time whose error is exactly 0, where the norm has no gradient). */
VM_API void vm_objective_gradient(const vm_target *target, const double *K, double *dJ_dK);

/* ---------- search ---------- */

typedef struct vm_search_params {
    char algorithm[32];  /* NLopt name without the NLOPT_ prefix: GN_CRS2_LM, GN_ISRES,
                            GN_DIRECT_L, LN_SBPLX, LN_BOBYQA, LN_COBYLA, LN_NELDERMEAD;
                            with a differentiable space (edges) also the gradient algorithms
                            LD_MMA, LD_CCSAQ, LD_SLSQP, LD_LBFGS */
    int n_starts;        /* >= 1 */
    int max_evals;       /* per start, >= 1 */
    double max_time;     /* seconds for the whole search; 0 = no limit */
    double max_cpu;      /* CPU seconds of the process (all threads; under MPI of every
                            rank) for the whole search, counted from its beginning; it
                            stops as at max_time. A budget
                            that the load of a shared machine does not change (2 threads
                            for 600 s of wall time are 1200 s of CPU). 0 = no limit */
    unsigned long seed;  /* start points and stochastic algorithms */
    int n_threads;       /* >= 1 */
    int cache_size;      /* per-thread mask cache entries; 0 = no cache */
    double xtol_rel;     /* NLopt's relative x tolerance; 0 = off */
    double initial_step; /* local algorithms' first step, as a fraction of each bound
                            interval (0 = NLopt's choice) */
    double perturbation; /* edges space: start s > 0 begins at the uniform network (or
                            start_x) plus uniform noise of this amplitude, as a fraction of
                            each bound interval (start 0 is that point itself) */
    const double *start_x; /* edges space: dim values to start from instead of the uniform
                              network (borrowed; NULL: x = 0) */
    const double *start_x_odd; /* edges space: when non-NULL, the odd starts begin at these
                                  dim values instead (borrowed): start 1 at this point itself,
                                  starts s >= 2 perturbed about their centre. vm_inverse_run's
                                  prestage_mix: even starts from the prestage, odd ones from
                                  the search's own start (NULL: every start about start_x) */
    double penalty;      /* >= 0: adds penalty * P(x) to the objective, P the mean over the
                            free parameters of 4 (x - lo)(hi - x) / (hi - lo)^2 (0 at a bound,
                            1 in the middle): the push toward two levels of the edges
                            space's levels = two continuation. 0 (default) = none */
    int restart;         /* gradient algorithms: 1 restarts NLopt (fresh asymptotes, fresh
                            quasi-Newton memory) from the start's best verified point when a
                            verification lands on another branch (branch_jump) or when
                            VM_SEARCH_STALL evaluations in a row return the same objective
                            (an inner loop whose steps have shrunk to nothing), within the
                            start's max_evals; a restart from the same best point as the last
                            one adds noise of perturbation / 10 of the box (else the fresh run
                            retraces its steps); 0 (default) = one NLopt run per start */
    double move_limit;   /* gradient algorithms: > 0 runs NLopt in rounds of at most
                            VM_SEARCH_ROUND evaluations, each inside the bounds narrowed to
                            +-move_limit of each bound interval about the round's start (a
                            trust region: NLopt's MMA and CCSAQ size their first moves by the
                            bounds and take no initial step); a round that lowers the
                            objective below its first evaluation's doubles the limit (at most
                            1), one that does not halves it (at least 1e-3), and the next
                            round starts from the round's best point. 0 (default) = off */
    /* The descent's levers (measured in docs/inverse.md, "The descent, measured"); 0 keeps
     * the behaviour above. */
    int jump_continue;   /* with restart: a branch jump does not restart NLopt, which goes on
                            from the full path's state (stalls still restart) */
    int inner_maxeval;   /* LD_MMA, LD_CCSAQ: at most this many inner iterations (evaluations
                            that make the approximation more conservative) per outer step,
                            NLopt's "inner_maxeval"; 0 = NLopt's default (no limit) */
    double objective_scale; /* > 0: NLopt sees this multiple of the objective (and gradient);
                               0 (default) = 1. Logged objectives are unscaled. MMA's
                               conservative approximation has a dimensionful floor (rho >=
                               1e-5), so the scale changes its steps: 10 is measured in
                               docs/inverse.md, "The descent, measured" (better on two
                               targets, worse on one, and its bolder first step can land on
                               the flat sheet) */
} vm_search_params;

/* Evaluations in a row with the same objective that count as a stalled gradient run. */
#define VM_SEARCH_STALL 5

/* Evaluations in one trust-region round (vm_search_params.move_limit). */
#define VM_SEARCH_ROUND 10

/* LN_SBPLX, 4 starts, 200 evaluations each, no time limit, seed 1, 1 thread, cache 4096,
 * xtol_rel 1e-4, initial step 0.25. */
VM_API void vm_search_params_default(vm_search_params *params);

/* Checks the parameters; an unknown algorithm name lists the allowed ones. */
VM_API vm_status vm_search_params_check(const vm_search_params *params, vm_error *err);

/* One finished evaluation, as the driver reports it. */
typedef struct vm_trial {
    int start, eval;          /* start index, evaluation index within the start (0-based) */
    int dim;
    const double *x;          /* dim parameters */
    const double *grad;       /* dim: dJ/dx, or NULL when no gradient was computed */
    const unsigned char *mask;/* n_edges */
    int n_edges;
    const vm_eval_result *res;
    double elapsed;           /* seconds since the search began */
    int stage;                /* 0: the search with its model; 1: the metric prestage
                                 (vm_inverse_run's [search] prestage), logged before it;
                                 2: the library start ([search] start = library), first */
} vm_trial;

/* A trial the driver may replay instead of evaluating (--resume). */
typedef struct vm_replay {
    int n;
    const int *start, *eval;  /* n each */
    const double *x;          /* n x dim */
    const double *grad;       /* n x dim, or NULL when the log holds no gradients */
    const vm_eval_result *res;/* n */
    int n_prestage;           /* rows of the log's prestage (stage 1), left out of the n */
    int n_library;            /* rows of the log's library start (stage 2), left out too */
} vm_replay;

typedef struct vm_search_hooks {
    /* Called for every finished evaluation, one at a time (the driver serialises the calls
     * in one critical section, so it may write HDF5). A status < 0 stops the search. */
    vm_status (*trial)(void *user, const vm_trial *trial, vm_error *err);
    void *user;
    /* When non-NULL and it becomes nonzero the search stops after the evaluations in
     * flight, keeping every result so far (Ctrl-C). */
    volatile sig_atomic_t *stop;
    const vm_replay *replay;  /* may be NULL */
} vm_search_hooks;

typedef struct vm_search_summary {
    double best_objective;
    int best_start;
    double *best_x;        /* dim values, owned: vm_search_summary_free */
    vm_eval_result best;
    long n_evals;          /* objective calls, cache hits and replays included */
    long n_forward;        /* forward-model evaluations actually run */
    long n_cache_hits;
    long n_replayed;
    long n_failed;         /* evaluations whose forward solve failed (objective +inf) */
    long n_restarts;       /* NLopt restarts (params.restart) */
    double wall;           /* seconds */
    double evals_per_second;  /* forward evaluations per wall second */
    double cpu_optimizer;  /* CPU seconds (of the search threads) inside nlopt_optimize but
                              outside the objective: NLopt's own work */
    double cpu_objective;  /* CPU seconds inside the objective, the evaluations included */
    double cpu_evaluate;   /* of those: the evaluations (design map, forward model, gradient) */
    int stopped;           /* 1 when stopped by the hook, the time limit, the CPU budget or a
                              trial error */
    double cpu;            /* CPU seconds of the process during the search (all threads;
                              under MPI, on rank 0, of every rank) */
    int nlopt_result[64];  /* per start (first 64) */
} vm_search_summary;

/* Runs the multistart search on `space` against `target` with `model`. A start's best is its
 * best verified evaluation (vm_forward_out.verified: K from the full path); when the
 * algorithm ends on a continuation evaluation, its answer is evaluated once more on the full
 * path (logged as a trial). Start s begins at a
 * point drawn from (seed, s) alone, uniform in the bounds, so results do not depend on the
 * thread count. A forward evaluation that fails counts as +inf (and n_failed) rather than
 * stopping the search. Returns VM_OK, VM_WARN_STOPPED when stopped early (the summary
 * holds the best so far), or an error. */
VM_API vm_status vm_search(const vm_space *space, const vm_target *target,
                           const vm_forward_model *model, const vm_search_params *params,
                           const vm_search_hooks *hooks, vm_search_summary *summary,
                           vm_error *err);

/* Whether the algorithm suits the space and the model: a gradient algorithm (LD_*) needs a
 * differentiable space (edges) and a model with a vjp. vm_search checks this too; callers
 * check first to fail before creating anything. */
VM_API vm_status vm_search_check(const vm_space *space, const vm_forward_model *model,
                                 const vm_search_params *params, vm_error *err);

/* Frees what vm_search allocated in the summary (best_x); accepts a zeroed summary. */
VM_API void vm_search_summary_free(vm_search_summary *summary);

/* The start point of start s (dim values, caller's array): uniform in the bounds for the mask
 * spaces; for the edges space, start 0 is the uniform network (x = 0) or params->start_x, and
 * start s > 0 adds uniform noise of +-perturbation times each bound interval (clamped); with
 * params->start_x_odd, odd starts centre on it instead and start 1 is that point itself. */
VM_API void vm_search_start_point(const vm_space *space, const vm_search_params *params, int s,
                                  double *x);

#endif
