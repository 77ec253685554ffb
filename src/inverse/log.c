/* The inverse design's trial log: every evaluation appended to /trials as it finishes, and
 * read back for --resume. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "io/h5.h"
#include "inverse/internal.h"

enum {
    COL_START, COL_PARAMS, COL_MASK, COL_COST, COL_NMAJOR, COL_OBJECTIVE, COL_ERROR, COL_SLOPE,
    COL_INTERCEPT, COL_R, COL_CONVERGED, COL_CACHED, COL_WALL, COL_ELAPSED, COL_GRAD,
    COL_GRADNORM, COL_VERIFIED, COL_BRANCH, COL_SELFX, COL_STAGE,
    COL_EVAL, /* last: its length counts the complete rows */
    N_COLS
};

static const char *const col_names[N_COLS] = {
    "start", "params", "mask",  "cost",   "n_major", "objective", "error", "slope",
    "intercept", "r",  "converged", "cached", "wall", "elapsed", "gradient", "gradient_norm",
    "verified", "branch_jump", "self_intersections", "stage", "eval"};

struct vm_trial_log {
    hid_t group, file;
    int dim, n_edges, n_times;
    vm_h5_series col[N_COLS];
    double *nan_row;   /* dim NaNs, for the gradient of a row that has none */
};

static hid_t col_type(int c)
{
    switch (c) {
    case COL_START:
    case COL_EVAL:
    case COL_NMAJOR:
    case COL_SELFX:
        return H5T_NATIVE_INT32;
    case COL_MASK:
    case COL_CONVERGED:
    case COL_CACHED:
    case COL_VERIFIED:
    case COL_BRANCH:
    case COL_STAGE:
        return H5T_NATIVE_UINT8;
    default:
        return H5T_NATIVE_DOUBLE;
    }
}

/* Trailing row length of column c (0 for a scalar per row). */
static hsize_t col_tail(const vm_trial_log *L, int c)
{
    switch (c) {
    case COL_PARAMS:
    case COL_GRAD:
        return (hsize_t)L->dim;
    case COL_MASK:
        return (hsize_t)L->n_edges;
    case COL_ERROR:
    case COL_SLOPE:
    case COL_INTERCEPT:
    case COL_R:
        return (hsize_t)L->n_times;
    default:
        return 0;
    }
}

void vm_trial_log_close(vm_trial_log *L)
{
    if (!L)
        return;
    for (int c = 0; c < N_COLS; c++)
        vm_h5_series_close(&L->col[c]);
    if (L->group >= 0)
        H5Gclose(L->group);
    free(L->nan_row);
    free(L);
}

long vm_trial_log_rows(const vm_trial_log *L)
{
    return (long)L->col[COL_EVAL].dims[0];
}

/* Opens an existing series as vm_h5_series_append expects it. */
static vm_status open_col(vm_trial_log *L, int c, vm_error *err)
{
    vm_h5_series *s = &L->col[c];
    s->dset = H5Dopen2(L->group, col_names[c], H5P_DEFAULT);
    if (s->dset < 0)
        return vm_error_set(err, VM_ERR_INVALID, "/trials/%s is missing: not a trial log",
                            col_names[c]);
    s->type = col_type(c);
    const int any_mask = c == COL_MASK && L->n_edges <= 0; /* reading: any edge count */
    hsize_t tail = col_tail(L, c);
    s->rank = tail || any_mask ? 2 : 1;
    hid_t sp = H5Dget_space(s->dset);
    hsize_t dims[3] = {0, 0, 0};
    const int rank = sp >= 0 ? H5Sget_simple_extent_ndims(sp) : -1;
    if (rank != s->rank || H5Sget_simple_extent_dims(sp, dims, NULL) < 0 ||
        (tail && dims[1] != tail && !any_mask)) {
        if (sp >= 0)
            H5Sclose(sp);
        return vm_error_set(err, VM_ERR_INVALID,
                            "/trials/%s has another shape than this search (%d x %llu, expected "
                            "rows x %llu): resume with the same search space and target",
                            col_names[c], rank, (unsigned long long)dims[1],
                            (unsigned long long)tail);
    }
    H5Sclose(sp);
    if (any_mask)
        tail = dims[1];
    s->dims[0] = dims[0];
    s->dims[1] = tail;
    s->dims[2] = 0;
    return VM_OK;
}

