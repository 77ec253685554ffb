/* Tests of the inverse design: search spaces keep the vein cost and reproduce the lettered
 * designs, lattice drawing, targets and their errors, the objective, and the multistart
 * driver (thread-count independence, cache, stop, replay) on the mock forward model. */
#include <hdf5.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <signal.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "io/h5.h"
#include "inverse/internal.h"

#include "veinmorph/design.h"
#include "veinmorph/inverse.h"
#include "veinmorph/mesh.h"
#include "veinmorph/scene.h"
#include "vmtest.h"

static double urand(unsigned long long *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*s >> 11) * 0x1.0p-53;
}

/* 1 when every major edge reaches the source through major edges. */
static int connected(const vm_mesh *m, const unsigned char *mask)
{
    int *stack = malloc(sizeof(int) * (size_t)m->n_nodes);
    unsigned char *seen = calloc((size_t)m->n_nodes, 1);
    int top = 0, ok = 1;
    stack[top++] = m->source;
    seen[m->source] = 1;
    while (top) {
        const int v = stack[--top];
        for (int p = m->adj_ptr[v]; p < m->adj_ptr[v + 1]; p++)
            if (mask[m->adj_edge[p]] && !seen[m->adj[p]]) {
                seen[m->adj[p]] = 1;
                stack[top++] = m->adj[p];
            }
    }
    for (int e = 0; e < m->n_edges; e++)
        if (mask[e] && !seen[m->edges[2 * e]])
            ok = 0;
    free(stack);
    free(seen);
    return ok;
}

static vm_space *make_space(const vm_mesh *m, vm_space_kind kind, vm_family fam, int nseg,
                            int search_ratio)
{
    vm_space_params p;
    vm_space_params_default(&p);
    p.kind = kind;
    p.family = fam;
    p.n_segments = nseg;
    if (search_ratio) {
        p.ratio_lo = 10;
        p.ratio_hi = 3000;
    }
    vm_space *s = NULL;
    vm_error err;
    const vm_status st = vm_space_create(m, &p, &s, &err);
    CHECK(st == VM_OK, "space create: %s", err.message);
    return s;
}

/* The conserved cost holds for every candidate of every space, and path-connected spaces
 * give designs whose veins all reach the source. */
static void test_cost_conserved(const vm_mesh *m)
{
    const double target_cost = m->n_edges / sqrt(0.2);
    struct {
        vm_space_kind kind;
        vm_family fam;
        int nseg, ratio;
    } cases[] = {{VM_SPACE_FAMILY, VM_FAMILY_FORK, 0, 0},   {VM_SPACE_FAMILY, VM_FAMILY_LEAF, 0, 0},
                 {VM_SPACE_FAMILY, VM_FAMILY_LOOP, 0, 1},   {VM_SPACE_SEGMENTS, VM_FAMILY_FORK, 4, 0},
                 {VM_SPACE_SEGMENTS, VM_FAMILY_FORK, 7, 1}};
    unsigned long long seed = 42;
    unsigned char *mask = malloc((size_t)m->n_edges);
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        vm_space *s = make_space(m, cases[c].kind, cases[c].fam, cases[c].nseg, cases[c].ratio);
        vm_space_work *w = NULL;
        vm_space_work_create(s, &w, NULL);
        const int D = vm_space_dim(s);
        double lo[VM_SPACE_MAX_DIM], hi[VM_SPACE_MAX_DIM], x[VM_SPACE_MAX_DIM];
        vm_space_bounds(s, lo, hi);
        double worst = 0.0;
        int all_connected = 1, min_major = m->n_edges, max_major = 0;
        for (int trial = 0; trial < 200; trial++) {
            for (int j = 0; j < D; j++)
                x[j] = lo[j] + urand(&seed) * (hi[j] - lo[j]);
            vm_design *d = NULL;
            vm_error err;
            const vm_status st = vm_space_design(s, w, x, &d, &err);
            CHECK(st == VM_OK, "design: %s", err.message);
            if (!d)
                continue;
            worst = fmax(worst, fabs(d->cost - target_cost) / target_cost);
            double ratio;
            vm_space_mask(s, w, x, mask, &ratio);
            all_connected &= connected(m, mask);
            min_major = d->n_major < min_major ? d->n_major : min_major;
            max_major = d->n_major > max_major ? d->n_major : max_major;
            if (cases[c].ratio)
                CHECK(ratio >= 10 && ratio <= 3000, "ratio %g outside its bounds", ratio);
            vm_design_destroy(d);
        }
        CHECK(worst < 1e-12, "case %zu: cost off by %.3g relative", c, worst);
        CHECK(all_connected, "case %zu: a candidate has veins cut off from the source", c);
        CHECK(max_major > min_major, "case %zu: every candidate has %d major edges", c,
              min_major);
        vm_space_work_destroy(w);
        vm_space_destroy(s);
    }
    free(mask);
}

static int same_mask_as_design(const vm_mesh *m, vm_space *s, const double *x,
                               const vm_design_params *dp)
{
    vm_space_work *w = NULL;
    vm_space_work_create(s, &w, NULL);
    unsigned char *mask = malloc((size_t)m->n_edges);
    double ratio;
    vm_space_mask(s, w, x, mask, &ratio);
    vm_design *d = NULL;
    vm_error err;
    int same = vm_design_build(m, dp, &d, &err) == VM_OK;
    CHECK(same, "design build: %s", err.message);
    int diff = 0;
    for (int e = 0; same && e < m->n_edges; e++)
        diff += (mask[e] != 0) != (d->major[e] != 0);
    if (diff)
        fprintf(stderr, "  %d edges differ\n", diff);
    vm_design_destroy(d);
    free(mask);
    vm_space_work_destroy(w);
    return same && diff == 0;
}

/* At the right parameters the family spaces give exactly the lettered designs. */
static void test_family_letters(const vm_mesh *m)
{
    vm_space *fork = make_space(m, VM_SPACE_FAMILY, VM_FAMILY_FORK, 0, 0);
    vm_space *leaf = make_space(m, VM_SPACE_FAMILY, VM_FAMILY_LEAF, 0, 0);
    vm_space *loop = make_space(m, VM_SPACE_FAMILY, VM_FAMILY_LOOP, 0, 0);
    vm_design_params dp;

    vm_design_params_default(&dp); /* fork c: rows 0, 8, 16 */
    dp.family = VM_FAMILY_FORK;
    dp.n_rows = 3;
    dp.rows[0] = 0, dp.rows[1] = 8, dp.rows[2] = 16;
    CHECK(same_mask_as_design(m, fork, (double[]){8.2, 0.05, 1.0}, &dp), "fork c");
    dp.n_rows = 2; /* fork d: rows 4, 12 */
    dp.rows[0] = 4, dp.rows[1] = 12;
    CHECK(same_mask_as_design(m, fork, (double[]){7.8, 0.5, 0.98}, &dp), "fork d");
    dp.n_rows = 5; /* fork b: rows 0, 4, 8, 12, 16 (a recovery target of bench_inverse) */
    for (int r = 0; r < 5; r++)
        dp.rows[r] = 4 * r;
    CHECK(same_mask_as_design(m, fork, (double[]){4.1, 0.0, 1.0}, &dp), "fork b");
    dp.n_rows = 9; /* fork a: every 2nd row */
    for (int r = 0; r < 9; r++)
        dp.rows[r] = 2 * r;
    CHECK(same_mask_as_design(m, fork, (double[]){2.0, 0.2, 1.0}, &dp), "fork a");

    vm_design_params_default(&dp);
    dp.family = VM_FAMILY_LEAF;
    dp.spacing = 2;
    CHECK(same_mask_as_design(m, leaf, (double[]){2.0, 0.0, 60.0, 1.0}, &dp), "leaf a");
    dp.spacing = 12;
    CHECK(same_mask_as_design(m, leaf, (double[]){12.3, 0.0, 60.0, 1.0}, &dp), "leaf d");

    vm_design_params_default(&dp); /* loop b: leaf s = 6, rows 6, 12 */
    dp.family = VM_FAMILY_LOOP;
    dp.spacing = 6;
    dp.n_rows = 2;
    dp.rows[0] = 6, dp.rows[1] = 12;
    CHECK(same_mask_as_design(m, loop, (double[]){6, 0, 60, 1, 6, 0, 1}, &dp), "loop b");
    vm_space_destroy(fork);
    vm_space_destroy(leaf);
    vm_space_destroy(loop);
}

