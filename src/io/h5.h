/* Internal HDF5 helpers for result files: whole arrays, attributes, and time series that
 * grow one output time at a time (chunked, extendible), so a run that stops early leaves
 * every finished time readable. Every call checks HDF5's return value and reports through
 * vm_error; none prints. */
#ifndef VM_IO_H5_H
#define VM_IO_H5_H

#include <hdf5.h>

#include "veinmorph/status.h"

/* HDF5 prints its error stack on stderr by default (a corrupt file gave eleven lines before
 * our one). A library call that uses HDF5 turns that printing off on its own thread for as
 * long as it runs and puts the caller's setting back on the way out, so the process-wide
 * (in a thread-safe HDF5: per-thread) state is as the caller left it. */
typedef struct vm_h5_quiet_state {
    H5E_auto2_t func;
    void *data;
    int saved; /* 0 when H5Eget_auto2 failed: nothing to put back */
} vm_h5_quiet_state;

void vm_h5_quiet_begin(vm_h5_quiet_state *saved);
void vm_h5_quiet_end(const vm_h5_quiet_state *saved);

/* Turns the printing off for good on the calling thread: for programs (the command line at
 * its start, tests), never called by the library. */
void vm_h5_quiet(void);

/* Creates (truncating) a result file; the caller closes it with H5Fclose. */
vm_status vm_h5_create(const char *path, hid_t *file, vm_error *err);

/* Creates group `name` under loc (e.g. "mesh"); close with H5Gclose. */
vm_status vm_h5_group(hid_t loc, const char *name, hid_t *group, vm_error *err);

/* Writes a whole array of `rank` dims; type is a native memory type (H5T_NATIVE_DOUBLE,
 * H5T_NATIVE_INT32, H5T_NATIVE_UINT8), stored as the matching little-endian file type. */
vm_status vm_h5_write(hid_t loc, const char *name, hid_t type, int rank, const hsize_t *dims,
                      const void *data, vm_error *err);

/* Writes n strings as a 1-D dataset of fixed-length strings (the longest sets the size). */
vm_status vm_h5_write_strings(hid_t loc, const char *name, int n, const char *const *strings,
                              vm_error *err);

vm_status vm_h5_attr_double(hid_t loc, const char *name, double value, vm_error *err);
vm_status vm_h5_attr_int(hid_t loc, const char *name, long long value, vm_error *err);
vm_status vm_h5_attr_string(hid_t loc, const char *name, const char *value, vm_error *err);
/* A scalar string attribute stored as a variable-length UTF-8 string (h5py reads it as
 * str). The form for every new string attribute; the older ones above stay fixed-length
 * ASCII so that existing readers see what they always saw. */
vm_status vm_h5_attr_text(hid_t loc, const char *name, const char *value, vm_error *err);

/* Gives dataset (or group) `dset` its `units` and `description` attributes, both
 * variable-length UTF-8 strings. units names the unit of the stored numbers ("1" for
 * counts, flags and ratios); description says what one element is. Replaces earlier
 * values, so it may be called again. */
vm_status vm_h5_describe(hid_t dset, const char *units, const char *description,
                         vm_error *err);

/* The same for the dataset at `path` under loc (e.g. "flow/time"), opened and closed here. */
vm_status vm_h5_describe_at(hid_t loc, const char *path, const char *units,
                            const char *description, vm_error *err);

/* Provenance attributes at `loc` (a file's root): git_commit (of the source tree the
 * program was built from, "unknown" outside a git checkout), created (UTC, ISO 8601),
 * host, and command_line (as the caller gives it; "" for NULL, e.g. a library caller). */
vm_status vm_h5_provenance(hid_t loc, const char *command_line, vm_error *err);

/* A dataset that grows along its first axis, one row (the trailing dims) per append. */
typedef struct vm_h5_series {
    hid_t dset;
    hid_t type;
    int rank;               /* 1 + number of trailing dims */
    hsize_t dims[3];        /* current size; dims[0] rows */
} vm_h5_series;

vm_status vm_h5_series_create(hid_t loc, const char *name, hid_t type, int n_tail,
                              const hsize_t *tail, vm_h5_series *series, vm_error *err);
vm_status vm_h5_series_append(vm_h5_series *series, const void *row, vm_error *err);
/* A series that owns nothing yet; closing it is a no-op. */
#define VM_H5_SERIES_INIT {.dset = H5I_INVALID_HID}

/* Closes the dataset; safe on VM_H5_SERIES_INIT. */
void vm_h5_series_close(vm_h5_series *series);

#endif
