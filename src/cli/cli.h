/* Shared pieces of the command-line face: each subcommand is a function taking the
 * arguments after its name, returning the process exit code. */
#ifndef VM_CLI_H
#define VM_CLI_H

#include <signal.h>
#include <stdio.h>

#include "veinmorph/status.h"

/* Exit codes: 0 success, 1 the run failed, 2 bad usage or input (a missing or unreadable
 * input file too), 128 + N stopped by signal N (130 SIGINT, 143 SIGTERM; the file is valid
 * and marked incomplete). */
enum { VM_EXIT_OK = 0, VM_EXIT_FAILED = 1, VM_EXIT_USAGE = 2 };

/* Prints "veinmorph: MESSAGE" (one line) to stderr and returns the exit code that fits
 * the status: VM_EXIT_USAGE for bad input, 128 + the signal for a run stopped by
 * vm_cli_stop_on_signals' handler (VM_ERR_INTERRUPTED), VM_EXIT_FAILED otherwise. */
int vm_cli_fail(const vm_error *err);

/* As vm_cli_fail for the error of loading an input file (scene, sweep, inverse-design,
 * result file): every failure but running out of memory is bad input, VM_EXIT_USAGE, a
 * missing or unreadable file included. */
int vm_cli_fail_input(const vm_error *err);

/* Prints "veinmorph CMD: message" for a usage problem and returns VM_EXIT_USAGE. */
int vm_cli_usage(const char *cmd, const char *fmt, ...) VM_PRINTF(2, 3);

/* Installs the SIGINT/SIGTERM handlers of the long-running commands and returns the flag
 * they set: the first signal asks for a clean stop (the run keeps what it finished), a
 * second one ends the process at once with the signal's default action. */
volatile sig_atomic_t *vm_cli_stop_on_signals(void);

/* The exit code of a run stopped on request: 128 + the signal that asked (130 for SIGINT,
 * 143 for SIGTERM), VM_EXIT_FAILED when no signal came. */
int vm_cli_stopped_exit(void);

/* Prints "veinmorph VERSION (git COMMIT)" (the commit when the build knew it) to stdout;
 * returns VM_EXIT_OK. For -V/--version of every command. */
int vm_cli_version(void);

/* getopt_long with the house's messages. Call vm_cli_getopt_begin before the first
 * vm_cli_next_option of a command; argv[0] is the command's name, options and operands
 * may mix, "--" ends the options. Returns getopt_long's value, -1 at the end (operands
 * from optind), or VM_CLI_BAD_OPTION after printing one usage line for an unknown option,
 * a missing value or a value given to a flag. shortopts must start with ':'. */
struct option;
void vm_cli_getopt_begin(void);
int vm_cli_next_option(const char *cmd, int argc, char **argv, const char *shortopts,
                       const struct option *longopts);
enum { VM_CLI_BAD_OPTION = -2 };

/* Checks that `text`, the value of option `opt`, is a whole number in [lo, hi] and stores
 * it; returns VM_CLI_PARSED or, after one usage line, VM_EXIT_USAGE. */
int vm_cli_int(const char *cmd, const char *opt, const char *text, long lo, long hi, int *out);

/* The progress lines' clock: "ELAPSED, ~LEFT left" where LEFT extrapolates the rate so far
 * (elapsed / done, in any unit of work) to `total`; just "ELAPSED" before the first unit
 * or after the last. With limit > 0 (a time budget in seconds) LEFT is at most what the
 * budget leaves ("at most ... left"). */
void vm_cli_eta(char *buf, size_t size, double elapsed, double done, double total, double limit);

/* Refuses "-" (standard output: the commands write HDF5 or other files by name) and the
 * empty name as the value of output option `opt`; VM_CLI_PARSED or VM_EXIT_USAGE. */
int vm_cli_output_name(const char *cmd, const char *opt, const char *name);

/* The options shared by run, sweep and design: one input file, -o/--output FILE
 * (-oFILE, --output=FILE), --set SECTION.KEY=VALUE (repeatable, also --set=...),
 * -q/--quiet, -h/--help, -V/--version, and where `allow` says so -j/--threads N
 * (1 .. 1024) and --resume. */
