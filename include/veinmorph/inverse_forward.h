/* The real forward model of the inverse design (flow network, shapes, curvature), kept apart
 * from inverse.h so that the search machinery needs neither solver's header. */
#ifndef VEINMORPH_INVERSE_FORWARD_H
#define VEINMORPH_INVERSE_FORWARD_H

#include "veinmorph/flow.h"
#include "veinmorph/inverse.h"
#include "veinmorph/shape.h"

/* The real forward model, shaped for the search: the flow network is built for the design
 * and advanced only to the last target time; shapes are solved at every warm_every-th output
 * time on the way (t = 0, warm_every * output_every, ...) and at the target times, each from
 * the previous one, starting from the seeded flat sheet as `veinmorph run` does (with
 * warm_every = 1 the path is exactly the run's); curvature only at the target times. Nothing
 * is stored. */
/*
 * Design-space continuation (continuation = 1): consecutive evaluations of a search differ
 * little, so an evaluation may start each target time's equilibrium from an earlier
 * evaluation's equilibrium at that time (a few Newton steps) instead of following the whole
 * path from t = 0: the lowest-objective one since the last full path (continuation_last
 * below). The first evaluation after a reset, one in every verify_every, and any
 * evaluation whose continuation solve does not converge follow the full path exactly as
 * above (vm_forward_out.verified = 1); at a verification the continuation state is computed
 * too, and when the two disagree (another branch: a relative error differs by more than
 * 1e-6) branch_jump = 1 and the full path's shapes become the new state.
 *
 * The model has a gradient (vjp): the implicit function theorem at each target time's
 * equilibrium, the rest-length map, and the adjoint of the flow network. */
typedef struct vm_forward_config {
    vm_flow_params flow;
    vm_shape_params shape;
    double output_every;   /* the scene's output spacing, > 0 */
    int warm_every;        /* >= 1 */
    int continuation;      /* 0: every evaluation follows the full path (default); 1: see above */
    int verify_every;      /* >= 1 when continuation is on */
    int continuation_last; /* 0 (default): a continuation solve starts from the equilibria
                              of the lowest-objective evaluation since the last full path (the
                              anchor), so that a rejected step that landed on another buckled
                              state does not drag the next evaluations there; a full path
                              makes its own state the anchor. 1: from the last evaluation's
                              equilibria (the behaviour before; docs/inverse.md, "The descent,
                              measured") */
    struct vm_forward_stats *stats; /* NULL, or where each workspace adds its counts when it
                                       is destroyed (under one critical section), for the
                                       benchmarks: see vm_forward_stats */
} vm_forward_config;

/* Where the CPU time of a search's forward evaluations goes (CPU seconds of the thread that
 * ran them, so other jobs on the cores do not change them), by part. Flow: building the
 * network and advancing it (both passes); the other CPU figures leave it out. */
typedef struct vm_forward_stats {
    long n_evals;          /* eval calls */
    long n_continuation;   /* answered by the continuation pass alone */
    long n_verify;         /* full paths as the periodic verification (the continuation pass
                              ran too, for the branch test) */
    long n_fallback;       /* full paths because a continuation solve did not converge */
    long n_fresh;          /* full paths without a state (a start's first, or after a reset:
                              restarts away from the best point) */
    long n_jumps;          /* verifications that found another branch */
    long n_vjp;
    double cpu_flow;       /* vm_flow_create and vm_flow_advance, every pass */
    double cpu_continuation;     /* continuation passes of continuation evaluations */
    double cpu_verify_continuation; /* continuation passes at verifications and fallbacks */
    double cpu_full_verify, cpu_full_fallback, cpu_full_fresh; /* full paths, by cause */
    double cpu_full_setup; /* of those: the fresh shape workspace (pattern, symbolic analysis) */
    double cpu_vjp_shape;  /* the gradient: curvature VJP and equilibrium adjoints */
    double cpu_vjp_flow;   /* the gradient: the flow network's adjoint */
    double cpu_check;      /* self-intersection counts */
    long newton_continuation, newton_full;   /* Newton iterations (all continuation passes;
                                                full paths) */
    long factor_continuation, factor_full;   /* CHOLMOD numeric factorisations, the same */
    long escapes;          /* saddles left, both kinds of solve */
} vm_forward_stats;

/* Adds b's counts to a. */
VM_API void vm_forward_stats_add(vm_forward_stats *a, const vm_forward_stats *b);
VM_API vm_forward_model vm_forward_real(const vm_forward_config *config);

/* ---------- the metric curvature (the first stage of an edges search) ---------- */

/* The Gaussian curvature of the rest-length metric: K_i = (2 pi - sum of the angles at node
 * i) / A_i as vm_gaussian_curvature defines it, with each triangle's angles from its three
 * edge rest lengths by the law of cosines and its area by Heron's formula, so no shape is
 * solved (Theorema Egregium: the curvature a sheet that keeps its rest lengths has). For rest
 * lengths that are the chord lengths of an embedded mesh it equals that mesh's angle deficit;
 * a flat rest metric gives 0. rest: n_edges; K (n_nodes) written, boundary nodes 0; area
 * (may be NULL) gets A_i. VM_ERR_NUMERIC when a face's rest lengths break the triangle
 * inequality. */
VM_API vm_status vm_metric_curvature(const vm_mesh *mesh, const double *rest, double *K,
                                     double *area, vm_error *err);

/* Its vector-Jacobian product: dJ_drest[e] = sum_i dJ_dK[i] dK_i / d rest_e (n_edges,
 * written), from the analytic derivatives of the angles and Heron's area with respect to the
 * side lengths. Boundary nodes and nodes with dJ_dK = 0 contribute nothing. */
VM_API vm_status vm_metric_curvature_vjp(const vm_mesh *mesh, const double *rest,
                                         const double *dJ_dK, double *dJ_drest, vm_error *err);

/* A forward model whose K at each target time is the metric curvature of the rest lengths
 * rho = rho0 + (m/2)(w_j + w_k) of the flow's w there (base->flow, base->shape's rho0 and m;
 * no shape solve: milliseconds, one flow solve and its adjoint for the gradient). With
 * scale_free, K is alpha_j K_metric with alpha_j = <K_metric, K*_j> / <K_metric, K_metric>
 * over the interior nodes (the scale that fits the target best, since a sheet of finite
 * thickness realises a smaller and smoother K than its metric's), differentiated exactly. Its
 * evaluations count as verified (exact for this model); they say nothing of a real sheet. */
typedef struct vm_forward_metric_config {
    const vm_forward_config *base; /* borrowed */
    int scale_free;
    int smooth_steps; /* >= 0: K_metric is smoothed by this many explicit diffusion steps
                         f <- f + (1/8) L f over the interior nodes (a smoothing length of
                         about sqrt(steps / 2) edges), as bending smooths the realised K */
} vm_forward_metric_config;
VM_API vm_forward_model vm_forward_metric(const vm_forward_metric_config *config);

#endif
