/* One run: scene -> mesh -> design -> flow -> shape -> analysis -> result file.
 *
 * The pipeline computes only what the scene's outputs need: a flow-only scene builds no
 * mechanics, a scene with a prescribed fluid field builds no flow network, curvature and
 * regression run only when asked. Results are written as they are made, one output time
 * at a time, so a run that fails or is stopped leaves every finished time readable in a
 * file whose root attribute `complete` is 0; it becomes 1 only once everything is written. */
#ifndef VEINMORPH_RUN_H
#define VEINMORPH_RUN_H

#include <signal.h>

#include "veinmorph/scene.h"
#include "veinmorph/status.h"

/* What the pipeline tells its driver after each output time. */
typedef struct vm_run_progress {
    int index, n_outputs; /* output index j (0-based) and their count */
    double t;             /* output time */
    double mean_w;        /* mean relative fluid content over all nodes */
    int shape_done;       /* 1 when a shape was solved at this time */
    int converged;        /* that solve converged */
    int iterations;       /* its iterations */
    int self_intersections; /* that shape's self-intersections (veinmorph/selfcheck.h) */
    double min_gap;       /* its smallest gap between non-adjacent elements */
    int stable;           /* that shape's stability test (vm_shape_report.stable): 1 stable,
                             0 an unstable equilibrium (no real sheet stays there), -1 not
                             tested (not converged) */
    double lowest_eigenvalue; /* its lowest Hessian eigenvalue off the rigid motions when
                             computed (vm_shape_report.lowest_eigenvalue), NaN otherwise */
    double elapsed;       /* wall seconds since the run started */
} vm_run_progress;

typedef struct vm_run_hooks {
    /* Called after each output time (may be NULL). Must not call back into the run. */
    void (*progress)(void *user, const vm_run_progress *p);
    void *user;
    /* When non-NULL and it becomes nonzero, the run stops after the current output time,
     * closes the file valid with complete = 0, and returns VM_ERR_INTERRUPTED. */
    volatile sig_atomic_t *stop;
    /* The command that started the run, written as the file's command_line attribute
     * (NULL writes ""). Borrowed for the call. */
    const char *command_line;
} vm_run_hooks;

/* Summary figures of one run (also written as attributes). */
typedef struct vm_run_summary {
    int n_outputs;        /* output times written */
    int n_shapes, n_converged;
    double tau, tau_a, tau_B, tau_residual; /* NaN when not fitted */
    double peak_r, peak_r_time;             /* largest r in the regression window; NaN if none */
    double peak_slope, peak_intercept;      /* the regression line at peak_r_time */
    double max_abs_K;                       /* largest |K| over interior nodes and times */
    double max_extent;                      /* largest out-of-plane extent: the spread of the
                                               positions along their least principal axis */
    double wall_flow, wall_shape, wall_analysis, wall_total; /* seconds */
    /* Shapes that pass through themselves (veinmorph/selfcheck.h): output times with a
     * self-intersection, the first and last of them (NaN when none), and the smallest gap
     * over all shapes (+inf without shapes). */
    int n_self_intersecting;
    double self_intersection_t_first, self_intersection_t_last;
    double min_gap;
    /* contact = barrier: output times with element pairs within contact_gap, and the
     * largest contact energy over the shapes (0 and 0 without contact). */
    int n_contact_times;
    double max_energy_contact;
    /* Stability (vm_shape_report.stable): output times whose shape is an unstable
     * equilibrium, the first and last of them (NaN when none); the stability tests'
     * factorisations, the tests that needed none (Newton's factor proved them), and the
     * saddles left by mechanics.escape. */
    int n_unstable;
    double unstable_t_first, unstable_t_last;
    int stability_factorizations, stability_shortcuts, escapes;
} vm_run_summary;

/* Runs `scene` and writes the result to `out_path` (the layout of docs/file-format.md). hooks and
 * summary may be NULL. Fails before creating the file when the scene cannot be built (bad
 * design, unstable time step, unreadable fluid field); a failure after that leaves the file
 * with complete = 0 and the finished output times. A shape solve that does not converge is
 * flagged in /shape/converged and either continues or stops the run, as
 * mechanics.on_failure says. */
VM_API vm_status vm_run(const vm_scene *scene, const char *out_path, const vm_run_hooks *hooks,
                        vm_run_summary *summary, vm_error *err);

#endif
