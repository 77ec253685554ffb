/* HDF5 result-file helpers (see h5.h). */
#include "io/h5.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "vm_git.h"

void vm_h5_quiet(void)
{
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
}

void vm_h5_quiet_begin(vm_h5_quiet_state *saved)
{
    saved->saved = H5Eget_auto2(H5E_DEFAULT, &saved->func, &saved->data) >= 0;
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
}

void vm_h5_quiet_end(const vm_h5_quiet_state *saved)
{
    if (saved->saved)
        H5Eset_auto2(H5E_DEFAULT, saved->func, saved->data);
}

/* The file type that stores a native memory type, fixed little-endian so files are alike
 * on every machine. */
static hid_t file_type(hid_t mem)
{
    if (H5Tequal(mem, H5T_NATIVE_DOUBLE) > 0)
        return H5T_IEEE_F64LE;
    if (H5Tequal(mem, H5T_NATIVE_INT32) > 0)
        return H5T_STD_I32LE;
    if (H5Tequal(mem, H5T_NATIVE_UINT8) > 0)
        return H5T_STD_U8LE;
    if (H5Tequal(mem, H5T_NATIVE_INT64) > 0)
        return H5T_STD_I64LE;
    return H5I_INVALID_HID;
}

vm_status vm_h5_create(const char *path, hid_t *file, vm_error *err)
{
    /* Ask the OS first: HDF5's own message for a missing folder or full disk is vague. */
    FILE *probe = fopen(path, "wb");
    if (!probe)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot create: %s", path, strerror(errno));
    fclose(probe);
    *file = H5Fcreate(path, H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    if (*file < 0)
        return vm_error_set(err, VM_ERR_IO, "%s: HDF5 cannot create the file", path);
    return VM_OK;
}

vm_status vm_h5_group(hid_t loc, const char *name, hid_t *group, vm_error *err)
{
    *group = H5Gcreate2(loc, name, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    if (*group < 0)
        return vm_error_set(err, VM_ERR_IO, "HDF5: cannot create group %s", name);
    return VM_OK;
}

vm_status vm_h5_write(hid_t loc, const char *name, hid_t type, int rank, const hsize_t *dims,
                      const void *data, vm_error *err)
{
    vm_status st = VM_OK;
    hid_t space = H5Screate_simple(rank, dims, NULL);
    hid_t dset = H5I_INVALID_HID;
    if (space < 0) {
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot make the dataspace of %s", name);
        goto done;
    }
    dset = H5Dcreate2(loc, name, file_type(type), space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    if (dset < 0) {
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot create dataset %s", name);
        goto done;
    }
    hsize_t total = 1;
    for (int r = 0; r < rank; r++)
        total *= dims[r];
    if (total > 0 && H5Dwrite(dset, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot write dataset %s (disk full?)", name);
done:
    if (dset >= 0)
        H5Dclose(dset);
    if (space >= 0)
        H5Sclose(space);
    return st;
}

vm_status vm_h5_write_strings(hid_t loc, const char *name, int n, const char *const *strings,
                              vm_error *err)
{
    size_t width = 1;
    for (int j = 0; j < n; j++)
        if (strlen(strings[j]) + 1 > width)
            width = strlen(strings[j]) + 1;
    char *buf = calloc((size_t)(n > 0 ? n : 1), width);
    if (!buf)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory writing %s", name);
    for (int j = 0; j < n; j++)
        memcpy(buf + (size_t)j * width, strings[j], strlen(strings[j]));
    vm_status st = VM_OK;
    hid_t type = H5Tcopy(H5T_C_S1);
    const hsize_t dims[1] = {(hsize_t)n};
    hid_t space = H5Screate_simple(1, dims, NULL);
    hid_t dset = H5I_INVALID_HID;
    if (type < 0 || space < 0 || H5Tset_size(type, width) < 0 ||
        H5Tset_strpad(type, H5T_STR_NULLTERM) < 0 ||
        (dset = H5Dcreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT)) < 0 ||
        (n > 0 && H5Dwrite(dset, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) < 0))
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot write string dataset %s", name);
    if (dset >= 0)
        H5Dclose(dset);
    if (space >= 0)
        H5Sclose(space);
    if (type >= 0)
        H5Tclose(type);
    free(buf);
    return st;
}

static vm_status write_attr(hid_t loc, const char *name, hid_t ftype, hid_t mtype,
                            const void *value, vm_error *err)
{
    vm_status st = VM_OK;
    hid_t space = H5Screate(H5S_SCALAR);
    hid_t attr = H5I_INVALID_HID;
    if (space < 0) {
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot make the dataspace of attribute %s", name);
        goto done;
    }
    if (H5Aexists(loc, name) > 0 && H5Adelete(loc, name) < 0) {
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot replace attribute %s", name);
        goto done;
    }
    attr = H5Acreate2(loc, name, ftype, space, H5P_DEFAULT, H5P_DEFAULT);
    if (attr < 0 || H5Awrite(attr, mtype, value) < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot write attribute %s", name);
done:
    if (attr >= 0)
        H5Aclose(attr);
    if (space >= 0)
        H5Sclose(space);
    return st;
}

vm_status vm_h5_attr_double(hid_t loc, const char *name, double value, vm_error *err)
{
    return write_attr(loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &value, err);
}

vm_status vm_h5_attr_int(hid_t loc, const char *name, long long value, vm_error *err)
{
    const int64_t v = value;
    return write_attr(loc, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &v, err);
}

vm_status vm_h5_attr_string(hid_t loc, const char *name, const char *value, vm_error *err)
{
    hid_t type = H5Tcopy(H5T_C_S1);
    if (type < 0)
        return vm_error_set(err, VM_ERR_IO, "HDF5: cannot make a string type");
    vm_status st;
    if (H5Tset_size(type, strlen(value) + 1) < 0 || H5Tset_strpad(type, H5T_STR_NULLTERM) < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot size string attribute %s", name);
    else
        st = write_attr(loc, name, type, type, value, err);
    H5Tclose(type);
    return st;
}

vm_status vm_h5_attr_text(hid_t loc, const char *name, const char *value, vm_error *err)
{
    hid_t type = H5Tcopy(H5T_C_S1);
    if (type < 0)
        return vm_error_set(err, VM_ERR_IO, "HDF5: cannot make a string type");
    vm_status st;
    if (H5Tset_size(type, H5T_VARIABLE) < 0 || H5Tset_cset(type, H5T_CSET_UTF8) < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot make the type of attribute %s", name);
    else {
        const char *v = value ? value : "";
        st = write_attr(loc, name, type, type, &v, err);
    }
    H5Tclose(type);
    return st;
}

vm_status vm_h5_describe(hid_t dset, const char *units, const char *description,
                         vm_error *err)
{
    vm_status st = vm_h5_attr_text(dset, "units", units, err);
    if (st == VM_OK)
        st = vm_h5_attr_text(dset, "description", description, err);
    return st;
}

vm_status vm_h5_describe_at(hid_t loc, const char *path, const char *units,
                            const char *description, vm_error *err)
{
    hid_t d = H5Oopen(loc, path, H5P_DEFAULT);
    if (d < 0)
        return vm_error_set(err, VM_ERR_IO, "HDF5: cannot open %s to describe it", path);
    vm_status st = vm_h5_describe(d, units, description, err);
    if (st != VM_OK)
        vm_error_prefix(err, "%s: ", path);
    H5Oclose(d);
    return st;
}

vm_status vm_h5_provenance(hid_t loc, const char *command_line, vm_error *err)
{
    char created[32] = "unknown", host[256] = "unknown";
    const time_t now = time(NULL);
    struct tm utc;
    if (now != (time_t)-1 && gmtime_r(&now, &utc))
        strftime(created, sizeof created, "%Y-%m-%dT%H:%M:%SZ", &utc);
    if (gethostname(host, sizeof host) != 0)
        snprintf(host, sizeof host, "unknown");
    host[sizeof host - 1] = '\0';
    vm_status st;
    if ((st = vm_h5_attr_text(loc, "git_commit", VM_GIT_COMMIT, err)) != VM_OK ||
        (st = vm_h5_attr_text(loc, "created", created, err)) != VM_OK ||
        (st = vm_h5_attr_text(loc, "host", host, err)) != VM_OK)
        return st;
    return vm_h5_attr_text(loc, "command_line", command_line ? command_line : "", err);
}

vm_status vm_h5_series_create(hid_t loc, const char *name, hid_t type, int n_tail,
                              const hsize_t *tail, vm_h5_series *s, vm_error *err)
{
    memset(s, 0, sizeof *s);
    s->dset = H5I_INVALID_HID;
    s->type = type;
    s->rank = 1 + n_tail;
    hsize_t maxdims[3] = {H5S_UNLIMITED, 0, 0}, chunk[3] = {1, 1, 1};
    hsize_t row = 1;
    for (int r = 0; r < n_tail; r++) {
        s->dims[1 + r] = maxdims[1 + r] = chunk[1 + r] = tail[r];
        row *= tail[r];
    }
    /* Chunks of whole rows, a few rows each for short rows, so appends touch one chunk. */
    chunk[0] = row >= 4096 ? 1 : 4096 / (row > 0 ? row : 1);
    vm_status st = VM_OK;
    hid_t space = H5Screate_simple(s->rank, s->dims, maxdims);
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    if (space < 0 || dcpl < 0 || H5Pset_chunk(dcpl, s->rank, chunk) < 0) {
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot lay out time series %s", name);
        goto done;
    }
    s->dset = H5Dcreate2(loc, name, file_type(type), space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    if (s->dset < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot create time series %s", name);
done:
    if (dcpl >= 0)
        H5Pclose(dcpl);
    if (space >= 0)
        H5Sclose(space);
    return st;
}

vm_status vm_h5_series_append(vm_h5_series *s, const void *row, vm_error *err)
{
    hsize_t start[3] = {s->dims[0], 0, 0}, count[3];
    for (int r = 0; r < s->rank; r++)
        count[r] = r == 0 ? 1 : s->dims[r];
    hsize_t grown[3] = {s->dims[0] + 1, s->dims[1], s->dims[2]};
    if (H5Dset_extent(s->dset, grown) < 0)
        return vm_error_set(err, VM_ERR_IO, "HDF5: cannot extend a time series");
    vm_status st = VM_OK;
    hid_t fspace = H5Dget_space(s->dset);
    hid_t mspace = H5Screate_simple(s->rank, count, NULL);
    if (fspace < 0 || mspace < 0 ||
        H5Sselect_hyperslab(fspace, H5S_SELECT_SET, start, NULL, count, NULL) < 0 ||
        H5Dwrite(s->dset, s->type, mspace, fspace, H5P_DEFAULT, row) < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot append to a time series (disk full?)");
    else
        s->dims[0]++;
    if (mspace >= 0)
        H5Sclose(mspace);
    if (fspace >= 0)
        H5Sclose(fspace);
    return st;
}

void vm_h5_series_close(vm_h5_series *s)
{
    if (s && s->dset >= 0) {
        H5Dclose(s->dset);
        s->dset = H5I_INVALID_HID;
    }
}
