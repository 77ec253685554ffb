/* Private body of the shape workspace, shared by the driver (shape.c) and the minimisers
 * (newton.c, lbfgs.c). Nothing here is public API. */
#ifndef VM_SHAPE_INTERNAL_H
#define VM_SHAPE_INTERNAL_H

#include "veinmorph/contact.h"
#include "veinmorph/shape.h"

#include <cholmod.h>
#include <nlopt.h>

typedef struct vm_minimizer_type vm_minimizer_type;

struct vm_shape {
    const vm_mesh *mesh;
    vm_shape_params p;
    const vm_minimizer_type *min; /* the minimiser of p.minimizer */
    int n;                 /* 3 n_nodes */
    double *x, *g;         /* current positions and gradient */
    double *rest;          /* rest lengths, n_edges */
    double *xt, *gt;       /* trial point of the line search, and its gradient */
    double *step;          /* Newton direction */
    vm_energy_parts e;     /* energy at x */
    double ginf;           /* |g|_inf at x */
    int started;           /* vm_shape_start has run since the positions last changed */
    vm_shape_report rep;   /* figures of the current solve */
    double *xk, *xk1, *xk2; /* the last three converged shapes, for the predictor */
    int hist;              /* how many of them are valid (0..3) */
    int untouched;         /* positions unchanged since the last converged solve */

    /* The energy the minimisers see: the rest lengths, moduli and optional terms (the
     * contact term when it is on), set up by vm_shape_create. */
    vm_energy_model model;
    vm_energy_term terms[1];

    /* The contact term (NULL without it), the node pairs its terms added to the Hessian
     * pattern (sorted, p < q; only ever grows), and the start of the pre-phase. */
    vm_contact *contact;
    int *extra, n_extra;
    double *xpre;
    int active_t;          /* contact pairs within the gap at the trial point */

    /* Newton */
    vm_hessian *H;
    cholmod_common cc;
    int cc_started;
    cholmod_factor *L;
    cholmod_dense *B, *X, *Y, *Ew; /* right side, solution and cholmod_solve2's workspace */
    double mu;             /* current shift of H + mu I */
    double mu_floor;       /* smallest shift: keeps the six rigid zero modes factorable */
    double mu_first;       /* shift of the first good factorisation of the last solve */
    int first_factor;      /* no factorisation has succeeded yet in this solve */
    int have_factor;       /* L holds a positive definite factorisation (of an older H) */
    double *hp;            /* H p, for the predicted decrease; H d in PCG */
    double *pr, *pz, *pd;  /* PCG residual, preconditioned residual, search direction */
    double *rigid;         /* 6 x n: orthonormal basis of the rigid motions at x */
    int n_rigid;           /* its size (6, fewer for a degenerate mesh) */
    int rigid_ok;          /* rigid holds the basis at the current x */
    double *rigid_f;       /* the same basis at the shape the held factor L was made at */
    int n_rigid_f;         /* its size; 0 when unknown (then PCG projects with rigid only) */
    double *hf;            /* the values of the last positive definite factorisation's H_f
                              when its shift mu_hf was small enough for the stability
                              shortcut (vm_newton_known_stable); hf_nnz of them */
    int hf_nnz, have_hf;
    double mu_hf;

    /* L-BFGS (NLopt) */
    nlopt_opt opt;
    double *xbest;         /* first evaluated point that passed the gradient test */
    int have_conv;
    int evals;             /* evaluations in the current solve */
    vm_status eval_status; /* first failure inside the NLopt objective */
    vm_error eval_err;
    int stalls;            /* consecutive NLopt runs that did not lower the energy */

    /* vm_shape_adjoint's workspace (shape_adjoint.c), made on its first call; it shares
     * nothing with the minimisers' state, so an adjoint leaves their next solve unchanged. */
    struct vm_adjoint_ws *adj;
};

double vm_inf_norm(const double *a, int n);

/* The shape's energy at x: vm_energy_model_eval of s->model (*active, may be NULL: the
 * contact term's pairs within the gap). grad may be NULL. */
vm_status vm_shape_energy(vm_shape *s, const double *x, vm_energy_parts *e, double *grad,
                          int *active, vm_error *err);

/* Evaluates energy and gradient at s->x into s->e, s->g, s->ginf. */
vm_status vm_shape_eval_current(vm_shape *s, vm_error *err);

/* A minimiser as a method table (GSL's gsl_multimin_fdfminimizer_type): the driver in shape.c
 * calls these and names no minimiser. Its state lives in vm_shape (the fields above). The
 * minimisers, by name, are the table in shape.c beside the parameter table's names. */
