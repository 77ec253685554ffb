/* Inverse design: search the major-vein layout, under the conserved vein cost, so that the
 * sheet takes a target Gaussian-curvature field at one or more times.
 *
 * Pieces, each usable alone (tests call them with plain arrays):
 *   - a target (vm_target): K* on the mesh nodes at n_times times, with weights;
 *   - a search space (vm_space): continuous parameters -> a major-edge mask on the lattice;
 *     every candidate becomes a design through vm_design_from_mask, so the cost
 *     sum_e 1/sqrt(R_e) = E / sqrt(R0) holds by construction;
 *   - a forward model behind one function pointer (vm_forward_model): design -> K and w at
 *     the target times; the real one (flow + shape + curvature) and a cheap mock;
 *   - the objective: sum_j weight_j ||K_j - K*_j|| / ||K*_j|| over interior nodes;
 *   - the NLopt multistart driver (vm_search), starts in parallel with OpenMP, each thread
 *     with its own NLopt object, forward workspace and mask cache;
 *   - an HDF5 trial log written as trials finish (the pipeline's vm_inverse_run).
 *
 * Gaussian curvature is invariant under rigid motions and mirror images, so an up-down flip
 * of the buckled sheet costs nothing in the objective.
 *
 * Units: curvature in 1 / (lattice unit)^2, times in the flow's time unit, wall times in
 * seconds. Every array named in a struct below belongs to that struct unless it says
 * otherwise. Nothing here holds global state; read-only objects (target, space, model
 * config) may be shared between threads, workspaces may not.
 *
 * The declarations are in five headers, included here: inverse_target.h, inverse_space.h,
 * inverse_search.h, inverse_library.h and inverse_run.h. */
#ifndef VEINMORPH_INVERSE_H
#define VEINMORPH_INVERSE_H

#include "veinmorph/inverse_target.h"
#include "veinmorph/inverse_space.h"
#include "veinmorph/inverse_search.h"
#include "veinmorph/inverse_library.h"
#include "veinmorph/inverse_run.h"

#endif
