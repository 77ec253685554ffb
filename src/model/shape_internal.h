/* Private body of the shape workspace, shared by the driver (shape.c) and the minimisers
 * (newton.c, lbfgs.c). Nothing here is public API. */
#ifndef VM_SHAPE_INTERNAL_H
#define VM_SHAPE_INTERNAL_H

#include "veinmorph/contact.h"
#include "veinmorph/shape.h"

#include <cholmod.h>
#include <nlopt.h>

struct vm_shape {
    const vm_mesh *mesh;
    vm_shape_params p;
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

    /* The contact term (NULL without it), its node pairs added to the Hessian pattern
     * (sorted, p < q; only ever grows), and the start of the pre-phase. */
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

/* The shape's energy at x: vm_energy_eval plus the contact term when it is on (*active, may
 * be NULL, its pairs within the gap). grad may be NULL. */
vm_status vm_shape_energy(vm_shape *s, const double *x, vm_energy_parts *e, double *grad,
                          int *active, vm_error *err);

/* Evaluates energy and gradient at s->x into s->e, s->g, s->ginf. */
vm_status vm_shape_eval_current(vm_shape *s, vm_error *err);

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

void vm_adjoint_free(vm_shape *s);

vm_status vm_lbfgs_init(vm_shape *s, vm_error *err);
void vm_lbfgs_free(vm_shape *s);
void vm_lbfgs_begin(vm_shape *s);
vm_status vm_lbfgs_iterate(vm_shape *s, vm_error *err);

#endif
