/* The flow object's body and the helpers shared by flow.c (set-up, outputs) and
 * flow_integrators.c (the time steppers). Not part of the public API. */
#ifndef VEINMORPH_FLOW_INTERNAL_H
#define VEINMORPH_FLOW_INTERNAL_H

#include "veinmorph/flow.h"

#include <cholmod.h>

typedef struct vm_flow_integrator_type vm_flow_integrator_type;

struct vm_flow {
    vm_flow_params p;
    const vm_flow_integrator_type *type; /* the integrator of p.integrator */
    int n, source;
    /* L in CSR, both triangles, diagonal included. */
    int *lp, *li;
    double *lx;
    double lambda_g; /* Gershgorin upper bound on the largest eigenvalue of L */

    /* CHOLMOD: one symbolic analysis of the pattern of I + alpha L, then one numeric
     * factor per constant matrix. */
    cholmod_common cm;
    int cm_started;
    cholmod_sparse *kmat;    /* I + alpha L, lower triangle; values refilled per alpha */
    cholmod_factor *fsym;    /* symbolic analysis, copied for each factor */
    cholmod_factor *fa;      /* I + Rc L (= Rc A): pressures from v, and M's action */
    cholmod_factor *fk;      /* the implicit integrator's step matrix */
    cholmod_factor *fk1;     /* BDF2's backward-Euler start */
    cholmod_dense *rhs, *sol, *ywork, *ework;

    /* State: v = V - Pp (capacitor voltage minus its final value). */
    double *v, *v_prev, *tmp, *tmp2;
    double *P, *W, *w;
    double t;
    long step;       /* fixed-step integrators: steps taken; t = step * dt */
    long n_solves, n_matvecs;

    /* exact: L = Q diag(lambda) Q^T, coefficients c = Q^T v(0). */
    double *q, *lambda, *mu, *c, *ework_exact;

    /* chebyshev: basis T_k(Y) v(t_start), Y = I - kappa Rc L (I + Rc L)^{-1}. */
    int m_cap, m_built;
    double *basis;   /* (m_cap + 1) x n */
    double *bessel;  /* m_cap + VM_CHEB_GUARD + 1 */
    double t_start, tau_max, z_rate, kappa_rc, tail_tol;
};

/* Terms beyond m_cap used to estimate the tail of the Chebyshev series. */
#define VM_CHEB_GUARD 40

/* y = L x. */
void vm_flow_matvec(vm_flow *f, const double *x, double *y);
/* y = K^{-1} x with a CHOLMOD factor; x and y may alias. */
vm_status vm_flow_solve(vm_flow *f, cholmod_factor *factor, const double *x, double *y,
                        vm_error *err);

/* A time integrator as a method table (GSL's gsl_odeiv2_step_type): vm_flow_create and
 * vm_flow_advance call these and name no integrator. The integrators, by name, are the table
 * in flow.c beside the parameter table's names; each is defined in flow_integrators.c. */
struct vm_flow_integrator_type {
    const char *name; /* its name in the parameter table ("bdf2") */
    /* Its checks against the network and its factorisations and state, after the common
     * part of vm_flow_create (f->v holds v(0), f->lambda_g the Gershgorin bound). */
    vm_status (*setup)(vm_flow *f, vm_error *err);
    /* The state to time t >= f->t, into f->v and f->t. */
    vm_status (*advance)(vm_flow *f, double t, vm_error *err);
    /* A fixed-step integrator's step of dt (its advance takes whole steps of it, counted in
     * f->step); NULL for one that advances to any t. */
    vm_status (*step)(vm_flow *f, vm_error *err);
};

extern const vm_flow_integrator_type vm_flow_euler, vm_flow_backward_euler,
    vm_flow_crank_nicolson, vm_flow_bdf2, vm_flow_exact, vm_flow_chebyshev;

/* The method table of integrator i, found by its name in the parameter table; NULL for a
 * value with no name or no table. */
const vm_flow_integrator_type *vm_flow_integrator_type_of(vm_integrator i);

/* Chebyshev coefficients e^{-z} I_k(z), k = 0..kmax, into c; returns the degree m whose
 * series tail 2 sum_{k>m} c_k is below tail_tol, or -1 when m > kmax - VM_CHEB_GUARD. */
int vm_flow_cheb_coefficients(double z, int kmax, double tail_tol, double *c, vm_error *err,
                              vm_status *s);

/* vm_flow_sensitivity, and when grad_source is not NULL also dJ/d(1/Rp) there (the source
 * resistor as one more edge, from the source node to the fixed pressure Pp). */
vm_status vm_flow_sensitivity_full(vm_flow *f, const vm_mesh *mesh, int n_times,
                                   const double *times, const double *lambda, double *grad,
                                   double *grad_source, vm_error *err);

/* Numeric factor of I + alpha L (analysis reused). */
vm_status vm_flow_factor(vm_flow *f, double alpha, cholmod_factor **out, vm_error *err);

#endif
