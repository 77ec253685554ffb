/* veinmorph sweep: many scenes in parallel into one file, a progress line per case. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli.h"
#include "veinmorph/sweep.h"

static const char sweep_help[] =
    "usage: veinmorph sweep SWEEP.ini [-o OUT.h5] [-j THREADS] [--set S.K=V ...] [--quiet]\n"
    "                       [--resume]\n"
    "\n"
    "Runs every case of a sweep file in parallel and writes one HDF5 file: a group per\n"
    "case, laid out like a 'veinmorph run' result, and /summary with one row per case\n"
    "(name, tau, peak r and its time, slope and intercept there, max |K|, max out-of-\n"
    "plane extent, converged fraction, wall time). Results do not depend on -j.\n"
    "\n"
    "A sweep file names scenes, or a base scene with lists of values (all combinations):\n"
    "  [sweep]                         [sweep]\n"
    "  scenes = fork_a.ini fork_b.ini  base = fork_c.ini\n"
    "                                  [vary]\n"
    "                                  design.ratio = 10 100 1000\n"
    "                                  mechanics.seed = 1 2\n"
    "Paths are relative to the sweep file. experiments/paper.ini is the paper's sweep.\n"
    "\n"
    "  -o, --output OUT.h5   result file (default: SWEEP.h5 beside the working directory)\n"
    "  -j, --threads N       cases run at once (default 1)\n"
    "  --set S.K=VALUE       override a scene key in every case (repeatable)\n"
    "  --resume              continue the sweep in OUT.h5 (same sweep file and --set):\n"
    "                        finished cases are kept, the others run again from their\n"
    "                        start; a missing OUT.h5 starts the sweep\n"
    "  -q, --quiet           no progress lines\n"
    "  -h, --help            this text\n"
    "  -V, --version         the program version\n"
    "\n"
    "Ctrl-C lets running cases stop after their current output time and keeps them\n"
    "(the file is marked incomplete); a second Ctrl-C ends at once. Every finished case\n"
    "is on disk as it finishes, so --resume loses none of them, even after kill -9.\n"
    "Exit status: 0 success, 1 a case failed, 2 bad usage or input (a missing file too),\n"
    "130 (SIGINT) or 143 (SIGTERM) stopped.\n";

typedef struct sweep_view {
    int quiet;
    unsigned char *has_output; /* per case: it wrote output times (so an XDMF index fits) */
    int n_kept;                /* cases kept from an earlier run (--resume) */
} sweep_view;

static void print_case(void *user, const vm_sweep_progress *p)
{
    sweep_view *v = user;
    if (v->has_output && p->summary)
        v->has_output[p->index] = p->summary->n_outputs > 0;
    if (p->resumed)
        v->n_kept++;
    if (v->quiet)
        return;
    const vm_run_summary *s = p->summary;
    if (p->resumed) {
        fprintf(stderr, "[%d/%d] %-14s kept: finished before (tau %.4g, %.1f s then)\n", p->done,
                p->n_cases, p->name, s->tau, s->wall_total);
        return;
    }
    /* The time left extrapolates the cases run so far in this invocation. */
    char clock[96];
    vm_cli_eta(clock, sizeof clock, p->elapsed, p->done - v->n_kept, p->n_cases - v->n_kept, 0);
    if (p->status == VM_OK) {
        fprintf(stderr,
                "[%d/%d] %-14s tau %-8.4g peak r %-7.3f at t = %-5g %d/%d converged  %.1f s  "
                "(sweep %s)\n",
                p->done, p->n_cases, p->name, s->tau, s->peak_r, s->peak_r_time, s->n_converged,
                s->n_shapes, s->wall_total, clock);
        if (s->n_self_intersecting > 0)
            fprintf(stderr, "        %-14s SELF-INTERSECTING at %d output times (t = %g..%g): not "
                    "a physical shape\n", p->name, s->n_self_intersecting,
                    s->self_intersection_t_first, s->self_intersection_t_last);
        if (s->n_unstable > 0)
            fprintf(stderr, "        %-14s UNSTABLE at %d output times (t = %g..%g): saddles, "
                    "not states a real sheet keeps\n", p->name, s->n_unstable,
                    s->unstable_t_first, s->unstable_t_last);
    } else
        fprintf(stderr, "[%d/%d] %-14s FAILED: %s  (sweep %s)\n", p->done, p->n_cases, p->name,
                p->message, clock);
}

