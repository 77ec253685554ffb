/* Targets of the inverse design: a Gaussian-curvature field on the interior nodes at one or
 * more times, from values, a named preset, a result file or a CSV file; and the relative
 * L2 error against it. */
#include <hdf5.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "io/field.h"
#include "veinmorph/inverse_target.h"

#define VM_PI 3.14159265358979323846

static const char *const preset_names[] = {[VM_PRESET_BOWL] = "bowl",
                                           [VM_PRESET_SADDLE] = "saddle",
                                           [VM_PRESET_ALTERNATING] = "alternating"};

const char *vm_target_preset_name(vm_target_preset p)
{
    return (unsigned)p < 3 ? preset_names[p] : NULL;
}

vm_status vm_target_preset_from_name(const char *name, vm_target_preset *out)
{
    for (int j = 0; name && j < 3; j++)
        if (strcmp(name, preset_names[j]) == 0) {
            *out = (vm_target_preset)j;
            return VM_OK;
        }
    return VM_ERR_INVALID;
}

void vm_target_destroy(vm_target *t)
{
    if (!t)
        return;
    free(t->K);
    free(t->interior);
    free(t);
}

static vm_status check_times(int n_times, const double *times, const double *weights,
                             vm_error *err)
{
    if (n_times < 1 || n_times > VM_TARGET_MAX_TIMES)
        return vm_error_set(err, VM_ERR_INVALID, "target.times: %d times (allowed: 1 .. %d)",
                            n_times, VM_TARGET_MAX_TIMES);
    double wsum = 0.0;
    for (int j = 0; j < n_times; j++) {
        if (!(isfinite(times[j]) && times[j] > 0))
            return vm_error_set(err, VM_ERR_INVALID,
                                "target.times: time %g must be positive and finite (the sheet "
                                "is flat at t = 0)",
                                times[j]);
        if (j > 0 && !(times[j] > times[j - 1]))
            return vm_error_set(err, VM_ERR_INVALID,
                                "target.times: %g after %g: times must increase", times[j],
                                times[j - 1]);
        const double w = weights ? weights[j] : 1.0;
        if (!(isfinite(w) && w >= 0))
            return vm_error_set(err, VM_ERR_INVALID,
                                "target.weights: weight %g at t = %g must be finite and >= 0", w,
                                times[j]);
        wsum += w;
    }
    if (!(wsum > 0))
        return vm_error_set(err, VM_ERR_INVALID,
                            "target.weights: all weights are 0 (give at least one positive)");
    return VM_OK;
}