vm_status vm_trial_log_open(hid_t loc, hid_t file, int dim, int n_edges, int n_times,
                            int resume, vm_trial_log **out, vm_error *err)
{
    *out = NULL;
    vm_trial_log *L = calloc(1, sizeof *L);
    if (!L)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    L->group = H5I_INVALID_HID;
    L->file = file;
    L->dim = dim;
    L->n_edges = n_edges;
    L->n_times = n_times;
    for (int c = 0; c < N_COLS; c++)
        L->col[c] = (vm_h5_series)VM_H5_SERIES_INIT;
    vm_status st = VM_OK;
    if (resume) {
        if (H5Lexists(loc, "trials", H5P_DEFAULT) <= 0) {
            st = vm_error_set(err, VM_ERR_INVALID, "no /trials group to resume from");
            goto fail;
        }
        L->group = H5Gopen2(loc, "trials", H5P_DEFAULT);
        if (L->group < 0) {
            st = vm_error_set(err, VM_ERR_IO, "cannot open /trials");
            goto fail;
        }
        hsize_t rows = (hsize_t)-1;
        for (int c = 0; c < N_COLS; c++) {
            if ((st = open_col(L, c, err)) != VM_OK)
                goto fail;
            if (L->col[c].dims[0] < rows)
                rows = L->col[c].dims[0];
        }
        /* A killed run may have extended some columns past the last complete row; a
         * writer trims them, a reader (resume == 2) only ignores them. */
        for (int c = 0; c < N_COLS; c++)
            if (L->col[c].dims[0] != rows && resume == 2) {
                L->col[c].dims[0] = rows;
            } else if (L->col[c].dims[0] != rows) {
                hsize_t d[3] = {rows, L->col[c].dims[1], 0};
                if (H5Dset_extent(L->col[c].dset, d) < 0) {
                    st = vm_error_set(err, VM_ERR_IO, "cannot trim /trials/%s", col_names[c]);
                    goto fail;
                }
                L->col[c].dims[0] = rows;
            }
    } else {
        if ((st = vm_h5_group(loc, "trials", &L->group, err)) != VM_OK)
            goto fail;
        for (int c = 0; c < N_COLS; c++) {
            const hsize_t tail = col_tail(L, c);
            if ((st = vm_h5_series_create(L->group, col_names[c], col_type(c), tail ? 1 : 0,
                                          &tail, &L->col[c], err)) != VM_OK)
                goto fail;
        }
    }
    *out = L;
    return VM_OK;
fail:
    vm_trial_log_close(L);
    return st;
}

vm_status vm_trial_log_append(vm_trial_log *L, const vm_trial *tr, vm_error *err)
{
    const vm_eval_result *r = tr->res;
    const int32_t start = tr->start, eval = tr->eval, n_major = r->n_major,
                  selfx = r->self_intersections;
    const unsigned char conv = (unsigned char)r->converged, cached = (unsigned char)r->cached;
    const unsigned char verified = (unsigned char)r->verified,
                        branch = (unsigned char)r->branch_jump,
                        stage = (unsigned char)tr->stage;
    /* Rows without a gradient hold NaN there. */
    if (!tr->grad && !L->nan_row) {
        L->nan_row = malloc(sizeof(double) * (size_t)(L->dim > 0 ? L->dim : 1));
        if (!L->nan_row)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        for (int j = 0; j < L->dim; j++)
            L->nan_row[j] = NAN;
    }
    const void *row[N_COLS] = {
        [COL_GRAD] = tr->grad ? tr->grad : L->nan_row, [COL_GRADNORM] = &r->grad_norm,
        [COL_VERIFIED] = &verified,   [COL_BRANCH] = &branch,     [COL_SELFX] = &selfx, [COL_STAGE] = &stage,
        [COL_START] = &start,         [COL_PARAMS] = tr->x,       [COL_MASK] = tr->mask,
        [COL_COST] = &r->cost,        [COL_NMAJOR] = &n_major,    [COL_OBJECTIVE] = &r->objective,
        [COL_ERROR] = r->error,       [COL_SLOPE] = r->slope,     [COL_INTERCEPT] = r->intercept,
        [COL_R] = r->r,               [COL_CONVERGED] = &conv,    [COL_CACHED] = &cached,
        [COL_WALL] = &r->wall,        [COL_ELAPSED] = &tr->elapsed, [COL_EVAL] = &eval};
    for (int c = 0; c < N_COLS; c++) {
        const vm_status st = vm_h5_series_append(&L->col[c], row[c], err);
        if (st != VM_OK) {
            vm_error_prefix(err, "trial log /trials/%s: ", col_names[c]);
            return st;
        }
    }
    /* A flush per trial: a trial costs a forward solve (tenths of a second), a flush about a
     * millisecond, and a killed search then keeps every finished trial. */
    if (L->file >= 0 && H5Fflush(L->file, H5F_SCOPE_GLOBAL) < 0)
        return vm_error_set(err, VM_ERR_IO, "trial log: cannot flush the file (disk full?)");
    return VM_OK;
}

