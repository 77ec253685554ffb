/* Parallel sweeps (see sweep.h): load every case, create the file and one group per case,
 * run the cases over an OpenMP loop, then write the /summary table. */
#include "veinmorph/sweep.h"

#include <math.h>
#include <omp.h>
#include <stdlib.h>
#include <string.h>

#include "io/h5.h"
#include "pipeline/run_internal.h"
#include "vm_config.h"
#include "model/clock.h"

typedef struct case_result {
    vm_status status;
    vm_error err;
    vm_run_summary sum;
} case_result;

/* Writes the /summary table: one column dataset per figure, one row per case. */
static vm_status write_summary(hid_t file, const vm_sweep *sw, const case_result *res,
                               vm_error *err)
{
    const int n = sw->n_cases;
    hid_t g;
    vm_status st = vm_h5_group(file, "summary", &g, err);
    if (st != VM_OK)
        return st;
    double *col = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    int32_t *icol = malloc(sizeof(int32_t) * (size_t)(n > 0 ? n : 1));
    const char **names = malloc(sizeof(char *) * (size_t)(n > 0 ? n : 1));
    const char **msgs = malloc(sizeof(char *) * (size_t)(n > 0 ? n : 1));
    if (!col || !icol || !names || !msgs) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    for (int c = 0; c < n; c++) {
        names[c] = sw->cases[c].name;
        msgs[c] = res[c].status == VM_OK ? "" : res[c].err.message;
    }
    const hsize_t dims[1] = {(hsize_t)n};
    if ((st = vm_h5_write_strings(g, "name", n, names, err)) != VM_OK ||
        (st = vm_h5_write_strings(g, "message", n, msgs, err)) != VM_OK)
        goto done;
    for (int c = 0; c < n; c++)
        icol[c] = res[c].status;
    if ((st = vm_h5_write(g, "status", H5T_NATIVE_INT32, 1, dims, icol, err)) != VM_OK)
        goto done;
#define COLUMN(label, expr)                                                            \
    do {                                                                               \
        for (int c = 0; c < n; c++) {                                                  \
            const vm_run_summary *s = &res[c].sum;                                     \
            col[c] = (expr);                                                           \
        }                                                                              \
        if ((st = vm_h5_write(g, label, H5T_NATIVE_DOUBLE, 1, dims, col, err)) != VM_OK) \
            goto done;                                                                 \
    } while (0)
    COLUMN("tau", s->tau);
    COLUMN("peak_r", s->peak_r);
    COLUMN("peak_r_time", s->peak_r_time);
    COLUMN("peak_slope", s->peak_slope);
    COLUMN("peak_intercept", s->peak_intercept);
    COLUMN("max_abs_K", s->n_shapes ? s->max_abs_K : NAN);
    COLUMN("max_extent", s->n_shapes ? s->max_extent : NAN);
    COLUMN("converged_fraction", s->n_shapes ? (double)s->n_converged / s->n_shapes : NAN);
    COLUMN("wall_time", s->wall_total);
    /* Output times whose shape passes through itself, and the smallest gap (selfcheck.h). */
    COLUMN("self_intersecting_times", s->n_shapes ? (double)s->n_self_intersecting : NAN);
    COLUMN("min_gap", s->n_shapes ? s->min_gap : NAN);
#undef COLUMN
    st = vm_h5_attr_string(g, "columns",
                           "name status message tau peak_r peak_r_time peak_slope "
                           "peak_intercept max_abs_K max_extent converged_fraction wall_time "
                           "self_intersecting_times min_gap",
                           err);
done:
    free(col);
    free(icol);
    free(names);
    free(msgs);
    H5Gclose(g);
    return st;
}