/* SWEEP.ini -> SWEEP.h5 in the working directory. */
static char *default_output(const char *path)
{
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    const size_t len = strcspn(base, ".");
    char *out = malloc(len + 4);
    if (out)
        snprintf(out, len + 4, "%.*s.h5", (int)len, base);
    return out;
}

int vm_cli_sweep(int argc, char **argv)
{
    char *out_default = NULL;
    vm_sweep *sw = NULL;
    vm_cli_options o;
    int code = vm_cli_parse("sweep", "sweep file", VM_CLI_THREADS | VM_CLI_RESUME, argc, argv, &o);
    if (code != VM_CLI_PARSED)
        goto done;
    code = VM_EXIT_OK;
    if (o.help) {
        fputs(sweep_help, stdout);
        goto done;
    }
    if (o.version) {
        code = vm_cli_version();
        goto done;
    }
    const char *path = o.input, *out = o.output;
    const int quiet = o.quiet, threads = o.threads;
    vm_error err;
    vm_error_clear(&err);
    if (vm_sweep_load(path, &sw, &err) != VM_OK) {
        code = vm_cli_fail_input(&err);
        goto done;
    }
    if (!out)
        out = out_default = default_output(path);
    volatile sig_atomic_t *stop_requested = vm_cli_stop_on_signals();
#ifdef VM_HAVE_MPI
    /* Under mpirun: rank 0 writes the file and prints; the other ranks compute. */
    const int ranks = vm_cli_mpi_size(), worker = ranks > 0 && vm_cli_mpi_rank() != 0;
    if (worker) {
        const vm_sweep_hooks hooks = {.stop = stop_requested};
        if (vm_cli_mpi_sweep(sw, &o, out, &hooks, &err) != VM_OK)
            code = vm_cli_fail(&err);
        goto done;
    }
    if (ranks > 0 && !quiet)
        fprintf(stderr, "sweep %s: %d cases on %d rank%s x %d thread%s -> %s\n", path,
                sw->n_cases, ranks, ranks > 1 ? "s" : "", threads, threads > 1 ? "s" : "", out);
    else
#endif
    if (!quiet)
        fprintf(stderr, "sweep %s: %d cases on %d thread%s -> %s\n", path, sw->n_cases, threads,
                threads > 1 ? "s" : "", out);
    /* Index only the cases that wrote output times: an interrupted sweep gave one warning
     * line per case that never started. */
    sweep_view view = {.quiet = quiet, .has_output = calloc((size_t)sw->n_cases, 1)};
    char *command_line = vm_cli_command_line();
    if (!command_line) {
        free(view.has_output);
        vm_error_set(&err, VM_ERR_NOMEM, "out of memory");
        code = vm_cli_fail(&err);
        goto done;
    }
    const vm_sweep_hooks hooks = {.case_done = print_case,
                                  .user = &view,
                                  .stop = stop_requested,
                                  .command_line = command_line};
    vm_status st;
#ifdef VM_HAVE_MPI
    if (ranks > 0)
        st = vm_cli_mpi_sweep(sw, &o, out, &hooks, &err);
    else
#endif
        st = (o.resume ? vm_sweep_resume : vm_sweep_run)(sw, o.sets, o.n_sets, out, threads,
                                                         &hooks, &err);
    free(command_line);
    if (st == VM_OK || access(out, F_OK) == 0)
        for (int c = 0; c < sw->n_cases; c++)
            if (!view.has_output || view.has_output[c])
                vm_cli_xdmf_beside(out, sw->cases[c].name);
    free(view.has_output);
    if (st != VM_OK) {
        code = vm_cli_fail(&err);
        if (*stop_requested) /* stopped on request, whichever case reported first */
            code = vm_cli_stopped_exit();
    } else if (!quiet)
        fprintf(stderr, "wrote %s and an .xmf per case\n", out);
done:
    vm_sweep_destroy(sw);
    free(out_default);
    vm_cli_options_free(&o);
    return code;
}