static void test_draw(const vm_mesh *m)
{
    unsigned char *mask = calloc((size_t)m->n_edges, 1);
    /* Along the midline: exactly the row edges (0,0)-(0,1) ... (0,4)-(0,5). */
    CHECK(vm_lattice_draw_segment(m, 0, 0, 0, 5.0, mask) == 5, "midline segment");
    int ok = 1, count = 0;
    for (int i = 0; i < 5; i++)
        ok &= mask[vm_mesh_edge(m, vm_mesh_node(m, 0, i), vm_mesh_node(m, 0, i + 1))];
    for (int e = 0; e < m->n_edges; e++)
        count += mask[e];
    CHECK(ok && count == 5, "midline segment marks %d edges", count);
    /* Along the 60-degree lattice direction from (0, 3): (k, 3) for k = 0..3. */
    memset(mask, 0, (size_t)m->n_edges);
    CHECK(vm_lattice_draw_segment(m, 3, 0, 60, 3.0, mask) == 3, "60-degree segment");
    ok = 1;
    for (int k = 0; k < 3; k++)
        ok &= mask[vm_mesh_edge(m, vm_mesh_node(m, k, 3), vm_mesh_node(m, k + 1, 3))];
    CHECK(ok, "60-degree segment follows (k, 3)");
    /* An off-lattice direction: a connected path whose far end is within one step of the
     * ideal end point, and whose length in edges is between length and 2 x length. */
    memset(mask, 0, (size_t)m->n_edges);
    const double ang = 17.0, len = 12.0;
    const int n = vm_lattice_draw_segment(m, 2, 0, ang, len, mask);
    CHECK(n >= 12 && n <= 24, "17-degree segment of length 12 marks %d edges", n);
    double far = 0.0, ex = 2 + len * cos(ang * 3.14159265358979 / 180),
           ey = len * sin(ang * 3.14159265358979 / 180);
    double dmin = INFINITY;
    for (int e = 0; e < m->n_edges; e++)
        if (mask[e])
            for (int q = 0; q < 2; q++) {
                const int v = m->edges[2 * e + q];
                const double dx = m->xy[2 * v] - ex, dy = m->xy[2 * v + 1] - ey;
                dmin = fmin(dmin, sqrt(dx * dx + dy * dy));
                far = fmax(far, fabs((m->xy[2 * v + 1]) * cos(ang * 3.14159265358979 / 180) -
                                     (m->xy[2 * v] - 2) * sin(ang * 3.14159265358979 / 180)));
            }
    CHECK(dmin <= 0.6, "segment ends %g from its ideal end", dmin);
    CHECK(far <= 0.6, "segment strays %g from its line", far);
    /* Leaving the sheet stops the segment. */
    memset(mask, 0, (size_t)m->n_edges);
    CHECK(vm_lattice_draw_segment(m, 0, 0, 180, 10.0, mask) == 0, "segment off the sheet");
    free(mask);
}

static void test_bounds(const vm_mesh *m)
{
    vm_space *s = make_space(m, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, 3, 0);
    vm_error err;
    CHECK(vm_space_dim(s) == 12, "3 segments: %d parameters", vm_space_dim(s));
    CHECK(vm_space_set_bounds(s, "length", 2, 8, &err) == VM_OK, "%s", err.message);
    double lo[VM_SPACE_MAX_DIM], hi[VM_SPACE_MAX_DIM];
    vm_space_bounds(s, lo, hi);
    CHECK(lo[3] == 2 && hi[3] == 8 && lo[11] == 2 && hi[11] == 8, "length bounds on all");
    CHECK(vm_space_set_bounds(s, "angle_2", 10, 20, &err) == VM_OK, "%s", err.message);
    vm_space_bounds(s, lo, hi);
    CHECK(lo[6] == 10 && lo[2] == -180, "angle_2 alone");
    CHECK(vm_space_set_bounds(s, "spacing", 1, 2, &err) == VM_ERR_INVALID &&
              strstr(err.message, "not a parameter"),
          "unknown name: %s", err.message);
    CHECK(vm_space_set_bounds(s, "length", 5, 3, &err) == VM_ERR_INVALID, "lo > hi");
    CHECK(vm_space_set_bounds(s, "length", NAN, 3, &err) == VM_ERR_INVALID, "NaN bound");
    CHECK(vm_space_set_bounds(s, "angle", -400, 3, &err) == VM_ERR_INVALID &&
              strstr(err.message, "allowed range"),
          "out of range: %s", err.message);
    vm_space_destroy(s);
    vm_space_params p;
    vm_space_params_default(&p);
    p.kind = VM_SPACE_SEGMENTS;
    p.n_segments = 0;
    vm_space *bad = NULL;
    CHECK(vm_space_create(m, &p, &bad, &err) == VM_ERR_INVALID && !bad, "0 segments");
    p.kind = VM_SPACE_FAMILY;
    p.family = VM_FAMILY_UNIFORM;
    CHECK(vm_space_create(m, &p, &bad, &err) == VM_ERR_INVALID && !bad, "uniform family");
}

/* Segments far from the source are joined to it by a shortest path. */
static void test_connect(const vm_mesh *m)
{
    vm_space *s = make_space(m, VM_SPACE_SEGMENTS, VM_FAMILY_FORK, 1, 0);
    vm_space_work *w = NULL;
    vm_space_work_create(s, &w, NULL);
    unsigned char *mask = malloc((size_t)m->n_edges);
    double ratio;
    /* From (0, 10) along the midline for 4: 4 drawn edges, 10 more to reach (0, 0). */
    vm_space_mask(s, w, (double[]){10, 0, 0, 4}, mask, &ratio);
    int n = 0;
    for (int e = 0; e < m->n_edges; e++)
        n += mask[e];
    CHECK(n == 14 && connected(m, mask), "segment plus connection: %d edges", n);
    CHECK(ratio == 1000, "fixed ratio %g", ratio);
    vm_space_work_destroy(w);
    vm_space_destroy(s);
    free(mask);
}