struct vm_minimizer_type {
    const char *name;        /* its name in the parameter table ("newton") */
    const char *budget_unit; /* what its budget counts, for messages ("iterations") */
    int (*spent)(const vm_shape *s);  /* of the budget in the current solve; also what the
                                         report's iterations count at the end of a solve */
    int (*budget)(const vm_shape *s); /* per solve (params.max_iter or max_eval) */
    int bounded_steps;       /* its steps are cut by the collision check: it may run with
                                contact = barrier */
    int pre_phase;           /* a far start first runs the L-BFGS pre-phase (pre_gtol) */
    vm_status (*init)(vm_shape *s, vm_error *err); /* its state, once, at vm_shape_create */
    void (*free)(vm_shape *s);  /* its state; safe on a state never made, and twice */
    void (*begin)(vm_shape *s); /* a new solve from s->x (s->e, s->g evaluated there) */
    vm_status (*iterate)(vm_shape *s, vm_error *err); /* one step (VM_WARN_STOPPED: stuck) */
    /* The stability shortcut after a converged solve, NULL when the minimiser has none:
     * *known = 1 when its own last factorisation proves every eigenvalue of H at s->x
     * >= -bound (no factorisation). */
    vm_status (*known_stable)(vm_shape *s, double bound, int *known, vm_error *err);
    /* Takes F, the stability test's positive definite factor of H + mu I at the converged
     * s->x, as the factor it holds for the next solve; NULL when it holds none. */
    vm_status (*hold_factor)(vm_shape *s, const cholmod_factor *F, vm_error *err);
};

extern const vm_minimizer_type vm_minimizer_newton; /* newton.c */
extern const vm_minimizer_type vm_minimizer_lbfgs;  /* lbfgs.c */

/* The method table of minimiser m, found by its name in the parameter table; NULL for a
 * value with no name or no table. */
const vm_minimizer_type *vm_minimizer_type_of(vm_minimizer m);

vm_status vm_newton_init(vm_shape *s, vm_error *err);
void vm_newton_free(vm_shape *s);
void vm_newton_begin(vm_shape *s);
vm_status vm_newton_iterate(vm_shape *s, vm_error *err);
/* How many symbolic analyses (cholmod_analyze) the process has done: workspaces on a mesh
 * already analysed copy that analysis instead (for tests). */
int vm_newton_analyses(void);

/* cholmod_factorize_p of A + beta[0] I into L, with CHOLMOD's OpenMP loops kept serial (the
 * Newton solver's own factorisation call); returns cholmod_factorize_p's result. */
int vm_newton_factorize(cholmod_sparse *A, double beta[2], cholmod_factor *L,
                        cholmod_common *cc);

/* The Hessian at s->x into Newton's s->H, the contact barrier's included (its pattern
 * grown when a pair within the gap joins nodes outside it); Newton's next step evaluates it
 * again, so this changes nothing of its path. */
vm_status vm_newton_hessian(vm_shape *s, vm_error *err);
/* The stability shortcut: *known = 1 when the last positive definite factorisation of
 * H_f + mu_f I (have_hf) proves every eigenvalue of H at s->x, s->rest (and the contact
 * barrier) >= -bound, by Weyl's inequality lambda_min(H) >= -mu_f - |H - H_f|_2 with the
 * 2-norm bounded by the largest absolute row sum; no factorisation. Leaves H at x in s->H. */
vm_status vm_newton_known_stable(vm_shape *s, double bound, int *known, vm_error *err);
/* The held factor becomes a copy of F (a factor of the same symbolic analysis: the stability
 * test's, at the converged shape), in place of the one Newton held from its own last
 * factorisation; F of another structure is ignored. */
vm_status vm_newton_hold_factor(vm_shape *s, const cholmod_factor *F, vm_error *err);

/* The start of a new solve after a saddle: x = x0 + tau step (3 n_nodes each), tau = 1
 * without contact; with it the largest tau <= 1 of the continuous collision check
 * (vm_contact_step), so that no two elements meet on the way from x0 and every pair keeps a
 * part of its distance (the barrier stays finite). tau may be 0 (no room). */
vm_status vm_shape_escape_start(vm_shape *s, const double *x0, const double *step, double *x,
                                double *tau, vm_error *err);

void vm_adjoint_free(vm_shape *s);
/* The factor vm_shape_lowest_mode left for vm_shape_adjoint (H + mu I at s->x and s->rest,
 * positive definite), or NULL when it holds none for the current positions. */
const cholmod_factor *vm_adjoint_held_factor(const vm_shape *s);

vm_status vm_lbfgs_init(vm_shape *s, vm_error *err);
void vm_lbfgs_free(vm_shape *s);
void vm_lbfgs_begin(vm_shape *s);
vm_status vm_lbfgs_iterate(vm_shape *s, vm_error *err);

#endif
