/* Parallel sweeps (see sweep.h): load every case, create the file and one group per case
 * (or, resuming, reopen it and keep the finished cases), run the cases over an OpenMP loop,
 * then write the /summary table. */
#include "veinmorph/sweep.h"

#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "io/h5.h"
#include "pipeline/run_internal.h"
#include "pipeline/sink.h"
#include "pipeline/sweep_internal.h"
#include "vm_config.h"
#include "model/clock.h"

typedef struct case_result {
    vm_status status;
    vm_error err;
    vm_run_summary sum;
    int resumed; /* finished by an earlier invocation: kept, not run */
} case_result;

/* What /summary needs of a case is kept on its group as attribute `sweep_summary` once the
 * case has finished (written by the HDF5 sink, sink_h5.c), so that --resume can rebuild
 * /summary after the sweep was killed. */
/* A case group left by an earlier invocation is finished when it says complete = 1 and
 * holds its sweep_summary (written after that); then *sum gets the figures. */
static int read_finished_case(hid_t g, vm_run_summary *sum)
{
    long long complete = 0;
    double v[VM_SWEEP_SUMMARY_N];
    int ok = 0;
    if (H5Aexists(g, "complete") > 0 && H5Aexists(g, "sweep_summary") > 0) {
        hid_t a = H5Aopen(g, "complete", H5P_DEFAULT);
        if (a >= 0 && H5Aread(a, H5T_NATIVE_LLONG, &complete) >= 0 && complete == 1)
            ok = 1;
        if (a >= 0)
            H5Aclose(a);
        hid_t b = ok ? H5Aopen(g, "sweep_summary", H5P_DEFAULT) : H5I_INVALID_HID;
        hid_t space = b >= 0 ? H5Aget_space(b) : H5I_INVALID_HID;
        ok = space >= 0 && H5Sget_simple_extent_npoints(space) == VM_SWEEP_SUMMARY_N &&
             H5Aread(b, H5T_NATIVE_DOUBLE, v) >= 0;
        if (space >= 0)
            H5Sclose(space);
        if (b >= 0)
            H5Aclose(b);
    }
    if (ok)
        vm_sweep_summary_unpack(v, sum);
    return ok;
}

/* The command line's --set strings as one root attribute, "--set A --set B", so that a
 * resumed sweep can check it runs the same cases. NULL when out of memory. */
static char *join_overrides(const char *const *overrides, int n)
{
    size_t len = 1;
    for (int j = 0; j < n; j++)
        len += strlen(overrides[j]) + 7;
    char *s = malloc(len);
    if (!s)
        return NULL;
    s[0] = '\0';
    for (int j = 0; j < n; j++) {
        if (j)
            strcat(s, " ");
        strcat(s, "--set ");
        strcat(s, overrides[j]);
    }
    return s;
}

/* A fixed-length string attribute of `loc` into buf; 0 when absent or unreadable. */
static int read_string_attr(hid_t loc, const char *name, char *buf, size_t size)
{
    int ok = 0;
    if (H5Aexists(loc, name) <= 0)
        return 0;
    hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
    hid_t type = a >= 0 ? H5Aget_type(a) : H5I_INVALID_HID;
    if (type >= 0 && H5Tget_class(type) == H5T_STRING && !H5Tis_variable_str(type)) {
        const size_t len = H5Tget_size(type);
        if (len < size && H5Aread(a, type, buf) >= 0) {
            buf[len] = '\0';
            ok = 1;
        }
    }
    if (type >= 0)
        H5Tclose(type);
    if (a >= 0)
        H5Aclose(a);
    return ok;
}

/* Opens the file of an earlier invocation of the same sweep for --resume (open_path, read
 * only; messages name it `path`) and checks that it is one: kind "sweep", the same number
 * of cases, the same --set strings, and no group that is not one of this sweep's cases or
 * /summary. */
