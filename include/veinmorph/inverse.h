/* Inverse design: search the major-vein layout, under the conserved vein cost, so that the
 * sheet takes a target Gaussian-curvature field at one or more times.
 *
 * Pieces, each usable alone (tests call them with plain arrays):
 *   - a target (vm_target): K* on the mesh nodes at n_times times, with weights;
 *   - a search space (vm_space): continuous parameters -> a major-edge mask on the lattice;
 *     every candidate becomes a design through vm_design_from_mask, so the cost
 *     sum_e 1/sqrt(R_e) = E / sqrt(R0) holds by construction;
 *   - a forward model behind one function pointer (vm_forward_model): design -> K and w at
 *     the target times; the real one (flow + shape + curvature) and a cheap mock;
 *   - the objective: sum_j weight_j ||K_j - K*_j|| / ||K*_j|| over interior nodes;
 *   - the NLopt multistart driver (vm_search), starts in parallel with OpenMP, each thread
 *     with its own NLopt object, forward workspace and mask cache;
 *   - an HDF5 trial log written as trials finish (the pipeline's vm_inverse_run).
 *
 * Gaussian curvature is invariant under rigid motions and mirror images, so an up-down flip
 * of the buckled sheet costs nothing in the objective.
 *
 * Units: curvature in 1 / (lattice unit)^2, times in the flow's time unit, wall times in
 * seconds. Every array named in a struct below belongs to that struct unless it says
 * otherwise. Nothing here holds global state; read-only objects (target, space, model
 * config) may be shared between threads, workspaces may not. */
#ifndef VEINMORPH_INVERSE_H
#define VEINMORPH_INVERSE_H

#include <signal.h>

#include "veinmorph/design.h"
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
    double penalty;      /* >= 0: adds penalty * P(x) to the objective, P the mean over the
                            free parameters of 4 (x - lo)(hi - x) / (hi - lo)^2 (0 at a bound,
                            1 in the middle): the push toward two levels of the edges
                            space's levels = two continuation. 0 (default) = none */
} vm_search_params;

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
} vm_trial;

