/* veinmorph export-spice: the scene's flow network as a SPICE netlist, so an independent
 * circuit simulator (ngspice) can check the flow. */
#include <stdio.h>
#include <string.h>

#include "cli/cli.h"
#include "pipeline/run_internal.h"
#include "veinmorph/design.h"
#include "veinmorph/mesh.h"
#include "veinmorph/scene.h"
#include "veinmorph/spice.h"

static const char spice_help[] =
    "usage: veinmorph export-spice SCENE.ini -o NET.cir [--set S.K=V ...]\n"
    "\n"
    "Writes the scene's flow network as a SPICE netlist: node n<i> is mesh node i, c<i>\n"
    "its capacitor node; one resistor per edge, Rc and C per node, the source Pp\n"
    "through Rp into the source node, initial conditions from flow.initial, and a\n"
    ".tran card to flow.t_end printing every flow.output_every. Run it with\n"
    "  ngspice -b NET.cir\n"
    "and compare v(c<i>) / Pp with /flow/relative_fluid of a 'veinmorph run'.\n";

int vm_cli_export_spice(int argc, char **argv)
{
    const char *scene_path = NULL, *out = NULL;
    const char *sets[64];
    int n_set = 0;
    for (int a = 0; a < argc; a++) {
        if (strcmp(argv[a], "-h") == 0 || strcmp(argv[a], "--help") == 0) {
            fputs(spice_help, stdout);
            return VM_EXIT_OK;
        } else if ((strcmp(argv[a], "-o") == 0 || strcmp(argv[a], "--set") == 0) && a + 1 < argc) {
            if (argv[a][1] == 'o')
                out = argv[++a];
            else if (n_set < 64)
                sets[n_set++] = argv[++a];
            else
                return vm_cli_usage("export-spice", "at most 64 --set options");
        } else if (argv[a][0] == '-') {
            return vm_cli_usage("export-spice", "unknown option or missing value: %s", argv[a]);
        } else if (!scene_path) {
            scene_path = argv[a];
        } else {
            return vm_cli_usage("export-spice", "one scene file at a time");
        }
    }
    if (!scene_path || !out)
        return vm_cli_usage("export-spice", "needs SCENE.ini and -o NET.cir (see --help)");
    vm_error err;
    vm_error_clear(&err);
    vm_scene *sc = NULL;
    vm_mesh *mesh = NULL;
    vm_design *design = NULL;
    vm_flow_params fp;
    vm_status st = vm_scene_load(scene_path, sets, n_set, &sc, &err);
    if (st == VM_OK && sc->mechanics.fluid_field_file)
        st = vm_error_set(&err, VM_ERR_INVALID,
                          "%s: the scene prescribes its fluid field: it has no flow network",
                          scene_path);
    if (st == VM_OK)
        st = vm_mesh_create(sc->mesh.midline, sc->mesh.half_rows, &mesh, &err);
    if (st == VM_OK)
        st = vm_design_build(mesh, &sc->design, &design, &err);
    if (st == VM_OK)
        st = vm_run_flow_params(sc, &fp, &err);
    if (st == VM_OK)
        st = vm_spice_write_file(out, mesh, design->resistance, &fp, sc->flow.t_end,
                                 sc->flow.output_every, &err);
    vm_design_destroy(design);
    vm_mesh_destroy(mesh);
    vm_scene_destroy(sc);
    return st == VM_OK ? VM_EXIT_OK : vm_cli_fail(&err);
}
