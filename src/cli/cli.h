/* Shared pieces of the command-line face: each subcommand is a function taking the
 * arguments after its name, returning the process exit code. */
#ifndef VM_CLI_H
#define VM_CLI_H

#include <signal.h>
#include <stdio.h>

#include "veinmorph/status.h"

/* Exit codes: 0 success, 1 the run failed, 2 bad usage or input. */
enum { VM_EXIT_OK = 0, VM_EXIT_FAILED = 1, VM_EXIT_USAGE = 2 };

/* Prints "veinmorph: MESSAGE" (one line) to stderr and returns the exit code that fits
 * the status: VM_EXIT_USAGE for bad input, VM_EXIT_FAILED otherwise. */
int vm_cli_fail(const vm_error *err);

/* Prints "veinmorph CMD: message" for a usage problem and returns VM_EXIT_USAGE. */
int vm_cli_usage(const char *cmd, const char *fmt, ...) VM_PRINTF(2, 3);

/* Installs the SIGINT/SIGTERM handlers of the long-running commands and returns the flag
 * they set: the first signal asks for a clean stop (the run keeps what it finished), a
 * second one ends the process at once with the signal's default action. */
volatile sig_atomic_t *vm_cli_stop_on_signals(void);

/* The options shared by run, sweep and design: one input file, -o/--output FILE,
 * --set SECTION.KEY=VALUE (repeatable, also --set=...), -q/--quiet, -h/--help, and where
 * `allow` says so -j/--threads N (1 .. 1024) and --resume. */
typedef struct vm_cli_options {
    const char *input;   /* the one positional argument */
    const char *output;  /* NULL when not given */
    const char **sets;   /* n_sets override strings (pointers into argv) */
    int n_sets;
    int threads;         /* 1 unless given */
    int quiet, resume, help;
} vm_cli_options;
enum { VM_CLI_THREADS = 1u, VM_CLI_RESUME = 2u };
/* Returned by vm_cli_parse when the arguments are good (or --help was asked for). */
enum { VM_CLI_PARSED = -1 };

/* Parses argv into o. Returns VM_CLI_PARSED, or an exit code after printing one usage line
 * ("veinmorph CMD: ..."; `what` names the input, e.g. "scene file"). Always release o with
 * vm_cli_options_free. */
int vm_cli_parse(const char *cmd, const char *what, unsigned allow, int argc, char **argv,
                 vm_cli_options *o);
void vm_cli_options_free(vm_cli_options *o);

/* "veinmorph COMMAND ARG ..." with each argument quoted for a POSIX shell where it needs
 * it, so the string can be pasted back: the command_line attribute of result files.
 * Returns a malloc'd string (the caller frees it), NULL when out of memory. */
char *vm_cli_command_line(const char *command, int argc, char **argv);

int vm_cli_info(int argc, char **argv);

/* Writes OUT.xmf (or OUT_CASE.xmf for a sweep case) beside a result file so ParaView opens
 * it; a failure is a warning on stderr (the result itself stands). */
int vm_cli_xdmf_beside(const char *h5, const char *case_name);
int vm_cli_run(int argc, char **argv);
int vm_cli_sweep(int argc, char **argv);
int vm_cli_export_spice(int argc, char **argv);
int vm_cli_bench(int argc, char **argv);
int vm_cli_bench_flow(int argc, char **argv);
int vm_cli_bench_shape(int argc, char **argv);
int vm_cli_design(int argc, char **argv);
int vm_cli_xdmf(int argc, char **argv);

#endif
