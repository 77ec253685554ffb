/* A program outside the project that uses the installed library through its public headers
 * and pkg-config only (tests/test_install.sh builds it against a temporary install):
 * a 9 x 4 mesh, a fork design (spine, major rows 0 and +-2), the flow with the library's
 * default parameters advanced through t = 0, 1, .., 5 as `veinmorph run` does, then
 * the relative fluid w at the source node, printed to 17 digits. */
#include <stdio.h>

#include <veinmorph/design.h>
#include <veinmorph/flow.h>
#include <veinmorph/mesh.h>
#include <veinmorph/status.h>
#include <veinmorph/version.h>

int main(void)
{
    vm_init();
    vm_error err;
    vm_error_clear(&err);
    vm_mesh *mesh = NULL;
    vm_design *design = NULL;
    vm_flow *flow = NULL;
    vm_design_params dp;
    vm_design_params_default(&dp);
    dp.family = VM_FAMILY_FORK;
    dp.spine = 1;
    dp.n_rows = 2;
    dp.rows[0] = 0;
    dp.rows[1] = 2;
    const vm_flow_params fp = vm_flow_params_default();
    vm_status st = vm_mesh_create(9, 4, &mesh, &err);
    if (st == VM_OK)
        st = vm_design_build(mesh, &dp, &design, &err);
    if (st == VM_OK)
        st = vm_flow_create(mesh, design->resistance, &fp, &flow, &err);
    for (int j = 0; j <= 5 && st == VM_OK; j++)
        st = vm_flow_advance(flow, j * 1.0, &err);
    if (st == VM_OK) {
        printf("veinmorph %s (headers %s)\n", vm_version(), VM_VERSION_STRING);
        printf("w_source(t = 5) = %.17g\n", vm_flow_relative_fluid(flow)[mesh->source]);
    } else {
        fprintf(stderr, "consumer: %s\n", err.message[0] ? err.message : vm_strerror(st));
    }
    vm_flow_destroy(flow);
    vm_design_destroy(design);
    vm_mesh_destroy(mesh);
    return st == VM_OK ? 0 : 1;
}