static vm_status open_for_resume(const vm_sweep *sw, const char *open_path, const char *path,
                                 const char *overrides, hid_t *file, vm_error *err)
{
    *file = H5Fopen(open_path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (*file < 0)
        return vm_error_set(err, VM_ERR_IO,
                            "%s: cannot open the sweep to resume (not an HDF5 file, or damaged)",
                            path);
    char buf[4096];
    long long n_cases = -1;
    if (!read_string_attr(*file, "kind", buf, sizeof buf) || strcmp(buf, "sweep") != 0)
        return vm_error_set(err, VM_ERR_INVALID, "%s: not a sweep file: nothing to resume",
                            path);
    if (H5Aexists(*file, "n_cases") > 0) {
        hid_t a = H5Aopen(*file, "n_cases", H5P_DEFAULT);
        if (a >= 0) {
            if (H5Aread(a, H5T_NATIVE_LLONG, &n_cases) < 0)
                n_cases = -1;
            H5Aclose(a);
        }
    }
    if (n_cases != sw->n_cases)
        return vm_error_set(err, VM_ERR_INVALID,
                            "%s holds a sweep of %lld cases, %s makes %d: resume with the same "
                            "sweep file",
                            path, n_cases, sw->path, sw->n_cases);
    if (!read_string_attr(*file, "overrides", buf, sizeof buf))
        buf[0] = '\0';
    if (strcmp(buf, overrides) != 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "%s was run with '%s', this resume has '%s': resume with the same "
                            "--set options",
                            path, buf, overrides);
    H5G_info_t gi;
    if (H5Gget_info(*file, &gi) < 0)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot list its groups", path);
    for (hsize_t k = 0; k < gi.nlinks; k++) {
        const ssize_t len = H5Lget_name_by_idx(*file, ".", H5_INDEX_NAME, H5_ITER_INC, k, buf,
                                               sizeof buf, H5P_DEFAULT);
        if (len <= 0 || (size_t)len >= sizeof buf)
            return vm_error_set(err, VM_ERR_IO, "%s: cannot read the name of group %llu", path,
                                (unsigned long long)k);
        int known = strcmp(buf, "summary") == 0;
        for (int c = 0; c < sw->n_cases && !known; c++)
            known = strcmp(buf, sw->cases[c].name) == 0;
        if (!known)
            return vm_error_set(err, VM_ERR_INVALID,
                                "%s holds case '%s', which %s does not make: resume with the "
                                "same sweep file",
                                path, buf, sw->path);
    }
    return VM_OK;
}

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
    /* Output times whose shape is an unstable equilibrium, and what the tests cost. */
    COLUMN("unstable_times", s->n_shapes ? (double)s->n_unstable : NAN);
    COLUMN("stability_factorizations", s->n_shapes ? (double)s->stability_factorizations : NAN);
#undef COLUMN
    if ((st = vm_run_describe(file, err)) != VM_OK)
        goto done;
    st = vm_h5_attr_string(g, "columns",
                           "name status message tau peak_r peak_r_time peak_slope "
                           "peak_intercept max_abs_K max_extent converged_fraction wall_time "
                           "self_intersecting_times min_gap unstable_times "
                           "stability_factorizations",
                           err);
done:
    free(col);
    free(icol);
    free(names);
    free(msgs);
    H5Gclose(g);
    return st;
}

struct vm_sweep_job {
    const vm_sweep *sw;
    vm_scene **scenes;
    case_result *res;
    vm_sink *sink;
    const vm_sweep_hooks *hooks;
    double t0;
    int done_count;
};

int vm_sweep_job_n_cases(const vm_sweep_job *job)
{
    return job->sw->n_cases;
}

int vm_sweep_job_resumed(const vm_sweep_job *job, int c)
{
    return job->res[c].resumed;
}

const vm_scene *vm_sweep_job_scene(const vm_sweep_job *job, int c)
{
    return job->scenes[c];
}

vm_sink *vm_sweep_job_sink(vm_sweep_job *job)
{
    return job->sink;
}

volatile sig_atomic_t *vm_sweep_job_stop(const vm_sweep_job *job)
{
    return job->hooks ? job->hooks->stop : NULL;
}

void vm_sweep_job_case_done(vm_sweep_job *job, int c, vm_status status, const char *message,
                            const vm_run_summary *sum)
{
    case_result *r = &job->res[c];
    const vm_sweep_hooks *hooks = job->hooks;
    if (!r->resumed) {
        r->status = status;
        vm_error_clear(&r->err);
        if (status != VM_OK)
            vm_error_set(&r->err, status, "%s", message ? message : "");
        if (sum)
            r->sum = *sum;
    }
#pragma omp critical(vm_sweep_progress)
    {
        job->done_count++;
        if (hooks && hooks->case_done) {
            const vm_sweep_progress p = {.done = job->done_count,
                                         .n_cases = job->sw->n_cases,
                                         .index = c,
                                         .name = job->sw->cases[c].name,
                                         .status = r->status,
                                         .message = r->err.message,
                                         .summary = &r->sum,
                                         .elapsed = vm_clock_seconds() - job->t0,
                                         .resumed = r->resumed};
            hooks->case_done(hooks->user, &p);
        }
    }
}

vm_status vm_sweep_case_run(const vm_scene *scene, vm_sink *sink, int c,
                            volatile sig_atomic_t *stop, vm_run_summary *sum, vm_error *err)
{
    vm_error_clear(err);
    memset(sum, 0, sizeof *sum); /* a case that never ran reports zeros, as it always did */
    if (stop && *stop)
        return vm_error_set(err, VM_ERR_INTERRUPTED, "not started: interrupted");
    const vm_run_hooks run_hooks = {.stop = stop};
    vm_run_state *state = NULL;
    vm_status st = vm_run_prepare(scene, &state, err);
    if (st == VM_OK)
        st = vm_run_execute_sink(state, sink, c, &run_hooks, sum, err);
    vm_run_state_destroy(state);
    return st;
}

