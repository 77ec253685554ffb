/* Curvature and regression: a triangulated sphere (K = 1/a^2, Gauss-Bonnet to rounding),
 * the lattice wrapped on a sphere cap and on a cylinder (K = 1/a^2 and 0), the flat sheet,
 * the regression on synthetic data with a known line and a known r, and the invariance of K
 * (and so of the inverse design's objective) under rigid motions and mirror images. */
#include "veinmorph/analysis.h"
#include "veinmorph/inverse.h"
#include "vmtest.h"

#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

static int cmp_double(const void *pa, const void *pb)
{
    const double a = *(const double *)pa, b = *(const double *)pb;
    return (a > b) - (a < b);
}

/* ---------- an icosphere, built here so the test needs nothing else ---------- */

typedef struct sphere {
    int nv, nf, cap_v, cap_f;
    double *x;
    int *f;
    int *ptr, *nf_list;
} sphere;

/* Edge-midpoint cache: a linear table keyed by (min, max); -1 when absent. */
static int midpoint(const int *key, const int *val, int nkey, int a, int b)
{
    const int lo = a < b ? a : b, hi = a < b ? b : a;
    for (int k = 0; k < nkey; k++)
        if (key[2 * k] == lo && key[2 * k + 1] == hi)
            return val[k];
    return -1;
}

static void build_node_faces(int nv, int nf, const int *f, int **ptr, int **list)
{
    *ptr = calloc((size_t)nv + 1, sizeof(int));
    *list = malloc(sizeof(int) * 3 * (size_t)nf);
    for (int t = 0; t < 3 * nf; t++)
        (*ptr)[f[t] + 1]++;
    for (int v = 0; v < nv; v++)
        (*ptr)[v + 1] += (*ptr)[v];
    int *fill = malloc(sizeof(int) * (size_t)nv);
    memcpy(fill, *ptr, sizeof(int) * (size_t)nv);
    for (int t = 0; t < 3 * nf; t++)
        (*list)[fill[f[t]]++] = t / 3;
    free(fill);
}

