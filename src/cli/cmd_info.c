/* veinmorph info: what a result file holds — its completeness, parameters, groups and
 * datasets with their shapes, and the summary attributes (tau, regression peak). */
#include <getopt.h>
#include <hdf5.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cli/cli.h"
#include "io/h5.h"

static const char info_help[] =
    "usage: veinmorph info OUT.h5 [--json]\n"
    "\n"
    "Prints what a result file holds: whether the run completed, every attribute\n"
    "(the scene parameters as given and defaulted, the version, wall times, tau, h),\n"
    "and every dataset with its shape. Reads only; exit 2 if the file cannot be read.\n"
    "\n"
    "  --json          the same as one JSON object, for scripts: {\"file\", \"complete\",\n"
    "                  \"attributes\": {NAME: VALUE}, \"objects\": [{\"path\", \"type\":\n"
    "                  \"group\"|\"dataset\", \"shape\" (datasets), \"attributes\"}]}; a\n"
    "                  number is a JSON number (NaN and infinities null), up to 16 numbers\n"
    "                  a list, a longer attribute {\"n_values\": N}\n"
    "  -V, --version   the program version\n";

/* Prints one attribute's value as text: numbers, strings and short numeric arrays. */
/* A root attribute read as `type` into out, left as it is when the file has none (older
 * files lack the newer ones) or it cannot be read. */