static void test_targets(const vm_mesh *m)
{
    vm_error err;
    vm_target *t = NULL;
    const double times[2] = {10, 25};
    CHECK(vm_target_from_preset(m, VM_PRESET_BOWL, 0.01, 0, 2, times, NULL, &t, &err) == VM_OK,
          "%s", err.message);
    const int N = m->n_nodes, n_int = m->n_nodes - m->n_boundary;
    CHECK_NEAR(t->norm[0], 0.01 * sqrt(n_int), 1e-12);
    double *K = malloc(sizeof(double) * (size_t)N);
    for (int v = 0; v < N; v++)
        K[v] = 2 * t->K[v] + (m->boundary[v] ? 5.0 : 0.0); /* boundary values are ignored */
    CHECK_NEAR(vm_target_relative_error(t, 0, K), 1.0, 1e-12);
    CHECK_NEAR(vm_target_relative_error(t, 1, t->K + N), 0.0, 0.0);
    vm_target_destroy(t);

    CHECK(vm_target_from_preset(m, VM_PRESET_ALTERNATING, 0.02, 1.5, 1, times + 1, NULL, &t,
                                &err) == VM_OK,
          "%s", err.message);
    int pos = 0, neg = 0;
    for (int v = 0; v < N; v++)
        if (m->lattice[2 * v] == 0 && t->interior[v])
            pos += t->K[v] > 0, neg += t->K[v] < 0;
    CHECK(pos > 5 && neg > 5, "alternating: %d positive, %d negative on the midline", pos, neg);
    vm_target_destroy(t);
    CHECK(vm_target_from_preset(m, VM_PRESET_SADDLE, 0.0, 0, 1, times, NULL, &t, &err) ==
                  VM_ERR_INVALID &&
              !t,
          "zero amplitude");

    /* Bad values. */
    for (int v = 0; v < N; v++)
        K[v] = 0.0;
    CHECK(vm_target_create(m, 1, times, NULL, K, &t, &err) == VM_ERR_INVALID &&
              strstr(err.message, "zero"),
          "zero field: %s", err.message);
    int interior = 0;
    while (m->boundary[interior])
        interior++;
    K[interior] = NAN;
    CHECK(vm_target_create(m, 1, times, NULL, K, &t, &err) == VM_ERR_NUMERIC, "NaN target");
    K[interior] = 1.0;
    const double back[2] = {25, 10}, wneg[2] = {1, -1}, wzero[2] = {0, 0};
    double K2[2 * 2000];
    for (int j = 0; j < 2 * N; j++)
        K2[j] = 0.1;
    CHECK(vm_target_create(m, 2, back, NULL, K2, &t, &err) == VM_ERR_INVALID, "times order");
    CHECK(vm_target_create(m, 2, times, wneg, K2, &t, &err) == VM_ERR_INVALID, "neg weight");
    CHECK(vm_target_create(m, 2, times, wzero, K2, &t, &err) == VM_ERR_INVALID, "zero weights");

    /* CSV: right and wrong node counts. */
    char path[] = "/tmp/vm_target_XXXXXX";
    int fd = mkstemp(path);
    FILE *f = fdopen(fd, "w");
    for (int v = 0; v < N; v++)
        fprintf(f, "%s%.17g", v ? "," : "", 0.001 * (v % 7) + 0.001);
    fputc('\n', f);
    fclose(f);
    CHECK(vm_target_read_csv(m, path, 2, times, NULL, &t, &err) == VM_OK, "%s", err.message);
    if (t)
        CHECK(t->K[N + interior] == 0.001 * (interior % 7) + 0.001, "csv value");
    vm_target_destroy(t);
    f = fopen(path, "w");
    for (int v = 0; v < N - 1; v++)
        fprintf(f, "%s%g", v ? "," : "", 0.5);
    fputc('\n', f);
    fclose(f);
    CHECK(vm_target_read_csv(m, path, 1, times, NULL, &t, &err) == VM_ERR_INVALID &&
              strstr(err.message, "nodes"),
          "csv node count: %s", err.message);
    f = fopen(path, "w");
    for (int v = 0; v < N; v++)
        fprintf(f, "%s%s", v ? "," : "", v == interior ? "nan" : "0.5");
    fputc('\n', f);
    fclose(f);
    CHECK(vm_target_read_csv(m, path, 1, times, NULL, &t, &err) < 0 && !t, "csv NaN: %s",
          err.message);
    unlink(path);

    /* HDF5: a result-like file with /flow/time, /mesh/lattice and a T x N field. */
    char h5path[] = "/tmp/vm_target_h5_XXXXXX";
    fd = mkstemp(h5path);
    close(fd);
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    hid_t fid = H5Fcreate(h5path, H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    H5Gclose(H5Gcreate2(fid, "/flow", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    H5Gclose(H5Gcreate2(fid, "/mesh", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    H5Gclose(H5Gcreate2(fid, "/shape", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    const double ft[3] = {0, 10, 25};
    hsize_t d1 = 3, d2[2] = {3, (hsize_t)N}, dl[2] = {(hsize_t)N, 2};
    hid_t sp = H5Screate_simple(1, &d1, NULL);
    hid_t ds = H5Dcreate2(fid, "/flow/time", H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT,
                          H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, ft);
    H5Dclose(ds);
    H5Sclose(sp);
    double *field = malloc(sizeof(double) * 3 * (size_t)N);
    for (int r = 0; r < 3; r++)
        for (int v = 0; v < N; v++)
            field[r * N + v] = r * 0.01 + 1e-5 * v;
    sp = H5Screate_simple(2, d2, NULL);
    ds = H5Dcreate2(fid, "/shape/gaussian_curvature", H5T_IEEE_F64LE, sp, H5P_DEFAULT,
                    H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, field);
    H5Dclose(ds);
    H5Sclose(sp);
    int *lat = malloc(sizeof(int) * 2 * (size_t)N);
    memcpy(lat, m->lattice, sizeof(int) * 2 * (size_t)N);
    lat[2 * 5 + 1] += 1; /* one node named differently */
    sp = H5Screate_simple(2, dl, NULL);
    ds = H5Dcreate2(fid, "/mesh/lattice", H5T_STD_I32LE, sp, H5P_DEFAULT, H5P_DEFAULT,
                    H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, lat);
    H5Fclose(fid);
    CHECK(vm_target_read_h5(m, h5path, "/shape/gaussian_curvature", 1, times + 1, NULL, &t,
                            &err) == VM_ERR_INVALID &&
              strstr(err.message, "same mesh"),
          "lattice mismatch: %s", err.message);
    fid = H5Fopen(h5path, H5F_ACC_RDWR, H5P_DEFAULT);
    ds = H5Dopen2(fid, "/mesh/lattice", H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, m->lattice);
    H5Dclose(ds);
    H5Fclose(fid);
    H5Sclose(sp);
    CHECK(vm_target_read_h5(m, h5path, "/shape/gaussian_curvature", 2, times, NULL, &t, &err) ==
              VM_OK,
          "%s", err.message);
    if (t) {
        CHECK(t->K[interior] == 0.01 + 1e-5 * interior, "row of t = 10");
        CHECK(t->K[N + interior] == 0.02 + 1e-5 * interior, "row of t = 25");
    }
    vm_target_destroy(t);
    const double t7 = 7;
    CHECK(vm_target_read_h5(m, h5path, "/shape/gaussian_curvature", 1, &t7, NULL, &t, &err) ==
                  VM_ERR_INVALID &&
              strstr(err.message, "no row"),
          "missing time: %s", err.message);
    vm_mesh *small = NULL;
    vm_mesh_create(9, 4, &small, NULL);
    CHECK(vm_target_read_h5(small, h5path, "/shape/gaussian_curvature", 1, times, NULL, &t,
                            &err) == VM_ERR_INVALID,
          "node count mismatch: %s", err.message);
    vm_mesh_destroy(small);
    unlink(h5path);
    free(field);
    free(lat);
    free(K);
}

static void test_search_params(void)
{
    vm_search_params p;
    vm_search_params_default(&p);
    vm_error err;
    CHECK(vm_search_params_check(&p, &err) == VM_OK, "%s", err.message);
    snprintf(p.algorithm, sizeof p.algorithm, "LN_FOO");
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID && strstr(err.message, "LN_SBPLX"),
          "unknown algorithm: %s", err.message);
    /* The gradient algorithms are known names; vm_search refuses them on a space without a
     * gradient (test_edges_space). */
    static const char *const gradient_algs[] = {"LD_MMA", "LD_CCSAQ", "LD_SLSQP", "LD_LBFGS"};
    for (int j = 0; j < 4; j++) {
        snprintf(p.algorithm, sizeof p.algorithm, "%s", gradient_algs[j]);
        CHECK(vm_search_params_check(&p, &err) == VM_OK, "%s: %s", gradient_algs[j],
              err.message);
    }
    snprintf(p.algorithm, sizeof p.algorithm, "LD_TNEWTON");
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID, "an unlisted gradient algorithm");
    snprintf(p.algorithm, sizeof p.algorithm, "GN_CRS2_LM");
    p.perturbation = 1.5;
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID && strstr(err.message, "perturb"),
          "perturbation > 1: %s", err.message);
    p.perturbation = 0.1;
    snprintf(p.algorithm, sizeof p.algorithm, "GN_CRS2_LM");
    p.max_evals = 0;
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID, "0 evaluations");
    p.max_evals = 10;
    p.max_time = -1;
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID, "negative time");
    p.max_time = 0;
    p.inner_maxeval = -1;
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID && strstr(err.message, "inner"),
          "negative inner_maxeval: %s", err.message);
    p.inner_maxeval = 0;
    p.objective_scale = -2;
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID && strstr(err.message, "scale"),
          "negative objective_scale: %s", err.message);
    p.objective_scale = 1;
    p.max_cpu = -1;
    CHECK(vm_search_params_check(&p, &err) == VM_ERR_INVALID && strstr(err.message, "max_cpu"),
          "negative CPU budget: %s", err.message);
    p.max_cpu = 0;
}

/* ---------- driver on the mock model ---------- */

typedef struct logged {
    int start, eval;
    double x[VM_SPACE_MAX_DIM];
    vm_eval_result res;
} logged;

typedef struct trial_log {
    int n, cap, dim;
    logged *t;
    int stop_after;                 /* sets *stop when n reaches it (0: never) */
    volatile sig_atomic_t *stop;
} trial_log;

static vm_status record(void *user, const vm_trial *tr, vm_error *err)
{
    (void)err;
    trial_log *L = user;
    if (L->n == L->cap) {
        L->cap = L->cap ? 2 * L->cap : 256;
        L->t = realloc(L->t, sizeof(logged) * (size_t)L->cap);
    }
    logged *l = &L->t[L->n++];
    l->start = tr->start;
    l->eval = tr->eval;
    memcpy(l->x, tr->x, sizeof(double) * (size_t)tr->dim);
    l->res = *tr->res;
    L->dim = tr->dim;
    if (L->stop_after && L->n >= L->stop_after)
        *L->stop = 1;
    return VM_OK;
}

static int cmp_logged(const void *a, const void *b)
{
    const logged *x = a, *y = b;
    return x->start != y->start ? x->start - y->start : x->eval - y->eval;
}

static vm_target *mock_target(const vm_mesh *m, const vm_forward_model *model, double *xs,
                              const vm_space *space)
{
    /* K of a known layout of the space, from the same model. */
    vm_space_work *w = NULL;
    vm_space_work_create(space, &w, NULL);
    vm_design *d = NULL;
    vm_space_design(space, w, xs, &d, NULL);
    const double t25 = 25;
    vm_target *t0 = NULL;
    double *K = malloc(sizeof(double) * (size_t)m->n_nodes),
           *W = malloc(sizeof(double) * (size_t)m->n_nodes);
    for (int v = 0; v < m->n_nodes; v++)
        K[v] = 1;
    vm_target_create(m, 1, &t25, NULL, K, &t0, NULL);
    void *work = NULL;
    model->create(model->config, m, t0, &work, NULL);
    vm_forward_out fo = {.K = K, .w = W};
    model->eval(work, d, &fo, NULL);
    vm_target *t = NULL;
    vm_target_create(m, 1, &t25, NULL, K, &t, NULL);
    model->destroy(work);
    vm_target_destroy(t0);
    vm_design_destroy(d);
    vm_space_work_destroy(w);
    free(K);
    free(W);
    return t;
}

