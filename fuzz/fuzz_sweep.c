/* Fuzz target: sweep files. Parts (fuzz_common.h): sweep.ini, a.ini, b.ini (scenes the
 * sweep may name). A loaded sweep must have distinct non-empty case names; its first cases
 * are loaded as scenes. Every failure must be one line with an error code. */
#include "fuzz_common.h"
#include "veinmorph/scene.h"

#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    vm_init(); /* once; later calls return at once */
    vm_fuzz_part parts[VM_FUZZ_MAX_PARTS];
    const int n = vm_fuzz_split(data, size, parts);
    static const char *const names[] = {"sweep.ini", "a.ini", "b.ini"};
    const char *sweep_path = NULL;
    for (int j = 0; j < 3; j++) {
        const char *p = vm_fuzz_write(j, names[j], j < n ? &parts[j] : NULL);
        if (j == 0)
            sweep_path = p;
    }
    vm_error err;
    vm_error_clear(&err);
    vm_sweep *sw = NULL;
    vm_status st = vm_sweep_load(sweep_path, &sw, &err);
    if (st != VM_OK) {
        vm_fuzz_check_error("vm_sweep_load", st, &err);
        if (sw)
            vm_fuzz_fail("vm_sweep_load failed but left a sweep");
        return 0;
    }
    if (sw->n_cases < 1)
        vm_fuzz_fail("a sweep of %d cases", sw->n_cases);
    for (int c = 0; c < sw->n_cases; c++) {
        if (!sw->cases[c].name || !sw->cases[c].name[0] || !sw->cases[c].scene_path)
            vm_fuzz_fail("case %d has no name or scene", c);
        if (c < 64)
            for (int d = 0; d < c; d++)
                if (strcmp(sw->cases[c].name, sw->cases[d].name) == 0)
                    vm_fuzz_fail("cases %d and %d are both named %s", d, c, sw->cases[c].name);
    }
    const char *set[] = {"flow.t_end=10"};
    for (int c = 0; c < sw->n_cases && c < 4; c++) {
        vm_scene *s = NULL;
        vm_error_clear(&err);
        st = vm_sweep_case_load(sw, c, set, c & 1, &s, &err);
        if (st != VM_OK)
            vm_fuzz_check_error("vm_sweep_case_load", st, &err);
        vm_scene_destroy(s);
    }
    vm_sweep_destroy(sw);
    return 0;
}
