/* The whole inverse design (vm_inverse_run): scene, target and space from the inverse-design
 * file, the multistart search with the real forward model logging every trial, then the
 * best layout as a design file and a runnable scene, and a forward run of it through the
 * same pipeline as `veinmorph run`, stored in /forward and scored against the target. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "io/h5.h"
#include "inverse/internal.h"
#include "inverse/search_driver.h"
#include "model/clock.h"
#include "pipeline/run_internal.h"
#include "veinmorph/inverse_forward.h"
#include "veinmorph/inverse_library.h"
#include "veinmorph/scene.h"
#include "vm_config.h"

typedef struct log_ctx {
    vm_trial_log *log;
    const vm_inverse_hooks *hooks;
} log_ctx;

static vm_status on_trial(void *user, const vm_trial *tr, vm_error *err)
{
    log_ctx *c = user;
    const vm_status st = vm_trial_log_append(c->log, tr, err);
    if (st == VM_OK && c->hooks && c->hooks->trial)
        c->hooks->trial(c->hooks->user, tr, vm_trial_log_rows(c->log));
    return st;
}

static void stage(const vm_inverse_hooks *h, const char *msg);

/* The prestage's trials: stage 1, and on --resume only those past the n_skip already in
 * the log (the prestage is rerun, and it is deterministic, so trial k is the logged one). */
typedef struct prestage_log {
    log_ctx *lc;
    long seen, n_skip;
} prestage_log;

static vm_status on_prestage_trial(void *user, const vm_trial *tr, vm_error *err)
{
    prestage_log *p = user;
    if (p->seen++ < p->n_skip)
        return VM_OK;
    vm_trial t = *tr;
    t.stage = 1;
    return p->lc ? on_trial(p->lc, &t, err) : VM_OK;
}

static const char *prestage_name(vm_metric_prestage p)
{
    return p == VM_PRESTAGE_METRIC ? "metric" : p == VM_PRESTAGE_SCALED ? "scaled" : "none";
}

/* [search] prestage: one LD_MMA start with the metric model from the search's start 0; its
 * best point (dim values, new) becomes the search's start. */
static vm_status run_prestage(const vm_inverse_config *c, const vm_space *space,
                              const vm_target *target, const vm_forward_config *fc,
                              const vm_search_params *sp, log_ctx *lc, long n_skip,
                              const vm_inverse_hooks *hooks, double **x_out, vm_error *err)
{
    *x_out = NULL;
    vm_forward_metric_config mc = {.base = fc,
                                   .scale_free = c->prestage == VM_PRESTAGE_SCALED,
                                   .smooth_steps = c->prestage_smooth};
    const vm_forward_model mm = vm_forward_metric(&mc);
    vm_search_params pp = *sp;
    snprintf(pp.algorithm, sizeof pp.algorithm, "LD_MMA");
    pp.n_starts = 1;
    pp.n_threads = 1;
    pp.max_evals = c->prestage_evals;
    pp.max_time = 0;
    pp.max_cpu = 0;
    if (c->prestage_from_uniform)
        pp.start_x = NULL;
    pp.restart = 0;
    pp.move_limit = 0;
    pp.penalty = 0;
    char msg[160];
    snprintf(msg, sizeof msg, "prestage: %d evaluations of the %s metric-curvature model",
             c->prestage_evals, c->prestage == VM_PRESTAGE_SCALED ? "scale-free" : "plain");
    stage(hooks, msg);
    prestage_log pl = {lc, 0, n_skip};
    vm_search_hooks h = {.trial = on_prestage_trial,
                         .user = &pl,
                         .stop = hooks ? hooks->stop : NULL};
    vm_search_summary s;
    vm_status st = vm_search(space, target, &mm, &pp, &h, &s, err);
    if (st < 0) {
        vm_error_prefix(err, "prestage: ");
        return st;
    }
    if (st == VM_WARN_STOPPED || !isfinite(s.best_objective)) {
        vm_search_summary_free(&s);
        return st == VM_WARN_STOPPED ? VM_WARN_STOPPED
                                     : vm_error_set(err, VM_ERR_NUMERIC,
                                                    "prestage: no layout could be evaluated");
    }
    snprintf(msg, sizeof msg, "prestage: metric objective %.4g after %ld evaluations",
             s.best_objective, s.n_evals);
    stage(hooks, msg);
    *x_out = s.best_x;
    s.best_x = NULL;
    return VM_OK;
}

/* [search] start = library: every layout of the library (loaded before anything is written,
 * so that a bad folder leaves no file) on the full path against the target (n_threads),
 * logged as stage-2 trials past the n_skip already in the log (lc may be NULL: unlogged);
 * the best one's point (dim values, new) and name come back. */