static void root_attr(hid_t file, const char *name, hid_t type, void *out)
{
    if (H5Aexists(file, name) <= 0)
        return;
    hid_t a = H5Aopen(file, name, H5P_DEFAULT);
    if (a >= 0) {
        H5Aread(a, type, out);
        H5Aclose(a);
    }
}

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
    } else if (cls == H5T_STRING && n == 1) {
        /* A variable-length string (units, description, provenance). */
        char *text = NULL;
        hid_t mt = H5Tcopy(H5T_C_S1);
        if (mt >= 0 && H5Tset_size(mt, H5T_VARIABLE) >= 0 &&
            H5Tset_cset(mt, H5Tget_cset(type)) >= 0 && H5Aread(attr, mt, &text) >= 0 && text) {
            printf("%s", text);
            H5free_memory(text);
        }
        if (mt >= 0)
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

/* ---- --json: the same content as one JSON object. ---- */

/* A JSON string: quotes, backslashes and control characters escaped; other bytes as they
 * are (the file's strings are ASCII or UTF-8). */
static void json_string(const char *text)
{
    putchar('"');
    for (const unsigned char *c = (const unsigned char *)text; *c; c++) {
        if (*c == '"' || *c == '\\')
            printf("\\%c", *c);
        else if (*c == '\n')
            fputs("\\n", stdout);
        else if (*c < 0x20)
            printf("\\u%04x", *c);
        else
            putchar(*c);
    }
    putchar('"');
}

/* JSON has no NaN or infinity: they are null. */
static void json_number(double v)
{
    if (isfinite(v))
        printf("%.17g", v);
    else
        fputs("null", stdout);
}

typedef struct json_state {
    int first; /* no member written yet in the current object or array */
} json_state;

static herr_t json_attr(hid_t loc, const char *name, const H5A_info_t *info, void *data)
{
    (void)info;
    json_state *js = data;
    hid_t attr = H5Aopen(loc, name, H5P_DEFAULT);
    if (attr < 0)
        return 0;
    hid_t type = H5Aget_type(attr), space = H5Aget_space(attr);
    const hssize_t n = H5Sget_simple_extent_npoints(space);
    const int rank = H5Sget_simple_extent_ndims(space);
    fputs(js->first ? "" : ", ", stdout);
    js->first = 0;
    json_string(name);
    fputs(": ", stdout);
    const H5T_class_t cls = H5Tget_class(type);
    int written = 0;
    if (cls == H5T_STRING && !H5Tis_variable_str(type) && n == 1) {
        const size_t len = H5Tget_size(type);
        char buf[4096];
        if (len < sizeof buf && H5Aread(attr, type, buf) >= 0) {
            buf[len] = '\0';
            json_string(buf);
            written = 1;
        }
    } else if (cls == H5T_INTEGER && n >= 1 && n <= 16) {
        long long v[16];
        if (H5Aread(attr, H5T_NATIVE_LLONG, v) >= 0) {
            fputs(rank > 0 && n > 1 ? "[" : "", stdout);
            for (hssize_t j = 0; j < n; j++)
                printf(j ? ", %lld" : "%lld", v[j]);
            fputs(rank > 0 && n > 1 ? "]" : "", stdout);
            written = 1;
        }
    } else if (cls == H5T_FLOAT && n >= 1 && n <= 16) {
        double v[16];
        if (H5Aread(attr, H5T_NATIVE_DOUBLE, v) >= 0) {
            fputs(rank > 0 && n > 1 ? "[" : "", stdout);
            for (hssize_t j = 0; j < n; j++) {
                fputs(j ? ", " : "", stdout);
                json_number(v[j]);
            }
            fputs(rank > 0 && n > 1 ? "]" : "", stdout);
            written = 1;
        }
    }
    if (!written)
        printf("{\"n_values\": %lld}", (long long)n);
    H5Sclose(space);
    H5Tclose(type);
    H5Aclose(attr);
    return 0;
}

static void json_attributes(hid_t loc)
{
    json_state js = {.first = 1};
    fputs("{", stdout);
    H5Aiterate2(loc, H5_INDEX_NAME, H5_ITER_INC, NULL, json_attr, &js);
    fputs("}", stdout);
}

static herr_t json_object(hid_t root, const char *name, const H5O_info_t *info, void *data)
{
    json_state *js = data;
    if (strcmp(name, ".") == 0)
        return 0;
    if (info->type != H5O_TYPE_GROUP && info->type != H5O_TYPE_DATASET)
        return 0;
    hid_t obj = H5Oopen(root, name, H5P_DEFAULT);
    if (obj < 0)
        return 0;
    char path[4096];
    snprintf(path, sizeof path, "/%s", name);
    fputs(js->first ? "\n    {\"path\": " : ",\n    {\"path\": ", stdout);
    js->first = 0;
    json_string(path);
    if (info->type == H5O_TYPE_GROUP) {
        fputs(", \"type\": \"group\"", stdout);
    } else {
        fputs(", \"type\": \"dataset\", \"shape\": [", stdout);
        hid_t space = H5Dget_space(obj);
        hsize_t dims[32];
        const int rank = space >= 0 ? H5Sget_simple_extent_dims(space, dims, NULL) : 0;
        for (int r = 0; r < rank && r < 32; r++)
            printf(r ? ", %llu" : "%llu", (unsigned long long)dims[r]);
        fputs("]", stdout);
        if (space >= 0)
            H5Sclose(space);
    }
    fputs(", \"attributes\": ", stdout);
    json_attributes(obj);
    fputs("}", stdout);
    H5Oclose(obj);
    return 0;
}

static void print_json(const char *path, hid_t file, long long complete)
{
    fputs("{\"file\": ", stdout);
    json_string(path);
    printf(",\n  \"complete\": %s,\n  \"attributes\": ", complete ? "true" : "false");
    json_attributes(file);
    fputs(",\n  \"objects\": [", stdout);
    json_state js = {.first = 1};
    H5Ovisit2(file, H5_INDEX_NAME, H5_ITER_INC, json_object, &js, H5O_INFO_BASIC);
    fputs("]}\n", stdout);
}

int vm_cli_info(int argc, char **argv)
{
    enum { OPT_JSON = 256 };
    static const struct option longopts[] = {
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {"json", no_argument, NULL, OPT_JSON},
        {NULL, 0, NULL, 0},
    };
    int json = 0, c;
    vm_cli_getopt_begin();
    while ((c = vm_cli_next_option("info", argc, argv, ":hV", longopts)) != -1) {
        if (c == 'h') {
            fputs(info_help, stdout);
            return VM_EXIT_OK;
        } else if (c == 'V') {
            return vm_cli_version();
        } else if (c == OPT_JSON) {
            json = 1;
        } else {
            return VM_EXIT_USAGE;
        }
    }
    if (argc - optind != 1)
        return vm_cli_usage("info", "expects exactly one result file (see --help)");
    const char *path = argv[optind];
    hid_t file = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (file < 0) {
        vm_error err;
        vm_error_set(&err, VM_ERR_IO, "%s: not a readable HDF5 file", path);
        return vm_cli_fail_input(&err);
    }
    long long complete = 0;
    root_attr(file, "complete", H5T_NATIVE_LLONG, &complete);
    if (json) {
        print_json(path, file, complete);
        H5Fclose(file);
        return VM_EXIT_OK;
    }
    printf("%s: %s\n", path,
           complete ? "complete run" : "INCOMPLETE: the run did not finish; data are partial");
    /* A run whose shapes pass through themselves says so before anything else. */
    long long n_self = 0;
    root_attr(file, "self_intersecting_times", H5T_NATIVE_LLONG, &n_self);
    if (n_self > 0)
        printf("%s: SELF-INTERSECTING: the sheet passes through itself at %lld output times "
               "(/shape/self_intersections): not a physical shape\n",
               path, n_self);
    /* And one whose shapes are unstable equilibria. */
    long long n_unstable = 0;
    root_attr(file, "unstable_times", H5T_NATIVE_LLONG, &n_unstable);
    if (n_unstable > 0)
        printf("%s: UNSTABLE: the shape is an unstable equilibrium (a saddle) at %lld output "
               "times (/shape/stable = 0): not a state a real sheet keeps\n",
               path, n_unstable);
    /* With the contact barrier: how much it did, beside stretch and bend. */
    if (H5Aexists(file, "contact_times") > 0 && H5Aexists(file, "max_energy_contact") > 0) {
        long long n_contact = 0;
        double e_contact = 0;
        root_attr(file, "contact_times", H5T_NATIVE_LLONG, &n_contact);
        root_attr(file, "max_energy_contact", H5T_NATIVE_DOUBLE, &e_contact);
        printf("%s: contact = barrier: pairs within the gap at %lld output times, contact "
               "energy at most %.4g (/shape/energy_contact, beside energy_stretch and "
               "energy_bend)\n",
               path, n_contact, e_contact);
    }
    H5Aiterate2(file, H5_INDEX_NAME, H5_ITER_INC, NULL, print_attr, "  ");
    H5Ovisit2(file, H5_INDEX_NAME, H5_ITER_INC, print_object, NULL, H5O_INFO_BASIC);
    H5Fclose(file);
    return VM_EXIT_OK;
}
