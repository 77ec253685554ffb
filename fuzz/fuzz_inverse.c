/* Fuzz target: inverse-design files and the target files they name. Parts (fuzz_common.h):
 * inverse.ini, scene.ini, target.csv, target.h5. A loaded file's forward scene is loaded,
 * and on a small mesh (<= 400 nodes) its target is read (preset, CSV or HDF5) with the
 * file's times and weights. Every failure must be one line with an error status. */
#include "fuzz_common.h"
#include "veinmorph/inverse.h"
#include "veinmorph/mesh.h"
#include "veinmorph/scene.h"

#include <math.h>

static void check_target(const vm_inverse_config *cfg, const vm_scene *sc)
{
    const long M = sc->mesh.midline, H = sc->mesh.half_rows;
    if ((2 * H + 1) * M - H * (H + 1) > 400)
        return;
    vm_error err;
    vm_error_clear(&err);
    vm_mesh *mesh = NULL;
    vm_status st = vm_mesh_create(sc->mesh.midline, sc->mesh.half_rows, &mesh, &err);
    if (st != VM_OK) {
        vm_fuzz_check_error("vm_mesh_create", st, &err);
        return;
    }
    const double *w = cfg->n_weights ? cfg->weights : NULL;
    vm_target *t = NULL;
    switch (cfg->source) {
    case VM_TARGET_PRESET:
        st = vm_target_from_preset(mesh, cfg->preset, cfg->amplitude, cfg->periods, cfg->n_times,
                                   cfg->times, w, &t, &err);
        break;
    case VM_TARGET_CSV:
        st = vm_target_read_csv(mesh, cfg->target_file, cfg->n_times, cfg->times, w, &t, &err);
        break;
    case VM_TARGET_FILE:
        st = vm_target_read_h5(mesh, cfg->target_file, cfg->dataset, cfg->n_times, cfg->times, w,
                               &t, &err);
        break;
    default:
        vm_fuzz_fail("unknown target source %d", (int)cfg->source);
    }
    if (st != VM_OK) {
        vm_fuzz_check_error("target", st, &err);
        if (t)
            vm_fuzz_fail("a failed target read left a target");
    }
    vm_target_destroy(t);
    vm_mesh_destroy(mesh);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    vm_init(); /* once; later calls return at once */
    vm_fuzz_part parts[VM_FUZZ_MAX_PARTS];
    const int n = vm_fuzz_split(data, size, parts);
    static const char *const names[] = {"inverse.ini", "scene.ini", "target.csv", "target.h5"};
    const char *path = NULL;
    for (int j = 0; j < 4; j++) {
        const char *p = vm_fuzz_write(j, names[j], j < n ? &parts[j] : NULL);
        if (j == 0)
            path = p;
    }
    vm_error err;
    vm_error_clear(&err);
    vm_inverse_config *cfg = NULL;
    vm_status st = vm_inverse_config_load(path, NULL, 0, &cfg, &err);
    if (st != VM_OK) {
        vm_fuzz_check_error("vm_inverse_config_load", st, &err);
        if (cfg)
            vm_fuzz_fail("a failed load left a config");
        return 0;
    }
    if (cfg->n_times < 1 || cfg->n_times > VM_TARGET_MAX_TIMES)
        vm_fuzz_fail("%d target times", cfg->n_times);
    for (int j = 0; j < cfg->n_times; j++)
        if (!isfinite(cfg->times[j]))
            vm_fuzz_fail("target time %d is %g", j, cfg->times[j]);
    vm_scene *sc = NULL;
    st = vm_scene_load(cfg->scene_file, (const char *const *)cfg->scene_overrides,
                       cfg->n_scene_overrides, &sc, &err);
    if (st != VM_OK)
        vm_fuzz_check_error("forward scene", st, &err);
    else
        check_target(cfg, sc);
    vm_scene_destroy(sc);
    vm_inverse_config_destroy(cfg);
    return 0;
}
