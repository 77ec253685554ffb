/* veinmorph: the command-line face. Dispatches subcommands and turns status codes into
 * one clear line on stderr with a non-zero exit. */
#include <hdf5.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>


#include "cli/cli.h"
#include "io/h5.h"

static const char main_help[] =
    "usage: veinmorph COMMAND [ARGS...]\n"
    "\n"
    "Simulates a thin sheet fed by a vein network: an RC flow network fills capacitors,\n"
    "spring rest lengths grow with the stored fluid, and at each output time the sheet\n"
    "takes its least-energy shape. Measures Gaussian curvature and its regression on\n"
    "the relative fluid content.\n"
    "\n"
    "commands:\n"
    "  run SCENE.ini [-o OUT.h5] [--set S.K=V ...] [--quiet]   run one scene\n"
    "  sweep SWEEP.ini [-o OUT.h5] [-j N] [--set S.K=V ...]     many scenes in parallel\n"
    "  info OUT.h5 [--json]                                   describe a result file\n"
    "  design INVERSE.ini [-o OUT.h5] [-j N] [--resume]       inverse design of the layout\n"
    "  xdmf OUT.h5 [-o VIEW.xmf] [--case NAME]                index it for ParaView/VisIt\n"
    "  export-spice SCENE.ini -o NET.cir                      the flow network as SPICE\n"
    "  bench flow|shape [options]                             error-versus-time tables\n"
    "\n"
    "  veinmorph COMMAND --help   options of one command\n"
    "  veinmorph -V, --version    the program version (also after any command)\n"
    "\n"
    "Options take the usual forms: -o OUT.h5, -oOUT.h5, --output OUT.h5, --output=OUT.h5;\n"
    "-- ends the options.\n"
    "\n"
    "Exit status: 0 success, 1 the run failed, 2 bad usage or input (a missing input\n"
    "file too), 130 or 143 stopped by SIGINT or SIGTERM (the file is kept, incomplete).\n";

static void print_error(const vm_error *err)
{
    fprintf(stderr, "veinmorph: %s\n",
            err && err->message[0] ? err->message : vm_strerror(err ? err->status : VM_ERR_INTERNAL));
}

int vm_cli_fail(const vm_error *err)
{
    print_error(err);
    if (!err)
        return VM_EXIT_FAILED;
    switch (err->status) {
    case VM_ERR_INVALID:
    case VM_ERR_PARSE:
    case VM_ERR_UNSTABLE:
        return VM_EXIT_USAGE;
    case VM_ERR_INTERRUPTED:
        return vm_cli_stopped_exit();
    default:
        return VM_EXIT_FAILED;
    }
}

int vm_cli_fail_input(const vm_error *err)
{
    print_error(err);
    return err && (err->status == VM_ERR_NOMEM || err->status == VM_ERR_INTERNAL)
               ? VM_EXIT_FAILED
               : VM_EXIT_USAGE;
}

/* The process's one stop flag, holding the signal that set it: signal handlers can reach
 * nothing else. */
static volatile sig_atomic_t stop_requested;

static void on_stop_signal(int sig)
{
    if (stop_requested) {
        signal(sig, SIG_DFL);
        raise(sig);
        return;
    }
    stop_requested = sig;
}

int vm_cli_stopped_exit(void)
{
    return stop_requested ? 128 + (int)stop_requested : VM_EXIT_FAILED;
}

volatile sig_atomic_t *vm_cli_stop_on_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_stop_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    return &stop_requested;
}

typedef struct command {
    const char *name;
    int (*run)(int argc, char **argv);
} command;

static const command commands[] = {
    {"run", vm_cli_run},
    {"sweep", vm_cli_sweep},
    {"info", vm_cli_info},
    {"export-spice", vm_cli_export_spice},
    {"bench", vm_cli_bench},
    {"design", vm_cli_design},
    {"xdmf", vm_cli_xdmf},
};


int main(int argc, char **argv)
{
    /* HDF5 1.10.8 segfaults in its exit-time cleanup (H5F__close_cb) when an H5Fclose has
     * failed, as it does when the disk fills up mid-run: the run had already reported the
     * error, then the process crashed. Every file is closed explicitly, so the cleanup has
     * nothing to do; this must precede any other HDF5 call. */
    H5dont_atexit();
    /* The process-wide settings the library leaves to its caller (veinmorph/status.h), and
     * HDF5's error printing off for good: every failure becomes one vm_error line. */
    vm_init();
    vm_h5_quiet();
    if (argc < 2) {
        fputs(main_help, stderr);
        return VM_EXIT_USAGE;
    }
    if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 ||
        strcmp(argv[1], "help") == 0) {
        fputs(main_help, stdout);
        return VM_EXIT_OK;
    }
    if (strcmp(argv[1], "--version") == 0 || strcmp(argv[1], "-V") == 0) {
        return vm_cli_version();
    }
    vm_cli_remember_command_line(argc - 1, argv + 1);
#ifdef VM_HAVE_MPI
    /* Under mpirun: MPI for the commands that spread over ranks (sweep, design); every other
     * command refuses more than one rank rather than run N times into one file. */
    const int mpi = vm_cli_mpi_start(&argc, &argv);
    if (mpi < 0)
        return vm_cli_mpi_end(VM_EXIT_FAILED);
    if (mpi > 0 && vm_cli_mpi_size() > 1 && strcmp(argv[1], "sweep") != 0 &&
        strcmp(argv[1], "design") != 0) {
        if (vm_cli_mpi_rank() == 0)
            fprintf(stderr, "veinmorph %s: runs on one rank only (mpirun -n 1, or no mpirun); "
                    "'sweep' and 'design' spread over ranks\n", argv[1]);
        return vm_cli_mpi_end(VM_EXIT_USAGE);
    }
#endif
    /* Each command parses its argv as a program would, argv[0] being its name. */
    for (size_t c = 0; c < sizeof commands / sizeof commands[0]; c++)
        if (strcmp(argv[1], commands[c].name) == 0) {
            const int code = commands[c].run(argc - 1, argv + 1);
#ifdef VM_HAVE_MPI
            return vm_cli_mpi_end(code);
#else
            return code;
#endif
        }
    fprintf(stderr, "veinmorph: unknown command '%s' (try 'veinmorph --help')\n", argv[1]);
#ifdef VM_HAVE_MPI
    return vm_cli_mpi_end(VM_EXIT_USAGE);
#else
    return VM_EXIT_USAGE;
#endif
}