static void test_driver(const vm_mesh *m)
{
    vm_mock_config mc = {.length = 0.4, .gain = 0.05};
    const vm_forward_model model = vm_forward_mock(&mc);
    vm_space *space = make_space(m, VM_SPACE_FAMILY, VM_FAMILY_FORK, 0, 0);
    vm_target *target = mock_target(m, &model, (double[]){8, 0.55, 1}, space);
    CHECK(target != NULL, "mock target");
    if (!target)
        return;
    vm_error err;

    const char *algs[2] = {"GN_CRS2_LM", "LN_SBPLX"};
    for (int a = 0; a < 2; a++) {
        trial_log L1 = {0}, L2 = {0};
        vm_search_params p;
        vm_search_params_default(&p);
        snprintf(p.algorithm, sizeof p.algorithm, "%s", algs[a]);
        p.n_starts = 5;
        p.max_evals = 120;
        p.seed = 7;
        vm_search_hooks h1 = {.trial = record, .user = &L1}, h2 = {.trial = record, .user = &L2};
        vm_search_summary s1, s2;
        p.n_threads = 1;
        vm_status st1 = vm_search(space, target, &model, &p, &h1, &s1, &err);
        CHECK(st1 == VM_OK, "%s -j1: %s", algs[a], err.message);
        p.n_threads = 2;
        vm_status st2 = vm_search(space, target, &model, &p, &h2, &s2, &err);
        CHECK(st2 == VM_OK, "%s -j2: %s", algs[a], err.message);
        CHECK(L1.n == L2.n && L1.n == s1.n_evals && L1.n > p.n_starts, "%s: %d vs %d trials",
              algs[a], L1.n, L2.n);
        qsort(L1.t, (size_t)L1.n, sizeof(logged), cmp_logged);
        qsort(L2.t, (size_t)L2.n, sizeof(logged), cmp_logged);
        int same = L1.n == L2.n;
        for (int j = 0; same && j < L1.n; j++) {
            same &= L1.t[j].start == L2.t[j].start && L1.t[j].eval == L2.t[j].eval &&
                    L1.t[j].res.objective == L2.t[j].res.objective;
            for (int k = 0; k < L1.dim; k++)
                same &= L1.t[j].x[k] == L2.t[j].x[k];
        }
        CHECK(same, "%s: -j 1 and -j 2 made different trials", algs[a]);
        CHECK(s1.best_objective == s2.best_objective && s1.best_start == s2.best_start,
              "%s: best %g (start %d) vs %g (start %d)", algs[a], s1.best_objective,
              s1.best_start, s2.best_objective, s2.best_start);
        /* Cache: every evaluation is a hit or a forward run, and a hit repeats the result. */
        CHECK(s1.n_cache_hits + s1.n_forward == s1.n_evals && s1.n_cache_hits > 0,
              "%s: %ld hits + %ld runs != %ld", algs[a], s1.n_cache_hits, s1.n_forward,
              s1.n_evals);
        /* Recovery on the mock: the target's mask is in the space, so the error reaches 0. */
        CHECK(s1.best_objective < 1e-12, "%s: best error %g", algs[a], s1.best_objective);
        /* Starts are not at the answer (they begin from random points). */
        int first_zero = 0;
        for (int j = 0; j < L1.n; j++)
            first_zero += L1.t[j].eval == 0 && L1.t[j].res.objective < 1e-12;
        CHECK(first_zero == 0, "%s: %d starts began at the answer", algs[a], first_zero);
        double best_logged = INFINITY;
        for (int j = 0; j < L1.n; j++)
            best_logged = fmin(best_logged, L1.t[j].res.objective);
        CHECK(best_logged == s1.best_objective, "best logged %g vs summary %g", best_logged,
              s1.best_objective);

        /* Replay: a search that is handed the first half of the log re-evaluates only the
         * rest and ends with the same trials. */
        if (a == 1) {
            const int half = L1.n / 2;
            int *rs = malloc(sizeof(int) * (size_t)half), *re = malloc(sizeof(int) * (size_t)half);
            double *rx = malloc(sizeof(double) * (size_t)half * L1.dim);
            vm_eval_result *rr = malloc(sizeof(vm_eval_result) * (size_t)half);
            for (int j = 0; j < half; j++) {
                rs[j] = L1.t[j].start;
                re[j] = L1.t[j].eval;
                memcpy(rx + (size_t)j * L1.dim, L1.t[j].x, sizeof(double) * (size_t)L1.dim);
                rr[j] = L1.t[j].res;
            }
            vm_replay rp = {.n = half, .start = rs, .eval = re, .x = rx, .res = rr};
            trial_log L3 = {0};
            vm_search_hooks h3 = {.trial = record, .user = &L3, .replay = &rp};
            vm_search_summary s3;
            p.n_threads = 2;
            CHECK(vm_search(space, target, &model, &p, &h3, &s3, &err) == VM_OK, "%s",
                  err.message);
            CHECK(s3.n_replayed == half && L3.n == L1.n - half,
                  "replay: %ld replayed, %d new (expected %d, %d)", s3.n_replayed, L3.n, half,
                  L1.n - half);
            qsort(L3.t, (size_t)L3.n, sizeof(logged), cmp_logged);
            int same3 = L3.n == L1.n - half;
            for (int j = 0; same3 && j < L3.n; j++)
                same3 &= L3.t[j].start == L1.t[half + j].start &&
                         L3.t[j].eval == L1.t[half + j].eval &&
                         L3.t[j].res.objective == L1.t[half + j].res.objective;
            CHECK(same3, "replay: the continued trials differ from an uninterrupted search");
            CHECK(s3.best_objective == s1.best_objective, "replay best %g vs %g",
                  s3.best_objective, s1.best_objective);
            free(rs);
            free(re);
            free(rx);
            free(rr);
            free(L3.t);
            vm_search_summary_free(&s3);
        }
        free(L1.t);
        free(L2.t);
        vm_search_summary_free(&s1);
        vm_search_summary_free(&s2);
    }

    /* Stop: the search ends early, says so, and keeps what it found. */
    {
        volatile sig_atomic_t stop = 0;
        trial_log L = {.stop_after = 15, .stop = &stop};
        vm_search_params p;
        vm_search_params_default(&p);
        p.n_starts = 6;
        p.max_evals = 100;
        p.n_threads = 2;
        vm_search_hooks h = {.trial = record, .user = &L, .stop = &stop};
        vm_search_summary s;
        const vm_status st = vm_search(space, target, &model, &p, &h, &s, &err);
        CHECK(st == VM_WARN_STOPPED && s.stopped, "stop: status %d", st);
        CHECK(L.n >= 15 && L.n <= 17 && isfinite(s.best_objective),
              "stop: %d trials, best %g", L.n, s.best_objective);
        free(L.t);
        vm_search_summary_free(&s);
    }

    /* A CPU budget: with evaluations to spare the search stops once the process has used
     * max_cpu CPU seconds (all threads), as at max_time, and keeps what it found. */
    {
        trial_log L = {.stop_after = 0};
        vm_search_params p;
        vm_search_params_default(&p);
        snprintf(p.algorithm, sizeof p.algorithm, "GN_CRS2_LM");
        p.n_starts = 2;
        p.max_evals = 100000000;
        p.n_threads = 2;
        p.max_cpu = 0.3;
        vm_search_hooks h = {.trial = record, .user = &L};
        vm_search_summary s;
        const vm_status st = vm_search(space, target, &model, &p, &h, &s, &err);
        CHECK(st == VM_WARN_STOPPED && s.stopped, "CPU budget: status %d", st);
        CHECK(s.cpu >= 0.3 && s.cpu < 2.0 && L.n > 2 && L.n == s.n_evals &&
                  isfinite(s.best_objective),
              "CPU budget 0.3 s: CPU %.3f s, %d trials (%ld evaluations), best %g", s.cpu, L.n,
              s.n_evals, s.best_objective);
        free(L.t);
        vm_search_summary_free(&s);
    }
    vm_target_destroy(target);
    vm_space_destroy(space);
}


/* ---------- trial log: kill and resume ---------- */

/* The mock, slowed down so that a search lasts long enough to be killed in the middle. */
static vm_forward_model slow_base;
static vm_status slow_eval(void *work, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    const struct timespec pause = {0, 2000000};
    nanosleep(&pause, NULL);
    return slow_base.eval(work, d, out, err);
}

static vm_status log_trial(void *user, const vm_trial *tr, vm_error *err)
{
    return vm_trial_log_append(user, tr, err);
}

/* The child's hook: log the trial, then tell the parent through a pipe (one byte per trial),
 * so the parent kills it after a known number of trials, not after a time that a loaded
 * machine may not honour. */
typedef struct piped_log {
    vm_trial_log *log;
    int fd;
} piped_log;

static vm_status log_trial_piped(void *user, const vm_trial *tr, vm_error *err)
{
    piped_log *pl = user;
    const vm_status st = vm_trial_log_append(pl->log, tr, err);
    const char one = 1;
    if (st == VM_OK && write(pl->fd, &one, 1) != 1)
        return vm_error_set(err, VM_ERR_IO, "pipe to the test");
    return st;
}

static void kill_search_params(vm_search_params *p)
{
    vm_search_params_default(p);
    p->n_starts = 4;
    p->max_evals = 60;
    p->xtol_rel = 0;
    p->seed = 3;
    p->n_threads = 1;
}