vm_status vm_sweep_run(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                       const char *out_path, int threads, const vm_sweep_hooks *hooks,
                       vm_error *err)
{
    if (threads < 1)
        return vm_error_set(err, VM_ERR_INVALID, "-j %d: at least one thread", threads);
    const int n = sw->n_cases;
    vm_scene **scenes = calloc((size_t)(n > 0 ? n : 1), sizeof *scenes);
    case_result *res = calloc((size_t)(n > 0 ? n : 1), sizeof *res);
    hid_t *groups = malloc(sizeof(hid_t) * (size_t)(n > 0 ? n : 1));
    hid_t file = H5I_INVALID_HID;
    vm_status st = VM_OK;
    if (!scenes || !res || !groups) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    for (int c = 0; c < n; c++)
        groups[c] = H5I_INVALID_HID;
    /* Every case's scene first: a typo in the 16th scene should not cost 15 runs. */
    for (int c = 0; c < n; c++) {
        st = vm_sweep_case_load(sw, c, overrides, n_overrides, &scenes[c], err);
        if (st != VM_OK)
            goto done;
    }
    vm_h5_quiet();
    if ((st = vm_h5_create(out_path, &file, err)) != VM_OK)
        goto done;
    if ((st = vm_h5_attr_int(file, "complete", 0, err)) != VM_OK ||
        (st = vm_h5_attr_string(file, "version", VM_VERSION_STRING, err)) != VM_OK ||
        (st = vm_h5_attr_string(file, "kind", "sweep", err)) != VM_OK ||
        (st = vm_h5_attr_string(file, "sweep_file", sw->path, err)) != VM_OK ||
        (st = vm_h5_attr_int(file, "n_cases", n, err)) != VM_OK)
        goto done;
    for (int c = 0; c < n; c++)
        if ((st = vm_h5_group(file, sw->cases[c].name, &groups[c], err)) != VM_OK)
            goto done;

    const double t0 = vm_clock_seconds();
    int done_count = 0;
    const vm_run_hooks run_hooks = {.stop = hooks ? hooks->stop : NULL};
    /* Dynamic scheduling: cases differ a lot in cost (uniform runs to t = 500). */
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (int c = 0; c < n; c++) {
        case_result *r = &res[c];
        vm_error_clear(&r->err);
        if (hooks && hooks->stop && *hooks->stop) {
            r->status = vm_error_set(&r->err, VM_ERR_INTERRUPTED, "not started: interrupted");
        } else {
            vm_run_state *state = NULL;
            r->status = vm_run_prepare(scenes[c], &state, &r->err);
            if (r->status == VM_OK)
                r->status = vm_run_execute(state, groups[c], file, &run_hooks, &r->sum, &r->err);
            vm_run_state_destroy(state);
        }
#pragma omp critical(vm_sweep_progress)
        {
            done_count++;
            if (hooks && hooks->case_done) {
                const vm_sweep_progress p = {.done = done_count,
                                             .n_cases = n,
                                             .index = c,
                                             .name = sw->cases[c].name,
                                             .status = r->status,
                                             .message = r->err.message,
                                             .summary = &r->sum,
                                             .elapsed = vm_clock_seconds() - t0};
                hooks->case_done(hooks->user, &p);
            }
        }
    }
    for (int c = 0; c < n; c++) {
        H5Gclose(groups[c]);
        groups[c] = H5I_INVALID_HID;
    }
    if ((st = write_summary(file, sw, res, err)) != VM_OK ||
        (st = vm_h5_attr_double(file, "wall_total", vm_clock_seconds() - t0, err)) != VM_OK)
        goto done;
    int failed = 0, first_failed = -1;
    for (int c = 0; c < n; c++)
        if (res[c].status != VM_OK) {
            failed++;
            if (first_failed < 0)
                first_failed = c;
        }
    if (failed) {
        st = vm_error_set(err, res[first_failed].status,
                          "%d of %d cases did not finish (first: %s: %s); the file is marked "
                          "incomplete",
                          failed, n, sw->cases[first_failed].name, res[first_failed].err.message);
        goto done;
    }
    st = vm_h5_attr_int(file, "complete", 1, err);
done:
    for (int c = 0; groups && c < n; c++)
        if (groups[c] >= 0)
            H5Gclose(groups[c]);
    if (file >= 0 && H5Fclose(file) < 0 && st == VM_OK)
        st = vm_error_set(err, VM_ERR_IO, "%s: cannot close the file (disk full?)", out_path);
    for (int c = 0; scenes && c < n; c++)
        vm_scene_destroy(scenes[c]);
    free(scenes);
    free(res);
    free(groups);
    return st;
}