/* A case's expected cost, for the order of the loop below: output times times nodes, much
 * less without shapes. */
static double case_cost(const vm_scene *sc)
{
    const double nodes = (double)sc->mesh.midline * (2.0 * sc->mesh.half_rows + 1.0);
    return (double)sc->flow.n_outputs * nodes * (sc->mechanics.enabled ? 1.0 : 0.01);
}

/* The loop's order: the costliest cases first, equal ones in the file's order. Each case's
 * result depends only on its scene, and the file keeps the file's order. */
static void longest_first(const vm_sweep_job *job, int *order)
{
    const int n = job->sw->n_cases;
    for (int k = 0; k < n; k++) {
        const double ck = case_cost(job->scenes[k]);
        int j = k;
        for (; j > 0 && case_cost(job->scenes[order[j - 1]]) < ck; j--)
            order[j] = order[j - 1];
        order[j] = k;
    }
}

/* The cases over an OpenMP loop in this process. Dynamic scheduling: cases differ a lot
 * in cost (uniform runs to t = 500), and the costliest start first, so that a long case
 * does not begin when the others are done. */
static vm_status run_cases_omp(vm_sweep_job *job, int threads)
{
    const int n = job->sw->n_cases;
    volatile sig_atomic_t *stop = vm_sweep_job_stop(job);
    int *order = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
    if (order) /* without memory, the file's order */
        longest_first(job, order);
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (int k = 0; k < n; k++) {
        const int c = order ? order[k] : k;
        if (job->res[c].resumed) { /* finished before: its group and figures stand */
            vm_sweep_job_case_done(job, c, VM_OK, "", NULL);
            continue;
        }
        vm_error e;
        vm_run_summary sum;
        const vm_status st = vm_sweep_case_run(job->scenes[c], job->sink, c, stop, &sum, &e);
        vm_sweep_job_case_done(job, c, st, e.message, &sum);
    }
    free(order);
    return VM_OK;
}