static void test_kill_resume(const vm_mesh *m)
{
    vm_mock_config mc = {.length = 0.4, .gain = 0.05};
    slow_base = vm_forward_mock(&mc);
    vm_forward_model slow = slow_base;
    slow.eval = slow_eval;
    vm_space *space = make_space(m, VM_SPACE_FAMILY, VM_FAMILY_LOOP, 0, 0);
    vm_target *target = mock_target(m, &slow_base, (double[]){6, 0, 60, 1, 6, 0, 1}, space);
    const int D = vm_space_dim(space);
    char path[] = "/tmp/vm_trials_XXXXXX";
    close(mkstemp(path));
    vm_search_params p;
    kill_search_params(&p);

    /* The uninterrupted search, in memory, as the reference. */
    trial_log ref = {0};
    vm_search_hooks hr = {.trial = record, .user = &ref};
    vm_search_summary sref;
    vm_error err;
    CHECK(vm_search(space, target, &slow, &p, &hr, &sref, &err) == VM_OK, "%s", err.message);

    fflush(NULL);
    int fds[2];
    CHECK(pipe(fds) == 0, "pipe");
    const pid_t child = fork();
    if (child == 0) {
        close(fds[0]);
        vm_h5_quiet();
        hid_t file;
        if (vm_h5_create(path, &file, NULL) != VM_OK)
            _exit(3);
        vm_trial_log *L = NULL;
        if (vm_trial_log_open(file, file, D, m->n_edges, 1, 0, &L, NULL) != VM_OK)
            _exit(4);
        piped_log pl = {L, fds[1]};
        vm_search_hooks h = {.trial = log_trial_piped, .user = &pl};
        vm_search_summary s;
        vm_search(space, target, &slow, &p, &h, &s, NULL);
        _exit(5); /* finishing before the kill makes the test fail below */
    }
    close(fds[1]);
    /* Kill it in the middle: after 40 logged trials (of 240), whatever the machine's load. */
    int got = 0;
    char buf[64];
    while (got < 40) {
        const ssize_t r = read(fds[0], buf, sizeof buf < (size_t)(40 - got) ? sizeof buf
                                                                             : (size_t)(40 - got));
        if (r <= 0)
            break;
        got += (int)r;
    }
    kill(child, SIGKILL);
    close(fds[0]);
    int status = 0;
    waitpid(child, &status, 0);
    CHECK(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL, "child was not killed (status %d)",
          status);

    /* The killed file opens and holds finished trials that agree with the reference. */
    vm_h5_quiet();
    hid_t file = H5Fopen(path, H5F_ACC_RDWR, H5P_DEFAULT);
    CHECK(file >= 0, "killed log %s does not open", path);
    if (file < 0)
        goto out;
    vm_replay rp;
    CHECK(vm_trial_log_read(file, D, 1, &rp, &err) == VM_OK, "%s", err.message);
    CHECK(rp.n >= 40 && rp.n < ref.n, "killed log holds %d of %d trials (40 were flushed)", rp.n,
          ref.n);
    qsort(ref.t, (size_t)ref.n, sizeof(logged), cmp_logged);
    int agree = 1;
    for (int j = 0; j < rp.n; j++) {
        const logged *q = bsearch(&(logged){.start = rp.start[j], .eval = rp.eval[j]}, ref.t,
                                  (size_t)ref.n, sizeof(logged), cmp_logged);
        agree &= q && q->res.objective == rp.res[j].objective && q->x[0] == rp.x[(size_t)j * D];
    }
    CHECK(agree, "killed log rows differ from the uninterrupted search");

    /* Resume: replay the log, append the rest, end with the reference's trials. */
    vm_trial_log *L = NULL;
    CHECK(vm_trial_log_open(file, file, D, m->n_edges, 1, 1, &L, &err) == VM_OK, "%s",
          err.message);
    if (L) {
        vm_search_hooks h = {.trial = log_trial, .user = L, .replay = &rp};
        vm_search_summary s;
        CHECK(vm_search(space, target, &slow, &p, &h, &s, &err) == VM_OK, "%s", err.message);
        CHECK(s.n_replayed == rp.n && vm_trial_log_rows(L) == ref.n,
              "resume: %ld replayed, %ld rows, reference %d", s.n_replayed, vm_trial_log_rows(L),
              ref.n);
        CHECK(s.best_objective == sref.best_objective, "resumed best %g vs %g",
              s.best_objective, sref.best_objective);
        vm_search_summary_free(&s);
        vm_trial_log_close(L);
    }
    vm_replay_free(&rp);
    H5Fclose(file);
out:
    unlink(path);
    free(ref.t);
    vm_search_summary_free(&sref);
    vm_target_destroy(target);
    vm_space_destroy(space);
}

/* ---------- inverse-design files ---------- */

static vm_status load_text(const char *text, vm_inverse_config **cfg, vm_error *err)
{
    char path[] = "/tmp/vm_inverse_ini_XXXXXX";
    FILE *f = fdopen(mkstemp(path), "w");
    fputs(text, f);
    fclose(f);
    const vm_status st = vm_inverse_config_load(path, NULL, 0, cfg, err);
    unlink(path);
    return st;
}

static void test_config(void)
{
    vm_inverse_config *c = NULL;
    vm_error err;
    CHECK(load_text("[scene]\nfile = s.ini\n[target]\nsource = preset\npreset = saddle\n"
                    "amplitude = 0.02\ntimes = 10 25\nweights = 1 2\n[search]\nspace = segments\n"
                    "segments = 3\nalgorithm = GN_ISRES\nmax_evals = 50\nstarts = 3\n"
                    "[bounds]\nlength = 2 9\nratio = 100 1000\n",
                    &c, &err) == VM_OK,
          "%s", err.message);
    if (c) {
        CHECK(c->preset == VM_PRESET_SADDLE && c->amplitude == 0.02 && c->n_times == 2 &&
                  c->times[1] == 25 && c->weights[1] == 2,
              "target keys");
        CHECK(c->space.kind == VM_SPACE_SEGMENTS && c->space.n_segments == 3 &&
                  !strcmp(c->search.algorithm, "GN_ISRES") && c->search.max_evals == 50 &&
                  c->search.n_starts == 3,
              "search keys");
        CHECK(c->n_bounds == 1 && c->bounds[0].lo == 2 && c->bounds[0].line == 16 &&
                  c->space.ratio_lo == 100 && c->space.ratio_hi == 1000,
              "bounds");
        CHECK(c->scene_file && strstr(c->scene_file, "/tmp/s.ini"), "scene path resolved: %s",
              c->scene_file);
    }
    vm_inverse_config_destroy(c);
    /* The edges space's keys; its default algorithm is LD_MMA, a given one wins. */
    c = NULL;
    CHECK(load_text("[search]\nspace = edges\ncontinuation = true\nverify_every = 4\n"
                    "perturbation = 0.3\nstart = scene\nlevels = two\nrestart = true\n",
                    &c, &err) == VM_OK,
          "%s", err.message);
    if (c)
        CHECK(c->space.kind == VM_SPACE_EDGES && !strcmp(c->search.algorithm, "LD_MMA") &&
                  c->continuation == 1 && c->verify_every == 4 &&
                  c->search.perturbation == 0.3 && c->start_from_scene && c->two_levels &&
                  c->search.restart == 1,
              "edges keys (algorithm %s)", c->search.algorithm);
    vm_inverse_config_destroy(c);
    c = NULL;
    CHECK(load_text("[search]\nspace = edges\nalgorithm = LD_LBFGS\n", &c, &err) == VM_OK &&
              c && !strcmp(c->search.algorithm, "LD_LBFGS"),
          "a given algorithm wins: %s", c ? c->search.algorithm : err.message);
    vm_inverse_config_destroy(c);
    struct {
        const char *text, *needle;
    } bad[] = {
        {"[search]\ncontinuation = maybe\n", "expected true or false"},
        {"[search]\nrestart = often\n", "expected true or false"},
        {"[search]\nverify_every = 0\n", "verify_every >= 1"},
        {"[search]\nprestage = shapes\n", "unknown prestage (allowed: none, metric, scaled)"},
        {"[search]\nprestage_evals = 0\n", "prestage_evals >= 1"},
        {"[search]\nprestage_smooth = 20000\n", "0 .. 10000"},
        {"[search]\nmove_limit = 2\n", "[0, 1]"},
        {"[search]\nprestage = metric\n", "prestage = metric needs space = edges"},
        {"[search]\nperturbation = 2\n", "[0, 1]"},
        {"[search]\nstart = middle\n", "unknown start"},
        {"[search]\nlevels = 3\n", "unknown levels"},
        {"[search]\nalgorithm = LN_FOO\n", ":2: [search] algorithm = LN_FOO"},
        {"[search]\nalgorithm = LN_FOO\n", "LN_SBPLX"},
        {"[bounds]\nlength = 5 3\n", "empty range"},
        {"[bounds]\nlength = 5\n", "two numbers"},
        {"[target]\ntimes = 10\nweights = 1 2\n", "2 weights for 1 times"},
        {"[target]\nsource = file\n", "needs [target] file"},
        {"[target]\namplitude = 0\n", "nonzero"},
        {"[search]\nstarts = 0\n", "[search] starts = 0"},
        {"[search]\nfamily = uniform\n", "fork, leaf, loop"},
        {"[search]\nspeed = 3\n", "unknown key"},
        {"[flow]\ndt = 1\n", "unknown section [flow]"},
        {"[search]\nstarts = 2\nstarts = 3\n", "twice"},
        /* Numbers follow the scene files' rules: hexadecimal is refused (strtod reads
         * 0x1p-4 as 0.0625, and this reader once took it). */
        {"[target]\namplitude = 0x1p-4\n", ":2: [target] amplitude = 0x1p-4"},
        {"[target]\ntimes = 10 0x19\n", ":2: [target] times = 10 0x19"},
        {"[search]\nperturbation = 0X0.8\n", ":2: [search] perturbation = 0X0.8"},
        {"[search]\nmax_evals = 0x10\n", ":2: [search] max_evals = 0x10"},
    };
    for (size_t j = 0; j < sizeof bad / sizeof bad[0]; j++) {
        c = NULL;
        vm_error_clear(&err);
        const vm_status st = load_text(bad[j].text, &c, &err);
        CHECK(st < 0 && !c && strstr(err.message, bad[j].needle), "case %zu: %s", j,
              err.message);
        vm_inverse_config_destroy(c);
    }
    /* --set: inverse keys are taken, scene keys passed on. */
    char path[] = "/tmp/vm_inverse_ini_XXXXXX";
    FILE *f = fdopen(mkstemp(path), "w");
    fputs("[search]\nstarts = 2\n", f);
    fclose(f);
    const char *sets[3] = {"search.starts=5", "flow.t_end=30", "bounds.row_offset=0 0"};
    CHECK(vm_inverse_config_load(path, sets, 3, &c, &err) == VM_OK, "%s", err.message);
    if (c)
        CHECK(c->search.n_starts == 5 && c->n_scene_overrides == 1 &&
                  !strcmp(c->scene_overrides[0], "flow.t_end=30") && c->n_bounds == 1,
              "--set");
    vm_inverse_config_destroy(c);
    const char *badset[1] = {"search.algorithm=GN_FOO"};
    c = NULL;
    CHECK(vm_inverse_config_load(path, badset, 1, &c, &err) == VM_ERR_INVALID &&
              strstr(err.message, "--set search.algorithm=GN_FOO"),
          "--set error: %s", err.message);
    unlink(path);
}

/* The shipped inverse-design files load, and recover_fork_b.ini keeps the promise in its
 * header: none of its start points maps onto fork_b's own mask. */
