/* veinmorph run: one scene to one result file, with progress on stderr and a clean stop on
 * SIGINT/SIGTERM (a second signal ends the process at once). */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli.h"
#include "veinmorph/run.h"
#include "veinmorph/scene.h"

static const char run_help[] =
    "usage: veinmorph run SCENE.ini [-o OUT.h5] [--set SECTION.KEY=VALUE ...] [--quiet]\n"
    "\n"
    "Runs one scene: the flow network to t_end, and at every output time (unless\n"
    "[mechanics] enabled = false) the sheet's least-energy shape, its Gaussian\n"
    "curvature and the regression of curvature on relative fluid content.\n"
    "\n"
    "  -o, --output OUT.h5   result file (default: the scene's [output] file)\n"
    "  --set S.K=VALUE       override scene key K of section S (repeatable),\n"
    "                        e.g. --set flow.t_end=50 --set design.ratio=100\n"
    "  -q, --quiet           no progress lines\n"
    "  -h, --help            this text and every scene key\n"
    "  -V, --version         the program version\n"
    "\n"
    "The result file holds /mesh, /design, /flow, /shape and /regression (see the\n"
    "README); its root attribute 'complete' is 1 only when the run finished. Ctrl-C\n"
    "stops after the current output time and keeps what was computed (complete = 0);\n"
    "a second Ctrl-C ends at once.\n"
    "\n"
    "Exit status: 0 success, 1 the run failed, 2 bad usage or input (a missing or\n"
    "unreadable scene, design or field file too), 130 stopped by SIGINT, 143 by SIGTERM.\n"
    "\n"
    "Scene keys:\n";

typedef struct progress_state {
    int quiet, tty;
    double last_print;
} progress_state;

static void print_progress(void *user, const vm_run_progress *p)
{
    progress_state *ps = user;
    if (ps->quiet)
        return;
    const int last = p->index + 1 == p->n_outputs;
    /* A terminal gets a line redrawn in place; a log gets a line every few seconds. */
    if (!ps->tty && !last && p->elapsed - ps->last_print < 5.0 && p->index != 0)
        return;
    ps->last_print = p->elapsed;
    fprintf(stderr, "%st = %-8g [%d/%d] mean w %.4f", ps->tty ? "\r" : "", p->t, p->index + 1,
            p->n_outputs, p->mean_w);
    if (p->shape_done)
        fprintf(stderr, "  shape: %d it%s", p->iterations,
                p->converged ? "" : " NOT CONVERGED");
    char clock[96];
    vm_cli_eta(clock, sizeof clock, p->elapsed, p->index + 1, p->n_outputs, 0);
    if (p->shape_done && p->self_intersections > 0)
        fprintf(stderr, "  SELF-INTERSECTING (%d crossings)", p->self_intersections);
    if (p->shape_done && p->stable == 0) {
        if (isnan(p->lowest_eigenvalue))
            fprintf(stderr, "  UNSTABLE");
        else
            fprintf(stderr, "  UNSTABLE (lowest eigenvalue %.3g)", p->lowest_eigenvalue);
    }
    fprintf(stderr, "  %s%s", clock, ps->tty && !last ? "   " : "\n");
}

int vm_cli_run(int argc, char **argv)
{
    vm_cli_options o;
    int code = vm_cli_parse("run", "scene file", 0, argc, argv, &o);
    if (code != VM_CLI_PARSED)
        goto done;
    code = VM_EXIT_OK;
    if (o.help) {
        fputs(run_help, stdout);
        vm_scene_print_keys(stdout);
        goto done;
    }
    if (o.version) {
        code = vm_cli_version();
        goto done;
    }
    const char *scene_path = o.input, *out = o.output;
    const int quiet = o.quiet;

    vm_error err;
    vm_error_clear(&err);
    vm_scene *scene = NULL;
    if (vm_scene_load(scene_path, o.sets, o.n_sets, &scene, &err) != VM_OK) {
        code = vm_cli_fail_input(&err);
        goto done;
    }
    if (!out)
        out = scene->output.file;
    if (!out) {
        vm_scene_destroy(scene);
        code = vm_cli_usage("run", "no output file: give -o OUT.h5 or [output] file in %s",
                            scene_path);
        goto done;
    }
    volatile sig_atomic_t *stop_requested = vm_cli_stop_on_signals();

    progress_state ps = {.quiet = quiet, .tty = isatty(STDERR_FILENO)};
    char *command_line = vm_cli_command_line();
    if (!command_line) {
        vm_scene_destroy(scene);
        vm_error_set(&err, VM_ERR_NOMEM, "out of memory");
        code = vm_cli_fail(&err);
        goto done;
    }
    vm_run_hooks hooks = {.progress = print_progress,
                          .user = &ps,
                          .stop = stop_requested,
                          .command_line = command_line};
    vm_run_summary sum = {0};
    const vm_status st = vm_run(scene, out, &hooks, &sum, &err);
    free(command_line);
    /* An index for ParaView beside every file that holds output times, partial ones too. */
    if (sum.n_outputs > 0 && st != VM_ERR_IO) /* an I/O failure (disk full) left no file to index,
                                                  and its warning was a second stderr line */
        vm_cli_xdmf_beside(out, NULL);
    if (st != VM_OK) {
        code = vm_cli_fail(&err);
        if (code == VM_EXIT_USAGE && sum.n_outputs > 0)
            code = VM_EXIT_FAILED;
    } else if (!quiet) {
        fprintf(stderr, "wrote %s: %d output times", out, sum.n_outputs);
        if (sum.n_shapes)
            fprintf(stderr, ", %d/%d shapes converged", sum.n_converged, sum.n_shapes);
        if (sum.tau == sum.tau)
            fprintf(stderr, ", tau = %.4g", sum.tau);
        fprintf(stderr, " (%.2f s)\n", sum.wall_total);
    }
    /* Even with --quiet: this is about the result, not the progress. */
    if (sum.n_self_intersecting > 0)
        fprintf(stderr,
                "warning: the sheet intersects itself at %d output times (t = %g..%g): not a "
                "physical shape\n",
                sum.n_self_intersecting, sum.self_intersection_t_first,
                sum.self_intersection_t_last);
    if (sum.n_unstable > 0)
        fprintf(stderr,
                "warning: the shape is an unstable equilibrium (a saddle) at %d output times "
                "(t = %g..%g, /shape/stable = 0): not a state a real sheet keeps%s\n",
                sum.n_unstable, sum.unstable_t_first, sum.unstable_t_last,
                scene->mechanics.params.escape ? ""
                                               : "; mechanics.escape = true leaves saddles");
    vm_scene_destroy(scene);
done:
    vm_cli_options_free(&o);
    return code;
}