static vm_status sweep_run(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                           const char *out_path, int threads, const vm_sweep_hooks *hooks,
                           int resume, const vm_sweep_driver *driver, vm_error *err)
{
    if (threads < 1)
        return vm_error_set(err, VM_ERR_INVALID, "-j %d: at least one thread", threads);
    const int n = sw->n_cases;
    vm_scene **scenes = calloc((size_t)(n > 0 ? n : 1), sizeof *scenes);
    case_result *res = calloc((size_t)(n > 0 ? n : 1), sizeof *res);
    hid_t *groups = malloc(sizeof(hid_t) * (size_t)(n > 0 ? n : 1));
    hid_t file = H5I_INVALID_HID, old = H5I_INVALID_HID;
    vm_sink *sink = NULL;
    char old_path[4096];
    int moved = 0; /* out_path's earlier file sits at old_path */
    vm_status st = VM_OK;
    char *joined = join_overrides(overrides, n_overrides);
    if (!scenes || !res || !groups || !joined) {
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
    /* Resuming a sweep whose file was never made is starting it. */
    if (resume && access(out_path, F_OK) != 0)
        resume = 0;
    if (resume) {
        /* The killed file is not edited in place: a case cut off mid-write may hold links
         * HDF5 cannot remove. It is moved aside, checked, and its finished cases are copied
         * into a new file at out_path; /summary is rebuilt at the end, and every other case
         * runs again from its start. The old file goes once the copies are on disk; on a
         * failure before that it is put back. */
        snprintf(old_path, sizeof old_path, "%s.resume-old", out_path);
        if (rename(out_path, old_path) != 0) {
            st = vm_error_set(err, VM_ERR_IO, "%s: cannot move it aside to resume", out_path);
            goto done;
        }
        moved = 1;
        if ((st = open_for_resume(sw, old_path, out_path, joined, &old, err)) != VM_OK)
            goto done;
        if ((st = vm_h5_create(out_path, &file, err)) != VM_OK)
            goto done;
        for (int c = 0; c < n; c++) {
            const char *name = sw->cases[c].name;
            if (H5Lexists(old, name, H5P_DEFAULT) <= 0)
                continue;
            hid_t g = H5Gopen2(old, name, H5P_DEFAULT);
            res[c].resumed = g >= 0 && read_finished_case(g, &res[c].sum);
            if (g >= 0)
                H5Gclose(g);
            if (res[c].resumed &&
                H5Ocopy(old, name, file, name, H5P_DEFAULT, H5P_DEFAULT) < 0) {
                st = vm_error_set(err, VM_ERR_IO, "%s: cannot copy finished case %s",
                                  out_path, name);
                goto done;
            }
        }
    } else {
        if ((st = vm_h5_create(out_path, &file, err)) != VM_OK)
            goto done;
    }
    {
        if ((st = vm_h5_attr_int(file, "complete", 0, err)) != VM_OK ||
            (st = vm_h5_attr_string(file, "version", VM_VERSION_STRING, err)) != VM_OK ||
            (st = vm_h5_attr_string(file, "kind", "sweep", err)) != VM_OK ||
            (st = vm_h5_attr_string(file, "sweep_file", sw->path, err)) != VM_OK ||
            (st = vm_h5_attr_int(file, "n_cases", n, err)) != VM_OK ||
            (st = vm_h5_attr_string(file, "overrides", joined, err)) != VM_OK ||
            (st = vm_h5_provenance(file, hooks ? hooks->command_line : NULL, err)) != VM_OK)
            goto done;
    }
    if (moved) {
        if (H5Fflush(file, H5F_SCOPE_GLOBAL) < 0) {
            st = vm_error_set(err, VM_ERR_IO, "%s: cannot write the finished cases", out_path);
            goto done;
        }
        H5Fclose(old);
        old = H5I_INVALID_HID;
        unlink(old_path);
        moved = 0;
    }
    for (int c = 0; c < n; c++)
        if (!res[c].resumed &&
            (st = vm_h5_group(file, sw->cases[c].name, &groups[c], err)) != VM_OK)
            goto done;

    if ((st = vm_h5_sink_create(file, n, groups, 1, out_path, &sink, err)) != VM_OK)
        goto done;
    vm_sweep_job job = {.sw = sw,
                        .scenes = scenes,
                        .res = res,
                        .sink = sink,
                        .hooks = hooks,
                        .t0 = vm_clock_seconds(),
                        .done_count = 0};
    const double t0 = job.t0;
    /* A case the driver never reports did not start. */
    for (int c = 0; c < n; c++)
        if (!res[c].resumed)
            res[c].status = vm_error_set(&res[c].err, VM_ERR_INTERRUPTED,
                                         "not started: interrupted");
    const vm_status drive_st = driver ? driver->run_cases(driver->user, &job, threads, err)
                                      : run_cases_omp(&job, threads);
    vm_h5_sink_destroy(sink);
    sink = NULL;
    for (int c = 0; c < n; c++) {
        if (groups[c] >= 0)
            H5Gclose(groups[c]);
        groups[c] = H5I_INVALID_HID;
    }
    if ((st = write_summary(file, sw, res, err)) != VM_OK ||
        (st = vm_h5_attr_double(file, "wall_total", vm_clock_seconds() - t0, err)) != VM_OK)
        goto done;
    if (drive_st != VM_OK) { /* err says why; the file stays incomplete */
        st = drive_st;
        goto done;
    }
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
    vm_h5_sink_destroy(sink);
    for (int c = 0; groups && c < n; c++)
        if (groups[c] >= 0)
            H5Gclose(groups[c]);
    if (file >= 0 && H5Fclose(file) < 0 && st == VM_OK)
        st = vm_error_set(err, VM_ERR_IO, "%s: cannot close the file (disk full?)", out_path);
    if (old >= 0)
        H5Fclose(old);
    if (moved) /* failed before the finished cases were copied: the earlier file back */
        rename(old_path, out_path);
    for (int c = 0; scenes && c < n; c++)
        vm_scene_destroy(scenes[c]);
    free(joined);
    free(scenes);
    free(res);
    free(groups);
    return st;
}

vm_status vm_sweep_run(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                       const char *out_path, int threads, const vm_sweep_hooks *hooks,
                       vm_error *err)
{
    return vm_sweep_run_driven(sw, overrides, n_overrides, out_path, threads, hooks, 0, NULL,
                               err);
}

vm_status vm_sweep_resume(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                          const char *out_path, int threads, const vm_sweep_hooks *hooks,
                          vm_error *err)
{
    return vm_sweep_run_driven(sw, overrides, n_overrides, out_path, threads, hooks, 1, NULL,
                               err);
}

vm_status vm_sweep_run_driven(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                              const char *out_path, int threads, const vm_sweep_hooks *hooks,
                              int resume, const vm_sweep_driver *driver, vm_error *err)
{
    vm_h5_quiet_state quiet;
    vm_h5_quiet_begin(&quiet);
    const vm_status st = sweep_run(sw, overrides, n_overrides, out_path, threads, hooks, resume, driver, err);
    vm_h5_quiet_end(&quiet);
    return st;
}
