/* Prescribed fluid fields from CSV or HDF5 (see field.h). */
#include "io/field.h"
#include "io/h5.h"

#include <errno.h>
#include <hdf5.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static vm_status check_finite(const char *file, const double *v, int n_rows, int n_nodes,
                              vm_error *err)
{
    for (long j = 0; j < (long)n_rows * n_nodes; j++)
        if (!isfinite(v[j]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "%s: row %ld, node %ld: value %g is not finite", file,
                                j / n_nodes + 1, j % n_nodes, v[j]);
    return VM_OK;
}

static vm_status read_csv(const char *file, int n_nodes, double **values, int *n_rows,
                          vm_error *err)
{
    FILE *f = fopen(file, "r");
    if (!f)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot open: %s", file, strerror(errno));
    vm_status st = VM_OK;
    size_t cap = 0, rows = 0;
    double *v = NULL;
    char *line = NULL;
    size_t line_cap = 0;
    long lineno = 0;
    while (getline(&line, &line_cap, f) >= 0) {
        lineno++;
        char *p = line;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p == '#' || *p == '\n' || *p == '\r' || *p == '\0')
            continue;
        if (rows == cap) {
            cap = cap ? 2 * cap : 4;
            double *grown = realloc(v, sizeof(double) * cap * (size_t)n_nodes);
            if (!grown) {
                st = vm_error_set(err, VM_ERR_NOMEM, "%s: out of memory", file);
                goto done;
            }
            v = grown;
        }
        int count = 0;
        for (;;) {
            while (*p == ' ' || *p == '\t' || *p == ',')
                p++;
            if (*p == '\n' || *p == '\r' || *p == '\0')
                break;
            char *end;
            errno = 0;
            const double x = strtod(p, &end);
            /* A number must end at a separator: "0.5abc" is one bad value, not two. */
            const char *q = end;
            int ok = end != p && (*q == ' ' || *q == '\t' || *q == ',' || *q == '\n' ||
                                  *q == '\r' || *q == '\0');
            if (!ok)
                for (q = p; *q && *q != ' ' && *q != '\t' && *q != ',' && *q != '\n' && *q != '\r';)
                    q++;
            if (!ok || (errno == ERANGE && fabs(x) > 1.0)) {
                st = vm_error_set(err, VM_ERR_PARSE, "%s:%ld: value %d '%.*s' is %s (allowed: finite "
                                  "decimal numbers separated by spaces or commas)",
                                  file, lineno, count + 1, (int)(q - p > 40 ? 40 : q - p), p,
                                  ok ? "beyond the range of double" : "not a number");
                goto done;
            }
            if (count < n_nodes)
                v[rows * (size_t)n_nodes + (size_t)count] = x;
            count++;
            p = end;
        }
        if (count != n_nodes) {
            st = vm_error_set(err, VM_ERR_INVALID,
                              "%s:%ld: %d values, but the mesh has %d nodes (one value per "
                              "node per line)",
                              file, lineno, count, n_nodes);
            goto done;
        }
        rows++;
    }
    /* getline also returns -1 on a read error (a folder given as the file, an I/O error):
     * say so rather than "no values". */
    if (ferror(f))
        st = vm_error_set(err, VM_ERR_IO, "%s: cannot read: %s", file, strerror(errno));
    else if (rows == 0)
        st = vm_error_set(err, VM_ERR_INVALID, "%s: no values (expected %d per line)", file,
                          n_nodes);
done:
    free(line);
    fclose(f);
    if (st == VM_OK)
        st = check_finite(file, v, (int)rows, n_nodes, err);
    if (st != VM_OK) {
        free(v);
        return st;
    }
    *values = v;
    *n_rows = (int)rows;
    return VM_OK;
}

static vm_status read_h5(const char *file, const char *dataset, int n_nodes, double **values,
                         int *n_rows, vm_error *err)
{
    vm_status st = VM_OK;
    double *v = NULL;
    hid_t space = H5I_INVALID_HID, dset = H5I_INVALID_HID, type = H5I_INVALID_HID;
    hsize_t n_read = 0;
    /* The OS says why a file cannot be opened; HDF5 only that it failed. */
    FILE *probe = fopen(file, "rb");
    if (!probe)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot open: %s", file, strerror(errno));
    fclose(probe);
    hid_t fid = H5Fopen(file, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (fid < 0)
        return vm_error_set(err, VM_ERR_IO, "%s: not an HDF5 file, or a corrupt or truncated one",
                            file);
    if (H5Lexists(fid, dataset, H5P_DEFAULT) <= 0 ||
        (dset = H5Dopen2(fid, dataset, H5P_DEFAULT)) < 0) {
        st = vm_error_set(err, VM_ERR_INVALID, "%s: no dataset %s", file, dataset);
        goto done;
    }
    type = H5Dget_type(dset);
    const H5T_class_t cls = type >= 0 ? H5Tget_class(type) : H5T_NO_CLASS;
    if (cls != H5T_FLOAT && cls != H5T_INTEGER) {
        st = vm_error_set(err, VM_ERR_INVALID, "%s:%s: holds no numbers (allowed: a float or "
                          "integer dataset)", file, dataset);
        goto done;
    }
    space = H5Dget_space(dset);
    hsize_t dims[2] = {0, 0};
    const int rank = space >= 0 ? H5Sget_simple_extent_ndims(space) : -1;
    if (rank < 1 || rank > 2 || H5Sget_simple_extent_dims(space, dims, NULL) < 0) {
        st = vm_error_set(err, VM_ERR_INVALID, "%s:%s: expected N or T x N values", file, dataset);
        goto done;
    }
    const hsize_t rows = rank == 2 ? dims[0] : 1, cols = rank == 2 ? dims[1] : dims[0];
    if (cols != (hsize_t)n_nodes || rows == 0 || rows > 100000000) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s:%s: %llu x %llu values, but the mesh has %d nodes", file, dataset,
                          (unsigned long long)rows, (unsigned long long)cols, n_nodes);
        goto done;
    }
    v = malloc(sizeof(double) * rows * cols);
    if (!v) {
        st = vm_error_set(err, VM_ERR_NOMEM, "%s: out of memory", file);
        goto done;
    }
    if (H5Dread(dset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v) < 0) {
        st = vm_error_set(err, VM_ERR_IO, "%s:%s: cannot read (corrupt file?)", file, dataset);
        goto done;
    }
    st = check_finite(file, v, (int)rows, n_nodes, err);
    n_read = rows;
done:
    if (type >= 0)
        H5Tclose(type);
    if (space >= 0)
        H5Sclose(space);
    if (dset >= 0)
        H5Dclose(dset);
    H5Fclose(fid);
    if (st != VM_OK) {
        free(v);
        return st;
    }
    *values = v;
    *n_rows = (int)n_read;
    return VM_OK;
}

vm_status vm_field_read(const char *file, const char *dataset, int n_nodes, double **values,
                        int *n_rows, vm_error *err)
{
    *values = NULL;
    *n_rows = 0;
    if (!dataset)
        return read_csv(file, n_nodes, values, n_rows, err);
    vm_h5_quiet_state quiet;
    vm_h5_quiet_begin(&quiet);
    const vm_status st = read_h5(file, dataset, n_nodes, values, n_rows, err);
    vm_h5_quiet_end(&quiet);
    return st;
}