vm_status vm_target_create(const vm_mesh *mesh, int n_times, const double *times,
                           const double *weights, const double *K, vm_target **out,
                           vm_error *err)
{
    if (!out || !mesh || !times || !K)
        return vm_error_set(err, VM_ERR_INVALID, "vm_target_create: NULL argument");
    *out = NULL;
    vm_status st = check_times(n_times, times, weights, err);
    if (st != VM_OK)
        return st;
    const int N = mesh->n_nodes;
    vm_target *t = calloc(1, sizeof *t);
    if (!t)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    t->n_nodes = N;
    t->n_times = n_times;
    t->K = malloc(sizeof(double) * (size_t)N * (size_t)n_times);
    t->interior = malloc((size_t)N);
    if (!t->K || !t->interior) {
        vm_target_destroy(t);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    for (int v = 0; v < N; v++)
        t->interior[v] = !mesh->boundary[v];
    for (int j = 0; j < n_times; j++) {
        t->times[j] = times[j];
        t->weights[j] = weights ? weights[j] : 1.0;
        double nrm = 0.0;
        for (int v = 0; v < N; v++) {
            const double k = K[(size_t)j * N + v];
            if (!t->interior[v]) {
                t->K[(size_t)j * N + v] = 0.0;
                continue;
            }
            if (!isfinite(k)) {
                const int *l = mesh->lattice + 2 * v;
                vm_target_destroy(t);
                return vm_error_set(err, VM_ERR_NUMERIC,
                                    "target at t = %g: node %d (k=%d, i=%d) has value %g; every "
                                    "interior value must be finite",
                                    times[j], v, l[0], l[1], k);
            }
            t->K[(size_t)j * N + v] = k;
            nrm += k * k;
        }
        t->norm[j] = sqrt(nrm);
        if (!(t->norm[j] > 0)) {
            vm_target_destroy(t);
            return vm_error_set(err, VM_ERR_INVALID,
                                "target at t = %g is zero on every interior node: the relative "
                                "error ||K - K*|| / ||K*|| is undefined (choose a nonzero field)",
                                times[j]);
        }
    }
    *out = t;
    return VM_OK;
}

vm_status vm_target_from_preset(const vm_mesh *mesh, vm_target_preset preset, double amplitude,
                                double periods, int n_times, const double *times,
                                const double *weights, vm_target **out, vm_error *err)
{
    *out = NULL;
    if (!(isfinite(amplitude) && amplitude != 0))
        return vm_error_set(err, VM_ERR_INVALID,
                            "target.amplitude = %g must be finite and nonzero", amplitude);
    if (preset == VM_PRESET_ALTERNATING && !(isfinite(periods) && periods > 0))
        return vm_error_set(err, VM_ERR_INVALID, "target.periods = %g must be positive",
                            periods);
    if ((unsigned)preset > VM_PRESET_ALTERNATING)
        return vm_error_set(err, VM_ERR_INVALID, "target.preset: unknown preset %d",
                            (int)preset);
    vm_status st = check_times(n_times, times, weights, err);
    if (st != VM_OK)
        return st;
    const int N = mesh->n_nodes;
    double *K = malloc(sizeof(double) * (size_t)N * (size_t)n_times);
    if (!K)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    double xmin = INFINITY, xmax = -INFINITY;
    for (int v = 0; v < N; v++) {
        xmin = fmin(xmin, mesh->xy[2 * v]);
        xmax = fmax(xmax, mesh->xy[2 * v]);
    }
    for (int v = 0; v < N; v++) {
        double k = amplitude;
        if (preset == VM_PRESET_SADDLE)
            k = -amplitude;
        else if (preset == VM_PRESET_ALTERNATING)
            k = amplitude * cos(2 * VM_PI * periods * (mesh->xy[2 * v] - xmin) / (xmax - xmin));
        for (int j = 0; j < n_times; j++)
            K[(size_t)j * N + v] = k;
    }
    st = vm_target_create(mesh, n_times, times, weights, K, out, err);
    free(K);
    return st;
}

/* Reads a 1-D float dataset whole; *n its length. */
static vm_status read_vector(hid_t fid, const char *file, const char *name, double **out, int *n,
                             vm_error *err)
{
    *out = NULL;
    if (H5Lexists(fid, "/flow", H5P_DEFAULT) <= 0 || H5Lexists(fid, name, H5P_DEFAULT) <= 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "%s: no dataset %s (needed to find the rows of the target times)",
                            file, name);
    hid_t d = H5Dopen2(fid, name, H5P_DEFAULT);
    if (d < 0)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot open %s", file, name);
    hid_t sp = H5Dget_space(d);
    hsize_t dims[2] = {0, 0};
    vm_status st = VM_OK;
    if (sp < 0 || H5Sget_simple_extent_ndims(sp) != 1 ||
        H5Sget_simple_extent_dims(sp, dims, NULL) < 0) {
        st = vm_error_set(err, VM_ERR_INVALID, "%s:%s: expected one value per row", file, name);
    } else {
        *out = malloc(sizeof(double) * (dims[0] ? dims[0] : 1));
        if (!*out)
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        else if (dims[0] && H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, *out) < 0)
            st = vm_error_set(err, VM_ERR_IO, "%s:%s: cannot read", file, name);
        *n = (int)dims[0];
    }
    if (sp >= 0)
        H5Sclose(sp);
    H5Dclose(d);
    if (st != VM_OK) {
        free(*out);
        *out = NULL;
    }
    return st;
}

/* When the file holds /mesh/lattice, it must name the same (k, i) for every node. */
static vm_status check_lattice(hid_t fid, const char *file, const vm_mesh *mesh, vm_error *err)
{
    if (H5Lexists(fid, "/mesh", H5P_DEFAULT) <= 0 ||
        H5Lexists(fid, "/mesh/lattice", H5P_DEFAULT) <= 0)
        return VM_OK;
    hid_t d = H5Dopen2(fid, "/mesh/lattice", H5P_DEFAULT);
    if (d < 0)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot open /mesh/lattice", file);
    hid_t sp = H5Dget_space(d);
    hsize_t dims[2] = {0, 0};
    vm_status st = VM_OK;
    int *lat = NULL;
    if (sp < 0 || H5Sget_simple_extent_ndims(sp) != 2 ||
        H5Sget_simple_extent_dims(sp, dims, NULL) < 0 || dims[1] != 2) {
        st = vm_error_set(err, VM_ERR_INVALID, "%s:/mesh/lattice: expected N x 2", file);
        goto done;
    }
    if (dims[0] != (hsize_t)mesh->n_nodes) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: its mesh has %llu nodes, the scene's %d (midline %d, half_rows "
                          "%d): the target must come from a run on the same mesh",
                          file, (unsigned long long)dims[0], mesh->n_nodes, mesh->midline,
                          mesh->half_rows);
        goto done;
    }
    lat = malloc(sizeof(int) * 2 * (size_t)mesh->n_nodes);
    if (!lat) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    if (H5Dread(d, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, lat) < 0) {
        st = vm_error_set(err, VM_ERR_IO, "%s:/mesh/lattice: cannot read", file);
        goto done;
    }
    for (int v = 0; v < mesh->n_nodes; v++)
        if (lat[2 * v] != mesh->lattice[2 * v] || lat[2 * v + 1] != mesh->lattice[2 * v + 1]) {
            st = vm_error_set(err, VM_ERR_INVALID,
                              "%s: node %d is (k=%d, i=%d) there but (k=%d, i=%d) on the scene's "
                              "mesh: the target must come from a run on the same mesh",
                              file, v, lat[2 * v], lat[2 * v + 1], mesh->lattice[2 * v],
                              mesh->lattice[2 * v + 1]);
            break;
        }
