/* Sweeps: one group per case laid out like a run, a /summary row per case, and the same
 * data whatever the thread count (only wall times may differ). */
#include <hdf5.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/sweep.h"
#include "vmtest.h"
#include "describe_check.h"

static long read_doubles(hid_t file, const char *name, double **out)
{
    *out = NULL;
    if (H5Lexists(file, name, H5P_DEFAULT) <= 0)
        return -1;
    hid_t d = H5Dopen2(file, name, H5P_DEFAULT);
    hid_t s = H5Dget_space(d);
    const long n = (long)H5Sget_simple_extent_npoints(s);
    *out = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, *out);
    H5Sclose(s);
    H5Dclose(d);
    return n;
}

/* The same dataset in two files holds the same bits. */
static void check_same(hid_t a, hid_t b, const char *name)
{
    double *x, *y;
    const long n = read_doubles(a, name, &x), m = read_doubles(b, name, &y);
    CHECK(n > 0 && n == m, "%s: %ld vs %ld values", name, n, m);
    if (n > 0 && n == m) {
        /* NaN == NaN bitwise too: compare the bytes. */
        CHECK(memcmp(x, y, sizeof(double) * (size_t)n) == 0, "%s differs between -j 1 and -j 2",
              name);
    }
    free(x);
    free(y);
}

int main(void)
{
    vm_init();
    snprintf(vm_test_dir, sizeof vm_test_dir, "/tmp/vm_test_sweep_XXXXXX");
    if (!mkdtemp(vm_test_dir))
        return 1;
    vm_test_write("base.ini", "[mesh]\nmidline = 9\nhalf_rows = 4\n"
                           "[design]\nfamily = fork\nrows = 0 4\n"
                           "[flow]\nt_end = 6\n"
                           "[analysis]\nregression_t_min = 1\nregression_t_max = 6\n");
    vm_test_write("sweep.ini", "[sweep]\nbase = base.ini\n[vary]\ndesign.ratio = 10 1000\n"
                            "mechanics.seed = 1 2\n");
    vm_sweep *sw = NULL;
    vm_error err;
    CHECK(vm_sweep_load(vm_test_path("sweep.ini"), &sw, &err) == VM_OK, "%s", err.message);
    if (!sw)
        return vm_test_summary("test_sweep");
    CHECK(sw->n_cases == 4, "%d cases", sw->n_cases);
    const char *out1 = vm_test_path("j1.h5"), *out2 = vm_test_path("j2.h5");
    const time_t t_start = time(NULL);
    const vm_sweep_hooks hooks = {.command_line = "veinmorph sweep sweep.ini -j 1"};
    CHECK(vm_sweep_run(sw, NULL, 0, out1, 1, &hooks, &err) == VM_OK, "%s", err.message);
    CHECK(vm_sweep_run(sw, NULL, 0, out2, 2, NULL, &err) == VM_OK, "%s", err.message);
    /* Every dataset of every case and of /summary is described; the root has provenance. */
    hid_t p = H5Fopen(out1, H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(vm_test_check_described(p) == 4 * 27 + 16, "4 cases of 27 datasets and 16 summary "
                                                     "columns");
    vm_test_check_provenance(p, hooks.command_line, t_start);
    H5Fclose(p);

    hid_t a = H5Fopen(out1, H5F_ACC_RDONLY, H5P_DEFAULT), b = H5Fopen(out2, H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(a >= 0 && b >= 0, "cannot open the results");
    if (a >= 0 && b >= 0) {
        const char *fields[] = {"flow/relative_fluid", "flow/pressure",
                                "shape/positions",     "shape/gaussian_curvature",
                                "shape/energy",        "regression/slope",
                                "regression/r"};
        for (int c = 0; c < sw->n_cases; c++)
            for (size_t j = 0; j < sizeof fields / sizeof fields[0]; j++) {
                char name[256];
                snprintf(name, sizeof name, "/%s/%s", sw->cases[c].name, fields[j]);
                check_same(a, b, name);
            }
        const char *columns[] = {"/summary/tau", "/summary/peak_r", "/summary/max_abs_K",
                                 "/summary/max_extent", "/summary/converged_fraction"};
        for (size_t j = 0; j < sizeof columns / sizeof columns[0]; j++)
            check_same(a, b, columns[j]);
        /* The summary's peak r is the largest r stored in that case's regression series. */
        double *peak, *r;
        char name[256];
        snprintf(name, sizeof name, "/%s/regression/r", sw->cases[3].name);
        const long n = read_doubles(a, name, &r);
        read_doubles(a, "/summary/peak_r", &peak);
        double best = -2.0;
        for (long j = 0; j < n; j++)
            best = fmax(best, r[j]);
        CHECK(peak && n > 0 && peak[3] == best, "peak r %g, max stored r %g", peak ? peak[3] : 0,
              best);
        free(peak);
        free(r);
        /* Cases 0 and 2 differ in ratio (the first varied key is the outer loop): their
         * flows differ, so the table does not repeat one case. */
        double *tau;
        read_doubles(a, "/summary/tau", &tau);
        CHECK(tau && tau[0] != tau[2], "tau of ratio 10 and 1000 equal: %g", tau ? tau[0] : 0);
        free(tau);
        long long complete = 0;
        hid_t at = H5Aopen(a, "complete", H5P_DEFAULT);
        H5Aread(at, H5T_NATIVE_LLONG, &complete);
        H5Aclose(at);
        CHECK(complete == 1, "complete = %lld", complete);
    }
    if (a >= 0)
        H5Fclose(a);
    if (b >= 0)
        H5Fclose(b);

    /* A bad scene value in one case fails the sweep before any file exists. */
    const char *bad[] = {"flow.C=-1"};
    const char *out3 = vm_test_path("bad.h5");
    CHECK(vm_sweep_run(sw, bad, 1, out3, 2, NULL, &err) != VM_OK, "negative C accepted");
    CHECK(strstr(err.message, "C") != NULL, "message: %s", err.message);
    FILE *probe = fopen(out3, "r");
    CHECK(probe == NULL, "a refused sweep left %s", out3);
    if (probe)
        fclose(probe);
    vm_sweep_destroy(sw);

    /* A varied design file is relative to the sweep file, wherever the program runs; the
     * case is named after its stem. */
    vm_test_write("d_leaf.ini", "[design]\nfamily = leaf\nspacing = 4\n");
    vm_test_write("base2.ini", "[mesh]\nmidline = 9\nhalf_rows = 4\n[design]\nfile = d_fork.ini\n");
    vm_test_write("d_fork.ini", "[design]\nfamily = fork\nrows = 0\n");
    vm_test_write("sweep_files.ini", "[sweep]\nbase = base2.ini\n[vary]\ndesign.file = d_leaf.ini\n");
    sw = NULL;
    CHECK(vm_sweep_load(vm_test_path("sweep_files.ini"), &sw, &err) == VM_OK, "%s", err.message);
    if (sw) {
        CHECK(strcmp(sw->cases[0].name, "base2_file=d_leaf") == 0, "case name %s",
              sw->cases[0].name);
        vm_scene *sc = NULL;
        CHECK(vm_sweep_case_load(sw, 0, NULL, 0, &sc, &err) == VM_OK, "%s", err.message);
        CHECK(sc && sc->design.family == VM_FAMILY_LEAF && sc->design.spacing == 4,
              "varied design file not read");
        vm_scene_destroy(sc);
        vm_sweep_destroy(sw);
    }
    const int rc = vm_test_summary("test_sweep");
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", vm_test_dir);
    if (rc == 0 && system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", vm_test_dir);
    return rc;
}
