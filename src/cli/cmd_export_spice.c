/* veinmorph export-spice: the scene's flow network as a SPICE netlist, so an independent
 * circuit simulator (ngspice) can check the flow. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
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
    "and compare v(c<i>) / Pp with /flow/relative_fluid of a 'veinmorph run'.\n"
    "\n"
    "  -o, --output NET.cir  the netlist (required)\n"
    "  --set S.K=VALUE       override a scene key (repeatable)\n"
    "  -V, --version         the program version\n";

int vm_cli_export_spice(int argc, char **argv)
{
    const char *scene_path = NULL, *out = NULL;
    enum { OPT_SET = 256 };
    static const struct option longopts[] = {
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {"output", required_argument, NULL, 'o'},
        {"set", required_argument, NULL, OPT_SET},
        {NULL, 0, NULL, 0},
    };
    const char **sets = calloc((size_t)argc + 1, sizeof *sets);
    if (!sets) {
        fprintf(stderr, "veinmorph export-spice: out of memory for the arguments\n");
        return VM_EXIT_FAILED;
    }
    int n_set = 0, c, code = VM_CLI_PARSED;
    vm_cli_getopt_begin();
    while (code == VM_CLI_PARSED &&
           (c = vm_cli_next_option("export-spice", argc, argv, ":hVo:", longopts)) != -1) {
        if (c == 'h') {
            fputs(spice_help, stdout);
            code = VM_EXIT_OK;
        } else if (c == 'V') {
            code = vm_cli_version();
        } else if (c == 'o') {
            code = vm_cli_output_name("export-spice", "-o", optarg);
            out = optarg;
        } else if (c == OPT_SET) {
            sets[n_set++] = optarg;
        } else {
            code = VM_EXIT_USAGE;
        }
    }
    for (int a = optind; code == VM_CLI_PARSED && a < argc; a++) {
        if (!scene_path)
            scene_path = argv[a];
        else
            code = vm_cli_usage("export-spice", "one scene file at a time (got %s and %s)",
                                scene_path, argv[a]);
    }
    if (code == VM_CLI_PARSED && (!scene_path || !out))
        code = vm_cli_usage("export-spice", "needs SCENE.ini and -o NET.cir (see --help)");
    if (code != VM_CLI_PARSED) {
        free(sets);
        return code;
    }
    vm_error err;
    vm_error_clear(&err);
    vm_scene *sc = NULL;
    vm_mesh *mesh = NULL;
    vm_design *design = NULL;
    vm_status st = vm_scene_load(scene_path, sets, n_set, &sc, &err);
    const int load_failed = st != VM_OK;
    if (st == VM_OK && sc->mechanics.fluid_field_file)
        st = vm_error_set(&err, VM_ERR_INVALID,
                          "%s: the scene prescribes its fluid field: it has no flow network",
                          scene_path);
    if (st == VM_OK)
        st = vm_mesh_create(sc->mesh.midline, sc->mesh.half_rows, &mesh, &err);
    if (st == VM_OK)
        st = vm_design_build(mesh, &sc->design, &design, &err);
    if (st == VM_OK)
        st = vm_spice_write_file(out, mesh, design->resistance, &sc->flow.params, sc->flow.t_end,
                                 sc->flow.params.output_every, &err);
    vm_design_destroy(design);
    vm_mesh_destroy(mesh);
    vm_scene_destroy(sc);
    free(sets);
    return st == VM_OK ? VM_EXIT_OK : load_failed ? vm_cli_fail_input(&err) : vm_cli_fail(&err);
}
