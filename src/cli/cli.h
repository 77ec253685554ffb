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
