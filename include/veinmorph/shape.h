/* The sheet's shape (docs/model.md §4): the spring-and-hinge energy, its derivatives, and the
 * minimisers that find the least-energy shape for the rest lengths the stored fluid sets.
 *
 * Units: lengths in the lattice unit rho0 (the flat mesh has unit edges, scaled by rho0),
 * energies in units of eps * rho0^2. Positions are node-major, 3 doubles per node
 * (x0, y0, z0, x1, ...), in mesh node order. Rest lengths are one double per mesh edge, in
 * mesh edge order.
 *
 * Two layers:
 * - the energy model (vm_energy_model: rest lengths, moduli, optional terms) and the pure
 *   functions on it and plain arrays (vm_energy_model_eval, vm_rest_lengths), and a Hessian
 *   object whose sparse pattern is built once per mesh and whose values are refilled per
 *   call (vm_energy_model_hessian);
 * - a solver workspace (vm_shape, opaque) holding the positions, the rest lengths, the
 *   factorisation and the minimiser state. One workspace per thread; workspaces share
 *   nothing, so several can run side by side. */
#ifndef VEINMORPH_SHAPE_H
#define VEINMORPH_SHAPE_H

#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

/* ---------- energy ---------- */

typedef struct vm_energy_parts {
    double total;   /* stretch + bend (+ contact with the contact term on) */
    double stretch; /* 1/2 sum_edges eps (|r_j - r_k| - rho_jk)^2 */
    double bend;    /* sum_hinges kappa (1 - n_a . n_b) */
    double contact; /* the contact barrier (veinmorph/contact.h); 0 without it */
} vm_energy_parts;

/* Rest lengths rho_jk = rho0 + (m/2)(w_j + w_k) for every edge, from the relative fluid w
 * (n_nodes values). `rest` (n_edges values) is the caller's. Fails with VM_ERR_NUMERIC,
 * naming the node, when a w is not finite, and with VM_ERR_INVALID when a rest length would
 * not be positive. */
VM_API vm_status vm_rest_lengths(const vm_mesh *mesh, const double *w, double rho0, double m,
                                 double *rest, vm_error *err);

/* The sparse Hessian of the energy: a symmetric 3N x 3N matrix stored as its upper triangle
 * in compressed columns (CHOLMOD's stype = 1). The pattern (node pairs joined by an edge or
 * sharing a hinge) is built once by vm_hessian_create; vm_energy_model_hessian (below)
 * refills the values without allocating. The object owns the matrix. */
typedef struct vm_hessian vm_hessian;

VM_API vm_status vm_hessian_create(const vm_mesh *mesh, vm_hessian **out, vm_error *err);
/* The same pattern with the node pairs extra[2 t], extra[2 t + 1] (t < n_extra, two
 * distinct nodes each, in either order, repeats allowed) added: the contact term's pairs.
 * With n_extra = 0 it is vm_hessian_create's pattern. */
VM_API vm_status vm_hessian_create_extra(const vm_mesh *mesh, const int *extra, int n_extra,
                                         vm_hessian **out, vm_error *err);
/* Adds the 3x3 block B (row-major, leading dimension ld) of rows of node p and columns of
 * node q (p == q: its upper part to the diagonal block) to the values, for a term added
 * after the sheet's. Returns 0, changing nothing, when the pair is not in the pattern. */
VM_API int vm_hessian_add_pair_block(vm_hessian *h, int p, int q, const double *B, int ld);
/* 1 when node pair (p, q) is in the pattern. */
VM_API int vm_hessian_has_pair(const vm_hessian *h, int p, int q);
VM_API void vm_hessian_destroy(vm_hessian *h);
/* The matrix as a `cholmod_sparse *` (void * so that this header needs no CHOLMOD include);
 * owned by h, valid until vm_hessian_destroy, values as of the last evaluation. */
VM_API void *vm_hessian_matrix(vm_hessian *h);
/* out = H v for the last evaluated Hessian (v, out: 3 n_nodes, distinct). */
VM_API void vm_hessian_mult(const vm_hessian *h, const double *v, double *out);
/* Entry (i, j) of the last evaluated Hessian (either triangle), 0 outside the pattern. For
 * tests and diagnostics: it searches a column. */
VM_API double vm_hessian_entry(const vm_hessian *h, int i, int j);

/* ---------- the energy model ---------- */

