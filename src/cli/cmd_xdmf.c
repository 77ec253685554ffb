/* veinmorph xdmf: writes the XDMF index of a result file (one .xmf per run or sweep case)
 * so ParaView opens the shapes over time with the fluid and curvature fields. */
#include <getopt.h>
#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
#include "io/h5.h"
#include "veinmorph/xdmf.h"

static const char xdmf_help[] =
    "usage: veinmorph xdmf OUT.h5 [-o VIEW.xmf] [--case NAME] [--form xdmf3|xdmf2]\n"
    "\n"
    "Writes an XDMF file indexing a result: one grid per output time with the shape\n"
    "(or the flat sheet for a flow-only run), relative_fluid and gaussian_curvature on\n"
    "the nodes. The .xmf refers to the .h5 by a path relative to itself; keep the pair\n"
    "together.\n"
    "\n"
    "Open the default (xdmf3) file in ParaView with the reader it offers for .xmf, the\n"
    "Xdmf3 reader (in pvpython: OpenDataFile('./VIEW.xmf'); that reader fails on a bare\n"
    "file name without a folder). ParaView's legacy \"XDMF Reader\" needs --form xdmf2\n"
    "(so, presumably, do other XDMF 2 readers such as VisIt's; not tested), which the\n"
    "Xdmf3 reader in turn cannot read.\n"
    "\n"
    "  -o VIEW.xmf   output file (default: OUT.xmf beside OUT.h5; for a sweep file,\n"
    "                OUT_CASE.xmf for each case)\n"
    "  --case NAME   only this case of a sweep file\n"
    "  --form F      xdmf3 (default): rows selected in the HDF reference, for ParaView's\n"
    "                Xdmf3 readers; xdmf2: HyperSlab items, for XDMF 2 readers\n"
    "  -V, --version the program version\n";

/* Collects the names of root groups that hold a run (a mesh group). */
typedef struct case_list {
    char names[256][128];
    int n;
} case_list;

/* By index rather than H5Literate, whose callback type differs between HDF5 1.10 and 1.12. */
static void list_cases(hid_t root, case_list *cl)
{
    H5G_info_t gi;
    if (H5Gget_info(root, &gi) < 0)
        return;
    for (hsize_t k = 0; k < gi.nlinks && cl->n < 256; k++) {
        char name[128], probe[160];
        const ssize_t len = H5Lget_name_by_idx(root, ".", H5_INDEX_NAME, H5_ITER_INC, k, name,
                                               sizeof name, H5P_DEFAULT);
        if (len <= 0 || (size_t)len >= sizeof name)
            continue;
        snprintf(probe, sizeof probe, "%s/mesh", name);
        if (H5Lexists(root, probe, H5P_DEFAULT) > 0)
            snprintf(cl->names[cl->n++], sizeof cl->names[0], "%s", name);
    }
}

/* OUT.h5 -> OUT[_case].xmf */
static void default_name(const char *h5, const char *cs, char *out, size_t size)
{
    const size_t n = strlen(h5);
    const size_t stem = n > 3 && strcmp(h5 + n - 3, ".h5") == 0 ? n - 3 : n;
    snprintf(out, size, "%.*s%s%s.xmf", (int)stem, h5, cs ? "_" : "", cs ? cs : "");
}

static int write_one(const char *xmf, const char *h5, const char *group, vm_xdmf_form form)
{
    vm_error err;
    vm_error_clear(&err);
    int n = 0;
    if (vm_xdmf_write_result(xmf, h5, group, form, &n, &err) != VM_OK)
        return vm_cli_fail(&err);
    printf("%s: %d output time%s of %s%s%s\n", xmf, n, n == 1 ? "" : "s", h5,
           *group ? ":/" : "", group);
    return VM_EXIT_OK;
}

