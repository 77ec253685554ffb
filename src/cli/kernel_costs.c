/* Unit costs of the energy kernels (kernel_costs.h). */
#include "cli/kernel_costs.h"

#include <math.h>
#include <stdlib.h>
#include <time.h>

static double thread_cpu(void)
{
    struct timespec t;
    if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t) != 0)
        return 0.0;
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

vm_status vm_cli_kernel_costs(const vm_energy_model *model, const double *x, vm_hessian *h,
                              int rounds, vm_kernel_costs *out, vm_error *err)
{
    const int n = 3 * model->mesh->n_nodes;
    double *g = malloc(sizeof(double) * (size_t)n), *v = malloc(sizeof(double) * (size_t)n);
    double *hv = malloc(sizeof(double) * (size_t)n);
    vm_status st = g && v && hv ? VM_OK : vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    if (st == VM_OK)
        for (int i = 0; i < n; i++)
            v[i] = (double)((i * 7919) % 101) / 101.0 - 0.5;
    /* Calls per round: each round takes some tens of milliseconds on the paper's mesh. */
    static const int calls[VM_KERNELS] = {400, 200, 40, 400};
    for (int k = 0; k < VM_KERNELS; k++)
        out->seconds[k] = INFINITY;
    vm_energy_parts parts = {0};
    for (int r = 0; r < (rounds > 1 ? rounds : 1) && st == VM_OK; r++)
        for (int k = 0; k < VM_KERNELS && st == VM_OK; k++) {
            const double t0 = thread_cpu();
            for (int c = 0; c < calls[k] && st == VM_OK; c++)
                switch (k) {
                case 0: st = vm_energy_model_eval(model, x, &parts, NULL, err); break;
                case 1: st = vm_energy_model_eval(model, x, &parts, g, err); break;
                case 2: st = vm_energy_model_hessian(model, x, h, NULL, err); break;
                default: vm_hessian_mult(h, v, hv); break;
                }
            const double per = (thread_cpu() - t0) / calls[k];
            if (per < out->seconds[k])
                out->seconds[k] = per;
        }
    /* The last round left H(x) in h and the energy at x in parts. */
    out->energy = parts.total;
    out->trace = 0;
    for (int i = 0; st == VM_OK && i < n; i++)
        out->trace += vm_hessian_entry(h, i, i);
    free(g);
    free(v);
    free(hv);
    return st;
}

void vm_cli_print_kernel_costs(FILE *out, const vm_kernel_costs *c)
{
    static const char *const names[VM_KERNELS] = {"energy", "energy + gradient",
                                                  "Hessian assembly", "H v"};
    for (int k = 0; k < VM_KERNELS; k++)
        fprintf(out, "  %-18s %9.1f us\n", names[k], 1e6 * c->seconds[k]);
    fprintf(out, "  check: trace of H %.17g, energy %.17g\n", c->trace, c->energy);
}