done:
    free(lat);
    if (sp >= 0)
        H5Sclose(sp);
    H5Dclose(d);
    return st;
}

vm_status vm_target_read_h5(const vm_mesh *mesh, const char *file, const char *dataset,
                            int n_times, const double *times, const double *weights,
                            vm_target **out, vm_error *err)
{
    *out = NULL;
    vm_status st = check_times(n_times, times, weights, err);
    if (st != VM_OK)
        return st;
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    hid_t fid = H5Fopen(file, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (fid < 0)
        return vm_error_set(err, VM_ERR_IO, "%s: not a readable HDF5 file", file);
    double *ft = NULL, *values = NULL, *K = NULL;
    int n_ft = 0, n_rows = 0;
    st = check_lattice(fid, file, mesh, err);
    if (st == VM_OK)
        st = read_vector(fid, file, "/flow/time", &ft, &n_ft, err);
    H5Fclose(fid);
    if (st != VM_OK)
        goto done;
    st = vm_field_read(file, dataset, mesh->n_nodes, &values, &n_rows, err);
    if (st != VM_OK) {
        vm_error_prefix(err, "target: ");
        goto done;
    }
    const int N = mesh->n_nodes;
    K = malloc(sizeof(double) * (size_t)N * (size_t)n_times);
    if (!K) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    for (int j = 0; j < n_times; j++) {
        int row = -1;
        for (int r = 0; r < n_ft && r < n_rows; r++)
            if (fabs(ft[r] - times[j]) <= 1e-9 * fmax(1.0, fabs(times[j])))
                row = r;
        if (row < 0) {
            st = vm_error_set(err, VM_ERR_INVALID,
                              "%s: no row of %s at t = %g (/flow/time has %d times from %g to "
                              "%g)",
                              file, dataset, times[j], n_ft, n_ft ? ft[0] : NAN,
                              n_ft ? ft[n_ft - 1] : NAN);
            goto done;
        }
        memcpy(K + (size_t)j * N, values + (size_t)row * N, sizeof(double) * (size_t)N);
    }
    st = vm_target_create(mesh, n_times, times, weights, K, out, err);
done:
    free(ft);
    free(values);
    free(K);
    return st;
}

vm_status vm_target_read_csv(const vm_mesh *mesh, const char *file, int n_times,
                             const double *times, const double *weights, vm_target **out,
                             vm_error *err)
{
    *out = NULL;
    vm_status st = check_times(n_times, times, weights, err);
    if (st != VM_OK)
        return st;
    double *values = NULL, *K = NULL;
    int n_rows = 0;
    st = vm_field_read(file, NULL, mesh->n_nodes, &values, &n_rows, err);
    if (st != VM_OK) {
        vm_error_prefix(err, "target: ");
        return st;
    }
    const int N = mesh->n_nodes;
    if (n_rows != 1 && n_rows != n_times) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: %d rows, but %d target times (give one row, or one per time)",
                          file, n_rows, n_times);
        goto done;
    }
    K = malloc(sizeof(double) * (size_t)N * (size_t)n_times);
    if (!K) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    for (int j = 0; j < n_times; j++)
        memcpy(K + (size_t)j * N, values + (size_t)(n_rows == 1 ? 0 : j) * N,
               sizeof(double) * (size_t)N);
    st = vm_target_create(mesh, n_times, times, weights, K, out, err);
done:
    free(values);
    free(K);
    return st;
}

double vm_target_relative_error(const vm_target *t, int j, const double *K)
{
    const int N = t->n_nodes;
    const double *Ks = t->K + (size_t)j * N;
    double s = 0.0;
    for (int v = 0; v < N; v++)
        if (t->interior[v]) {
            const double d = K[v] - Ks[v];
            s += d * d;
        }
    return sqrt(s) / t->norm[j];
}