/* An optional term of the energy beyond the sheet's springs and hinges: a method table
 * (below) and the term's own object. The contact barrier is one (vm_contact_term,
 * veinmorph/contact.h); a new term is a table of its own and needs no change to the model's
 * callers. */
typedef struct vm_energy_term_type vm_energy_term_type;
typedef struct vm_energy_term {
    const vm_energy_term_type *type;
    void *state; /* the term's object, passed to each method; owned by the caller */
} vm_energy_term;

struct vm_energy_term_type {
    const char *name; /* for messages ("contact") */
    /* Adds the term's energy at x (3 n_nodes) to e->total and to the term's own part of e,
     * and, when grad is not NULL, its gradient to grad. Required. */
    vm_status (*energy)(void *state, const double *x, vm_energy_parts *e, double *grad,
                        vm_error *err);
    /* Adds the term's Hessian at x to h's values. When it would join node pairs outside h's
     * pattern it adds nothing and sets *missing to their number (else 0). Required. */
    vm_status (*hessian)(void *state, const double *x, vm_hessian *h, int *missing,
                         vm_error *err);
    /* The node pairs its Hessian may join near x (p < q, sorted, no repeats; *n of them in
     * *pairs, owned by the term until its next call), for a larger pattern
     * (vm_hessian_create_extra). NULL for a term that stays inside the mesh's pattern. */
    vm_status (*pattern_pairs)(void *state, const double *x, const int **pairs, int *n,
                               vm_error *err);
};

/* Everything the energy depends on besides the positions. A moduli array, when not NULL,
 * replaces its scalar (which is then not read): eps_edge[e] is the stretching modulus of
 * edge e, kappa_hinge[h] the bending modulus of hinge h (mesh order), each finite and >= 0.
 * A hinge of modulus 0 is left out (a face of zero area there is no error), as with
 * kappa = 0. The model points at the caller's arrays and copies nothing; every pointer must
 * stay valid while the model is used. */
typedef struct vm_energy_model {
    const vm_mesh *mesh;
    const double *rest;          /* rest lengths, n_edges */
    double eps;                  /* stretching modulus of every edge, when eps_edge is NULL */
    double kappa;                /* bending modulus of every hinge, when kappa_hinge is NULL */
    const double *eps_edge;      /* n_edges per-edge moduli, or NULL */
    const double *kappa_hinge;   /* n_hinges per-hinge moduli, or NULL */
    const vm_energy_term *terms; /* n_terms optional terms, added in this order after the
                                    sheet's energy */
    int n_terms;
} vm_energy_model;

/* The model of uniform moduli eps, kappa and no optional term. */
VM_API vm_energy_model vm_energy_model_uniform(const vm_mesh *mesh, const double *rest,
                                               double eps, double kappa);

/* The model's energy at positions x (3 n_nodes): the springs' and hinges' parts, then every
 * optional term's. Writes the parts to *out (may be NULL) and, when grad is not NULL, the
 * gradient dE/dx (3 n_nodes) to grad. VM_ERR_INVALID for a NULL argument, a negative or
 * non-finite modulus or a term without its methods; VM_ERR_NUMERIC when an edge has zero
 * length or a hinge face zero area (the energy has no derivative there) or a value is not
 * finite, or a term's error. Nothing is allocated; *out is written only on success. */
VM_API vm_status vm_energy_model_eval(const vm_energy_model *model, const double *x,
                                      vm_energy_parts *out, double *grad, vm_error *err);

/* Fills h's values with the model's Hessian at x: the springs' and hinges', then every
 * optional term's. h must be built for model->mesh. When a term's Hessian joins node pairs
 * outside h's pattern, that term adds nothing and *missing counts those pairs (build a
 * larger pattern from the terms' pattern_pairs and call again); with missing NULL that is a
 * VM_ERR_INVALID error. Errors as vm_energy_model_eval's; nothing is allocated. */
VM_API vm_status vm_energy_model_hessian(const vm_energy_model *model, const double *x,
                                         vm_hessian *h, int *missing, vm_error *err);

/* ---------- minimisers ---------- */

typedef enum vm_minimizer {
    VM_MIN_NEWTON, /* Newton on the CHOLMOD-factored, shifted Hessian with Armijo backtracking */
    VM_MIN_LBFGS   /* NLopt's L-BFGS (NLOPT_LD_LBFGS), restarted until the gradient test holds */
} vm_minimizer;