static vm_status read_col(hid_t g, const char *name, hid_t type, size_t rows, size_t tail,
                          size_t elem, void **out, vm_error *err)
{
    *out = malloc(elem * (rows ? rows : 1) * (tail ? tail : 1));
    if (!*out)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory reading /trials/%s", name);
    if (!rows)
        return VM_OK;
    hid_t d = H5Dopen2(g, name, H5P_DEFAULT);
    if (d < 0)
        return vm_error_set(err, VM_ERR_INVALID, "/trials/%s is missing", name);
    hid_t fs = H5Dget_space(d);
    hsize_t start[2] = {0, 0}, count[2] = {rows, tail};
    const int rank = tail ? 2 : 1;
    hid_t ms = H5Screate_simple(rank, count, NULL);
    vm_status st = VM_OK;
    if (fs < 0 || ms < 0 || H5Sselect_hyperslab(fs, H5S_SELECT_SET, start, NULL, count, NULL) < 0 ||
        H5Dread(d, type, ms, fs, H5P_DEFAULT, *out) < 0)
        st = vm_error_set(err, VM_ERR_IO, "cannot read /trials/%s", name);
    if (ms >= 0)
        H5Sclose(ms);
    if (fs >= 0)
        H5Sclose(fs);
    H5Dclose(d);
    return st;
}

void vm_replay_free(vm_replay *rp)
{
    free((void *)rp->start);
    free((void *)rp->eval);
    free((void *)rp->x);
    free((void *)rp->grad);
    free((void *)rp->res);
    memset(rp, 0, sizeof *rp);
}

