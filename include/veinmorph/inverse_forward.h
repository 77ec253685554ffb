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
 * little, so an evaluation may start each target time's equilibrium from the previous
 * evaluation's equilibrium at that time (a few Newton steps) instead of following the whole
 * path from t = 0. The first evaluation after a reset, one in every verify_every, and any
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
} vm_forward_config;
VM_API vm_forward_model vm_forward_real(const vm_forward_config *config);

#endif