/* "newton", "lbfgs"; NULL for an unknown value. */
VM_API const char *vm_minimizer_name(vm_minimizer m);
/* Parses a name; VM_ERR_INVALID (with the allowed names in the message) when unknown. */
VM_API vm_status vm_minimizer_from_name(const char *name, vm_minimizer *out, vm_error *err);

typedef enum vm_factor_kind {
    VM_FACTOR_SUPERNODAL, /* CHOLMOD supernodal LL' through BLAS (default: ~3x faster than
                             simplicial on the paper's mesh with reference BLAS) */
    VM_FACTOR_SIMPLICIAL, /* CHOLMOD simplicial LL': no BLAS */
    VM_FACTOR_AUTO        /* CHOLMOD chooses from the fill-in */
} vm_factor_kind;

/* The contact term (veinmorph/contact.h). */
typedef enum vm_contact_model {
    VM_CONTACT_NONE,   /* the paper's energy: the sheet may pass through itself */
    VM_CONTACT_BARRIER /* a log barrier on distances below contact_gap (Newton only) */
} vm_contact_model;

/* "none", "barrier"; NULL for an unknown value. */
VM_API const char *vm_contact_model_name(vm_contact_model c);
/* Parses a name; VM_ERR_INVALID (with the allowed names) when unknown. */
VM_API vm_status vm_contact_model_from_name(const char *name, vm_contact_model *out,
                                            vm_error *err);

typedef struct vm_shape_params {
    double eps;          /* stretching modulus, > 0 (paper 1) */
    double kappa;        /* bending modulus, >= 0 (paper 0.306^2 = 0.093636) */
    double rho0;         /* rest length at w = 0, > 0 (paper 1) */
    double m;            /* rest-length growth per unit w (paper 1) */
    vm_minimizer minimizer;
    double gtol;         /* converged when the gradient's largest component is <= gtol */
    int max_iter;        /* Newton iterations per solve (default 500) */
    int max_eval;        /* L-BFGS energy evaluations per solve (default 200000) */
    unsigned long long seed; /* seed of the start perturbation */
    double perturbation; /* amplitude of the uniform out-of-plane start perturbation */
    vm_factor_kind factor;   /* CHOLMOD factorisation (default supernodal) */
    int reuse_factor;    /* Newton, before refactoring, use the factorisation already held
                            (even from the previous solve): 0 never; 1 as a chord step
                            (kept if it halves |g|); 2 (default) as the preconditioner of
                            conjugate gradients on the current H + mu I (an inexact Newton
                            step) */
    int extrapolate;     /* start a solve that follows two converged solves (positions not
                            set in between) from 2 x_k - x_{k-1}, or after three from
                            3 x_k - 3 x_{k-1} + x_{k-2}, whichever of these and the current
                            shape has the least energy under the new rest lengths; for
                            equally spaced output times. 1 by default */
    double pre_gtol;     /* Newton: a solve whose start is far from stationary (|g|_inf >
                            100 pre_gtol) and not flat first runs L-BFGS down to |g|_inf <=
                            pre_gtol, then Newton to gtol: the buckling of the first output
                            times otherwise costs many shifted factorisations (fork_c
                            t = 0..100: 197 instead of 241). From a flat start (the first
                            buckling, where the branch is chosen) Newton alone runs, as
                            before. 1e-3 by default; 0 turns it off */
    int escape;          /* leave a saddle. After every converged solve the shape is tested
                            for stability whatever escape says (vm_shape_report.stable): no
                            factorisation when Newton's last one proves it (stability_shortcut),
                            else one of H + mu I at a shift of 1e-10 of the modulus (kept for
                            a vm_shape_adjoint call at the same state); when that is not
                            positive definite, the lowest eigenvector off the rigid motions by
                            inverse iteration. With escape = 1, an eigenvalue below -1e-9 of
                            the modulus is left: a step of 0.05 rho0 along the mode (both
                            signs; with contact cut by the collision check) and a new solve,
                            keeping the lower converged energy; up to 3 times. 1 (on) by
                            default, so that every shape returned is a minimum or flagged;
                            0 keeps the old paths (which pass saddles on uniform_a..c, fork_d,
                            leaf_a and loop_a of the paper's sweep) and flags them */
    vm_contact_model contact; /* VM_CONTACT_NONE by default */
    double contact_gap;  /* the barrier's reach, > 0 and below sqrt(3) rho0 (default 0.8655,
                            the thickness h of the default moduli; the scene sets h of its
                            own moduli) */
    double contact_stiffness; /* kappa_c = contact_stiffness eps / contact_gap^2, > 0
                            (default 1: a pair at half the gap stores 0.78 eps gap^2) */
} vm_shape_params;

