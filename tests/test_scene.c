#include "veinmorph/scene.h"
#include "vmtest.h"
int main(void)
{
    vm_scene *s = NULL;
    vm_error err;
    CHECK(vm_scene_default(&s, &err) == VM_OK, "%s", err.message);
    vm_scene_destroy(s);
    return vm_test_summary("scene");
}
