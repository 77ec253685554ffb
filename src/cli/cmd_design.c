/* veinmorph design: the inverse design from an inverse-design file, with progress on stderr,
 * -j threads for the multistart, --resume from a trial log, and a clean stop on Ctrl-C that
 * keeps every trial and still writes the best layout found. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli.h"
#include "veinmorph/inverse.h"

static const char design_help[] =
    "usage: veinmorph design INVERSE.ini [-o OUT.h5] [-j THREADS] [--set S.K=V ...]\n"
    "                        [--quiet] [--resume]\n"
    "\n"
    "Searches the major-vein layout, at the conserved vein cost, so that the sheet's\n"
    "Gaussian curvature matches a target field at the target times. Every evaluation is\n"
    "logged to OUT.h5 (/trials) as it finishes; at the end OUT.h5 holds /target, /best and\n"
    "/forward (a run of the best layout), and OUT_best.ini (the layout as a design file)\n"
    "and OUT_best_scene.ini (veinmorph run OUT_best_scene.ini reproduces it) are written\n"
    "beside it.\n"
    "\n"
    "  -o, --output OUT.h5   output file (default: the file's [output] file)\n"
    "  -j, --threads N       starts run N at a time (default 1)\n"
    "  --set S.K=VALUE       override a key: sections target, search, bounds, output,\n"
    "                        scene of the inverse file; mesh, design, flow, mechanics,\n"
    "                        analysis of the forward scene (repeatable)\n"
    "  --resume              continue the search logged in OUT.h5 (same file and keys)\n"
    "  -q, --quiet           no progress lines\n"
    "  -h, --help            this text\n"
    "  -V, --version         the program version\n"
    "\n"
    "Inverse-design file sections: [scene] file; [target] source = preset|file|csv,\n"
    "preset = bowl|saddle|alternating, amplitude, periods, file, dataset, times, weights;\n"
    "[search] space = family|segments|edges, family = fork|leaf|loop, segments,\n"
    "connect = path|none, algorithm (GN_CRS2_LM, GN_ISRES, GN_DIRECT_L, LN_SBPLX,\n"
    "LN_BOBYQA, LN_COBYLA, ...; with space = edges also the gradient algorithms LD_MMA,\n"
    "LD_CCSAQ, LD_SLSQP, LD_LBFGS), max_evals (per start), max_time (s), max_cpu (CPU\n"
    "seconds of the process, all threads, start stages included, under mpirun every\n"
    "rank's: a budget the load of a shared machine does not change; it stops the search\n"
    "as max_time does), starts, seed,\n"
    "cache, xtol_rel, initial_step, warm_every, continuation (true: each evaluation\n"
    "starts from the last one's shapes), verify_every (continuation: one evaluation in N\n"
    "follows the full path), perturbation (edges: noise of starts after the first),\n"
    "start = uniform|scene|library (edges: begin at the scene's own design, or at the\n"
    "best on the full path of the layouts in the folder library = DIR, e.g. designs/, and\n"
    "the uniform network, as corners of the box; its trials have stage = 2), levels =\n"
    "continuous|two (edges: also a two-level layout at the design's ratio, by a\n"
    "penalised continuation, written as OUT_best_two_level.ini), restart (gradient\n"
    "algorithms: restart NLopt from the best verified point after a branch jump or a\n"
    "stall), move_limit (gradient algorithms: a trust region, +-this fraction of the\n"
    "box about each round's start; 0 = off), prestage = none|metric|scaled (edges:\n"
    "first prestage_evals LD_MMA evaluations of the rest metric's curvature, no shape\n"
    "solve; scaled fits the best scale; prestage_smooth diffusion steps smooth it; its\n"
    "best point starts the search; its trials have stage = 1 in /trials; prestage_from =\n"
    "start|uniform: it begins at the search's start or at the uniform network;\n"
    "prestage_mix = true: the odd starts begin at the search's own start instead);\n"
    "[bounds] PARAM = LO HI (edges: log_g = LO HI for every edge); [output] file, forward.\n"
    "The edges space has one parameter per mesh edge, the log of its conductance, with the\n"
    "vein cost held exactly; its best layout is written as per-edge resistances\n"
    "(OUT_best_resistance.txt, named by OUT_best.ini). See docs/inverse.md.\n"
    "\n"
    "Exit status: 0 success, 1 failed or stopped by max_time or max_cpu, 2 bad usage or\n"
    "input (a missing file too), 130 (SIGINT) or 143 (SIGTERM) stopped: the trials and\n"
    "the best layout so far are kept.\n";

typedef struct progress {
    int quiet, tty;
    double last, best;
    double total, max_time; /* evaluations at most (starts x max_evals), time budget (0: none) */
} progress;

static void on_trial(void *user, const vm_trial *t, long n_done)
{
    progress *p = user;
    /* As the search counts it: only a verified (full-path) evaluation can be the best. The
     * metric prestage's objective is another model's, shown but never the best. */
    if (t->stage == 0 && t->res->verified && t->res->objective < p->best)
        p->best = t->res->objective;
    if (p->quiet || (!p->tty && t->elapsed - p->last < 5.0 && t->stage == 0))
        return;
    if (t->stage != 0) {
        if (!p->tty)
            return; /* a log gets the stage's closing line (a stage message) only */
        if (t->stage == 2)
            fprintf(stderr, "\rlibrary layout %d: objective %.4g   ", t->eval,
                    t->res->objective);
        else
            fprintf(stderr, "\rprestage trial %d: metric objective %.4g   ", t->eval,
                    t->res->objective);
        return;
    }
    p->last = t->elapsed;
    /* The time left assumes every start uses all its evaluations: an upper estimate, as a
     * start may converge sooner. */
    char clock[96], extra[64] = "";
    vm_cli_eta(clock, sizeof clock, t->elapsed, (double)n_done, p->total, p->max_time);
    if (t->grad)
        snprintf(extra, sizeof extra, ", |grad| %.3g%s%s", t->res->grad_norm,
                 t->res->verified ? ", full path" : "",
                 t->res->branch_jump ? " (branch changed)" : "");
    fprintf(stderr, "%strial %ld/%.0f (start %d, eval %d): objective %.4g, best %.4g%s  %s%s",
            p->tty ? "\r" : "", n_done, p->total, t->start, t->eval, t->res->objective, p->best,
            extra, clock, p->tty ? "   " : "\n");
}

