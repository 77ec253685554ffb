/* veinmorph info: what a result file holds — its completeness, parameters, groups and
 * datasets with their shapes, and the summary attributes (tau, regression peak). */
#include <hdf5.h>
#include <stdio.h>
#include <string.h>

#include "cli/cli.h"
#include "io/h5.h"

static const char info_help[] =
    "usage: veinmorph info OUT.h5\n"
    "\n"
    "Prints what a result file holds: whether the run completed, every attribute\n"
    "(the scene parameters as given and defaulted, the version, wall times, tau, h),\n"
    "and every dataset with its shape. Reads only; exit 1 if the file cannot be read.\n";

/* Prints one attribute's value as text: numbers, strings and short numeric arrays. */
static herr_t print_attr(hid_t loc, const char *name, const H5A_info_t *info, void *indent)
{
    (void)info;
    hid_t attr = H5Aopen(loc, name, H5P_DEFAULT);
    if (attr < 0)
        return 0;
    hid_t type = H5Aget_type(attr), space = H5Aget_space(attr);
    const hssize_t n = H5Sget_simple_extent_npoints(space);
    printf("%s%s = ", (const char *)indent, name);
    const H5T_class_t cls = H5Tget_class(type);
    if (cls == H5T_STRING && !H5Tis_variable_str(type)) {
        const size_t len = H5Tget_size(type);
        char buf[4096];
        hid_t mt = H5Tcopy(type);
        if (len < sizeof buf && H5Aread(attr, mt, buf) >= 0) {
            buf[len] = '\0';
            printf("%s", buf);
        }
        H5Tclose(mt);
    } else if ((cls == H5T_FLOAT || cls == H5T_INTEGER) && n >= 1 && n <= 16) {
        double v[16];
        if (H5Aread(attr, H5T_NATIVE_DOUBLE, v) >= 0)
            for (hssize_t j = 0; j < n; j++)
                printf(j ? " %.10g" : "%.10g", v[j]);
    } else {
        printf("(%lld values)", (long long)n);
    }
    putchar('\n');
    H5Sclose(space);
    H5Tclose(type);
    H5Aclose(attr);
    return 0;
}

static herr_t print_object(hid_t root, const char *name, const H5O_info_t *info, void *data)
{
    (void)data;
    if (strcmp(name, ".") == 0)
        return 0;
    if (info->type == H5O_TYPE_GROUP) {
        printf("/%s/\n", name);
        hid_t g = H5Gopen2(root, name, H5P_DEFAULT);
        if (g >= 0) {
            H5Aiterate2(g, H5_INDEX_NAME, H5_ITER_INC, NULL, print_attr, "    ");
            H5Gclose(g);
        }
    } else if (info->type == H5O_TYPE_DATASET) {
        hid_t d = H5Dopen2(root, name, H5P_DEFAULT);
        if (d < 0)
            return 0;
        hid_t space = H5Dget_space(d);
        hsize_t dims[8];
        const int rank = H5Sget_simple_extent_dims(space, dims, NULL);
        printf("/%s  (", name);
        for (int r = 0; r < rank; r++)
            printf(r ? " x %llu" : "%llu", (unsigned long long)dims[r]);
        printf(")\n");
        H5Aiterate2(d, H5_INDEX_NAME, H5_ITER_INC, NULL, print_attr, "    ");
        H5Sclose(space);
        H5Dclose(d);
    }
    return 0;
}

int vm_cli_info(int argc, char **argv)
{
    if (argc >= 1 && (strcmp(argv[0], "--help") == 0 || strcmp(argv[0], "-h") == 0)) {
        fputs(info_help, stdout);
        return VM_EXIT_OK;
    }
    if (argc != 1)
        return vm_cli_usage("info", "expects exactly one result file (see --help)");
    vm_h5_quiet();
    const char *path = argv[0];
    hid_t file = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (file < 0) {
        vm_error err;
        vm_error_set(&err, VM_ERR_IO, "%s: not a readable HDF5 file", path);
        return vm_cli_fail(&err);
    }
    long long complete = 0;
    if (H5Aexists(file, "complete") > 0) {
        hid_t a = H5Aopen(file, "complete", H5P_DEFAULT);
        if (a >= 0) {
            H5Aread(a, H5T_NATIVE_LLONG, &complete);
            H5Aclose(a);
        }
    }
    printf("%s: %s\n", path,
           complete ? "complete run" : "INCOMPLETE: the run did not finish; data are partial");
    /* A run whose shapes pass through themselves says so before anything else. */
    long long n_self = 0;
    if (H5Aexists(file, "self_intersecting_times") > 0) {
        hid_t a = H5Aopen(file, "self_intersecting_times", H5P_DEFAULT);
        if (a >= 0) {
            H5Aread(a, H5T_NATIVE_LLONG, &n_self);
            H5Aclose(a);
        }
    }
    if (n_self > 0)
        printf("%s: SELF-INTERSECTING: the sheet passes through itself at %lld output times "
               "(/shape/self_intersections): not a physical shape\n",
               path, n_self);
    H5Aiterate2(file, H5_INDEX_NAME, H5_ITER_INC, NULL, print_attr, "  ");
    H5Ovisit2(file, H5_INDEX_NAME, H5_ITER_INC, print_object, NULL, H5O_INFO_BASIC);
    H5Fclose(file);
    return VM_EXIT_OK;
}
