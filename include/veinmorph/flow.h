/* The flow network (docs/model.md §2): node pressures P, capacitor voltages V and stored fluid
 * W = C V on the mesh, fed by the source pressure Pp through Rp into the source node.
 *
 * Units are the model's own: pressure in units of Pp's unit, resistance and capacitance as
 * given, time in the same unit as C * R (the paper's time unit is C Rc / 2). Ps = 0.
 *
 * Equations. L is the weighted graph Laplacian with conductances 1/R_e plus 1/Rp on the
 * source's diagonal; f = Pp/Rp at the source. Current into the capacitors I = f - L P,
 * V = P - Rc I, C dV/dt = I. Eliminating P, v = V - Pp obeys dv/dt = -M v with
 * M = (1/C) L (I + Rc L)^{-1}: symmetric, spectrum in [0, 1/(C Rc)). Every integrator
 * advances v; P, W and w are derived from it at each call of vm_flow_advance.
 *
 * A vm_flow owns its workspaces; it is not shared between threads, but any number of them
 * may run side by side (no global state). */
#ifndef VEINMORPH_FLOW_H
#define VEINMORPH_FLOW_H

#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

typedef enum vm_integrator {
    VM_INTEGRATOR_EULER,          /* the paper's forward Euler, fixed dt, needs dt < bound */
    VM_INTEGRATOR_BACKWARD_EULER, /* implicit, order 1, L-stable, fixed dt */
    VM_INTEGRATOR_CRANK_NICOLSON, /* implicit, order 2, A-stable, fixed dt */
    VM_INTEGRATOR_BDF2,           /* implicit, order 2, L-stable, fixed dt (BE first step) */
    VM_INTEGRATOR_EXACT,          /* modal decomposition of L (dense; small meshes only) */
    VM_INTEGRATOR_CHEBYSHEV       /* default: Chebyshev expansion of exp(-t M) in
                                     (I + Rc L)^{-1}; exact to ~1e-12, dt not used */
} vm_integrator;

#define VM_INTEGRATOR_COUNT 6

/* Scene name of an integrator ("euler", "backward_euler", "crank_nicolson", "bdf2",
 * "exact", "chebyshev"); NULL for an unknown value. */
VM_API const char *vm_integrator_name(vm_integrator integrator);
/* Parses a scene name; VM_ERR_INVALID for an unknown one and for "auto" (the caller names
 * the key; vm_scene_integrator_names lists the allowed values). */
VM_API vm_status vm_integrator_from_name(const char *name, vm_integrator *integrator);

typedef enum vm_initial {
    VM_INITIAL_EMPTY,        /* V(0) = 0: empty capacitors (docs/model.md §2 default) */
    VM_INITIAL_ZERO_PRESSURE /* P(0) = 0: the paper's literal start */
} vm_initial;

/* "empty", "zero_pressure"; NULL for an unknown value. */
VM_API const char *vm_initial_name(vm_initial initial);
VM_API vm_status vm_initial_from_name(const char *name, vm_initial *initial);

typedef struct vm_flow_params {
    double C;             /* capacitance of every node, > 0 */
    double Rc;            /* resistance node -> its capacitor, > 0 */
    double Rp;            /* source resistance, > 0 */
    double Pp;            /* source pressure, > 0 (w = W / (C Pp)) */
    vm_integrator integrator;
    double dt;            /* time step of the fixed-step integrators, > 0 */
    vm_initial initial;
    double output_every;  /* spacing of output times, > 0 (the driver's business; stored
                             so that a result file can report it) */
} vm_flow_params;

/* C = 2, Rc = 1, Rp = 0.001, Pp = 1, chebyshev, dt = 0.01, empty, output_every = 1: the
 * defaults of the flow library's parameter table (src/model/flow.c), which a scene's [flow]
 * section reads too. */
VM_API vm_flow_params vm_flow_params_default(void);

/* Checks every parameter against the same table (finite, the ranges above, a known
 * integrator and initial state); the message names the key, the value and the allowed
 * range ("flow.C = -1: the capacitance per node must be finite and > 0"). Does not
 * check the explicit Euler stability bound (that needs the network: see vm_flow_create). */
VM_API vm_status vm_flow_params_check(const vm_flow_params *params, vm_error *err);

typedef struct vm_flow vm_flow;

/* Builds the network on `mesh` with one resistance per mesh edge (`resistance`, n_edges,
 * each positive and finite; copied) and factors its constant matrices once. The state is
 * set to the initial condition at t = 0. The mesh is only read during the call.
 * Refuses explicit Euler with dt beyond the stability bound (VM_ERR_UNSTABLE) and the
 * exact integrator on meshes too large for a dense eigendecomposition (VM_ERR_INVALID).
 * On failure *out is NULL. */
VM_API vm_status vm_flow_create(const vm_mesh *mesh, const double *resistance,
                                const vm_flow_params *params, vm_flow **out, vm_error *err);

/* Frees the flow and its workspaces; accepts NULL. */
VM_API void vm_flow_destroy(vm_flow *flow);

