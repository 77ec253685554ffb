/* The flow benchmark as a meson benchmark: the same body as `veinmorph bench flow`. */
#include "veinmorph/status.h"

int vm_cli_bench_flow(int argc, char **argv);

int main(int argc, char **argv)
{
    vm_init();
    return vm_cli_bench_flow(argc, argv);
}
