/* Unit costs of the energy model's kernels at one shape: shared by `veinmorph bench shape
 * --only kernels` and bench/bench_kernels.c (which compares two builds side by side). */
#ifndef VM_CLI_KERNEL_COSTS_H
#define VM_CLI_KERNEL_COSTS_H

#include "veinmorph/shape.h"

#include <stdio.h>

#define VM_KERNELS 4

/* Thread CPU seconds per call of the energy, the energy and gradient, the Hessian assembly
 * (into h) and H v, each the least over `rounds` rounds of many calls, at positions x. */
vm_status vm_cli_kernel_costs(const vm_energy_model *model, const double *x, vm_hessian *h,
                              int rounds, double best[VM_KERNELS], vm_error *err);

/* One line per kernel, then H's trace and the energy at x to 17 digits (equal for builds
 * that give the same bits). */
vm_status vm_cli_print_kernel_costs(FILE *out, const vm_energy_model *model, const double *x,
                                    vm_hessian *h, const double best[VM_KERNELS],
                                    vm_error *err);

#endif