/* Icosahedron subdivided `levels` times (each face into 4), projected on radius a. */
static sphere icosphere(int levels, double a)
{
    sphere s;
    const double p = (1 + sqrt(5.0)) / 2;
    const double v0[12][3] = {{-1, p, 0}, {1, p, 0}, {-1, -p, 0}, {1, -p, 0},
                              {0, -1, p}, {0, 1, p}, {0, -1, -p}, {0, 1, -p},
                              {p, 0, -1}, {p, 0, 1}, {-p, 0, -1}, {-p, 0, 1}};
    const int f0[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                           {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                           {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                           {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    int nf = 20;
    for (int l = 0; l < levels; l++)
        nf *= 4;
    s.cap_f = nf;
    s.cap_v = nf / 2 + 2;
    s.x = malloc(sizeof(double) * 3 * (size_t)s.cap_v);
    s.f = malloc(sizeof(int) * 3 * (size_t)s.cap_f);
    s.nv = 12;
    s.nf = 20;
    memcpy(s.x, v0, sizeof v0);
    memcpy(s.f, f0, sizeof f0);
    for (int l = 0; l < levels; l++) {
        const int ne = s.nf * 3 / 2;
        int *key = malloc(sizeof(int) * 2 * (size_t)ne), *val = malloc(sizeof(int) * (size_t)ne);
        int nkey = 0;
        int *nfaces = malloc(sizeof(int) * 12 * (size_t)s.nf);
        for (int t = 0; t < s.nf; t++) {
            int mid[3];
            for (int j = 0; j < 3; j++) {
                const int a2 = s.f[3 * t + j], b2 = s.f[3 * t + (j + 1) % 3];
                int m = midpoint(key, val, nkey, a2, b2);
                if (m < 0) {
                    m = s.nv++;
                    for (int c = 0; c < 3; c++)
                        s.x[3 * m + c] = 0.5 * (s.x[3 * a2 + c] + s.x[3 * b2 + c]);
                    key[2 * nkey] = a2 < b2 ? a2 : b2;
                    key[2 * nkey + 1] = a2 < b2 ? b2 : a2;
                    val[nkey++] = m;
                }
                mid[j] = m;
            }
            const int A = s.f[3 * t], B = s.f[3 * t + 1], C = s.f[3 * t + 2];
            const int q[4][3] = {{A, mid[0], mid[2]}, {mid[0], B, mid[1]}, {mid[2], mid[1], C},
                                 {mid[0], mid[1], mid[2]}};
            memcpy(nfaces + 12 * t, q, sizeof q);
        }
        s.nf *= 4;
        memcpy(s.f, nfaces, sizeof(int) * 3 * (size_t)s.nf);
        free(nfaces);
        free(key);
        free(val);
    }
    for (int v = 0; v < s.nv; v++) {
        double *q = s.x + 3 * v;
        const double l = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        for (int c = 0; c < 3; c++)
            q[c] *= a / l;
    }
    build_node_faces(s.nv, s.nf, s.f, &s.ptr, &s.nf_list);
    return s;
}

static void test_icosphere(void)
{
    const double a = 2.5;
    for (int levels = 2; levels <= 4; levels++) {
        sphere s = icosphere(levels, a);
        CHECK(s.nv == 10 * (s.nf / 20) + 2, "icosphere counts %d %d", s.nv, s.nf);
        vm_surface surf = {s.nv, s.nf, s.f, s.ptr, s.nf_list, NULL};
        double *K = malloc(sizeof(double) * s.nv), *A = malloc(sizeof(double) * s.nv);
        vm_error err;
        CHECK(vm_gaussian_curvature(&surf, s.x, K, A, &err) == VM_OK, "%s", err.message);
        /* Gauss-Bonnet: the angle deficits of a closed surface of genus 0 sum to 4 pi
         * exactly, on any triangulation. */
        double total = 0, area = 0, kmin = HUGE_VAL, kmax = -HUGE_VAL;
        for (int v = 0; v < s.nv; v++) {
            total += K[v] * A[v];
            area += A[v];
            kmin = fmin(kmin, K[v]);
            kmax = fmax(kmax, K[v]);
        }
        CHECK_NEAR(total, 4 * PI, 1e-11);
        /* The inscribed polyhedron has a little less area than the sphere. */
        CHECK(area < 4 * PI * a * a && area > 0.97 * 4 * PI * a * a, "area %g", area);
        printf("icosphere level %d (%d nodes): K a^2 in [%.5f, %.5f]\n", levels, s.nv,
               kmin * a * a, kmax * a * a);
        /* Pointwise, angle deficit over barycentric area is not consistent on irregular
         * meshes: near the twelve valence-5 nodes and along the subdivision seams K a^2
         * stays up to ~15% high at every level (measured: max 1.152, 1.147, 1.146). The
         * typical node is right: the median of K a^2 is within 1% on the finest level. The
         * pointwise 1% check is done on the regular lattice below. */
        qsort(K, (size_t)s.nv, sizeof *K, cmp_double);
        const double kmed = K[s.nv / 2] * a * a;
        printf("  median K a^2 %.5f\n", kmed);
        if (levels == 4)
            CHECK(fabs(kmed - 1) < 0.01, "median K a^2 = %g", kmed);
        CHECK(kmin * a * a > 0.99 && kmax * a * a < 1.2, "K a^2 in [%g, %g]", kmin * a * a,
              kmax * a * a);
        free(K);
        free(A);
        free(s.x);
        free(s.f);
        free(s.ptr);
        free(s.nf_list);
    }
}

/* The sheet's lattice wrapped onto a surface: sphere cap (geodesic polar map) or cylinder. */
static void wrap(const vm_mesh *m, int cylinder, double a, double *x)
{
    double cx = 0, cy = 0;
    for (int v = 0; v < m->n_nodes; v++) {
        cx += m->xy[2 * v] / m->n_nodes;
        cy += m->xy[2 * v + 1] / m->n_nodes;
    }
    for (int v = 0; v < m->n_nodes; v++) {
        const double px = m->xy[2 * v] - cx, py = m->xy[2 * v + 1] - cy;
        if (cylinder) {
            x[3 * v] = a * sin(px / a);
            x[3 * v + 1] = py;
            x[3 * v + 2] = a * cos(px / a);
        } else {
            const double r = hypot(px, py), ph = atan2(py, px);
            x[3 * v] = a * sin(r / a) * cos(ph);
            x[3 * v + 1] = a * sin(r / a) * sin(ph);
            x[3 * v + 2] = a * cos(r / a);
        }
    }
}

static void test_lattice_surfaces(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(41, 20, &m, NULL);
    vm_surface surf = vm_surface_from_mesh(m);
    double *x = malloc(sizeof(double) * 3 * m->n_nodes), *K = malloc(sizeof(double) * m->n_nodes);
    vm_error err;
    /* Sphere cap: radius 30 on a sheet of radius 20 (a cap of 38 degrees). */
    const double a = 30;
    wrap(m, 0, a, x);
    CHECK(vm_gaussian_curvature(&surf, x, K, NULL, &err) == VM_OK, "%s", err.message);
    double worst = 0;
    int bnd_nonzero = 0;
    for (int v = 0; v < m->n_nodes; v++) {
        if (m->boundary[v]) {
            bnd_nonzero += K[v] != 0.0;
            continue;
        }
        worst = fmax(worst, fabs(K[v] * a * a - 1));
    }
    CHECK(worst < 0.01, "sphere cap: max |K a^2 - 1| = %g at interior nodes", worst);
    CHECK(bnd_nonzero == 0, "%d boundary nodes with K != 0", bnd_nonzero);
    /* Cylinder of radius 8: K = 0 up to the discretisation. */
    wrap(m, 1, 8.0, x);
    vm_gaussian_curvature(&surf, x, K, NULL, NULL);
    double kc = 0;
    for (int v = 0; v < m->n_nodes; v++)
        kc = fmax(kc, fabs(K[v]));
    CHECK(kc * 64 < 1e-3, "cylinder: max |K| a^2 = %g", kc * 64);
    /* Flat sheet: exactly 0 to rounding. */
    for (int v = 0; v < m->n_nodes; v++) {
        x[3 * v] = m->xy[2 * v];
        x[3 * v + 1] = m->xy[2 * v + 1];
        x[3 * v + 2] = 0;
    }
    vm_gaussian_curvature(&surf, x, K, NULL, NULL);
    double kf = 0;
    for (int v = 0; v < m->n_nodes; v++)
        kf = fmax(kf, fabs(K[v]));
    CHECK(kf < 1e-13, "flat sheet: max |K| = %g", kf);
    /* A collapsed face is an error with a reason. */
    for (int v = 0; v < m->n_nodes; v++)
        x[3 * v] = x[3 * v + 1] = x[3 * v + 2] = 0;
    CHECK(vm_gaussian_curvature(&surf, x, K, NULL, &err) == VM_ERR_NUMERIC,
          "collapsed mesh accepted");
    free(x);
    free(K);
    vm_mesh_destroy(m);
}

static void test_regression(void)
{
    enum { N = 200 };
    double w[N], K[N], e[N];
    unsigned char skip[N];
    /* w on a grid; e an alternating pattern made orthogonal to 1 and w (Gram-Schmidt), so
     * the least-squares line is exactly K = 2 w - 0.5 and r has a closed form. */
    double mw = 0;
    for (int i = 0; i < N; i++) {
        w[i] = (double)i / N;
        mw += w[i] / N;
        e[i] = (i % 3 == 0 ? 1.0 : -0.5) * (1 + 0.3 * (i % 7));
    }
    double me = 0;
    for (int i = 0; i < N; i++)
        me += e[i] / N;
    double sww = 0, swe = 0;
    for (int i = 0; i < N; i++) {
        e[i] -= me;
        sww += (w[i] - mw) * (w[i] - mw);
        swe += (w[i] - mw) * e[i];
    }
    double see = 0;
    for (int i = 0; i < N; i++) {
        e[i] -= swe / sww * (w[i] - mw);
        see += e[i] * e[i];
        K[i] = 2 * w[i] - 0.5 + 0.1 * e[i];
        skip[i] = 0;
    }
    vm_regression r;
    vm_error err;
    CHECK(vm_regression_fit(w, K, NULL, N, NULL, &r, &err) == VM_OK, "%s", err.message);
    CHECK_NEAR(r.slope, 2.0, 1e-12);
    CHECK_NEAR(r.intercept, -0.5, 1e-12);
    const double r_exact = 2 * sqrt(sww) / sqrt(4 * sww + 0.01 * see);
    CHECK_NEAR(r.r, r_exact, 1e-12);
    CHECK(r.n == N && r.r < 0.999, "n %d r %g", r.n, r.r);
    /* Skipped nodes are left out even when they hold garbage. */
    double w2[N + 2], K2[N + 2], work[2 * (N + 2)];
    unsigned char skip2[N + 2];
    memcpy(w2, w, sizeof w);
    memcpy(K2, K, sizeof K);
    memcpy(skip2, skip, sizeof skip);
    w2[N] = 0.5;
    K2[N] = 1e6;
    w2[N + 1] = NAN;
    K2[N + 1] = 3;
    skip2[N] = skip2[N + 1] = 1;
    vm_regression r2;
    CHECK(vm_regression_fit(w2, K2, skip2, N + 2, work, &r2, &err) == VM_OK, "%s", err.message);
    CHECK(r2.n == N && r2.slope == r.slope && r2.r == r.r, "skip mask ignored");
    /* Negative slope gives negative r. */
    for (int i = 0; i < N; i++)
        K[i] = -K[i];
    vm_regression_fit(w, K, NULL, N, NULL, &r, NULL);
    CHECK_NEAR(r.r, -r_exact, 1e-12);
    /* Errors. */
    CHECK(vm_regression_fit(w, K, NULL, 2, NULL, &r, &err) == VM_ERR_INVALID, "2 points");
    K[5] = NAN;
    CHECK(vm_regression_fit(w, K, NULL, N, NULL, &r, &err) == VM_ERR_NUMERIC, "NaN accepted");
    for (int i = 0; i < N; i++)
        w[i] = 0.25;
    K[5] = 0;
    CHECK(vm_regression_fit(w, K, NULL, N, NULL, &r, &err) == VM_ERR_NUMERIC,
          "constant w accepted: %s", err.message);
    /* Constant K (a flat sheet): slope 0, r undefined (NaN). */
    for (int i = 0; i < N; i++) {
        w[i] = (double)i / N;
        K[i] = 0;
    }
    CHECK(vm_regression_fit(w, K, NULL, N, NULL, &r, &err) == VM_OK, "%s", err.message);
    CHECK(r.slope == 0 && isnan(r.r), "flat: slope %g r %g", r.slope, r.r);
}

/* K of a curved sheet is unchanged by a rotation plus translation and by mirror images
 * (z -> -z, the up-down flip of a buckled sheet; x -> -x): so is the inverse design's
 * relative error against a target made from the original. A real change of shape is seen. */
static void test_rigid_and_mirror(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(21, 8, &m, NULL);
    const int N = m->n_nodes;
    vm_surface surf = vm_surface_from_mesh(m);
    double *x0 = malloc(sizeof(double) * 3 * (size_t)N), *x = malloc(sizeof(double) * 3 * (size_t)N);
    double *K0 = malloc(sizeof(double) * (size_t)N), *K = malloc(sizeof(double) * (size_t)N);
    for (int v = 0; v < N; v++) {
        const double px = m->xy[2 * v], py = m->xy[2 * v + 1];
        x0[3 * v] = px;
        x0[3 * v + 1] = py;
        x0[3 * v + 2] = 3 * sin(0.3 * px) * cos(0.25 * py) + 0.02 * px * py;
    }
    vm_error err;
    CHECK(vm_gaussian_curvature(&surf, x0, K0, NULL, &err) == VM_OK, "%s", err.message);
    double kmax = 0;
    int pos = 0, neg = 0;
    for (int v = 0; v < N; v++)
        if (!m->boundary[v]) {
            kmax = fmax(kmax, fabs(K0[v]));
            pos += K0[v] > 1e-4;
            neg += K0[v] < -1e-4;
        }
    CHECK(pos > 0 && neg > 0, "the test surface has K of both signs (%d > 0, %d < 0)", pos, neg);
    const double t_one = 1;
    vm_target *target = NULL;
    CHECK(vm_target_create(m, 1, &t_one, NULL, K0, &target, &err) == VM_OK, "%s", err.message);

    /* Rotation about the unit axis (2, -1, 3)/sqrt(14) by 1.1 rad (Rodrigues), then a shift. */
    const double n[3] = {2 / sqrt(14.0), -1 / sqrt(14.0), 3 / sqrt(14.0)}, th = 1.1;
    const double c = cos(th), sn = sin(th), C = 1 - c;
    const double R[3][3] = {
        {c + n[0] * n[0] * C, n[0] * n[1] * C - n[2] * sn, n[0] * n[2] * C + n[1] * sn},
        {n[1] * n[0] * C + n[2] * sn, c + n[1] * n[1] * C, n[1] * n[2] * C - n[0] * sn},
        {n[2] * n[0] * C - n[1] * sn, n[2] * n[1] * C + n[0] * sn, c + n[2] * n[2] * C}};
    const double shift[3] = {5.0, -7.5, 2.25};
    const char *names[4] = {"rotation + translation", "mirror z -> -z", "mirror x -> -x",
                            "z scaled by 1.1"};
    for (int k = 0; k < 4; k++) {
        for (int v = 0; v < N; v++) {
            const double *p = x0 + 3 * v;
            double *q = x + 3 * v;
            if (k == 0)
                for (int i = 0; i < 3; i++)
                    q[i] = R[i][0] * p[0] + R[i][1] * p[1] + R[i][2] * p[2] + shift[i];
            else {
                q[0] = k == 2 ? -p[0] : p[0];
                q[1] = p[1];
                q[2] = k == 1 ? -p[2] : k == 3 ? 1.1 * p[2] : p[2];
            }
        }
        CHECK(vm_gaussian_curvature(&surf, x, K, NULL, &err) == VM_OK, "%s", err.message);
        double dk = 0;
        for (int v = 0; v < N; v++)
            dk = fmax(dk, fabs(K[v] - K0[v]));
        const double e = vm_target_relative_error(target, 0, K);
        if (k < 3) {
            CHECK(dk <= 1e-12 * kmax, "%s: max |dK| = %g against max |K| = %g", names[k], dk, kmax);
            CHECK(e <= 1e-12, "%s: relative error %g against the original", names[k], e);
        } else {
            CHECK(e > 1e-2, "%s: relative error %g, a real change of shape unseen", names[k], e);
        }
    }
    vm_target_destroy(target);
    free(x0);
    free(x);
    free(K0);
    free(K);
    vm_mesh_destroy(m);
}

int main(void)
{
    vm_init();
    test_icosphere();
    test_lattice_surfaces();
    test_regression();
    test_rigid_and_mirror();
    return vm_test_summary("curvature");
}