/* Advances the state to time t >= vm_flow_time(flow). Fixed-step integrators need t to be
 * an integer number of steps dt (to 1e-9 relative); they count steps as integers, so a
 * long run does not drift. The chebyshev and exact integrators accept any t. Fails with
 * VM_ERR_NUMERIC (naming the node and the time) when the state stops being finite. */
VM_API vm_status vm_flow_advance(vm_flow *flow, double t, vm_error *err);

/* Current time, and per-node fields at that time (n_nodes each, owned by the flow, valid
 * until the next advance or destroy): pressure P, stored fluid W = C V, relative fluid
 * w = W / (C Pp). */
VM_API double vm_flow_time(const vm_flow *flow);
VM_API int vm_flow_n_nodes(const vm_flow *flow);
VM_API const double *vm_flow_pressure(const vm_flow *flow);
VM_API const double *vm_flow_fluid(const vm_flow *flow);
VM_API const double *vm_flow_relative_fluid(const vm_flow *flow);
/* Current through Rp into the source node, (Pp - P_src) / Rp, at the current time. */
VM_API double vm_flow_inflow(const vm_flow *flow);
/* The parameters the flow was built with. */
VM_API const vm_flow_params *vm_flow_get_params(const vm_flow *flow);

/* Largest dt for which explicit Euler is stable on this network: 2 / g(lambda_G), with
 * g(lambda) = lambda / (C (1 + Rc lambda)) the decay rate of an L-mode and lambda_G the
 * Gershgorin upper bound on the largest eigenvalue of L. It is safe (never above the true
 * bound) and never below the 2 C Rc of docs/model.md §2. */
VM_API double vm_flow_stability_bound(const vm_flow *flow);

/* The same bound computed without building a flow (no factorisation): for scene checks. */
VM_API vm_status vm_flow_stability_bound_of(const vm_mesh *mesh, const double *resistance,
                                            const vm_flow_params *params, double *bound,
                                            vm_error *err);

/* Work counters since creation: linear solves and sparse matrix-vector products. */
VM_API void vm_flow_work(const vm_flow *flow, long *n_solves, long *n_matvecs);

/* Sensitivity of J = sum_j lambda_j . w(t_j) to every edge conductance g_e = 1 / R_e of the
 * network the flow was built with: grad[e] = dJ/dg_e (n_edges entries, mesh edge order,
 * caller's array), in units of J times resistance. w is the relative fluid, lambda holds
 * n_times rows of n_nodes (row-major), times[0] < ... < times[n_times - 1], each > 0.
 * `mesh` is the mesh the flow was built on.
 *
 * Computed by the adjoint of the linear network, not by differencing:
 * dJ/dg_e = -(1/C) int_0^{t_K} (b_e . A^{-1} mu(s)) (b_e . A^{-1} v(s)) ds, the time integral
 * of the edge's pressure drop in the forward flow times that in the adjoint flow
 * (docs/flow-integrators.md). It is the sensitivity of the exact flow whatever integrator
 * the flow was built with (both propagations use the Chebyshev series of exp(-t M), the
 * integral composite Gauss-Legendre with an a-priori error bound of 1e-14 per mode pair):
 * with a fixed-step integrator it is not the derivative of that integrator's discrete map.
 * Both initial conditions are handled (for either, v(0) does not depend on g).
 *
 * Reads the flow's factor and network only: its time and state are not touched (the work
 * counters of vm_flow_work do count the sensitivity's solves). Costs about one Chebyshev
 * propagation over [0, t_K] forward, one backward, ~10 solves per target time, and stores
 * the forward state at every quadrature node (at most about rho t_K + 16 n_times vectors of
 * n_nodes, rho < 1/(C Rc)). VM_ERR_INVALID for bad input (NULL, times not increasing or not
 * positive, non-finite lambda, a mesh that is not the flow's, a run so long against C Rc
 * that the stored states would exceed 1e8 values). */
VM_API vm_status vm_flow_sensitivity(vm_flow *flow, const vm_mesh *mesh, int n_times,
                                     const double *times, const double *lambda, double *grad,
                                     vm_error *err);

/* The same with respect to the resistances: grad[e] = dJ/dR_e = -g_e^2 dJ/dg_e. */
VM_API vm_status vm_flow_sensitivity_resistance(vm_flow *flow, const vm_mesh *mesh,
                                                int n_times, const double *times,
                                                const double *lambda, double *grad,
                                                vm_error *err);

/* Fit of y(t) = a - B exp(-t / tau) by nonlinear least squares (GSL multifit_nlinear,
 * trust region). `residual` is the root-mean-square misfit; n the number of points. */
typedef struct vm_tau_fit {
    double a, B, tau, residual;
    int n;
} vm_tau_fit;

/* t and y have n >= 4 entries, t increasing. VM_WARN_NOT_CONVERGED when the solver stops
 * without meeting its tolerance (out still holds its last iterate); VM_ERR_INVALID for bad
 * input or a series without an exponential approach (e.g. constant). */
VM_API vm_status vm_fit_tau(const double *t, const double *y, int n, vm_tau_fit *out,
                            vm_error *err);

#endif
