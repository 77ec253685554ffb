/* Unit costs of the energy model's kernels at a shape of a result file: the energy, the
 * energy and gradient, the Hessian assembly and the product H v, in thread CPU time per call
 * (the least of R rounds of calls, so a loaded machine inflates it least).
 *
 *   bench_kernels RESULT.h5 [T] [R]
 *
 * RESULT.h5 is a `veinmorph run` file with positions stored (the default); T is the output
 * index (default 30, or the last), R the rounds (default 7). The rest lengths are those of
 * the file's relative fluid at T and its mechanics.rho0, mechanics.m; the moduli its
 * mechanics.eps and mechanics.kappa; the mesh its mesh.midline and mesh.half_rows.
 *
 * The measurement is `veinmorph bench shape --only kernels`'s (src/cli/kernel_costs.c). This
 * program is linked against the shared library, so two builds are compared side by side by
 * running the same binary with LD_LIBRARY_PATH pointing at each build's
 * libveinmorph.so.0, alternately (README, "Shape: error against run time"). The last line
 * prints the trace of H and the energy to 17 digits: equal for builds that give the same
 * bits. */
#include "cli/kernel_costs.h"
#include "veinmorph/mesh.h"
#include "veinmorph/shape.h"

#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>

static int attr_double(hid_t f, const char *name, double *v)
{
    if (H5Aexists(f, name) <= 0)
        return 0;
    const hid_t a = H5Aopen(f, name, H5P_DEFAULT);
    const herr_t st = H5Aread(a, H5T_NATIVE_DOUBLE, v);
    H5Aclose(a);
    return st >= 0;
}

/* Row t of a 2-D (rows x n) or 3-D (rows x n x 3) dataset into out (count doubles). */
static int read_row(hid_t f, const char *name, int *t, double *out, hsize_t count)
{
    const hid_t d = H5Dopen2(f, name, H5P_DEFAULT);
    if (d < 0)
        return 0;
    const hid_t s = H5Dget_space(d);
    hsize_t dims[3] = {0, 0, 0};
    const int rank = H5Sget_simple_extent_dims(s, dims, NULL);
    int ok = rank >= 2 && dims[0] > 0;
    if (ok) {
        if (*t < 0 || (hsize_t)*t >= dims[0])
            *t = (int)dims[0] - 1;
        hsize_t start[3] = {(hsize_t)*t, 0, 0}, cnt[3] = {1, dims[1], rank == 3 ? dims[2] : 1};
        ok = dims[1] * cnt[2] == count &&
             H5Sselect_hyperslab(s, H5S_SELECT_SET, start, NULL, cnt, NULL) >= 0;
        const hid_t ms = H5Screate_simple(1, &count, NULL);
        ok = ok && H5Dread(d, H5T_NATIVE_DOUBLE, ms, s, H5P_DEFAULT, out) >= 0;
        H5Sclose(ms);
    }
    H5Sclose(s);
    H5Dclose(d);
    return ok;
}

int main(int argc, char **argv)
{
    if (argc < 2 || argc > 4) {
        fprintf(stderr, "usage: bench_kernels RESULT.h5 [T] [R]\n");
        return 2;
    }
    int t = argc > 2 ? atoi(argv[2]) : 30;
    const int R = argc > 3 ? atoi(argv[3]) : 7;
    vm_init();
    const hid_t f = H5Fopen(argv[1], H5F_ACC_RDONLY, H5P_DEFAULT);
    double mid = 0, half = 0, rho0 = 1, mm = 1, eps = 1, kappa = 0.093636;
    if (f < 0 || !attr_double(f, "mesh.midline", &mid) ||
        !attr_double(f, "mesh.half_rows", &half)) {
        fprintf(stderr, "bench_kernels: %s: not a veinmorph result file\n", argv[1]);
        return 1;
    }
    attr_double(f, "mechanics.rho0", &rho0);
    attr_double(f, "mechanics.m", &mm);
    attr_double(f, "mechanics.eps", &eps);
    attr_double(f, "mechanics.kappa", &kappa);
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create((int)mid, (int)half, &m, &err) != VM_OK) {
        fprintf(stderr, "bench_kernels: %s\n", err.message);
        return 1;
    }
    const int N = m->n_nodes, n = 3 * N;
    double *x = malloc(sizeof(double) * n), *w = malloc(sizeof(double) * N);
    double *rest = malloc(sizeof(double) * m->n_edges);
    int tw = t;
    if (!read_row(f, "/shape/positions", &t, x, (hsize_t)n) ||
        !read_row(f, "/flow/relative_fluid", &tw, w, (hsize_t)N) || tw != t) {
        fprintf(stderr, "bench_kernels: %s: no positions and fluid at output %d\n", argv[1], t);
        return 1;
    }
    H5Fclose(f);
    vm_hessian *h = NULL;
    if (vm_rest_lengths(m, w, rho0, mm, rest, &err) != VM_OK ||
        vm_hessian_create(m, &h, &err) != VM_OK) {
        fprintf(stderr, "bench_kernels: %s\n", err.message);
        return 1;
    }
    const vm_energy_model model = vm_energy_model_uniform(m, rest, eps, kappa);
    vm_kernel_costs costs;
    if (vm_cli_kernel_costs(&model, x, h, R, &costs, &err) != VM_OK) {
        fprintf(stderr, "bench_kernels: %s\n", err.message);
        return 1;
    }
    printf("bench_kernels: %s, output %d: %d nodes, %d edges, %d hinges; thread CPU per call, "
           "least of %d rounds\n",
           argv[1], t, N, m->n_edges, m->n_hinges, R > 1 ? R : 1);
    vm_cli_print_kernel_costs(stdout, &costs);
    vm_hessian_destroy(h);
    vm_mesh_destroy(m);
    free(x), free(w), free(rest);
    return 0;
}