static vm_status run_library(const vm_inverse_config *c, const vm_layout_library *lib,
                             const vm_mesh *mesh, const vm_space *space,
                             const vm_target *target, const vm_forward_config *fc,
                             int n_threads, log_ctx *lc, long n_skip,
                             const vm_inverse_hooks *hooks, double **x_out, char *name,
                             size_t name_size, vm_error *err)
{
    *x_out = NULL;
    vm_status st = VM_OK;
    char msg[256];
    snprintf(msg, sizeof msg, "library: %d layouts of %s (and the uniform network) on the full "
                              "path",
             lib->n - 1, c->library_dir);
    stage(hooks, msg);
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    const int E = mesh->n_edges, D = vm_space_dim(space);
    vm_eval_result *res = calloc((size_t)lib->n, sizeof *res);
    unsigned char *mask = malloc((size_t)E);
    vm_space_work *sw = NULL;
    if (!res || !mask)
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    if (st == VM_OK)
        st = vm_space_work_create(space, &sw, err);
    const double t0 = vm_clock_seconds();
    int n_run = lib->n;
    if (st == VM_OK) {
        st = vm_layout_library_run(lib, mesh, space, target, &model, n_threads,
                                   hooks ? hooks->stop : NULL, res, NULL, NULL, err);
        if (st == VM_WARN_STOPPED) {
            /* Stopped between layouts: the run ones up to the first not run are logged, so
             * that --resume, which reruns the stage, goes on after them. */
            n_run = 0;
            while (n_run < lib->n && !isnan(res[n_run].objective))
                n_run++;
            st = VM_OK;
        }
    }
    /* The log, in entry order (the rows do not depend on the thread count); each row's mask
     * as the search's rows have it. */
    for (int i = 0; st == VM_OK && lc && i < n_run; i++) {
        if (i < n_skip)
            continue;
        const double *x = lib->x + (size_t)i * E;
        double ratio;
        vm_space_mask(space, sw, x, mask, &ratio);
        vm_trial tr = {.start = 0,
                       .eval = i,
                       .dim = D,
                       .x = x,
                       .grad = NULL,
                       .mask = mask,
                       .n_edges = E,
                       .res = &res[i],
                       .elapsed = vm_clock_seconds() - t0,
                       .stage = 2};
        st = on_trial(lc, &tr, err);
    }
    if (st == VM_OK && n_run < lib->n)
        st = vm_error_set(err, VM_ERR_INTERRUPTED,
                          "stopped during the library stage after %d of its %d layouts, before "
                          "the search (those trials are logged; --resume reruns the stage and "
                          "goes on)",
                          n_run, lib->n);
    const int b = st == VM_OK ? vm_layout_library_best(res, lib->n) : -1;
    if (st == VM_OK && b < 0)
        st = vm_error_set(err, VM_ERR_NUMERIC,
                          "%s: [search] start = library: no layout of %s could be evaluated",
                          c->path, c->library_dir);
    if (st == VM_OK && !(*x_out = malloc(sizeof(double) * (size_t)E)))
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    if (st == VM_OK) {
        memcpy(*x_out, lib->x + (size_t)b * E, sizeof(double) * (size_t)E);
        snprintf(name, name_size, "%s", lib->name[b]);
        snprintf(msg, sizeof msg, "library: start at %s (objective %.4g of %d layouts, %.1f s)",
                 lib->name[b], res[b].objective, lib->n, vm_clock_seconds() - t0);
        stage(hooks, msg);
    }
    free(res);
    free(mask);
    vm_space_work_destroy(sw);
    return st;
}

static void stage(const vm_inverse_hooks *h, const char *msg)
{
    if (h && h->stage)
        h->stage(h->user, msg);
}

static vm_status forward_config_from_scene(const vm_scene *sc, const vm_inverse_config *c,
                                           vm_forward_config *fc, vm_error *err)
{
    memset(fc, 0, sizeof *fc);
    fc->flow = sc->flow.params;
    fc->shape = sc->mechanics.params;
    fc->output_every = sc->flow.params.output_every;
    fc->warm_every = c->warm_every;
    fc->continuation = c->continuation;
    fc->verify_every = c->verify_every;
    return vm_flow_params_check(&fc->flow, err);
}

static vm_status build_target(const vm_inverse_config *c, const vm_mesh *mesh, vm_target **t,
                              vm_error *err)
{
    const double *w = c->n_weights ? c->weights : NULL;
    vm_status st;
    switch (c->source) {
    case VM_TARGET_PRESET:
        st = vm_target_from_preset(mesh, c->preset, c->amplitude, c->periods, c->n_times,
                                   c->times, w, t, err);
        break;
    case VM_TARGET_FILE:
        st = vm_target_read_h5(mesh, c->target_file, c->dataset, c->n_times, c->times, w, t,
                               err);
        break;
    default:
        st = vm_target_read_csv(mesh, c->target_file, c->n_times, c->times, w, t, err);
    }
    if (st != VM_OK)
        vm_error_prefix(err, "%s: [target]: ", c->path);
    return st;
}

/* The path beside out_path with `suffix` in place of its extension. */
static void sibling(const char *out_path, const char *suffix, char *buf, size_t n)
{
    const char *slash = strrchr(out_path, '/');
    const char *dot = strrchr(out_path, '.');
    const size_t stem = dot && (!slash || dot > slash) ? (size_t)(dot - out_path)
                                                       : strlen(out_path);
    snprintf(buf, n, "%.*s%s", (int)stem, out_path, suffix);
}

/* The per-edge resistances of a continuous layout, one per line in mesh edge order, to 17
 * digits so that a run reads back exactly these numbers. */
static vm_status write_resistance_file(const char *path, const vm_design *d, vm_error *err)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot create the resistance file", path);
    fprintf(f, "# one resistance per mesh edge, in mesh edge order (%d edges)\n", d->n_edges);
    for (int e = 0; e < d->n_edges; e++)
        fprintf(f, "%.17g\n", d->resistance[e]);
    if (fclose(f) != 0)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot write (disk full?)", path);
    return VM_OK;
}

/* The best layout as a design file: explicit major edges by lattice coordinates, lines kept
 * under the scene reader's limit by indented continuations; for a continuous layout
 * (resistance_file given) a file of per-edge resistances beside it. */