static void test_shipped_files(const vm_mesh *m)
{
    const char *src = getenv("VM_SOURCE_DIR");
    CHECK(src != NULL, "VM_SOURCE_DIR is not set (run through meson test)");
    if (!src)
        return;
    char path[1024];
    vm_error err;
    vm_inverse_config *c = NULL;
    snprintf(path, sizeof path, "%s/experiments/inverse/design_bowl.ini", src);
    CHECK(vm_inverse_config_load(path, NULL, 0, &c, &err) == VM_OK, "%s", err.message);
    if (c)
        CHECK(c->source == VM_TARGET_PRESET && c->preset == VM_PRESET_BOWL &&
                  c->space.kind == VM_SPACE_FAMILY && c->space.family == VM_FAMILY_FORK,
              "design_bowl.ini: bowl target, fork space");
    vm_inverse_config_destroy(c);
    c = NULL;
    /* edges_library.ini: the library start over the toolkit's designs/ folder, whose 13
     * letters load on the default mesh as box corners beside the uniform network (the three
     * uniform designs are the uniform network again). */
    snprintf(path, sizeof path, "%s/experiments/inverse/edges_library.ini", src);
    CHECK(vm_inverse_config_load(path, NULL, 0, &c, &err) == VM_OK, "%s", err.message);
    if (c) {
        CHECK(c->start_from_library && c->library_dir && c->prestage_from_uniform &&
                  c->prestage_mix && c->search.max_cpu == 1200 &&
                  c->space.kind == VM_SPACE_EDGES,
              "edges_library.ini: library start, prestage from uniform, 1200 CPU s");
        vm_space_params lp;
        vm_space_params_default(&lp);
        lp.kind = VM_SPACE_EDGES;
        vm_space *ls = NULL;
        vm_layout_library *lib = NULL;
        CHECK(vm_space_create(m, &lp, &ls, &err) == VM_OK, "%s", err.message);
        CHECK(ls && c->library_dir &&
                  vm_layout_library_load(m, ls, c->library_dir, &lib, &err) == VM_OK,
              "library %s: %s", c->library_dir ? c->library_dir : "?", err.message);
        if (lib) {
            CHECK(lib->n == 14 && lib->n_skipped == 3 && lib->n_unfit == 0 &&
                      !strcmp(lib->name[0], "uniform") && !strcmp(lib->name[2], "fork_b"),
                  "designs/: %d layouts (%d skipped, %d unfit), [2] = %s", lib->n,
                  lib->n_skipped, lib->n_unfit, lib->name[2]);
            /* fork_b's corner is fork_b's own design at the space's ratio. */
            vm_design_params fb;
            vm_design_params_default(&fb);
            fb.family = VM_FAMILY_FORK;
            fb.spine = 1;
            fb.n_rows = 0;
            for (int k = 0; k <= m->half_rows; k += 4)
                fb.rows[fb.n_rows++] = k;
            vm_design *d = NULL;
            CHECK(vm_design_build(m, &fb, &d, &err) == VM_OK, "%s", err.message);
            int same = d != NULL;
            for (int e = 0; same && e < m->n_edges; e++) {
                double lo, hi;
                vm_space_param_bounds(ls, e, &lo, &hi);
                same = lib->x[(size_t)2 * m->n_edges + e] == (d->major[e] ? hi : lo);
            }
            CHECK(same, "designs/fork_b.ini is not fork_b's corner of the box");
            vm_design_destroy(d);
        }
        vm_layout_library_destroy(lib);
        vm_space_destroy(ls);
    }
    vm_inverse_config_destroy(c);
    c = NULL;
    snprintf(path, sizeof path, "%s/experiments/inverse/recover_fork_b.ini", src);
    CHECK(vm_inverse_config_load(path, NULL, 0, &c, &err) == VM_OK, "%s", err.message);
    if (!c)
        return;
    CHECK(c->source == VM_TARGET_FILE && c->n_times == 1 && c->times[0] == 10 &&
              c->space.kind == VM_SPACE_FAMILY && c->space.family == VM_FAMILY_FORK &&
              !strcmp(c->search.algorithm, "GN_CRS2_LM") && c->search.n_starts == 8,
          "recover_fork_b.ini: file target at t = 10, fork space, CRS2, 8 starts");
    CHECK(c->scene_file && strstr(c->scene_file, "experiments/inverse/../fork_b.ini"),
          "recover_fork_b.ini: scene %s", c->scene_file ? c->scene_file : "(none)");
    vm_scene *sc = NULL;
    CHECK(c->scene_file && vm_scene_load(c->scene_file, NULL, 0, &sc, &err) == VM_OK, "%s",
          err.message);
    vm_design *target = NULL;
    if (sc) {
        CHECK(sc->mesh.midline == m->midline && sc->mesh.half_rows == m->half_rows &&
                  sc->flow.t_end >= 10,
              "fork_b scene: default mesh, t_end %g reaches t = 10", sc->flow.t_end);
        CHECK(vm_design_build(m, &sc->design, &target, &err) == VM_OK, "%s", err.message);
    }
    vm_space *space = NULL;
    vm_space_work *w = NULL;
    if (target && vm_space_create(m, &c->space, &space, &err) == VM_OK &&
        vm_space_work_create(space, &w, &err) == VM_OK) {
        unsigned char *mask = malloc((size_t)m->n_edges);
        double x[VM_SPACE_MAX_DIM], ratio;
        int hits = 0;
        for (int st = 0; st < c->search.n_starts; st++) {
            vm_search_start_point(space, &c->search, st, x);
            vm_space_mask(space, w, x, mask, &ratio);
            int same = 1;
            for (int e = 0; e < m->n_edges && same; e++)
                same = (mask[e] != 0) == (target->major[e] != 0);
            hits += same;
        }
        CHECK(hits == 0, "recover_fork_b.ini: %d of its start points are fork_b itself", hits);
        free(mask);
    } else {
        CHECK(0, "recover_fork_b.ini: no space (%s)", err.message);
    }
    vm_space_work_destroy(w);
    vm_space_destroy(space);
    vm_design_destroy(target);
    vm_scene_destroy(sc);
    vm_inverse_config_destroy(c);
}

/* A pseudo-random number in [0, 1) (a fixed sequence: the test is reproducible). */
static double unit_rand(unsigned long long *state)
{
    *state = *state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*state >> 11) * 0x1.0p-53;
}

/* The edges space: the cost at every point, the uniform start, two-level layouts inside the
 * box, the chain rule against central differences, and what it refuses. */