static void on_stage(void *user, const char *msg)
{
    progress *p = user;
    if (!p->quiet)
        fprintf(stderr, "%s%s\n", p->tty && p->last > 0 ? "\n" : "", msg);
}

int vm_cli_design(int argc, char **argv)
{
    vm_cli_options o;
    int code = vm_cli_parse("design", "inverse-design file", VM_CLI_THREADS | VM_CLI_RESUME,
                            argc, argv, &o);
    if (code != VM_CLI_PARSED)
        goto done;
    code = VM_EXIT_OK;
    if (o.help) {
        fputs(design_help, stdout);
        goto done;
    }
    if (o.version) {
        code = vm_cli_version();
        goto done;
    }
    const char *path = o.input, *out = o.output;
    const int quiet = o.quiet, threads = o.threads, resume = o.resume;
    vm_error err;
    vm_error_clear(&err);
    vm_inverse_config *cfg = NULL;
    if (vm_inverse_config_load(path, o.sets, o.n_sets, &cfg, &err) != VM_OK) {
        code = vm_cli_fail_input(&err);
        goto done;
    }
    if (!out)
        out = cfg->output_file;
    if (!out) {
        vm_inverse_config_destroy(cfg);
        code = vm_cli_usage("design", "no output file: give -o OUT.h5 or [output] file in %s",
                            path);
        goto done;
    }
    volatile sig_atomic_t *stop_requested = vm_cli_stop_on_signals();
#ifdef VM_HAVE_MPI
    /* Under mpirun: rank 0 writes and prints, the other ranks run starts. */
    const int ranks = vm_cli_mpi_size(), worker = ranks > 0 && vm_cli_mpi_rank() != 0;
    if (ranks > 1 && resume) {
        vm_inverse_config_destroy(cfg);
        code = worker ? VM_EXIT_USAGE
                      : vm_cli_usage("design", "--resume runs on one rank (no mpirun, or -n 1)");
        goto done;
    }
    if (worker) {
        const vm_inverse_hooks wh = {.stop = stop_requested};
        vm_inverse_summary wsum;
        const vm_status wst = vm_cli_mpi_design(cfg, out, threads, &wh, &wsum, &err);
        if (wst < 0)
            code = vm_cli_fail(&err);
        vm_inverse_config_destroy(cfg);
        goto done;
    }
#endif
    progress pr = {.quiet = quiet,
                   .tty = isatty(STDERR_FILENO),
                   .last = -1e300, /* a log gets the first trial's line at once */
                   .best = 1e300,
                   .total = (double)cfg->search.n_starts * cfg->search.max_evals,
                   .max_time = cfg->search.max_time};
    char *command_line = vm_cli_command_line();
    if (!command_line) {
        vm_inverse_config_destroy(cfg);
        vm_error_set(&err, VM_ERR_NOMEM, "out of memory");
        code = vm_cli_fail(&err);
        goto done;
    }
    vm_inverse_hooks hooks = {.trial = on_trial,
                              .stage = on_stage,
                              .user = &pr,
                              .stop = stop_requested,
                              .command_line = command_line};
    vm_inverse_summary sum;
    vm_status st;
#ifdef VM_HAVE_MPI
    if (ranks > 1)
        st = vm_cli_mpi_design(cfg, out, threads, &hooks, &sum, &err);
    else
#endif
        st = vm_inverse_run(cfg, out, threads, resume, &hooks, &sum, &err);
    free(command_line);
    if (st < 0) {
        code = vm_cli_fail(&err);
    } else {
        const vm_search_summary *s = &sum.search;
        if (!quiet) {
            fprintf(stderr,
                    "%s%s: best objective %.6g (start %d), %ld evaluations (%ld forward, %ld "
                    "cache hits, %ld replayed, %ld failed), %.1f s (CPU %.1f s), %.2f "
                    "evaluations/s\n",
                    pr.tty ? "\n" : "", st == VM_WARN_STOPPED ? "stopped" : "done",
                    s->best_objective, s->best_start, s->n_evals, s->n_forward,
                    s->n_cache_hits, s->n_replayed, s->n_failed, s->wall, sum.cpu,
                    s->evals_per_second);
            for (int j = 0; j < cfg->n_times; j++)
                fprintf(stderr,
                        "  t = %g: relative error %.4g (forward run %.4g), slope %.4g, "
                        "intercept %.4g, r %.4f\n",
                        cfg->times[j], s->best.error[j], sum.forward_error[j], s->best.slope[j],
                        s->best.intercept[j], s->best.r[j]);
            if (sum.two_level_design_file[0])
                fprintf(stderr,
                        "two levels: %d major edges, objective %.4g (full path; the plain "
                        "threshold of the continuous layout: %.4g), %s\n",
                        sum.two_level_major, sum.two_level_objective, sum.threshold_objective,
                        sum.two_level_design_file);
            fprintf(stderr, "wrote %s, %s, %s\n", out, sum.design_file, sum.scene_file);
        }
        if (st == VM_WARN_STOPPED)
            code = vm_cli_stopped_exit();
    }
    vm_inverse_config_destroy(cfg);
done:
    vm_cli_options_free(&o);
    return code;
}