vm_status vm_trial_log_read(hid_t loc, int dim, int n_times, vm_replay *out, vm_error *err)
{
    memset(out, 0, sizeof *out);
    vm_trial_log *L = NULL;
    /* Opening as for a resume checks the shapes and finds the complete rows. */
    vm_status st = vm_trial_log_open(loc, -1, dim, 0, n_times, 2, &L, err);
    if (st != VM_OK)
        return st;
    const size_t n = (size_t)vm_trial_log_rows(L), T = (size_t)n_times;
    const hid_t g = L->group;
    void *start = NULL, *eval = NULL, *x = NULL, *cost = NULL, *nmaj = NULL, *obj = NULL,
         *e = NULL, *sl = NULL, *ic = NULL, *r = NULL, *conv = NULL, *wall = NULL,
         *grad = NULL, *gnorm = NULL, *ver = NULL, *br = NULL, *sx = NULL, *stg = NULL;
    if ((st = read_col(g, "start", H5T_NATIVE_INT, n, 0, sizeof(int), &start, err)) ||
        (st = read_col(g, "eval", H5T_NATIVE_INT, n, 0, sizeof(int), &eval, err)) ||
        (st = read_col(g, "params", H5T_NATIVE_DOUBLE, n, (size_t)dim, sizeof(double), &x,
                       err)) ||
        (st = read_col(g, "cost", H5T_NATIVE_DOUBLE, n, 0, sizeof(double), &cost, err)) ||
        (st = read_col(g, "n_major", H5T_NATIVE_INT, n, 0, sizeof(int), &nmaj, err)) ||
        (st = read_col(g, "objective", H5T_NATIVE_DOUBLE, n, 0, sizeof(double), &obj, err)) ||
        (st = read_col(g, "error", H5T_NATIVE_DOUBLE, n, T, sizeof(double), &e, err)) ||
        (st = read_col(g, "slope", H5T_NATIVE_DOUBLE, n, T, sizeof(double), &sl, err)) ||
        (st = read_col(g, "intercept", H5T_NATIVE_DOUBLE, n, T, sizeof(double), &ic, err)) ||
        (st = read_col(g, "r", H5T_NATIVE_DOUBLE, n, T, sizeof(double), &r, err)) ||
        (st = read_col(g, "converged", H5T_NATIVE_UCHAR, n, 0, 1, &conv, err)) ||
        (st = read_col(g, "wall", H5T_NATIVE_DOUBLE, n, 0, sizeof(double), &wall, err)) ||
        (st = read_col(g, "gradient", H5T_NATIVE_DOUBLE, n, (size_t)dim, sizeof(double), &grad,
                       err)) ||
        (st = read_col(g, "gradient_norm", H5T_NATIVE_DOUBLE, n, 0, sizeof(double), &gnorm,
                       err)) ||
        (st = read_col(g, "verified", H5T_NATIVE_UCHAR, n, 0, 1, &ver, err)) ||
        (st = read_col(g, "branch_jump", H5T_NATIVE_UCHAR, n, 0, 1, &br, err)) ||
        (st = read_col(g, "self_intersections", H5T_NATIVE_INT, n, 0, sizeof(int), &sx, err)) ||
        (st = read_col(g, "stage", H5T_NATIVE_UCHAR, n, 0, 1, &stg, err)))
        goto done;
    vm_eval_result *res = calloc(n ? n : 1, sizeof *res);
    if (!res) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    /* The prestage's and the library's rows are not the search's: they are left out of the
     * replay (each stage is rerun, it is deterministic) and counted. Rows are compacted in
     * place, k <= j. */
    size_t k = 0;
    for (size_t j = 0; j < n; j++) {
        if (((unsigned char *)stg)[j]) {
            if (((unsigned char *)stg)[j] == 2)
                out->n_library++;
            else
                out->n_prestage++;
            continue;
        }
        vm_eval_result *q = &res[k];
        q->objective = ((double *)obj)[j];
        q->cost = ((double *)cost)[j];
        q->n_major = ((int *)nmaj)[j];
        q->converged = ((unsigned char *)conv)[j];
        q->wall = ((double *)wall)[j];
        q->grad_norm = ((double *)gnorm)[j];
        q->verified = ((unsigned char *)ver)[j];
        q->branch_jump = ((unsigned char *)br)[j];
        q->self_intersections = ((int *)sx)[j];
        for (size_t t = 0; t < VM_TARGET_MAX_TIMES; t++) {
            const int in = t < T;
            q->error[t] = in ? ((double *)e)[j * T + t] : NAN;
            q->slope[t] = in ? ((double *)sl)[j * T + t] : NAN;
            q->intercept[t] = in ? ((double *)ic)[j * T + t] : NAN;
            q->r[t] = in ? ((double *)r)[j * T + t] : NAN;
        }
        ((int *)start)[k] = ((int *)start)[j];
        ((int *)eval)[k] = ((int *)eval)[j];
        memmove((double *)x + k * (size_t)dim, (double *)x + j * (size_t)dim,
                sizeof(double) * (size_t)dim);
        memmove((double *)grad + k * (size_t)dim, (double *)grad + j * (size_t)dim,
                sizeof(double) * (size_t)dim);
        k++;
    }
    out->n = (int)k;
    out->start = start;
    out->eval = eval;
    out->x = x;
    out->grad = grad;
    out->res = res;
    start = eval = x = grad = NULL;
done:
    free(start);
    free(eval);
    free(x);
    free(cost);
    free(nmaj);
    free(obj);
    free(e);
    free(sl);
    free(ic);
    free(r);
    free(conv);
    free(wall);
    free(grad);
    free(gnorm);
    free(ver);
    free(br);
    free(sx);
    free(stg);
    vm_trial_log_close(L);
    return st;
}
