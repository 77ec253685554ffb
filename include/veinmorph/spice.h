/* The flow network as a SPICE netlist (`veinmorph export-spice`, README "Commands"), so any
 * circuit simulator can check the flow integrators.
 *
 * Node n<i> is mesh node i (its pressure P_i), c<i> its capacitor's top plate (V_i);
 * ground is Ps = 0; node `src` holds the source pressure Pp. Elements: VPP (src to ground,
 * DC Pp), RP (src to n<source>, Rp), R<e> per mesh edge, RC<i> (n<i> to c<i>, Rc), C<i>
 * (c<i> to ground, C) with the initial voltage of the `initial` condition, and a `.tran`
 * card to t_end with `uic` so the simulator starts from those voltages. Units are the
 * model's: SPICE reads them as volts, ohms, farads and seconds. */
#ifndef VEINMORPH_SPICE_H
#define VEINMORPH_SPICE_H

#include <stdio.h>

#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"
#include "veinmorph/status.h"

/* Writes the netlist to `out` (caller-owned, left open). resistance: n_edges values, as
 * for vm_flow_create; params as checked by vm_flow_params_check (integrator and dt are
 * not used: the simulator picks its own steps, at most output_every / 10). t_end > 0,
 * output_every > 0 sets the .tran print step. VM_ERR_IO when writing fails. */
VM_API vm_status vm_spice_write(FILE *out, const vm_mesh *mesh, const double *resistance,
                                const vm_flow_params *params, double t_end,
                                double output_every, vm_error *err);

/* The same, to a file at `path` (created or truncated). */
VM_API vm_status vm_spice_write_file(const char *path, const vm_mesh *mesh,
                                     const double *resistance, const vm_flow_params *params,
                                     double t_end, double output_every, vm_error *err);

#endif
