/* Threads must not change results: the paper's first four scenes swept on two threads, six
 * times over, give the same bits as on one thread. Before CHOLMOD's orderings were
 * serialised (METIS keeps global random-number state), 5 of 10 such sweeps differed from
 * the one-thread run, by up to 2e-6 in positions after three output times. */
#include <hdf5.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/sweep.h"
#include "vmtest.h"

static long read_positions(const char *file, const char *cs, double **out)
{
    char name[256];
    snprintf(name, sizeof name, "/%s/shape/positions", cs);
    *out = NULL;
    hid_t f = H5Fopen(file, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0)
        return -1;
    long n = -1;
    hid_t d = H5Dopen2(f, name, H5P_DEFAULT);
    if (d >= 0) {
        hid_t s = H5Dget_space(d);
        n = (long)H5Sget_simple_extent_npoints(s);
        *out = malloc(sizeof(double) * (size_t)n);
        H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, *out);
        H5Sclose(s);
        H5Dclose(d);
    }
    H5Fclose(f);
    return n;
}

int main(void)
{
    vm_init();
    const char *src = getenv("VM_SOURCE_DIR");
    CHECK(src != NULL, "VM_SOURCE_DIR is not set (run through meson test)");
    if (!src)
        return vm_test_summary("test_threads");
    char dir[] = "/tmp/vm_test_threads_XXXXXX";
    if (!mkdtemp(dir))
        return 1;
    char sweep_path[1024], out1[1100], outj[1100];
    snprintf(sweep_path, sizeof sweep_path, "%s/sweep.ini", dir);
    FILE *f = fopen(sweep_path, "w");
    if (!f)
        return 1;
    fprintf(f, "[sweep]\nscenes = %s/experiments/uniform_a.ini %s/experiments/uniform_b.ini "
               "%s/experiments/fork_a.ini %s/experiments/fork_b.ini\n",
            src, src, src, src);
    fclose(f);
    vm_sweep *sw = NULL;
    vm_error err;
    CHECK(vm_sweep_load(sweep_path, &sw, &err) == VM_OK, "%s", err.message);
    if (!sw)
        return vm_test_summary("test_threads");
    const char *sets[] = {"flow.t_end=3", "output.store=positions"};
    snprintf(out1, sizeof out1, "%s/j1.h5", dir);
    CHECK(vm_sweep_run(sw, sets, 2, out1, 1, NULL, &err) == VM_OK, "%s", err.message);
    const int repeats = getenv("VM_TEST_LIGHT") ? 2 : 6;
    int differ = 0, runs = 0;
    for (int r = 0; r < repeats; r++) {
        snprintf(outj, sizeof outj, "%s/j2_%d.h5", dir, r);
        if (vm_sweep_run(sw, sets, 2, outj, 2, NULL, &err) != VM_OK) {
            CHECK(0, "sweep %d: %s", r, err.message);
            continue;
        }
        for (int c = 0; c < sw->n_cases; c++) {
            double *a, *b;
            const long na = read_positions(out1, sw->cases[c].name, &a);
            const long nb = read_positions(outj, sw->cases[c].name, &b);
            runs++;
            if (na <= 0 || na != nb || memcmp(a, b, sizeof(double) * (size_t)na) != 0) {
                differ++;
                fprintf(stderr, "sweep %d, case %s: positions differ from -j 1\n", r,
                        sw->cases[c].name);
            }
            free(a);
            free(b);
        }
    }
    CHECK(differ == 0, "%d of %d cases on two threads differ from one thread", differ, runs);
    vm_sweep_destroy(sw);
    const int rc = vm_test_summary("test_threads");
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", dir);
    return rc;
}
