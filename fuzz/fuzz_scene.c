/* Fuzz target: scene files with the files they name. The input's parts (fuzz_common.h) are
 * scene.ini, design.ini, res.csv, field.csv and --set overrides (one per line); a part not
 * present is a missing file. A loaded scene must satisfy the documented ranges; a small one
 * is built into a mesh and a design, and its fluid field read, so the design builder and the
 * CSV field reader see fuzzed values too. Every failure must be one line with an error code. */
#include "fuzz_common.h"
#include "io/field.h"
#include "veinmorph/design.h"
#include "veinmorph/mesh.h"
#include "veinmorph/scene.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MAX_SET 8

static void check_scene(const vm_scene *s)
{
    if (s->mesh.midline < 2 || s->mesh.half_rows < 0 || s->mesh.half_rows >= s->mesh.midline)
        vm_fuzz_fail("mesh %d x %d out of range", s->mesh.midline, s->mesh.half_rows);
    const vm_scene_flow *f = &s->flow;
    const double pos[] = {f->params.C, f->params.Rc, f->params.Rp, f->params.Pp, f->params.dt, f->t_end, f->params.output_every,
                          s->mechanics.params.eps, s->mechanics.params.rho0, s->mechanics.params.gtol, s->design.R0};
    for (size_t j = 0; j < sizeof pos / sizeof pos[0]; j++)
        if (!(pos[j] > 0 && isfinite(pos[j])))
            vm_fuzz_fail("positive parameter %zu is %g", j, pos[j]);
    if (f->n_outputs < 2 || f->params.dt > f->params.output_every || f->params.output_every > f->t_end)
        vm_fuzz_fail("times: dt %g, output_every %g, t_end %g, %d outputs", f->params.dt,
                     f->params.output_every, f->t_end, f->n_outputs);
    if (!vm_integrator_name(f->params.integrator) || !vm_initial_name(f->params.initial) ||
        !vm_minimizer_name(s->mechanics.params.minimizer) || !s->mechanics.on_failure)
        vm_fuzz_fail("a name is unset");
    if (!(s->mechanics.params.kappa >= 0 && isfinite(s->mechanics.params.m) && s->design.ratio >= 1))
        vm_fuzz_fail("kappa %g, m %g, ratio %g", s->mechanics.params.kappa, s->mechanics.params.m,
                     s->design.ratio);
    if (s->analysis.regression_t_min > s->analysis.regression_t_max)
        vm_fuzz_fail("regression window reversed");
    const int n = vm_scene_n_params(s);
    for (int j = 0; j < n; j++) {
        vm_scene_param p;
        if (vm_scene_param_get(s, j, &p) != VM_OK || !p.section || !p.key || !p.value || !p.origin)
            vm_fuzz_fail("parameter %d unreadable", j);
    }
}

static void build_small(const vm_scene *s)
{
    const long M = s->mesh.midline, H = s->mesh.half_rows;
    const long nodes = (2 * H + 1) * M - H * (H + 1);
    if (nodes > 400)
        return; /* the builders are linear; big meshes only slow the fuzzer down */
    vm_error err;
    vm_error_clear(&err);
    vm_mesh *mesh = NULL;
    vm_status st = vm_mesh_create(s->mesh.midline, s->mesh.half_rows, &mesh, &err);
    if (st != VM_OK) {
        vm_fuzz_check_error("vm_mesh_create", st, &err);
        return;
    }
    if (mesh->n_nodes != nodes)
        vm_fuzz_fail("mesh has %d nodes, expected %ld", mesh->n_nodes, nodes);
    vm_design *d = NULL;
    st = vm_design_build(mesh, &s->design, &d, &err);
    if (st != VM_OK) {
        vm_fuzz_check_error("vm_design_build", st, &err);
    } else {
        if (d->n_edges != mesh->n_edges)
            vm_fuzz_fail("design has %d edges, mesh %d", d->n_edges, mesh->n_edges);
        for (int e = 0; e < d->n_edges; e++)
            if (!(d->resistance[e] > 0 && isfinite(d->resistance[e])))
                vm_fuzz_fail("edge %d: resistance %g", e, d->resistance[e]);
    }
    vm_design_destroy(d);
    if (s->mechanics.fluid_field_file && !s->mechanics.fluid_field_dataset) {
        double *v = NULL;
        int rows = 0;
        st = vm_field_read(s->mechanics.fluid_field_file, NULL, mesh->n_nodes, &v, &rows, &err);
        if (st != VM_OK) {
            vm_fuzz_check_error("vm_field_read", st, &err);
        } else {
            if (rows < 1 || !v)
                vm_fuzz_fail("field read: %d rows", rows);
            for (long j = 0; j < (long)rows * mesh->n_nodes; j++)
                if (!isfinite(v[j]))
                    vm_fuzz_fail("field value %ld is %g", j, v[j]);
        }
        free(v);
    }
    vm_mesh_destroy(mesh);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    vm_init(); /* once; later calls return at once */
    vm_fuzz_part parts[VM_FUZZ_MAX_PARTS];
    const int n = vm_fuzz_split(data, size, parts);
    static const char *const names[] = {"scene.ini", "design.ini", "res.csv", "field.csv"};
    const char *scene = NULL;
    for (int j = 0; j < 4; j++) {
        const char *p = vm_fuzz_write(j, names[j], j < n ? &parts[j] : NULL);
        if (j == 0)
            scene = p;
    }
    /* Overrides: lines of part 4, at most MAX_SET, each NUL-terminated in a copy. */
    char *sets_buf = NULL;
    const char *sets[MAX_SET];
    int n_set = 0;
    if (n > 4) {
        sets_buf = malloc(parts[4].size + 1);
        if (!sets_buf)
            return 0;
        memcpy(sets_buf, parts[4].data, parts[4].size);
        sets_buf[parts[4].size] = '\0';
        for (char *line = sets_buf; line && n_set < MAX_SET;) {
            char *nl = strchr(line, '\n');
            if (nl)
                *nl = '\0';
            sets[n_set++] = line;
            line = nl ? nl + 1 : NULL;
        }
    }
    vm_error err;
    vm_error_clear(&err);
    vm_scene *s = NULL;
    const vm_status st = vm_scene_load(scene, sets, n_set, &s, &err);
    if (st != VM_OK) {
        vm_fuzz_check_error("vm_scene_load", st, &err);
        if (s)
            vm_fuzz_fail("vm_scene_load failed but left a scene");
    } else {
        check_scene(s);
        build_small(s);
        vm_scene_destroy(s);
    }
    free(sets_buf);
    return 0;
}