static void test_edges_space(const vm_mesh *m)
{
    vm_space_params sp;
    vm_space_params_default(&sp);
    sp.kind = VM_SPACE_EDGES;
    sp.R0 = 0.2;
    sp.ratio = sp.ratio_lo = sp.ratio_hi = 1000;
    sp.connect = VM_CONNECT_NONE; /* the mask as thresholded, not joined to the source */
    vm_space *space = NULL;
    vm_error err;
    CHECK(vm_space_create(m, &sp, &space, &err) == VM_OK, "%s", err.message);
    if (!space)
        return;
    const int E = m->n_edges, D = vm_space_dim(space);
    CHECK(D == E, "dimension %d, edges %d", D, E);
    CHECK(vm_space_differentiable(space) == 1, "edges space differentiable");
    double lo, hi;
    vm_space_param_bounds(space, 0, &lo, &hi);
    CHECK_NEAR(hi - lo, log(1000.0), 1e-12);
    double *x = malloc(sizeof(double) * (size_t)E), *R = malloc(sizeof(double) * (size_t)E);
    double *xp = malloc(sizeof(double) * (size_t)E), *Rp = malloc(sizeof(double) * (size_t)E);
    double *c = malloc(sizeof(double) * (size_t)E), *g = malloc(sizeof(double) * (size_t)E);
    double *dir = malloc(sizeof(double) * (size_t)E);
    unsigned long long rs = 12345;
    const double cost = E / sqrt(0.2);

    /* x = 0: the uniform network at R0, the shipped start 0. */
    vm_search_params prm;
    vm_search_params_default(&prm);
    vm_search_start_point(space, &prm, 0, x);
    vm_space_resistance(space, x, R);
    double worst = 0.0;
    for (int e = 0; e < E; e++)
        worst = fmax(worst, fabs(R[e] / 0.2 - 1));
    CHECK(worst <= 1e-13, "start 0 is the uniform network: max |R/R0 - 1| = %.3g", worst);

    /* The cost holds at random points, near the bounds and past them (clamped). */
    for (int trial = 0; trial < 20; trial++) {
        const double spread = trial < 10 ? 1.0 : 3.0;
        for (int e = 0; e < E; e++)
            x[e] = spread * (lo + (hi - lo) * unit_rand(&rs));
        vm_space_resistance(space, x, R);
        double sum = 0.0;
        for (int e = 0; e < E; e++)
            sum += 1.0 / sqrt(R[e]);
        CHECK(fabs(sum - cost) <= 1e-12 * cost, "trial %d: cost %.17g, expected %.17g", trial,
              sum, cost);
    }
    /* Adding a constant changes nothing. */
    for (int e = 0; e < E; e++) {
        x[e] = lo + (hi - lo) * unit_rand(&rs);
        xp[e] = x[e] + 0.3;
    }
    vm_space_set_bounds(space, "log_g", -10, 10, &err);
    vm_space_resistance(space, x, R);
    vm_space_resistance(space, xp, Rp);
    worst = 0.0;
    for (int e = 0; e < E; e++)
        worst = fmax(worst, fabs(Rp[e] / R[e] - 1));
    CHECK(worst <= 1e-13, "shift invariance: %.3g", worst);

    /* Every two-level layout at the ratio lies in the default box: its corners give the
     * design that vm_design_from_mask builds for the same mask. */
    CHECK(vm_space_set_bounds(space, "log_g", lo, hi, &err) == VM_OK, "%s", err.message);
    unsigned char *mask = malloc((size_t)E), *mask2 = malloc((size_t)E);
    for (int e = 0; e < E; e++) {
        mask[e] = unit_rand(&rs) < 0.2;
        x[e] = mask[e] ? hi : lo;
    }
    vm_design *two = NULL, *cont = NULL;
    vm_space_work *w = NULL;
    CHECK(vm_space_work_create(space, &w, &err) == VM_OK, "%s", err.message);
    CHECK(vm_design_from_mask(m, mask, 0.2, 1000, &two, &err) == VM_OK, "%s", err.message);
    CHECK(vm_space_design(space, w, x, &cont, &err) == VM_OK, "%s", err.message);
    if (two && cont) {
        worst = 0.0;
        int same_mask = 1;
        for (int e = 0; e < E; e++) {
            worst = fmax(worst, fabs(cont->resistance[e] / two->resistance[e] - 1));
            same_mask &= cont->major[e] == two->major[e];
        }
        CHECK(worst <= 1e-12, "a two-level corner of the box = the mask's design: %.3g", worst);
        CHECK(same_mask && cont->n_major == two->n_major, "major edges read back");
        CHECK(fabs(cont->cost - two->cost) <= 1e-12 * cost, "cost %.17g vs %.17g", cont->cost,
              two->cost);
    }
    double ratio;
    vm_space_mask(space, w, x, mask2, &ratio);
    CHECK(memcmp(mask, mask2, (size_t)E) == 0 && ratio == 1000, "mask of a corner");
    vm_design_destroy(two);
    vm_design_destroy(cont);

    /* The chain rule against central differences, for J = sum c_e log R_e +
     * (sum c_e R_e)^2 / E (a nonlinear J), on random directions and single edges. */
    for (int e = 0; e < E; e++) {
        c[e] = 2 * unit_rand(&rs) - 1;
        x[e] = 0.8 * (lo + (hi - lo) * unit_rand(&rs));
    }
    double *dJ_dR = malloc(sizeof(double) * (size_t)E);
    vm_space_resistance(space, x, R);
    double lin = 0.0;
    for (int e = 0; e < E; e++)
        lin += c[e] * R[e];
    for (int e = 0; e < E; e++)
        dJ_dR[e] = c[e] / R[e] + 2 * lin * c[e] / E;
    vm_space_resistance_vjp(space, x, dJ_dR, g);
    for (int trial = 0; trial < 6; trial++) {
        for (int e = 0; e < E; e++)
            dir[e] = trial < 3 ? 2 * unit_rand(&rs) - 1 : (e == (trial * 977) % E);
        double Jv[2];
        const double h = 1e-5;
        for (int sgn = 0; sgn < 2; sgn++) {
            for (int e = 0; e < E; e++)
                xp[e] = x[e] + (sgn ? -h : h) * dir[e];
            vm_space_resistance(space, xp, Rp);
            double a = 0.0, b = 0.0;
            for (int e = 0; e < E; e++) {
                a += c[e] * log(Rp[e]);
                b += c[e] * Rp[e];
            }
            Jv[sgn] = a + b * b / E;
        }
        const double fd = (Jv[0] - Jv[1]) / (2 * h);
        double an = 0.0;
        for (int e = 0; e < E; e++)
            an += g[e] * dir[e];
        CHECK(fabs(fd - an) <= 1e-6 * fabs(an), "direction %d: analytic %.12g, central "
              "difference %.12g", trial, an, fd);
    }
    /* The gradient is orthogonal to the all-ones direction (the shift invariance). */
    double gsum = 0.0, gabs = 0.0;
    for (int e = 0; e < E; e++) {
        gsum += g[e];
        gabs += fabs(g[e]);
    }
    CHECK(fabs(gsum) <= 1e-12 * gabs, "sum of dJ/dx = %.3g (|g|_1 = %.3g)", gsum, gabs);

    /* Refused: the ratio as a parameter, bounds outside the allowed range; a gradient
     * algorithm on a mask space. */
    CHECK(vm_space_set_bounds(space, "log_g", -30, 1, &err) == VM_ERR_INVALID,
          "bounds past [-20, 20]");
    vm_space *bad = NULL;
    sp.ratio_lo = 10;
    sp.ratio_hi = 1000;
    CHECK(vm_space_create(m, &sp, &bad, &err) == VM_ERR_INVALID && strstr(err.message, "ratio"),
          "searched ratio in the edges space: %s", err.message);
    vm_space_destroy(bad);
    vm_space_params fp;
    vm_space_params_default(&fp);
    vm_space *fam = NULL;
    CHECK(vm_space_create(m, &fp, &fam, &err) == VM_OK, "%s", err.message);
    vm_target *target = NULL;
    const double t1 = 10;
    CHECK(vm_target_from_preset(m, VM_PRESET_BOWL, 0.01, 1, 1, &t1, NULL, &target, &err) == VM_OK,
          "%s", err.message);
    vm_mock_config mc = {.length = 5, .gain = 1};
    const vm_forward_model mock = vm_forward_mock(&mc);
    snprintf(prm.algorithm, sizeof prm.algorithm, "LD_MMA");
    vm_search_summary sum;
    memset(&sum, 0, sizeof sum);
    CHECK(fam && target &&
              vm_search(fam, target, &mock, &prm, NULL, &sum, &err) == VM_ERR_INVALID &&
              strstr(err.message, "edges"),
          "a gradient algorithm on the family space: %s", err.message);
    CHECK(target && vm_search(space, target, &mock, &prm, NULL, &sum, &err) == VM_ERR_INVALID &&
              strstr(err.message, "no"),
          "a gradient algorithm with a model without gradient: %s", err.message);
    vm_search_summary_free(&sum);
    vm_target_destroy(target);
    vm_space_destroy(fam);
    vm_space_work_destroy(w);
    free(mask);
    free(mask2);
    free(dJ_dR);
    free(x);
    free(R);
    free(xp);
    free(Rp);
    free(c);
    free(g);
    free(dir);
    vm_space_destroy(space);
}

/* ---------- restarts (vm_search_params.restart) ---------- */

/* A smooth stand-in with a gradient: K_v = 0.01 sum of log R_e over the edges at v, exact
 * vjp; every evaluation is "verified", and the 4th of the search reports a branch jump. */
typedef struct jump_work {
    const vm_mesh *mesh;
    double *logR;
    int evals;
} jump_work;

static vm_status jump_create(const void *config, const vm_mesh *mesh, const vm_target *target,
                             void **work, vm_error *err)
{
    (void)config;
    (void)target;
    (void)err;
    jump_work *j = calloc(1, sizeof *j);
    j->mesh = mesh;
    j->logR = malloc(sizeof(double) * (size_t)mesh->n_edges);
    *work = j;
    return VM_OK;
}
static vm_status jump_eval(void *work, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    (void)err;
    jump_work *j = work;
    const vm_mesh *m = j->mesh;
    memset(out->K, 0, sizeof(double) * (size_t)m->n_nodes);
    for (int v = 0; v < m->n_nodes; v++)
        out->w[v] = 0.5;
    for (int e = 0; e < m->n_edges; e++) {
        j->logR[e] = log(d->resistance[e]);
        out->K[m->edges[2 * e]] += 0.01 * j->logR[e];
        out->K[m->edges[2 * e + 1]] += 0.01 * j->logR[e];
    }
    out->converged = out->verified = 1;
    out->branch_jump = ++j->evals == 4;
    out->self_intersections = 0;
    out->n_solves = 1;
    return VM_OK;
}
static vm_status jump_vjp(void *work, const double *dJ_dK, double *dJ_dR, vm_error *err)
{
    (void)err;
    jump_work *j = work;
    const vm_mesh *m = j->mesh;
    for (int e = 0; e < m->n_edges; e++)
        dJ_dR[e] = 0.01 * (dJ_dK[m->edges[2 * e]] + dJ_dK[m->edges[2 * e + 1]]) /
                   exp(j->logR[e]);
    return VM_OK;
}
/* Nothing carried between evaluations; the count is the test's (one jump per search). */
static void jump_reset(void *work) { (void)work; }
static void jump_destroy(void *work)
{
    jump_work *j = work;
    if (j)
        free(j->logR);
    free(j);
}

typedef struct restart_log {
    int dim, n;
    double best;
    double *best_x;  /* the best verified point before each trial */
    int after_jump;  /* the trial after the jump started at the best point */
    int jump_at;     /* eval index of the jump, -1 */
    double first;    /* the first trial's objective */
} restart_log;

static vm_status restart_trial(void *user, const vm_trial *tr, vm_error *err)
{
    (void)err;
    restart_log *l = user;
    if (l->jump_at >= 0 && tr->eval == l->jump_at + 1)
        l->after_jump = memcmp(tr->x, l->best_x, sizeof(double) * (size_t)l->dim) == 0;
    if (tr->res->branch_jump)
        l->jump_at = tr->eval;
    if (l->n == 0)
        l->first = tr->res->objective;
    if (tr->res->verified && tr->res->objective < l->best) {
        l->best = tr->res->objective;
        memcpy(l->best_x, tr->x, sizeof(double) * (size_t)l->dim);
    }
    l->n++;
    return VM_OK;
}

/* One LD_MMA start of at most max_evals evaluations, no x tolerance. */
static vm_search_params mma_params(int max_evals)
{
    vm_search_params p;
    vm_search_params_default(&p);
    snprintf(p.algorithm, sizeof p.algorithm, "LD_MMA");
    p.n_starts = 1;
    p.max_evals = max_evals;
    p.xtol_rel = 0;
    return p;
}

