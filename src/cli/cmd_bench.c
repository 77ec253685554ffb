/* veinmorph bench: the error-versus-run-time tables of each solver stage. */
#include <stdio.h>
#include <string.h>

#include "cli/cli.h"

static const char bench_help[] =
    "usage: veinmorph bench flow|shape [options]\n"
    "\n"
    "  flow    every flow integrator over a range of dt: max |w - w_exact| over t = 0..100\n"
    "          and median wall time, for uniform and fork_c; mesh-size scaling\n"
    "  shape   every minimiser over a range of gtol: K-field and energy error against a\n"
    "          tightly converged reference, iterations, median wall time\n"
    "\n"
    "  veinmorph bench flow --help, veinmorph bench shape --help: their options.\n"
    "Figures vary with machine load: quote medians and ratios from one run.\n";

int vm_cli_bench(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0) {
        fputs(bench_help, argc < 2 ? stderr : stdout);
        return argc < 2 ? VM_EXIT_USAGE : VM_EXIT_OK;
    }
    if (strcmp(argv[1], "--version") == 0 || strcmp(argv[1], "-V") == 0)
        return vm_cli_version();
    /* The benchmarks parse options from argv[1], as the standalone bench programs' mains
     * do: the benchmark's name stands in for the program name. */
    if (strcmp(argv[1], "flow") == 0)
        return vm_cli_bench_flow(argc - 1, argv + 1);
    if (strcmp(argv[1], "shape") == 0)
        return vm_cli_bench_shape(argc - 1, argv + 1);
    return vm_cli_usage("bench", "unknown benchmark '%s' (allowed: flow, shape)", argv[1]);
}
