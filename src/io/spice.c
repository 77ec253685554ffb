/* SPICE netlist writer for the flow network (see spice.h for the node names). */
#include "veinmorph/spice.h"

#include <errno.h>
#include <math.h>
#include <string.h>

vm_status vm_spice_write(FILE *out, const vm_mesh *m, const double *r, const vm_flow_params *p,
                         double t_end, double output_every, vm_error *err)
{
    vm_status s = vm_flow_params_check(p, err);
    if (s)
        return s;
    if (!out || !m || !r)
        return vm_error_set(err, VM_ERR_INVALID, "spice: out, mesh or resistance is NULL");
    if (!(isfinite(t_end) && t_end > 0) || !(isfinite(output_every) && output_every > 0))
        return vm_error_set(err, VM_ERR_INVALID,
                            "spice: t_end = %g and output_every = %g must be positive", t_end,
                            output_every);
    for (int e = 0; e < m->n_edges; e++)
        if (!(isfinite(r[e]) && r[e] > 0))
            return vm_error_set(err, VM_ERR_INVALID, "spice: edge %d resistance %g must be "
                                "positive and finite", e, r[e]);
    /* Initial capacitor voltages: empty V = 0; zero_pressure P = 0, so I = f and
     * V = P - Rc I = -Rc Pp / Rp at the source, 0 elsewhere. */
    const double v_src = p->initial == VM_INITIAL_ZERO_PRESSURE ? -p->Rc * p->Pp / p->Rp : 0.0;
    fprintf(out, "* veinmorph flow network: %d nodes, %d edges (mesh midline %d, half_rows %d)\n",
            m->n_nodes, m->n_edges, m->midline, m->half_rows);
    fprintf(out, "* C = %.17g, Rc = %.17g, Rp = %.17g, Pp = %.17g, initial = %s\n", p->C, p->Rc,
            p->Rp, p->Pp, vm_initial_name(p->initial));
    fprintf(out, "* n<i>: node pressure P_i; c<i>: capacitor voltage V_i; W_i = C V_i\n");
    fprintf(out, "VPP src 0 DC %.17g\n", p->Pp);
    fprintf(out, "RP src n%d %.17g\n", m->source, p->Rp);
    for (int e = 0; e < m->n_edges; e++)
        fprintf(out, "R%d n%d n%d %.17g\n", e, m->edges[2 * e], m->edges[2 * e + 1], r[e]);
    for (int i = 0; i < m->n_nodes; i++) {
        fprintf(out, "RC%d n%d c%d %.17g\n", i, i, i, p->Rc);
        fprintf(out, "C%d c%d 0 %.17g IC=%.17g\n", i, i, p->C, i == m->source ? v_src : 0.0);
    }
    /* Tight tolerances: the point is to check integrators, not to be quick. */
    fprintf(out, ".options reltol=1e-6 abstol=1e-12 vntol=1e-9 chgtol=1e-16\n");
    fprintf(out, ".tran %.17g %.17g 0 %.17g uic\n", output_every, t_end, output_every / 10);
    fprintf(out, ".end\n");
    if (ferror(out))
        return vm_error_set(err, VM_ERR_IO, "spice: write failed: %s", strerror(errno));
    return VM_OK;
}

vm_status vm_spice_write_file(const char *path, const vm_mesh *m, const double *r,
                              const vm_flow_params *p, double t_end, double output_every,
                              vm_error *err)
{
    FILE *f = path ? fopen(path, "w") : NULL;
    if (!f)
        return vm_error_set(err, VM_ERR_IO, "spice: cannot write '%s': %s",
                            path ? path : "(null)", strerror(errno));
    vm_status s = vm_spice_write(f, m, r, p, t_end, output_every, err);
    if (fclose(f) != 0 && !s)
        s = vm_error_set(err, VM_ERR_IO, "spice: closing '%s' failed: %s", path, strerror(errno));
    if (s)
        vm_error_prefix(err, "%s: ", path);
    return s;
}