static vm_status write_design_file(const char *path, const vm_mesh *mesh, const vm_design *d,
                                   const vm_inverse_config *c, double objective,
                                   const char *resistance_file, vm_error *err)
{
    if (resistance_file) {
        vm_status st = write_resistance_file(resistance_file, d, err);
        if (st != VM_OK)
            return st;
    }
    FILE *f = fopen(path, "w");
    if (!f)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot create the design file", path);
    fprintf(f, "# Found by 'veinmorph design %s' (objective %.6g: sum of relative L2 errors of\n"
               "# the Gaussian curvature against the target). Cost sum 1/sqrt(R) = %.10g.\n",
            c->path, objective, d->cost);
    if (resistance_file) {
        const char *slash = strrchr(resistance_file, '/');
        fprintf(f, "[design]\nfamily = explicit\nR0 = %.17g\nresistance_file = %s\n", d->R0,
                slash ? slash + 1 : resistance_file);
        if (fclose(f) != 0)
            return vm_error_set(err, VM_ERR_IO, "%s: cannot write (disk full?)", path);
        return VM_OK;
    }
    if (d->n_major == 0) {
        /* No major edge: the uniform network of the same cost (every edge at R0), which an
         * explicit design cannot say with an empty edge list. */
        fprintf(f, "[design]\nfamily = uniform\nR = %.17g\n", d->resistance[0]);
        if (fclose(f) != 0)
            return vm_error_set(err, VM_ERR_IO, "%s: cannot write (disk full?)", path);
        return VM_OK;
    }
    fprintf(f, "[design]\nfamily = explicit\nR0 = %.17g\nratio = %.17g\nmajor =", d->R0,
            d->ratio);
    int col = 7, first = 1;
    for (int e = 0; e < mesh->n_edges; e++) {
        if (!d->major[e])
            continue;
        const int *a = mesh->lattice + 2 * mesh->edges[2 * e];
        const int *b = mesh->lattice + 2 * mesh->edges[2 * e + 1];
        char item[64];
        const int len = snprintf(item, sizeof item, "%d,%d-%d,%d", a[0], a[1], b[0], b[1]);
        if (!first && col + 1 + len > 150) {
            fputs("\n   ", f);
            col = 3;
        }
        fprintf(f, " %s", item);
        col += 1 + len;
        first = 0;
    }
    fputc('\n', f);
    if (fclose(f) != 0)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot write (disk full?)", path);
    return VM_OK;
}

/* A scene that runs the layout: every non-design key the forward scene was given, then
 * [design] file = the design file. */
static vm_status write_scene_file(const char *path, const char *design_path, const vm_scene *sc,
                                  vm_error *err)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot create the scene file", path);
    fprintf(f, "# The forward scene of the inverse design with its best layout: veinmorph run "
               "%s\n",
            path);
    const char *section = "";
    const int n = vm_scene_n_params(sc);
    for (int j = 0; j < n; j++) {
        vm_scene_param p;
        if (vm_scene_param_get(sc, j, &p) != VM_OK || !p.given)
            continue;
        if (!strcmp(p.section, "design") || !strcmp(p.section, "output"))
            continue;
        if (strcmp(section, p.section) != 0) {
            fprintf(f, "[%s]\n", p.section);
            section = p.section;
        }
        fprintf(f, "%s = %s\n", p.key, p.value);
    }
    const char *slash = strrchr(design_path, '/');
    fprintf(f, "[design]\nfile = %s\n[output]\nstore = relative_fluid gaussian_curvature\n",
            slash ? slash + 1 : design_path);
    if (fclose(f) != 0)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot write (disk full?)", path);
    return VM_OK;
}

static vm_status write_rows(hid_t loc, const char *name, int rows, int cols, const double *v,
                            vm_error *err)
{
    const hsize_t d[2] = {(hsize_t)rows, (hsize_t)cols};
    return vm_h5_write(loc, name, H5T_NATIVE_DOUBLE, cols ? 2 : 1, d, v, err);
}

