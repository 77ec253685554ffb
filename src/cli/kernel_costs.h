/* Unit costs of the energy model's kernels at one shape: shared by `veinmorph bench shape
 * --only kernels` and bench/bench_kernels.c (which compares two builds side by side). */
#ifndef VM_CLI_KERNEL_COSTS_H
#define VM_CLI_KERNEL_COSTS_H

#include "veinmorph/shape.h"

#include <stdio.h>

#define VM_KERNELS 4

typedef struct vm_kernel_costs {
    /* thread CPU seconds per call of the energy, the energy and gradient, the Hessian
     * assembly and H v, each the least over the rounds */
    double seconds[VM_KERNELS];
    double trace, energy; /* of H and of the energy at the shape: equal bits for builds that
                             compute the same values */
} vm_kernel_costs;

/* Measures the kernels at positions x over `rounds` rounds (at least one) of many calls; h
 * is the Hessian workspace for model->mesh and holds H(x) afterwards. */
vm_status vm_cli_kernel_costs(const vm_energy_model *model, const double *x, vm_hessian *h,
                              int rounds, vm_kernel_costs *out, vm_error *err);

/* One line per kernel, then the trace of H and the energy to 17 digits. */
void vm_cli_print_kernel_costs(FILE *out, const vm_kernel_costs *c);

#endif
