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
typedef struct vm_forward_config {
    vm_flow_params flow;
    vm_shape_params shape;
    double output_every;   /* the scene's output spacing, > 0 */
    int warm_every;        /* >= 1 */
} vm_forward_config;
VM_API vm_forward_model vm_forward_real(const vm_forward_config *config);

#endif