static vm_status write_header(hid_t file, const vm_inverse_config *c, const vm_mesh *mesh,
                              const vm_target *t, const vm_space *space, vm_error *err)
{
    vm_status st;
    hid_t g;
    if ((st = vm_h5_attr_int(file, "complete", 0, err)) != VM_OK ||
        (st = vm_h5_attr_string(file, "version", VM_VERSION_STRING, err)) != VM_OK ||
        (st = vm_h5_attr_string(file, "kind", "inverse design", err)) != VM_OK ||
        (st = vm_h5_attr_string(file, "inverse_file", c->path, err)) != VM_OK)
        return st;
    if ((st = vm_run_write_mesh(mesh, file, err)) != VM_OK ||
        (st = vm_h5_group(file, "target", &g, err)) != VM_OK)
        return st;
    if ((st = write_rows(g, "time", t->n_times, 0, t->times, err)) == VM_OK &&
        (st = write_rows(g, "weight", t->n_times, 0, t->weights, err)) == VM_OK &&
        (st = write_rows(g, "gaussian_curvature", t->n_times, t->n_nodes, t->K, err)) == VM_OK)
        st = vm_h5_attr_string(g, "source",
                               c->source == VM_TARGET_PRESET ? vm_target_preset_name(c->preset)
                               : c->target_file                ? c->target_file
                                                               : "",
                               err);
    H5Gclose(g);
    if (st != VM_OK || (st = vm_h5_group(file, "search", &g, err)) != VM_OK)
        return st;
    const vm_space_params *sp = vm_space_get_params(space);
    const int D = vm_space_dim(space);
    /* The edges space has one parameter per edge: its names follow one pattern. */
    char names[VM_SPACE_MAX_DIM * 24] = "";
    size_t len = 0;
    if (sp->kind == VM_SPACE_EDGES)
        snprintf(names, sizeof names, "log_g_0 .. log_g_%d", D - 1);
    else
        for (int j = 0; j < D; j++)
            len += (size_t)snprintf(names + len, sizeof names - len, "%s%s", j ? " " : "",
                                    vm_space_param_name(space, j));
    double *lo = malloc(sizeof(double) * (size_t)D), *hi = malloc(sizeof(double) * (size_t)D);
    if (!lo || !hi) {
        free(lo);
        free(hi);
        H5Gclose(g);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    vm_space_bounds(space, lo, hi);
    if ((st = vm_h5_attr_string(g, "space", vm_space_kind_name(sp->kind), err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "family", vm_family_name(sp->family), err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "segments", sp->n_segments, err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "connect", vm_connect_name(sp->connect), err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "algorithm", c->search.algorithm, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "starts", c->search.n_starts, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "max_evals", c->search.max_evals, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "max_time", c->search.max_time, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "seed", (long long)c->search.seed, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "warm_every", c->warm_every, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "continuation", c->continuation, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "verify_every", c->verify_every, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "perturbation", c->search.perturbation, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "restart", c->search.restart, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "move_limit", c->search.move_limit, err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "prestage", prestage_name(c->prestage), err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "prestage_evals", c->prestage_evals, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "prestage_smooth", c->prestage_smooth, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "prestage_mix", c->prestage_mix, err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "start",
                                 c->start_from_scene     ? "scene"
                                 : c->start_from_library ? "library"
                                                         : "uniform",
                                 err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "library", c->library_dir ? c->library_dir : "", err)) ==
            VM_OK &&
        (st = vm_h5_attr_string(g, "prestage_from",
                                c->prestage_from_uniform ? "uniform" : "start", err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "max_cpu", c->search.max_cpu, err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "param_names", names, err)) == VM_OK &&
        (st = write_rows(g, "lower", D, 0, lo, err)) == VM_OK)
        st = write_rows(g, "upper", D, 0, hi, err);
    free(lo);
    free(hi);
    H5Gclose(g);
    return st;
}

static vm_status write_best(hid_t file, const vm_search_summary *s, double cpu,
                            const vm_space *space, const vm_design *d, const vm_target *t,
                            const char *design_file, vm_error *err)
{
    hid_t g;
    vm_status st;
    if (H5Lexists(file, "best", H5P_DEFAULT) > 0)
        H5Ldelete(file, "best", H5P_DEFAULT);
    if ((st = vm_h5_group(file, "best", &g, err)) != VM_OK)
        return st;
    const hsize_t e1[1] = {(hsize_t)d->n_edges};
    if ((st = write_rows(g, "params", vm_space_dim(space), 0, s->best_x, err)) == VM_OK &&
        (st = vm_h5_write(g, "major", H5T_NATIVE_UINT8, 1, e1, d->major, err)) == VM_OK &&
        (st = vm_h5_write(g, "resistance", H5T_NATIVE_DOUBLE, 1, e1, d->resistance, err)) ==
            VM_OK &&
        (st = write_rows(g, "error", t->n_times, 0, s->best.error, err)) == VM_OK &&
        (st = write_rows(g, "slope", t->n_times, 0, s->best.slope, err)) == VM_OK &&
        (st = write_rows(g, "intercept", t->n_times, 0, s->best.intercept, err)) == VM_OK &&
        (st = write_rows(g, "r", t->n_times, 0, s->best.r, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "objective", s->best_objective, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "start", s->best_start, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "cost", d->cost, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_major", d->n_major, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "ratio", d->ratio, err)) == VM_OK &&
        (st = vm_h5_attr_string(g, "design_file", design_file, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_evals", s->n_evals, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_forward", s->n_forward, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_cache_hits", s->n_cache_hits, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_replayed", s->n_replayed, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_failed", s->n_failed, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_restarts", s->n_restarts, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "wall", s->wall, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "cpu", cpu, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "evals_per_second", s->evals_per_second, err)) == VM_OK)
        st = vm_h5_attr_int(g, "stopped", s->stopped, err);
    H5Gclose(g);
    return st;
}

/* Reads the forward run's K at the target times and scores it. */
static vm_status score_forward(hid_t g, const vm_target *t, vm_inverse_summary *sum,
                               vm_error *err)
{
    const int N = t->n_nodes;
    hid_t dt = H5Dopen2(g, "flow/time", H5P_DEFAULT);
    hid_t dk = H5Dopen2(g, "shape/gaussian_curvature", H5P_DEFAULT);
    vm_status st = VM_OK;
    double *times = NULL, *K = NULL;
    if (dt < 0 || dk < 0) {
        st = vm_error_set(err, VM_ERR_INTERNAL, "forward run: no flow/time or curvature stored");
        goto done;
    }
    hid_t sp = H5Dget_space(dt);
    hsize_t T = 0;
    H5Sget_simple_extent_dims(sp, &T, NULL);
    H5Sclose(sp);
    times = malloc(sizeof(double) * (T ? T : 1));
    K = malloc(sizeof(double) * (T ? T : 1) * (size_t)N);
    if (!times || !K) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    if (T && (H5Dread(dt, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, times) < 0 ||
              H5Dread(dk, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, K) < 0)) {
        st = vm_error_set(err, VM_ERR_IO, "forward run: cannot read its curvature");
        goto done;
    }
    double obj = 0.0;
    for (int j = 0; j < t->n_times; j++) {
        int row = -1;
        for (hsize_t r = 0; r < T; r++)
            if (fabs(times[r] - t->times[j]) <= 1e-9 * fmax(1.0, t->times[j]))
                row = (int)r;
        sum->forward_error[j] = row >= 0 ? vm_target_relative_error(t, j, K + (size_t)row * N)
                                         : NAN;
        obj += t->weights[j] * sum->forward_error[j];
    }
    sum->forward_objective = obj;
    st = vm_h5_attr_double(g, "objective", obj, err);
    if (st == VM_OK)
        st = write_rows(g, "target_error", t->n_times, 0, sum->forward_error, err);
done:
    if (dt >= 0)
        H5Dclose(dt);
    if (dk >= 0)
        H5Dclose(dk);
    free(times);
    free(K);
    return st;
}

/* The full-path objective of a two-level layout (major-edge mask) at the space's ratio. */
static vm_status score_mask(const vm_mesh *mesh, const vm_space *space, const vm_target *t,
                            const vm_forward_config *fc, const unsigned char *mask,
                            vm_design **out, vm_eval_result *res, vm_error *err)
{
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    const size_t NT = (size_t)mesh->n_nodes * (size_t)t->n_times;
    double *K = malloc(sizeof(double) * NT), *w = malloc(sizeof(double) * NT);
    void *work = NULL;
    vm_status st = K && w ? VM_OK : vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    const vm_space_params *sp = vm_space_get_params(space);
    if (st == VM_OK)
        st = vm_design_from_mask(mesh, mask, sp->R0, sp->ratio, out, err);
    if (st == VM_OK)
        st = model.create(model.config, mesh, t, &work, err);
    vm_forward_out fo = {.K = K, .w = w};
    if (st == VM_OK && (st = model.eval(work, *out, &fo, err)) >= 0) {
        vm_objective_from_fields(t, K, w, res);
        res->converged = fo.converged;
        st = VM_OK;
    }
    model.destroy(work);
    free(K);
    free(w);
    return st;
}

/* levels = two: the penalised continuation from the best continuous layout, the threshold,
 * and the scores of both two-level layouts (see vm_inverse_run in inverse.h). */
static vm_status two_level(const vm_inverse_config *c, const vm_mesh *mesh,
                           const vm_space *space, const vm_target *target,
                           const vm_forward_model *model, const vm_search_params *sp0,
                           const vm_forward_config *fc, const double *x_best, hid_t file,
                           const char *out_path, const vm_inverse_hooks *hooks,
                           vm_inverse_summary *sum, vm_error *err)
{
    const int D = vm_space_dim(space), E = mesh->n_edges;
    double *x = malloc(sizeof(double) * (size_t)D);
    unsigned char *mask = malloc((size_t)E), *mask0 = malloc((size_t)E);
    vm_space_work *work = NULL;
    vm_design *two = NULL, *thr = NULL;
    vm_status st = x && mask && mask0 ? VM_OK : vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    if (st == VM_OK)
        st = vm_space_work_create(space, &work, err);
    if (st != VM_OK)
        goto done;
    memcpy(x, x_best, sizeof(double) * (size_t)D);
    static const double betas[3] = {0.02, 0.1, 0.5};
    double stage_obj[3] = {NAN, NAN, NAN};
    for (int k = 0; k < 3; k++) {
        char msg[96];
        snprintf(msg, sizeof msg, "two levels: continuation stage %d of 3 (penalty %g)", k + 1,
                 betas[k]);
        stage(hooks, msg);
        vm_search_params sp = *sp0;
        sp.n_starts = 1;
        sp.n_threads = 1;
        sp.perturbation = 0;
        sp.start_x = x;
        sp.penalty = betas[k];
        vm_search_hooks h = {.stop = hooks ? hooks->stop : NULL};
        vm_search_summary ss;
        const vm_status sst = vm_search(space, target, model, &sp, &h, &ss, err);
        if (sst < 0) {
            st = sst;
            goto done;
        }
        if (isfinite(ss.best_objective))
            memcpy(x, ss.best_x, sizeof(double) * (size_t)D);
        stage_obj[k] = ss.best_objective;
        vm_search_summary_free(&ss);
        if (sst == VM_WARN_STOPPED)
            break;
    }
    double ratio;
    vm_space_mask(space, work, x, mask, &ratio);
    vm_space_mask(space, work, x_best, mask0, &ratio);
    stage(hooks, "two levels: full-path runs of the thresholded layouts");
    vm_eval_result r2, r0;
    if ((st = score_mask(mesh, space, target, fc, mask, &two, &r2, err)) != VM_OK ||
        (st = score_mask(mesh, space, target, fc, mask0, &thr, &r0, err)) != VM_OK)
        goto done;
    sum->two_level_objective = r2.objective;
    sum->threshold_objective = r0.objective;
    sum->two_level_major = two->n_major;
    sibling(out_path, "_best_two_level.ini", sum->two_level_design_file,
            sizeof sum->two_level_design_file);
    if ((st = write_design_file(sum->two_level_design_file, mesh, two, c, r2.objective, NULL,
                                err)) != VM_OK)
        goto done;
    hid_t g;
    if (H5Lexists(file, "best_two_level", H5P_DEFAULT) > 0)
        H5Ldelete(file, "best_two_level", H5P_DEFAULT);
    if ((st = vm_h5_group(file, "best_two_level", &g, err)) != VM_OK)
        goto done;
    const hsize_t e1[1] = {(hsize_t)E};
    if ((st = vm_h5_write(g, "major", H5T_NATIVE_UINT8, 1, e1, two->major, err)) == VM_OK &&
        (st = vm_h5_write(g, "resistance", H5T_NATIVE_DOUBLE, 1, e1, two->resistance, err)) ==
            VM_OK &&
        (st = write_rows(g, "error", target->n_times, 0, r2.error, err)) == VM_OK &&
        (st = write_rows(g, "stage_objective", 3, 0, stage_obj, err)) == VM_OK &&
        (st = write_rows(g, "stage_penalty", 3, 0, betas, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "objective", r2.objective, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "threshold_objective", r0.objective, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "threshold_n_major", thr->n_major, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_major", two->n_major, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "ratio", two->ratio, err)) == VM_OK)
        st = vm_h5_attr_string(g, "design_file", sum->two_level_design_file, err);
    H5Gclose(g);
done:
    vm_design_destroy(two);
    vm_design_destroy(thr);
    vm_space_work_destroy(work);
    free(x);
    free(mask);
    free(mask0);
    return st;
}

/* [search] start = scene: the scene's own design as the first point of the edges space,
 * x_e = -ln R_e about the middle of its range (the map is blind to a common constant), so a
 * two-level design at the space's ratio lands on a corner of the default box; values beyond
 * the bounds are clamped by the map. */
static vm_status scene_start(const vm_inverse_config *c, const vm_scene *scene,
                             const vm_mesh *mesh, const vm_space *space, double **out,
                             vm_error *err)
{
    if (vm_space_get_params(space)->kind != VM_SPACE_EDGES)
        return vm_error_set(err, VM_ERR_INVALID,
                            "%s: [search] start = scene needs space = edges (the mask spaces "
                            "draw their start points in their bounds)",
                            c->path);
    vm_design *d = NULL;
    vm_status st = vm_design_build(mesh, &scene->design, &d, err);
    if (st != VM_OK) {
        vm_error_prefix(err, "%s: [search] start = scene: ", c->path);
        return st;
    }
    double *x = malloc(sizeof(double) * (size_t)mesh->n_edges);
    if (!x) {
        vm_design_destroy(d);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    double lo = INFINITY, hi = -INFINITY;
    for (int e = 0; e < mesh->n_edges; e++) {
        x[e] = -log(d->resistance[e]);
        lo = fmin(lo, x[e]);
        hi = fmax(hi, x[e]);
    }
    for (int e = 0; e < mesh->n_edges; e++)
        x[e] -= 0.5 * (lo + hi);
    vm_design_destroy(d);
    *out = x;
    return VM_OK;
}

/* vm_inverse_run with the search's starts spread by `driver` (NULL: in this process). With
 * `worker` (the hooks of a worker's search: its trial forwarding and stop flag) only the
 * search runs, and no file is touched: out_path, resume and hooks are unused. */
static vm_status inverse_run(const vm_inverse_config *c, const char *out_path, int n_threads,
                             int resume, const vm_inverse_hooks *hooks,
                             const vm_search_driver *driver, const vm_search_hooks *worker,
                             vm_inverse_summary *sum, vm_error *err)
{
    memset(sum, 0, sizeof *sum);
    sum->forward_objective = NAN;
    sum->two_level_objective = sum->threshold_objective = NAN;
    for (int j = 0; j < VM_TARGET_MAX_TIMES; j++)
        sum->forward_error[j] = NAN;
    vm_scene *scene = NULL, *best_scene = NULL;
    vm_mesh *mesh = NULL;
    vm_target *target = NULL;
    vm_space *space = NULL;
    vm_space_work *work = NULL;
    vm_design *best = NULL;
    vm_trial_log *log = NULL;
    vm_replay replay;
    memset(&replay, 0, sizeof replay);
    vm_run_state *run = NULL;
    double *start_x = NULL, *start_pre = NULL;
    /* max_cpu's clock: this process's CPU, or under MPI on rank 0 the whole job's. */
    const double cpu0 = vm_search_job_cpu(driver);
    char start_layout[64] = "";
    vm_layout_library *lib = NULL;
    hid_t file = H5I_INVALID_HID;
    vm_status search_st = VM_OK;

    vm_status st = vm_scene_load(c->scene_file, (const char *const *)c->scene_overrides,
                                 c->n_scene_overrides, &scene, err);
    if (st != VM_OK)
        goto done;
    if (!scene->mechanics.enabled || scene->mechanics.fluid_field_file) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: the forward scene %s must solve shapes from its own flow network "
                          "(mechanics.enabled = true, no mechanics.fluid_field)",
                          c->path, c->scene_file ? c->scene_file : "(defaults)");
        goto done;
    }
    if ((st = vm_mesh_create(scene->mesh.midline, scene->mesh.half_rows, &mesh, err)) != VM_OK ||
        (st = build_target(c, mesh, &target, err)) != VM_OK)
        goto done;
    for (int j = 0; j < target->n_times; j++) {
        const double q = target->times[j] / scene->flow.params.output_every;
        if (fabs(q - round(q)) > 1e-9 * fmax(1.0, q) ||
            target->times[j] > scene->flow.t_end * (1 + 1e-12)) {
            st = vm_error_set(err, VM_ERR_INVALID,
                              "%s: [target] times: t = %g must be an output time of the scene "
                              "(a multiple of flow.output_every = %g, at most flow.t_end = %g)",
                              c->path, target->times[j], scene->flow.params.output_every,
                              scene->flow.t_end);
            goto done;
        }
    }
    vm_space_params spp = c->space;
    spp.R0 = scene->design.R0;
    spp.ratio = scene->design.ratio;
    if (!(spp.ratio_hi > spp.ratio_lo))
        spp.ratio_lo = spp.ratio_hi = spp.ratio;
    if ((st = vm_space_create(mesh, &spp, &space, err)) != VM_OK) {
        vm_error_prefix(err, "%s: [search]: ", c->path);
        goto done;
    }
    for (int b = 0; b < c->n_bounds; b++)
        if ((st = vm_space_set_bounds(space, c->bounds[b].name, c->bounds[b].lo, c->bounds[b].hi,
                                      err)) != VM_OK) {
            if (c->bounds[b].line)
                vm_error_prefix(err, "%s:%d: [bounds] %s: ", c->path, c->bounds[b].line,
                                c->bounds[b].name);
            else
                vm_error_prefix(err, "--set bounds.%s: ", c->bounds[b].name);
            goto done;
        }
    vm_forward_config fc;
    if ((st = forward_config_from_scene(scene, c, &fc, err)) != VM_OK)
        goto done;
    const vm_forward_model model = vm_forward_real(&fc);
    vm_search_params sp = c->search;
    sp.n_threads = n_threads;
    if ((st = vm_search_params_check(&sp, err)) != VM_OK ||
        (st = vm_search_check(space, &model, &sp, err)) != VM_OK)
        goto done;
    if (c->start_from_scene && (st = scene_start(c, scene, mesh, space, &start_x, err)) != VM_OK)
        goto done;
    if (c->start_from_library &&
        (st = vm_layout_library_load(mesh, space, c->library_dir, &lib, err)) != VM_OK) {
        vm_error_prefix(err, "%s: [search] start = library: ", c->path);
        goto done;
    }
    if (c->two_levels && (spp.kind != VM_SPACE_EDGES || !(spp.ratio > 1))) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: [search] levels = two needs space = edges and a ratio > 1 (the "
                          "forward scene's design.ratio = %g)",
                          c->path, spp.ratio);
        goto done;
    }
    sp.start_x = start_x;
    if (worker) {
        /* A worker reruns the library and the prestage (deterministic) unlogged, so its
         * starts begin where rank 0's do. */
        if (c->start_from_library) {
            if ((st = run_library(c, lib, mesh, space, target, &fc, n_threads, NULL, 0, NULL,
                                  &start_x, start_layout, sizeof start_layout, err)) != VM_OK)
                goto done;
            sp.start_x = start_x;
        }
        if (c->prestage != VM_PRESTAGE_NONE) {
            double *xp = NULL;
            if ((st = run_prestage(c, space, target, &fc, &sp, NULL, 0, NULL, &xp, err)) !=
                VM_OK)
                goto done;
            start_pre = xp;
            sp.start_x = start_pre;
            if (c->prestage_mix) {
                if (!start_x &&
                    !(start_x = calloc((size_t)vm_space_dim(space), sizeof(double)))) {
                    st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                    goto done;
                }
                sp.start_x_odd = start_x;
            }
        }
        st = vm_search_driven(space, target, &model, &sp, worker, driver, &sum->search, err);
        goto done;
    }

    /* The output file: new, or the log of the search to resume. */
    const int D = vm_space_dim(space);
    if (resume) {
        file = H5Fopen(out_path, H5F_ACC_RDWR, H5P_DEFAULT);
        if (file < 0) {
            st = vm_error_set(err, VM_ERR_IO, "%s: cannot open the trial log to resume", out_path);
            goto done;
        }
        if ((st = vm_trial_log_read(file, D, target->n_times, &replay, err)) != VM_OK ||
            (st = vm_trial_log_open(file, file, D, mesh->n_edges, target->n_times, 1, &log,
                                    err)) != VM_OK) {
            vm_error_prefix(err, "%s: resume: ", out_path);
            goto done;
        }
        for (const char *g = "forward"; g; g = NULL)
            if (H5Lexists(file, g, H5P_DEFAULT) > 0)
                H5Ldelete(file, g, H5P_DEFAULT);
    } else {
        if ((st = vm_h5_create(out_path, &file, err)) != VM_OK ||
            (st = write_header(file, c, mesh, target, space, err)) != VM_OK ||
            (st = vm_trial_log_open(file, file, D, mesh->n_edges, target->n_times, 0, &log,
                                    err)) != VM_OK ||
            (st = vm_h5_provenance(file, hooks ? hooks->command_line : NULL, err)) != VM_OK ||
            (st = vm_run_describe(file, err)) != VM_OK)
            goto done;
        H5Fflush(file, H5F_SCOPE_GLOBAL);
    }

    log_ctx lc = {log, hooks};
    if (c->start_from_library) {
        hid_t g;
        if ((st = run_library(c, lib, mesh, space, target, &fc, n_threads, &lc,
                              replay.n_library, hooks, &start_x, start_layout,
                              sizeof start_layout, err)) !=
                VM_OK ||
            (g = H5Gopen2(file, "search", H5P_DEFAULT)) < 0) {
            if (st == VM_OK)
                st = vm_error_set(err, VM_ERR_IO, "%s: no /search group", out_path);
            goto done;
        }
        st = vm_h5_attr_string(g, "start_layout", start_layout, err);
        H5Gclose(g);
        if (st != VM_OK)
            goto done;
        sp.start_x = start_x;
    }
    if (c->prestage != VM_PRESTAGE_NONE) {
        double *xp = NULL;
        search_st = run_prestage(c, space, target, &fc, &sp, &lc, replay.n_prestage, hooks, &xp,
                                 err);
        if (search_st < 0) {
            st = search_st;
            goto done;
        }
        if (search_st == VM_WARN_STOPPED) {
            /* Stopped inside the prestage: there is no verified layout to write yet. */
            st = vm_error_set(err, VM_ERR_INTERRUPTED,
                              "stopped during the prestage, before the search (its trials are "
                              "logged; --resume reruns it and goes on)");
            goto done;
        }
        start_pre = xp;
        sp.start_x = start_pre;
        /* prestage_mix: the odd starts from the search's own start (NULL: uniform). */
        if (c->prestage_mix) {
            if (!start_x && !(start_x = calloc((size_t)D, sizeof(double)))) {
                st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                goto done;
            }
            sp.start_x_odd = start_x;
        }
    }
    stage(hooks, "searching");
    /* max_cpu counts the start stages (library, prestage) in: what is left is the search's. */
    if (c->search.max_cpu > 0)
        sp.max_cpu = fmax(1e-9, c->search.max_cpu - (vm_search_job_cpu(driver) - cpu0));
    vm_search_hooks sh = {.trial = on_trial,
                          .user = &lc,
                          .stop = hooks ? hooks->stop : NULL,
                          .replay = replay.n ? &replay : NULL};
    search_st = vm_search_driven(space, target, &model, &sp, &sh, driver, &sum->search, err);
    if (search_st < 0) {
        st = search_st;
        goto done;
    }
    sum->cpu = vm_search_job_cpu(driver) - cpu0;
    if (!isfinite(sum->search.best_objective)) {
        st = vm_error_set(err, VM_ERR_NUMERIC,
                          "no candidate layout could be evaluated (%ld evaluations, %ld failed)",
                          sum->search.n_evals, sum->search.n_failed);
        goto done;
    }

    /* The best layout, as data, a design file and a scene. */
    if ((st = vm_space_work_create(space, &work, err)) != VM_OK ||
        (st = vm_space_design(space, work, sum->search.best_x, &best, err)) != VM_OK)
        goto done;
    sibling(out_path, "_best.ini", sum->design_file, sizeof sum->design_file);
    sibling(out_path, "_best_scene.ini", sum->scene_file, sizeof sum->scene_file);
    char resistance_file[1024];
    sibling(out_path, "_best_resistance.txt", resistance_file, sizeof resistance_file);
    if ((st = write_design_file(sum->design_file, mesh, best, c, sum->search.best_objective,
                                vm_space_differentiable(space) ? resistance_file : NULL,
                                err)) != VM_OK ||
        (st = write_scene_file(sum->scene_file, sum->design_file, scene, err)) != VM_OK ||
        (st = write_best(file, &sum->search, sum->cpu, space, best, target, sum->design_file,
                         err)) !=
            VM_OK)
        goto done;
    H5Fflush(file, H5F_SCOPE_GLOBAL);
    if (c->two_levels && search_st == VM_OK &&
        (st = two_level(c, mesh, space, target, &model, &sp, &fc, sum->search.best_x, file,
                        out_path, hooks, sum, err)) != VM_OK)
        goto done;

    /* A forward run of it, exactly as `veinmorph run BEST_SCENE` does it. */
    if (c->forward) {
        stage(hooks, "forward run of the best layout");
        hid_t g;
        if ((st = vm_scene_load(sum->scene_file, NULL, 0, &best_scene, err)) != VM_OK) {
            vm_error_prefix(err, "reading back the best layout: ");
            goto done;
        }
        if ((st = vm_run_prepare(best_scene, &run, err)) != VM_OK ||
            (st = vm_h5_group(file, "forward", &g, err)) != VM_OK)
            goto done;
        vm_run_hooks rh = {.stop = NULL};
        vm_run_summary rs;
        st = vm_run_execute(run, g, file, &rh, &rs, err);
        if (st == VM_OK)
            st = score_forward(g, target, sum, err);
        H5Gclose(g);
        if (st != VM_OK)
            goto done;
    }
    if ((st = vm_run_describe(file, err)) == VM_OK)
        st = vm_h5_attr_int(file, "complete", search_st == VM_OK, err);
done:
    if (st == VM_OK && search_st == VM_WARN_STOPPED)
        st = VM_WARN_STOPPED;
    vm_run_state_destroy(run);
    vm_scene_destroy(best_scene);
    vm_trial_log_close(log);
    vm_replay_free(&replay);
    if (file >= 0 && H5Fclose(file) < 0 && st >= 0)
        st = vm_error_set(err, VM_ERR_IO, "%s: cannot close the file (disk full?)", out_path);
    vm_search_summary_free(&sum->search); /* best_x: the parameters are in the file */
    free(start_x);
    free(start_pre);
    vm_layout_library_destroy(lib);
    vm_design_destroy(best);
    vm_space_work_destroy(work);
    vm_space_destroy(space);
    vm_target_destroy(target);
    vm_mesh_destroy(mesh);
    vm_scene_destroy(scene);
    return st;
}

vm_status vm_inverse_run(const vm_inverse_config *c, const char *out_path, int n_threads,
                         int resume, const vm_inverse_hooks *hooks, vm_inverse_summary *sum,
                         vm_error *err)
{
    return vm_inverse_run_driven(c, out_path, n_threads, resume, hooks, NULL, sum, err);
}

vm_status vm_inverse_run_driven(const vm_inverse_config *c, const char *out_path, int n_threads,
                                int resume, const vm_inverse_hooks *hooks,
                                const vm_search_driver *driver, vm_inverse_summary *sum,
                                vm_error *err)
{
    vm_h5_quiet_state quiet;
    vm_h5_quiet_begin(&quiet);
    const vm_status st = inverse_run(c, out_path, n_threads, resume, hooks, driver, NULL, sum, err);
    vm_h5_quiet_end(&quiet);
    return st;
}

vm_status vm_inverse_search_worker(const vm_inverse_config *c, int n_threads,
                                   const vm_search_hooks *hooks, const vm_search_driver *driver,
                                   vm_error *err)
{
    vm_inverse_summary sum;
    return inverse_run(c, NULL, n_threads, 0, NULL, driver, hooks, &sum, err);
}