typedef struct vm_cli_options {
    const char *input;   /* the one positional argument */
    const char *output;  /* NULL when not given */
    const char **sets;   /* n_sets override strings (pointers into argv) */
    int n_sets;
    int threads;         /* 1 unless given */
    int quiet, resume, help, version;
} vm_cli_options;
enum { VM_CLI_THREADS = 1u, VM_CLI_RESUME = 2u };
/* Returned by vm_cli_parse when the arguments are good (or --help or --version was asked
 * for: o->help, o->version). */
enum { VM_CLI_PARSED = -1 };

/* Parses argv (argv[0] the command's name) into o. Returns VM_CLI_PARSED, or an exit code after printing one usage line
 * ("veinmorph CMD: ..."; `what` names the input, e.g. "scene file"). Always release o with
 * vm_cli_options_free. */
int vm_cli_parse(const char *cmd, const char *what, unsigned allow, int argc, char **argv,
                 vm_cli_options *o);
void vm_cli_options_free(vm_cli_options *o);

/* "veinmorph COMMAND ARG ..." with each argument quoted for a POSIX shell where it needs
 * it, so the string can be pasted back: the command_line attribute of result files. main
 * remembers its argv (argv[1] on) before a command's getopt_long reorders it;
 * vm_cli_command_line returns a malloc'd copy (the caller frees it), NULL when out of
 * memory. */
void vm_cli_remember_command_line(int argc, char **argv);
char *vm_cli_command_line(void);

int vm_cli_info(int argc, char **argv);

/* Writes OUT.xmf (or OUT_CASE.xmf for a sweep case) beside a result file so ParaView opens
 * it; a failure is a warning on stderr (the result itself stands). */
int vm_cli_xdmf_beside(const char *h5, const char *case_name);
int vm_cli_run(int argc, char **argv);
int vm_cli_sweep(int argc, char **argv);

/* MPI (src/cli/mpi.c, built with -Dmpi; VM_HAVE_MPI). vm_cli_mpi_start initialises
 * MPI when mpirun started the process (1), leaves it alone otherwise (0), or fails (-1);
 * vm_cli_mpi_end finalises it (or ends the job when rank 0 left workers waiting) and
 * returns `code`. vm_cli_mpi_size is the world's size under mpirun, 0 otherwise. */
int vm_cli_mpi_start(int *argc, char ***argv);
int vm_cli_mpi_end(int code);
int vm_cli_mpi_size(void);
int vm_cli_mpi_rank(void);
/* The sweep over the ranks: on rank 0 what vm_sweep_run (o->resume: vm_sweep_resume) returns,
 * the cases spread over every rank's o->threads threads; on a worker VM_OK once rank 0 has
 * no case left, or why it could not go on. */
struct vm_sweep;
struct vm_sweep_hooks;
vm_status vm_cli_mpi_sweep(const struct vm_sweep *sw, const vm_cli_options *o, const char *out,
                           const struct vm_sweep_hooks *hooks, vm_error *err);
/* The inverse design over the ranks: on rank 0 what vm_inverse_run returns (no resume), the
 * search's starts spread over every rank's `threads` threads, the trial log and the result
 * written by rank 0; on a worker VM_OK (or VM_WARN_STOPPED) once rank 0 has no start left. */
struct vm_inverse_config;
struct vm_inverse_hooks;
struct vm_inverse_summary;
vm_status vm_cli_mpi_design(const struct vm_inverse_config *cfg, const char *out, int threads,
                            const struct vm_inverse_hooks *hooks,
                            struct vm_inverse_summary *sum, vm_error *err);
int vm_cli_export_spice(int argc, char **argv);
int vm_cli_bench(int argc, char **argv);
int vm_cli_bench_flow(int argc, char **argv);
int vm_cli_bench_shape(int argc, char **argv);
int vm_cli_design(int argc, char **argv);
int vm_cli_xdmf(int argc, char **argv);

#endif
