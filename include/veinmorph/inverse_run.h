/* Inverse design, the whole run: inverse-design files (INI) and vm_inverse_run, which
 * searches and writes the result file with its trial log.
 * Part of veinmorph/inverse.h, which includes every inverse-design header. */
#ifndef VEINMORPH_INVERSE_RUN_H
#define VEINMORPH_INVERSE_RUN_H

#include <signal.h>

#include "veinmorph/inverse_search.h"

/* ---------- inverse-design files and the whole run ---------- */

typedef enum vm_target_source {
    VM_TARGET_PRESET, /* [target] preset = bowl|saddle|alternating, amplitude, periods */
    VM_TARGET_FILE,   /* [target] file = result.h5, dataset = /shape/gaussian_curvature */
    VM_TARGET_CSV     /* [target] file = values.csv */
} vm_target_source;

/* [search] prestage: none, or a first stage of the edges search with the metric-curvature
 * model (vm_forward_metric): plain K_metric, or scale-free (alpha K_metric). */
typedef enum vm_metric_prestage {
    VM_PRESTAGE_NONE,
    VM_PRESTAGE_METRIC,
    VM_PRESTAGE_SCALED
} vm_metric_prestage;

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
 *             max_time = 0 (seconds, whole search; 0 = none), max_cpu = 0 (CPU seconds of
 *             the process, all threads, from the run's beginning, its start stages counted
 *             in; under MPI every rank's; 0 = none; it stops the search as max_time does),
 *             starts = 4, seed = 1,
 *             cache = 4096, xtol_rel = 1e-4, initial_step = 0.25,
 *             warm_every = 1 (shape solves every warm_every output times on the way to the
 *             target times: 1 follows `veinmorph run` exactly; larger is faster),
 *             continuation = false (start each target time's equilibrium from the previous
 *             evaluation's: see vm_forward_config), verify_every = 10 (with continuation:
 *             one evaluation in this many follows the full path), perturbation = 0.1 (edges
 *             space: noise of the starts after the first, a fraction of each bound interval),
 *             start = uniform|scene|library (edges space: the first start is the uniform
 *             network, the forward scene's own design, or the best of the layout library
 *             `library = DIR` on the full path), levels = continuous|two (edges space: also
 *             a two-level layout at the design's ratio, see vm_inverse_run),
 *             restart = false, move_limit = 0 (gradient algorithms: a trust region, see
 *             vm_search_params), prestage = none|metric|scaled, prestage_evals = 200,
 *             prestage_smooth = 0, prestage_mix = false, prestage_from = start|uniform
 *             (edges space: a first stage with the metric-curvature model, see
 *             vm_inverse_run)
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
    int start_from_library;     /* edges space: start = library (see vm_inverse_run) */
    char *library_dir;          /* [search] library = DIR (resolved): the library's folder */
    int prestage_from_uniform;  /* prestage_from = uniform: the prestage begins at the uniform
                                   network, not at the search's start (default 0) */
    int two_levels;             /* edges space: levels = two (see vm_inverse_run) */
    vm_metric_prestage prestage; /* edges space: [search] prestage (see vm_inverse_run) */
    int prestage_evals;         /* its evaluations, >= 1 (default 200) */
    int prestage_smooth;        /* its smoothing steps, >= 0 (default 0) */
    int prestage_mix;           /* 1: only the even starts begin from the prestage's point,
                                   the odd ones from the search's own start (default 0) */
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
    double cpu;                 /* CPU seconds of the process from the run's beginning to the
                                   search's end (library and prestage included; /best cpu) */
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

/* start = library (edges space): before the prestage and the search, every layout of
 * vm_layout_library_load(library) (the uniform network and the folder's two-level designs as
 * box corners) runs on the full path against the target, on the run's threads; the one with
 * the lowest objective is the search's start (start 0, and with prestage_mix the odd starts).
 * Its trials are logged first, with stage = 2 (start 0, eval = the entry); --resume reruns
 * it (deterministic) and logs only the rows not yet there. The chosen layout's name is the
 * /search attribute `start_layout`.
 *
 * prestage = metric|scaled (edges space): before the search, one start of LD_MMA with the
 * metric-curvature model (vm_forward_metric; scaled = scale-free; prestage_smooth diffusion
 * steps) from the search's start 0 (prestage_from = uniform: from the uniform network) for
 * prestage_evals evaluations (no time limit of its own:
 * it takes about 10 ms an evaluation on the default mesh); its best point becomes start 0 of
 * the search (and the centre of the perturbed starts; with prestage_mix of the even starts
 * only, the odd ones centring on the search's own start, start 1 on it exactly). Its trials
 * are logged first (after the library's), with stage = 1; --resume reruns it (it is deterministic) and logs only the rows not yet there.
 *
 * levels = two (edges space): after the search, the best continuous layout is pushed toward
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