/* The paper's values and the defaults above. eps, kappa, rho0, m, minimizer, gtol, seed and
 * perturbation come from the shape library's parameter table (src/model/shape.c), which a
 * scene's [mechanics] section reads too; that table's max_iter, a scene's default, is 200,
 * and a direct caller gets 500. vm_shape_create checks the table's ranges. */
VM_API vm_shape_params vm_shape_params_default(void);

/* What one solve did. */
typedef struct vm_shape_report {
    double energy, energy_stretch, energy_bend;
    double grad_inf;        /* largest |component| of the gradient at the returned positions */
    int iterations;         /* Newton steps, or L-BFGS energy evaluations */
    int converged;          /* 1 only when grad_inf <= gtol */
    int n_factorizations;   /* CHOLMOD numeric factorisations, failed ones included */
    int n_reused;           /* Newton steps taken with an earlier factorisation */
    int cg_iterations;      /* preconditioned CG iterations in those steps */
    double factor_seconds;  /* wall time inside cholmod_factorize_p */
    double max_shift;       /* largest shift mu of H + mu I used (Newton) */
    int nlopt_result;       /* last NLopt result code (L-BFGS), 0 otherwise */
    int extrapolated;       /* 1 (linear) or 2 (quadratic) when the solve started from an
                               extrapolated shape, 0 otherwise */
    int pre_evals;          /* energy evaluations of the L-BFGS pre-phase (params.pre_gtol),
                               not counted in iterations */
    int escapes;            /* saddles left (params.escape); the counts above include the
                               solves after each escape */
    int unstable;           /* 1 when the returned shape still has an eigenvalue below -1e-9
                               of the modulus off the rigid motions (escape off, no escape
                               lowered the energy, or 3 did not suffice): not a state a real
                               sheet keeps */
    int stable;             /* the stability test of every converged vm_shape_relax: 1 stable
                               (no eigenvalue below -1e-9 of the modulus off the rigid
                               motions), 0 unstable (then unstable = 1), -1 not tested (the
                               solve did not converge, or the test broke down numerically) */
    double lowest_eigenvalue; /* the last test's lowest eigenvalue off the rigid motions, by
                               inverse iteration, when H + mu I was not positive definite at
                               the smallest shift; NaN when it was not computed: the test
                               found no eigenvalue below about -1e-10 of the modulus (first
                               shift positive definite, or stability_shortcut), or the solve
                               did not converge */
    int stability_factorizations; /* factorisations of the stability tests (not counted in
                               n_factorizations) */
    int stability_shortcut; /* 1 when the last test needed no factorisation: Newton's last
                               positive definite factorisation H_f + mu_f I bounds every
                               eigenvalue of H here from below by -(mu_f + |H - H_f|), and that
                               bound is above -1e-9 of the modulus (Weyl's inequality) */
    double energy_contact;  /* the contact barrier's part of energy (0 without contact) */
    int contact_pairs;      /* pairs within the gap at the returned positions */
    double contact_distance; /* vm_shape_relax with contact: the smallest distance between
                               elements the barrier acts on when below the gap, +inf
                               otherwise (and without contact) */
    int n_analyses;         /* CHOLMOD symbolic analyses of a grown contact pattern */
    int n_step_cut;         /* Newton steps shortened by the collision check */
    int pre_rejected;       /* 1 when the pre-phase's result was dropped: the straight path
                               to it was not free of contact (the solve went on from its
                               start) */
    int n_solves;           /* Newton: triangular solve pairs with a factor (one per step
                               factored, one per CG iteration and PCG start) */
    int n_hessians;         /* Newton: Hessian assemblies */
    int n_energy;           /* energy and gradient evaluations (line searches, predictor,
                               pre-phase, L-BFGS) */
} vm_shape_report;

typedef struct vm_shape vm_shape;

/* Builds a workspace for `mesh` (which must outlive it): checks the parameters, builds the
 * Hessian pattern and runs cholmod_analyze once (or copies the analysis of an identical
 * pattern made earlier in the process: one per mesh for a whole sweep or search). Positions
 * start flat (mesh xy scaled by
 * rho0, z = 0) plus the seeded perturbation, rest lengths at rho0 (w = 0). */
VM_API vm_status vm_shape_create(const vm_mesh *mesh, const vm_shape_params *params,
                                 vm_shape **out, vm_error *err);