/* With restart = 1, a branch jump restarts NLopt at the start's best verified point (the
 * next trial is that point, and the summary counts the restart), within max_evals; with
 * restart = 0 it does not, nor with restart = 1 and jump_continue = 1 (r = 2 below). */
static void test_restart(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(11, 4, &m, NULL);
    vm_space_params spp;
    vm_space_params_default(&spp);
    spp.kind = VM_SPACE_EDGES;
    vm_space *space = NULL;
    vm_error err;
    CHECK(vm_space_create(m, &spp, &space, &err) == VM_OK, "%s", err.message);
    const int D = vm_space_dim(space);
    /* The target: K of a layout with random log-conductances. */
    const vm_forward_model model = {jump_create, jump_eval, jump_destroy, NULL, jump_vjp,
                                    jump_reset};
    double *xt = malloc(sizeof(double) * (size_t)D);
    for (int e = 0; e < D; e++)
        xt[e] = sin(1.7 * e + 0.3); /* a fixed, irregular layout inside the box */
    vm_space_work *sw = NULL;
    vm_design *d = NULL;
    void *work = NULL;
    double *K = malloc(sizeof(double) * (size_t)m->n_nodes);
    double *w = malloc(sizeof(double) * (size_t)m->n_nodes);
    vm_forward_out fo = {.K = K, .w = w};
    vm_target *target = NULL;
    const double t1 = 1;
    CHECK(vm_space_work_create(space, &sw, &err) == VM_OK &&
              vm_space_design(space, sw, xt, &d, &err) == VM_OK &&
              model.create(NULL, m, NULL, &work, &err) == VM_OK &&
              model.eval(work, d, &fo, &err) == VM_OK &&
              vm_target_create(m, 1, &t1, NULL, K, &target, &err) == VM_OK,
          "restart target: %s", err.message);
    model.destroy(work);
    /* objective_scale: NLopt sees 10 J, the log and the summary J itself. The first trial
     * (the start point) is the same objective either way, and the best is the least
     * logged one. */
    double best_of[3], first[3];
    long evals_of[3];
    for (int sc = 0; sc <= 2 && target; sc++) {
        vm_search_params p = mma_params(12);
        p.objective_scale = sc == 0 ? 0 : sc == 1 ? 10 : 1; /* 0: the default, 1 */
        restart_log l = {.dim = D, .best = INFINITY, .jump_at = -1,
                         .best_x = malloc(sizeof(double) * (size_t)D)};
        vm_search_hooks h = {.trial = restart_trial, .user = &l};
        vm_search_summary sum;
        CHECK(vm_search(space, target, &model, &p, &h, &sum, &err) >= 0, "%s", err.message);
        first[sc] = l.first;
        best_of[sc] = sum.best_objective;
        evals_of[sc] = sum.n_evals;
        CHECK(sum.best_objective == l.best && l.best < l.first,
              "objective_scale %g: best %.17g, least logged %.17g, first %.17g",
              p.objective_scale, sum.best_objective, l.best, l.first);
        if (sc)
            CHECK(first[0] == first[sc], "objective_scale: the start's objective %.17g vs %.17g",
                  first[sc], first[0]);
        /* The default (0) is a scale of 1: the same run. */
        if (sc == 2)
            CHECK(best_of[2] == best_of[0] && evals_of[2] == evals_of[0],
                  "objective_scale 1 (%.17g, %ld evaluations) vs the default 0 (%.17g, %ld)",
                  best_of[2], evals_of[2], best_of[0], evals_of[0]);
        vm_search_summary_free(&sum);
        free(l.best_x);
    }
    for (int r = 0; r <= 2 && target; r++) {
        vm_search_params p = mma_params(30);
        p.restart = r > 0;
        p.jump_continue = r == 2;
        restart_log l = {.dim = D, .best = INFINITY, .jump_at = -1,
                         .best_x = malloc(sizeof(double) * (size_t)D)};
        vm_search_hooks h = {.trial = restart_trial, .user = &l};
        vm_search_summary sum;
        CHECK(vm_search(space, target, &model, &p, &h, &sum, &err) >= 0, "%s", err.message);
        CHECK(l.jump_at == 3, "restart %d: the jump was at eval %d", r, l.jump_at);
        if (r == 1) {
            CHECK(sum.n_restarts >= 1 && l.after_jump,
                  "restart: %ld restarts; the trial after the jump %s at the best point",
                  sum.n_restarts, l.after_jump ? "was" : "was not");
        } else {
            CHECK(sum.n_restarts == 0 && !l.after_jump,
                  "restart %s: %ld restarts; the trial after the jump %s at the best point",
                  r ? "on, jump_continue" : "off", sum.n_restarts,
                  l.after_jump ? "was" : "was not");
        }
        CHECK(sum.n_evals <= 30 && l.n == sum.n_evals, "restart %d: %ld evaluations, %d logged",
              r, sum.n_evals, l.n);
        CHECK(sum.best_objective < 0.5, "restart %d: best %g", r, sum.best_objective);
        vm_search_summary_free(&sum);
        free(l.best_x);
    }
    vm_target_destroy(target);
    vm_design_destroy(d);
    vm_space_work_destroy(sw);
    vm_space_destroy(space);
    free(xt);
    free(K);
    free(w);
    vm_mesh_destroy(m);
}

/* The layout library's stop (vm_layout_library_run): the mock model wrapped so that its
 * third evaluation raises the flag. One thread: entries 0..2 run, the rest are not run
 * (objective NaN) and the call says VM_WARN_STOPPED; a flag raised before the call runs none;
 * no flag runs all, with the results of the stopped run for the entries both ran. */
static volatile sig_atomic_t lib_stop;
static int lib_evals, lib_stop_at;
static vm_forward_model lib_inner;
static vm_status lib_eval(void *work, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    const vm_status st = lib_inner.eval(work, d, out, err);
    if (++lib_evals == lib_stop_at)
        lib_stop = 1;
    return st;
}

static void test_library_stop(const vm_mesh *m)
{
    vm_mock_config mc = {.length = 0.4, .gain = 0.05};
    lib_inner = vm_forward_mock(&mc);
    vm_forward_model model = lib_inner;
    model.eval = lib_eval;
    vm_space *space = make_space(m, VM_SPACE_EDGES, VM_FAMILY_FORK, 0, 0);
    double *x0 = calloc((size_t)m->n_edges, sizeof(double)); /* the uniform network */
    vm_target *target = space && x0 ? mock_target(m, &lib_inner, x0, space) : NULL;
    enum { NL = 6 };
    vm_layout_library lib = {.n = NL, .n_edges = m->n_edges};
    char names[NL][64];
    lib.name = names;
    lib.x = calloc((size_t)NL * (size_t)m->n_edges, sizeof(double));
    vm_eval_result res[NL], all[NL];
    vm_error err;
    CHECK(target && lib.x, "library stop: set-up");
    if (!target || !lib.x)
        goto done;
    for (int i = 0; i < NL; i++) {
        snprintf(names[i], sizeof names[i], "l%d", i);
        for (int e = 0; e < m->n_edges; e++) {
            double lo, hi;
            vm_space_param_bounds(space, e, &lo, &hi);
            lib.x[(size_t)i * m->n_edges + e] = (e + i) % (i + 2) == 0 ? hi : lo;
        }
    }
    lib_stop = 0, lib_evals = 0, lib_stop_at = 0;
    vm_status st = vm_layout_library_run(&lib, m, space, target, &model, 1, &lib_stop, all,
                                         NULL, NULL, &err);
    int finite = 0;
    for (int i = 0; i < NL; i++)
        finite += isfinite(all[i].objective);
    CHECK(st == VM_OK && finite == NL && lib_evals == NL, "no stop: status %d, %d of %d run",
          st, finite, NL);
    lib_stop = 0, lib_evals = 0, lib_stop_at = 3;
    st = vm_layout_library_run(&lib, m, space, target, &model, 1, &lib_stop, res, NULL, NULL,
                               &err);
    int prefix = 1;
    for (int i = 0; i < NL; i++)
        prefix &= i < 3 ? res[i].objective == all[i].objective : isnan(res[i].objective);
    CHECK(st == VM_WARN_STOPPED && lib_evals == 3 && prefix,
          "stop at the third: status %d, %d evaluations, the run ones a prefix: %d", st,
          lib_evals, prefix);
    lib_stop = 1, lib_evals = 0, lib_stop_at = 0;
    st = vm_layout_library_run(&lib, m, space, target, &model, 2, &lib_stop, res, NULL, NULL,
                               &err);
    int none = 1;
    for (int i = 0; i < NL; i++)
        none &= isnan(res[i].objective) != 0;
    CHECK(st == VM_WARN_STOPPED && lib_evals == 0 && none,
          "stop before the call: status %d, %d evaluations", st, lib_evals);
    CHECK(vm_layout_library_best(res, NL) == -1, "a stopped library has no best entry");
done:
    free(lib.x);
    free(x0);
    vm_target_destroy(target);
    vm_space_destroy(space);
}

int main(void)
{
    vm_init();
    vm_mesh *m = NULL;
    if (vm_mesh_create(37, 16, &m, NULL) != VM_OK)
        return 1;
    /* First, while no OpenMP thread exists yet: it forks. */
    test_kill_resume(m);
    test_cost_conserved(m);
    test_family_letters(m);
    test_draw(m);
    test_bounds(m);
    test_connect(m);
    test_targets(m);
    test_search_params();
    test_edges_space(m);
    test_config();
    test_shipped_files(m);
    test_driver(m);
    test_restart();
    test_library_stop(m);
    vm_mesh_destroy(m);
    return vm_test_summary("inverse");
}