/* A trial the driver may replay instead of evaluating (--resume). */
typedef struct vm_replay {
    int n;
    const int *start, *eval;  /* n each */
    const double *x;          /* n x dim */
    const double *grad;       /* n x dim, or NULL when the log holds no gradients */
    const vm_eval_result *res;/* n */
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
    double wall;           /* seconds */
    double evals_per_second;  /* forward evaluations per wall second */
    int stopped;           /* 1 when stopped by the hook, the time limit or a trial error */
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
 * start s > 0 adds uniform noise of +-perturbation times each bound interval (clamped). */
VM_API void vm_search_start_point(const vm_space *space, const vm_search_params *params, int s,
                                  double *x);

/* ---------- inverse-design files and the whole run ---------- */

typedef enum vm_target_source {
    VM_TARGET_PRESET, /* [target] preset = bowl|saddle|alternating, amplitude, periods */
    VM_TARGET_FILE,   /* [target] file = result.h5, dataset = /shape/gaussian_curvature */
    VM_TARGET_CSV     /* [target] file = values.csv */
} vm_target_source;

typedef struct vm_inverse_bound {
    char name[24];
    double lo, hi;
    int line;          /* where it was given (0 for --set) */
} vm_inverse_bound;

/* An inverse-design file (INI), sections and keys:
 *   [scene]   file = SCENE.ini (the forward scene; relative to this file; default: defaults)
 *   [target]  source = preset|file|csv, preset = bowl|saddle|alternating, amplitude = 0.01,
 *             periods = 1.5, file = PATH, dataset = /shape/gaussian_curvature,
 *             times = 25 (list), weights = 1 (list, one per time; default all 1)
 *   [search]  space = family|segments|edges, family = fork|leaf|loop, segments = 4,
 *             connect = path|none, algorithm = LN_SBPLX (LD_MMA for the edges space),
 *             max_evals = 200 (per start),
 *             max_time = 0 (seconds, whole search; 0 = none), starts = 4, seed = 1,
 *             cache = 4096, xtol_rel = 1e-4, initial_step = 0.25,
 *             warm_every = 1 (shape solves every warm_every output times on the way to the
 *             target times: 1 follows `veinmorph run` exactly; larger is faster),
 *             continuation = false (start each target time's equilibrium from the previous
 *             evaluation's: see vm_forward_config), verify_every = 10 (with continuation:
 *             one evaluation in this many follows the full path), perturbation = 0.1 (edges
 *             space: noise of the starts after the first, a fraction of each bound interval),
 *             start = uniform|scene (edges space: the first start is the uniform network or
 *             the forward scene's own design), levels = continuous|two (edges space: also
 *             a two-level layout at the design's ratio, see vm_inverse_run)
 *   [bounds]  NAME = LO HI for any parameter of the space (see vm_space), and ratio = LO HI
 *             to search the major/minor ratio too
 *   [output]  file = OUT.h5, forward = true (run the best layout and store it in /forward)
 * Unknown sections and keys, bad values, a key given twice: errors naming file, line, key. */
typedef struct vm_inverse_config {
    char *path;                 /* the file as given */
    char *scene_file;           /* resolved, or NULL for the default scene */
    char **scene_overrides;     /* --set entries for scene sections, passed to vm_scene_load */
    int n_scene_overrides;
    vm_target_source source;
    vm_target_preset preset;
    double amplitude, periods;
    char *target_file;          /* resolved */
    char *dataset;
    int n_times;
    double times[VM_TARGET_MAX_TIMES];
    int n_weights;              /* 0: all 1 */
    double weights[VM_TARGET_MAX_TIMES];
    vm_space_params space;      /* R0 and ratio are taken from the scene's design */
    vm_search_params search;
    int warm_every;
    int continuation, verify_every;
    int start_from_scene;       /* edges space: start from the scene's design, not uniform */
    int two_levels;             /* edges space: levels = two (see vm_inverse_run) */
    int n_bounds;
    vm_inverse_bound bounds[VM_SPACE_MAX_DIM];
    char *output_file;          /* resolved, or NULL: the command line's -o decides */
    int forward;
} vm_inverse_config;

/* Reads `path` and applies --set overrides "SECTION.KEY=VALUE": sections target, search,
 * bounds, output and scene are this file's; mesh, design, flow, mechanics and analysis go to
 * the forward scene. On success *out owns a new config. */
VM_API vm_status vm_inverse_config_load(const char *path, const char *const *overrides,
                                        int n_overrides, vm_inverse_config **out,
                                        vm_error *err);
VM_API void vm_inverse_config_destroy(vm_inverse_config *cfg);

/* Progress of the whole run, for the command line (may be NULL). */
typedef struct vm_inverse_hooks {
    /* After each finished trial (inside the driver's critical section). */
    void (*trial)(void *user, const vm_trial *trial, long n_done);
    /* Free-text stage messages ("forward run of the best layout"). */
    void (*stage)(void *user, const char *message);
    void *user;
    volatile sig_atomic_t *stop;
    const char *command_line;  /* stored in the file's provenance (may be NULL) */
} vm_inverse_hooks;

typedef struct vm_inverse_summary {
    vm_search_summary search;
    double forward_objective;   /* objective recomputed from the forward run of the best
                                   layout (NaN when not run) */
    double forward_error[VM_TARGET_MAX_TIMES];
    char design_file[1024];     /* the best layout as a design file */
    char scene_file[1024];      /* a scene that runs it: veinmorph run SCENE */
    /* levels = two: the two-level layout after the penalised continuation, and the plain
     * threshold of the continuous answer, each scored by a full path (NaN when not run). */
    double two_level_objective, threshold_objective;
    int two_level_major;
    char two_level_design_file[1024];
} vm_inverse_summary;

/* levels = two (edges space): after the search, the best continuous layout is pushed toward
 * two levels by three more searches from it with the penalty 0.02, 0.1 and 0.5 (each at most
 * max_evals evaluations, one start, not logged in /trials), then thresholded at the middle of
 * the box into a major-edge mask at the design's ratio; that layout and the plain threshold of
 * the continuous answer are each scored by a full path, /best_two_level holds the first
 * (mask, resistance, error; attributes objective, threshold_objective, n_major) and
 * OUT_best_two_level.ini is its design file.
 *
 * The whole inverse design: loads the scene, builds the target and the space, runs the
 * search with the real forward model, logging every trial to `out_path` (/trials), writes
 * /target, /best and (cfg->forward) /forward (a run of the best layout laid out as a result
 * file), and the best layout as OUT_best.ini with a runnable OUT_best_scene.ini beside the
 * output. With `resume`, continues the search logged in out_path. Stopped early (hooks->stop
 * or max_time), it still writes the best found so far and returns VM_WARN_STOPPED. */
VM_API vm_status vm_inverse_run(const vm_inverse_config *cfg, const char *out_path,
                                int n_threads, int resume, const vm_inverse_hooks *hooks,
                                vm_inverse_summary *summary, vm_error *err);

#endif