VM_API void vm_shape_destroy(vm_shape *s);

/* Rest lengths from relative fluid w (n_nodes values, copied). */
VM_API vm_status vm_shape_set_fluid(vm_shape *s, const double *w, vm_error *err);
/* Rest lengths given directly (n_edges values, copied; each finite and > 0). */
VM_API vm_status vm_shape_set_rest(vm_shape *s, const double *rest, vm_error *err);
/* The current rest lengths (n_edges), owned by s. */
VM_API const double *vm_shape_rest(const vm_shape *s);

/* Current positions (3 n_nodes), owned by s, valid until the next call that changes them. */
VM_API const double *vm_shape_positions(const vm_shape *s);
/* Replaces the positions (3 n_nodes values, copied; each finite). */
VM_API vm_status vm_shape_set_positions(vm_shape *s, const double *x, vm_error *err);
/* Back to the flat sheet plus the seeded perturbation (the same every time). */
VM_API void vm_shape_reset(vm_shape *s);

/* Minimises from the current positions (or their extrapolation, see params.extrapolate)
 * with the chosen method. Returns VM_OK with
 * rep->converged = 1 when grad_inf <= gtol; VM_WARN_NOT_CONVERGED with converged = 0 when the
 * iteration budget ran out or the method could make no more progress (the positions are the
 * best found, and err says why); an error (VM_ERR_NUMERIC, VM_ERR_SOLVER, ...) otherwise.
 * rep may be NULL. */
VM_API vm_status vm_shape_relax(vm_shape *s, vm_shape_report *rep, vm_error *err);

/* The same solve split GSL-fashion so a driver can log each step:
 *   vm_shape_start(s)            evaluates energy and gradient at the current positions;
 *   vm_shape_iterate(s)          one Newton step (one NLopt run for L-BFGS);
 *   vm_shape_test(s)             VM_OK when converged, VM_WARN_NOT_CONVERGED (still going);
 *   vm_shape_get_report(s, rep)  the figures so far.
 * vm_shape_iterate returns VM_WARN_STOPPED when no further progress is possible. */
VM_API vm_status vm_shape_start(vm_shape *s, vm_error *err);
VM_API vm_status vm_shape_iterate(vm_shape *s, vm_error *err);
VM_API vm_status vm_shape_test(const vm_shape *s);
VM_API void vm_shape_get_report(const vm_shape *s, vm_shape_report *rep);

/* ---------- derivatives of the equilibrium ---------- */

/* What the last vm_shape_adjoint did. */
typedef struct vm_shape_adjoint_report {
    double residual;      /* |P (b - H a)|_2 / |P b|_2 at the returned adjoint a (recomputed,
                             not CG's running value); P the projection off the rigid motions */
    double rigid_removed; /* |b - P b|_2 / |b|_2: the part of dJ/dx along the rigid motions,
                             which the projection removed (rounding for a rigid-invariant J) */
    double grad_inf;      /* |grad E|_inf at the positions (<= gtol, else the call fails) */
    double shift;         /* mu of the factored H + mu I that preconditions CG */
    int n_factorizations; /* in this call: 0 when the factor held from the last call was for
                             the same positions and rest lengths, failed tries included */
    int cg_iterations;    /* preconditioned CG iterations, over all refinement passes */
    int refinements;      /* CG passes on the recomputed residual (1 when the first sufficed) */
    double factor_seconds, seconds; /* wall time in the factorisation, and in the call */
} vm_shape_adjoint_report;

