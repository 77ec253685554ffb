/* SPICE export: the netlist's structure, and, when ngspice is on PATH, its transient
 * against the exact modal solution on a small mesh (exit 77, a skip, without ngspice). */
#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"
#include "veinmorph/spice.h"
#include "vmtest.h"

#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int count_prefix(const char *path, const char *prefix)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    char line[512];
    int n = 0;
    while (fgets(line, sizeof line, f))
        if (strncmp(line, prefix, strlen(prefix)) == 0)
            n++;
    fclose(f);
    return n;
}

/* Runs ngspice on `net` with a control block that writes v(c<i>) and v(n<i>) on the .tran
 * grid (linearize) to `data`. Returns 0 on success. */
static int run_ngspice(const char *dir, const char *net, const vm_mesh *m, const char *data)
{
    char wrapper[512], cmd[1024];
    snprintf(wrapper, sizeof wrapper, "%s/wrap.cir", dir);
    FILE *in = fopen(net, "r"), *out = fopen(wrapper, "w");
    if (!in || !out)
        return -1;
    char line[512];
    while (fgets(line, sizeof line, in))
        if (strncmp(line, ".end\n", 5) != 0)
            fputs(line, out);
    fclose(in);
    fprintf(out, ".control\nset wr_singlescale\nset numdgt=12\nrun\nlinearize\nwrdata %s", data);
    for (int i = 0; i < m->n_nodes; i++)
        fprintf(out, " v(c%d)", i);
    for (int i = 0; i < m->n_nodes; i++)
        fprintf(out, " v(n%d)", i);
    fprintf(out, "\nquit\n.endc\n.end\n");
    fclose(out);
    snprintf(cmd, sizeof cmd, "ngspice -b %s > %s/ngspice.log 2>&1", wrapper, dir);
    return system(cmd);
}

int main(void)
{
    vm_init();
    vm_mesh *m;
    vm_error err;
    vm_mesh_create(5, 2, &m, NULL);
    double *r = malloc(sizeof(double) * (size_t)m->n_edges);
    for (int e = 0; e < m->n_edges; e++)
        r[e] = 0.1 + 0.05 * (e % 3); /* uneven, so a swapped edge would show */
    char dir[] = "/tmp/vm_spice_XXXXXX";
    if (!mkdtemp(dir)) {
        fprintf(stderr, "cannot make a temporary directory\n");
        return 1;
    }
    const int have_ngspice = system("command -v ngspice > /dev/null 2>&1") == 0;
    const vm_initial inits[2] = {VM_INITIAL_EMPTY, VM_INITIAL_ZERO_PRESSURE};
    for (int q = 0; q < 2; q++) {
        vm_flow_params p = vm_flow_params_default();
        p.Rp = 0.05;
        p.initial = inits[q];
        p.integrator = VM_INTEGRATOR_EXACT;
        char net[512], data[512];
        snprintf(net, sizeof net, "%s/net%d.cir", dir, q);
        snprintf(data, sizeof data, "%s/out%d.txt", dir, q);
        const double t_end = 20, every = 0.5;
        CHECK(vm_spice_write_file(net, m, r, &p, t_end, every, &err) == VM_OK, "%s", err.message);
        /* One resistor per edge, RC per node, plus RP; one capacitor per node. */
        CHECK(count_prefix(net, "R") == m->n_edges + m->n_nodes + 1, "resistor lines %d",
              count_prefix(net, "R"));
        CHECK(count_prefix(net, "C") == m->n_nodes, "capacitor lines %d", count_prefix(net, "C"));
        CHECK(count_prefix(net, ".tran") == 1, "no .tran card");
        if (!have_ngspice)
            continue;
        CHECK(run_ngspice(dir, net, m, data) == 0, "ngspice failed: see %s/ngspice.log", dir);
        vm_flow *f = NULL;
        CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_OK, "%s", err.message);
        FILE *in = fopen(data, "r");
        CHECK(in != NULL, "no ngspice output %s", data);
        if (!in || !f) {
            vm_flow_destroy(f);
            continue;
        }
        const int n = m->n_nodes;
        double *row = malloc(sizeof(double) * (size_t)(2 * n + 1));
        double worst_v = 0, worst_p = 0;
        int rows = 0;
        char line[65536];
        while (fgets(line, sizeof line, in)) {
            char *s = line, *end;
            int k = 0;
            for (; k < 2 * n + 1; k++) {
                row[k] = strtod(s, &end);
                if (end == s)
                    break;
                s = end;
            }
            if (k < 2 * n + 1)
                continue; /* header or a short line */
            const double t = row[0];
            /* The grid is j * every; compare on it (exact accepts any t). */
            if (t > 0 && vm_flow_advance(f, t, &err) != VM_OK)
                break;
            const double *W = vm_flow_fluid(f), *P = vm_flow_pressure(f);
            for (int i = 0; i < n; i++) {
                worst_v = fmax(worst_v, fabs(row[1 + i] - W[i] / p.C) / fabs(p.Pp));
                worst_p = fmax(worst_p, fabs(row[1 + n + i] - P[i]) / fabs(p.Pp));
            }
            rows++;
        }
        fclose(in);
        printf("ngspice vs exact (%s): %d times, max |dV| / Pp = %.3g, max |dP| / Pp = %.3g\n",
               vm_initial_name(p.initial), rows, worst_v, worst_p);
        CHECK(rows >= 40, "only %d rows from ngspice", rows);
        /* ngspice: trapezoidal rule with reltol 1e-6 (local, relative to the signal), steps
         * <= 0.05, linear interpolation onto the grid. Its errors scale with the largest
         * voltage in the run, max(|Pp|, |V(0)|) (V_src(0) = -Rc Pp / Rp = -20 for
         * zero_pressure), so allow 1e-4 of that: ten times the 1e-5 measured, and far
         * below what a wrong element would do (>= 1e-2). */
        const double scale = p.initial == VM_INITIAL_ZERO_PRESSURE ? p.Rc / p.Rp : 1.0;
        CHECK(worst_v < 1e-4 * scale && worst_p < 1e-4 * scale, "ngspice disagrees: V %g, P %g "
              "(scale %g)", worst_v, worst_p, scale);
        free(row);
        vm_flow_destroy(f);
    }
    free(r);
    vm_mesh_destroy(m);
    if (!have_ngspice && vm_test_failed == 0) {
        printf("spice: ngspice not on PATH, simulation check skipped\n");
        return 77;
    }
    char cmd[600];
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (vm_test_failed == 0 && system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", dir);
    return vm_test_summary("spice");
}
