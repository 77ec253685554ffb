/* Benchmark program for the shape solvers: runs `veinmorph bench shape` with the same
 * arguments, so meson's `benchmark('shape', ...)` and the CLI print the same figures. */
#include "veinmorph/status.h"

int vm_cli_bench_shape(int argc, char **argv);

int main(int argc, char **argv)
{
    vm_init();
    return vm_cli_bench_shape(argc, argv);
}