int vm_cli_xdmf_beside(const char *h5, const char *case_name)
{
    char xmf[4096];
    default_name(h5, case_name, xmf, sizeof xmf);
    vm_error err;
    vm_error_clear(&err);
    if (vm_xdmf_write_result(xmf, h5, case_name ? case_name : "", VM_XDMF_FORM_XDMF3, NULL,
                             &err) != VM_OK) {
        fprintf(stderr, "veinmorph: warning: no XDMF index written: %s\n", err.message);
        return VM_EXIT_FAILED;
    }
    return VM_EXIT_OK;
}

int vm_cli_xdmf(int argc, char **argv)
{
    const char *h5 = NULL, *out = NULL, *cs = NULL;
    vm_xdmf_form form = VM_XDMF_FORM_XDMF3;
    enum { OPT_CASE = 256, OPT_FORM };
    static const struct option longopts[] = {
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {"output", required_argument, NULL, 'o'},
        {"case", required_argument, NULL, OPT_CASE},
        {"form", required_argument, NULL, OPT_FORM},
        {NULL, 0, NULL, 0},
    };
    int c;
    vm_cli_getopt_begin();
    while ((c = vm_cli_next_option("xdmf", argc, argv, ":hVo:", longopts)) != -1) {
        if (c == 'h') {
            fputs(xdmf_help, stdout);
            return VM_EXIT_OK;
        } else if (c == 'V') {
            return vm_cli_version();
        } else if (c == 'o') {
            if (vm_cli_output_name("xdmf", "-o", optarg) != VM_CLI_PARSED)
                return VM_EXIT_USAGE;
            out = optarg;
        } else if (c == OPT_CASE) {
            cs = optarg;
        } else if (c == OPT_FORM) {
            if (strcmp(optarg, "xdmf3") == 0)
                form = VM_XDMF_FORM_XDMF3;
            else if (strcmp(optarg, "xdmf2") == 0)
                form = VM_XDMF_FORM_XDMF2;
            else
                return vm_cli_usage("xdmf", "--form %s: expected xdmf3 or xdmf2", optarg);
        } else {
            return VM_EXIT_USAGE;
        }
    }
    for (int a = optind; a < argc; a++) {
        if (!h5)
            h5 = argv[a];
        else
            return vm_cli_usage("xdmf", "one result file, got %s and %s", h5, argv[a]);
    }
    if (!h5)
        return vm_cli_usage("xdmf", "name a result file (see veinmorph xdmf --help)");
    char path[4096];
    if (cs) {
        if (!out)
            default_name(h5, cs, path, sizeof path);
        return write_one(out ? out : path, h5, cs, form);
    }
    hid_t f = H5Fopen(h5, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0) {
        vm_error err;
        vm_error_set(&err, VM_ERR_IO, "%s: cannot open as HDF5", h5);
        return vm_cli_fail_input(&err);
    }
    const int is_run = H5Lexists(f, "mesh", H5P_DEFAULT) > 0;
    case_list *cl = calloc(1, sizeof *cl);
    if (!cl) {
        H5Fclose(f);
        vm_error err;
        vm_error_set(&err, VM_ERR_NOMEM, "out of memory");
        return vm_cli_fail(&err);
    }
    if (!is_run)
        list_cases(f, cl);
    H5Fclose(f);
    int rc = VM_EXIT_OK;
    if (is_run) {
        if (!out)
            default_name(h5, NULL, path, sizeof path);
        rc = write_one(out ? out : path, h5, "", form);
    } else if (cl->n == 0) {
        vm_error err;
        vm_error_set(&err, VM_ERR_PARSE, "%s: neither a run nor a sweep (no mesh group)", h5);
        rc = vm_cli_fail(&err);
    } else if (out && cl->n > 1) {
        rc = vm_cli_usage("xdmf", "%s holds %d cases; with -o pick one with --case", h5, cl->n);
    } else {
        for (int k = 0; k < cl->n && rc == VM_EXIT_OK; k++) {
            if (!out)
                default_name(h5, cl->names[k], path, sizeof path);
            rc = write_one(out ? out : path, h5, cl->names[k], form);
        }
    }
    free(cl);
    return rc;
}
