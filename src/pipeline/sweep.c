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
#include "vm_config.h"
#include "model/clock.h"

typedef struct case_result {
    vm_status status;
    vm_error err;
    vm_run_summary sum;
    int resumed; /* finished by an earlier invocation: kept, not run */
} case_result;

/* What /summary needs of a case, kept on its group as attribute `sweep_summary` once the
 * case has finished, so that --resume can rebuild /summary after the sweep was killed. */
#define SWEEP_SUMMARY_N 15
static void summary_pack(const vm_run_summary *s, double v[SWEEP_SUMMARY_N])
{
    /* wall_total last: a resumed case's figures equal an uninterrupted one's but for it. */
    const double x[SWEEP_SUMMARY_N] = {
        s->n_outputs,   s->n_shapes,       s->n_converged, s->tau,       s->peak_r,
        s->peak_r_time, s->peak_slope,     s->peak_intercept, s->max_abs_K, s->max_extent,
        s->n_self_intersecting, s->self_intersection_t_first, s->self_intersection_t_last,
        s->min_gap,     s->wall_total};
    memcpy(v, x, sizeof x);
}

static void summary_unpack(const double v[SWEEP_SUMMARY_N], vm_run_summary *s)
{
    memset(s, 0, sizeof *s);
    s->n_outputs = (int)v[0];
    s->n_shapes = (int)v[1];
    s->n_converged = (int)v[2];
    s->tau = v[3];
    s->tau_a = s->tau_B = s->tau_residual = NAN; /* on the case's /flow group */
    s->peak_r = v[4];
    s->peak_r_time = v[5];
    s->peak_slope = v[6];
    s->peak_intercept = v[7];
    s->max_abs_K = v[8];
    s->max_extent = v[9];
    s->n_self_intersecting = (int)v[10];
    s->self_intersection_t_first = v[11];
    s->self_intersection_t_last = v[12];
    s->min_gap = v[13];
    s->wall_total = v[14];
}

/* Inside the HDF5 critical section. */
static vm_status write_case_summary(hid_t g, const vm_run_summary *sum, vm_error *err)
{
    double v[SWEEP_SUMMARY_N];
    summary_pack(sum, v);
    const hsize_t dims[1] = {SWEEP_SUMMARY_N};
    hid_t space = H5Screate_simple(1, dims, NULL), attr = H5I_INVALID_HID;
    vm_status st = VM_OK;
    if (space < 0 || (H5Aexists(g, "sweep_summary") > 0 && H5Adelete(g, "sweep_summary") < 0) ||
        (attr = H5Acreate2(g, "sweep_summary", H5T_IEEE_F64LE, space, H5P_DEFAULT,
                           H5P_DEFAULT)) < 0 ||
        H5Awrite(attr, H5T_NATIVE_DOUBLE, v) < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot write attribute sweep_summary");
    if (attr >= 0)
        H5Aclose(attr);
    if (space >= 0)
        H5Sclose(space);
    return st;
}

/* A case group left by an earlier invocation is finished when it says complete = 1 and
 * holds its sweep_summary (written after that); then *sum gets the figures. */
static int read_finished_case(hid_t g, vm_run_summary *sum)
{
    long long complete = 0;
    double v[SWEEP_SUMMARY_N];
    int ok = 0;
    if (H5Aexists(g, "complete") > 0 && H5Aexists(g, "sweep_summary") > 0) {
        hid_t a = H5Aopen(g, "complete", H5P_DEFAULT);
        if (a >= 0 && H5Aread(a, H5T_NATIVE_LLONG, &complete) >= 0 && complete == 1)
            ok = 1;
        if (a >= 0)
            H5Aclose(a);
        hid_t b = ok ? H5Aopen(g, "sweep_summary", H5P_DEFAULT) : H5I_INVALID_HID;
        hid_t space = b >= 0 ? H5Aget_space(b) : H5I_INVALID_HID;
        ok = space >= 0 && H5Sget_simple_extent_npoints(space) == SWEEP_SUMMARY_N &&
             H5Aread(b, H5T_NATIVE_DOUBLE, v) >= 0;
        if (space >= 0)
            H5Sclose(space);
        if (b >= 0)
            H5Aclose(b);
    }
    if (ok)
        summary_unpack(v, sum);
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
#undef COLUMN
    if ((st = vm_run_describe(file, err)) != VM_OK)
        goto done;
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

static vm_status sweep_run(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                           const char *out_path, int threads, const vm_sweep_hooks *hooks,
                           int resume, vm_error *err)
{
    if (threads < 1)
        return vm_error_set(err, VM_ERR_INVALID, "-j %d: at least one thread", threads);
    const int n = sw->n_cases;
    vm_scene **scenes = calloc((size_t)(n > 0 ? n : 1), sizeof *scenes);
    case_result *res = calloc((size_t)(n > 0 ? n : 1), sizeof *res);
    hid_t *groups = malloc(sizeof(hid_t) * (size_t)(n > 0 ? n : 1));
    hid_t file = H5I_INVALID_HID, old = H5I_INVALID_HID;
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

    const double t0 = vm_clock_seconds();
    int done_count = 0;
    const vm_run_hooks run_hooks = {.stop = hooks ? hooks->stop : NULL};
    /* Dynamic scheduling: cases differ a lot in cost (uniform runs to t = 500). */
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (int c = 0; c < n; c++) {
        case_result *r = &res[c];
        vm_error_clear(&r->err);
        if (r->resumed) {
            r->status = VM_OK; /* finished before: its group and figures stand */
        } else if (hooks && hooks->stop && *hooks->stop) {
            r->status = vm_error_set(&r->err, VM_ERR_INTERRUPTED, "not started: interrupted");
        } else {
            vm_run_state *state = NULL;
            r->status = vm_run_prepare(scenes[c], &state, &r->err);
            if (r->status == VM_OK)
                r->status = vm_run_execute(state, groups[c], file, &run_hooks, &r->sum, &r->err);
            vm_run_state_destroy(state);
            /* Mark it finished for --resume, and put that on disk now: a sweep killed later
             * keeps this case. */
            if (r->status == VM_OK) {
#pragma omp critical(vm_hdf5)
                {
                    r->status = write_case_summary(groups[c], &r->sum, &r->err);
                    if (r->status == VM_OK && H5Fflush(file, H5F_SCOPE_GLOBAL) < 0)
                        r->status = vm_error_set(&r->err, VM_ERR_IO,
                                                 "%s: cannot flush the file (disk full?)",
                                                 out_path);
                }
            }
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
                                             .elapsed = vm_clock_seconds() - t0,
                                             .resumed = r->resumed};
                hooks->case_done(hooks->user, &p);
            }
        }
    }
    for (int c = 0; c < n; c++) {
        if (groups[c] >= 0)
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
    vm_h5_quiet_state quiet;
    vm_h5_quiet_begin(&quiet);
    const vm_status st = sweep_run(sw, overrides, n_overrides, out_path, threads, hooks, 0, err);
    vm_h5_quiet_end(&quiet);
    return st;
}

vm_status vm_sweep_resume(const vm_sweep *sw, const char *const *overrides, int n_overrides,
                          const char *out_path, int threads, const vm_sweep_hooks *hooks,
                          vm_error *err)
{
    vm_h5_quiet_state quiet;
    vm_h5_quiet_begin(&quiet);
    const vm_status st = sweep_run(sw, overrides, n_overrides, out_path, threads, hooks, 1, err);
    vm_h5_quiet_end(&quiet);
    return st;
}