/* The gradient of J(x*(rho)) with respect to the rest lengths rho, where x* is the shape's
 * current positions, taken to be an equilibrium for its current rest lengths (gradient test
 * |grad E|_inf <= gtol), and dJ_dx (3 n_nodes) is dJ/dx at x*. By the implicit function
 * theorem on grad_x E(x*(rho), rho) = 0:
 *   H a = P dJ_dx on the complement of the rigid motions (a orthogonal to them),
 *   dJ_drest[e] = -a . d(grad E)/d rho_e = eps u_e . (a_j - a_k),
 * with H the exact Hessian at x*, P the orthogonal projection off the six infinitesimal
 * rigid motions at x* (J must be invariant under them, as a curvature objective is; dJ_dx is
 * projected whatever it is, see rep.rigid_removed), and u_e = (x_j - x_k) / |x_j - x_k| for
 * edge e = (j, k). Derivatives along the path through x* (the branch the solver followed),
 * with the rigid placement of x* held fixed.
 *
 * The solve: one CHOLMOD factorisation of H + mu I (a shift mu ~ 1e-10 of the modulus, raised
 * past the rotations' curvature; the workspace's own factor on a copy of the symbolic
 * analysis, so the minimisers' factor and their next solve are untouched), then conjugate
 * gradients on the projected system preconditioned by it, refined on the recomputed residual
 * to |P (b - H a)| <= 1e-12 |P b| or until it stops falling. A second call at the same
 * positions and rest lengths reuses the factor. dJ_drest (n_edges) is the caller's.
 *
 * Returns VM_OK; VM_ERR_INVALID when the positions are not an equilibrium (|grad E|_inf >
 * gtol: relax first) or an argument is NULL; VM_ERR_NUMERIC when dJ_dx is not finite or the
 * equilibrium is not stable: H + mu I is not positive definite for mu up to 1e-6 of the
 * modulus, or CG meets non-positive curvature on the complement (a saddle, whose derivative
 * the sheet would never follow); VM_WARN_NOT_CONVERGED, with dJ_drest written, when the
 * residual stayed above 1e-8; VM_ERR_SOLVER / VM_ERR_NOMEM on a CHOLMOD failure. */
VM_API vm_status vm_shape_adjoint(vm_shape *s, const double *dJ_dx, double *dJ_drest,
                                  vm_error *err);
/* The figures of the last vm_shape_adjoint call on s (zeros before the first). */
VM_API void vm_shape_adjoint_get_report(const vm_shape *s, vm_shape_adjoint_report *rep);

/* What vm_shape_lowest_mode found. */
typedef struct vm_shape_mode_report {
    double lambda;        /* Rayleigh quotient v . H v of the returned unit vector v (off the
                             rigid motions): the lowest eigenvalue of H there, once converged */
    double residual;      /* |P H v - lambda v|_2 */
    double shift;         /* mu of the positive definite H + mu I the iteration inverted */
    int stable;           /* 1 when H + mu I is positive definite at a shift mu <= 1e-6 of the
                             larger modulus, the test vm_shape_adjoint applies: no eigenvalue
                             below -1e-6 of the modulus off the rigid motions */
    int definite;         /* 1 when H + mu I was positive definite at the first, smallest
                             shift (1e-10 of the modulus, or twice the rotations' curvature):
                             no eigenvalue below about -1e-10 of the modulus */
    int iterations;       /* inverse iterations (one triangular solve pair each) */
    int n_factorizations; /* CHOLMOD factorisations, failed ones included */
} vm_shape_mode_report;

/* The lowest eigenvalue of the Hessian at the current positions and rest lengths, off the
 * six rigid motions, and its eigenvector (vec: 3 n_nodes, may be NULL), by inverse iteration
 * on P (H + mu I)^{-1} P with mu the smallest shift (tenfold steps from 1e-10 of the modulus,
 * bisected geometrically three times when above 1e-6) that makes H + mu I positive definite.
 * Stops when |P H v - lambda v| <= tol max(|lambda|, 1e-6 modulus) or after max_iter
 * iterations. Any state, converged or not; uses vm_shape_adjoint's workspace (a stable
 * factor is kept for an adjoint call at the same state). rep->stable is the stability test
 * alone, decided before any iteration. With skip_definite, a state whose first shift is
 * positive definite (rep->definite) returns after that one factorisation, with no iteration
 * (lambda NaN, vec untouched): the cheap test of vm_shape_params.escape. VM_ERR_NUMERIC when no shift up to 1e4 of the modulus
 * is positive definite. */
VM_API vm_status vm_shape_lowest_mode(vm_shape *s, int max_iter, double tol, int skip_definite,
                                      double *vec, vm_shape_mode_report *rep, vm_error *err);

/* The chain through vm_rest_lengths: with rho_e = rho0 + (m/2)(w_j + w_k),
 * dJ_dw[n] = (m/2) sum of dJ_drest[e] over the edges e at node n (n_nodes values, written;
 * dJ_drest has n_edges). Does nothing when an argument is NULL. */
VM_API void vm_rest_lengths_vjp(const vm_mesh *mesh, double m, const double *dJ_drest,
                                double *dJ_dw);

/* Effective thickness h = 2 sqrt(2 kappa / eps) (docs/model.md §4). */
VM_API double vm_shape_thickness(double eps, double kappa);

#endif
