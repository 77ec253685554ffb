/* The contact barrier (veinmorph/contact.h): b is C2 at the gap and unbounded at contact;
 * the pair energy's gradient and Hessian against central finite differences for every
 * closest-point type (point-plane, point-line, point-point, line-line, and edge pairs whose
 * closest points are an end and a line or two ends); its value against the self-check's
 * distances; and the step bound, which must keep a sheet free of crossings and at least
 * (1 - fraction) of its gap apart. */
#include <stdlib.h>
#include <string.h>

#include "veinmorph/contact.h"
#include "veinmorph/mesh.h"
#include "veinmorph/selfcheck.h"
#include "vmtest.h"

static unsigned long long rng_state = 0x9E3779B97F4A7C15ULL;
static double urand(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

static void test_barrier(void)
{
    const double sh = 0.09;
    double db, d2b;
    const double b = vm_contact_barrier(sh, sh, &db, &d2b);
    CHECK(b == 0 && db == 0 && d2b == 0, "C2 at the gap: b %g b' %g b'' %g", b, db, d2b);
    CHECK(vm_contact_barrier(0.2, sh, NULL, NULL) == 0, "zero beyond the gap");
    CHECK(isinf(vm_contact_barrier(0.0, sh, NULL, NULL)), "infinite at contact");
    CHECK(vm_contact_barrier(1e-12, sh, NULL, NULL) > vm_contact_barrier(1e-6, sh, NULL, NULL) &&
              vm_contact_barrier(1e-6, sh, NULL, NULL) > vm_contact_barrier(0.05, sh, NULL, NULL) &&
              vm_contact_barrier(0.05, sh, NULL, NULL) > 0,
          "decreasing towards the gap");
    /* Derivatives against central differences, and their approach to 0 at the gap. */
    for (int k = 1; k <= 8; k++) {
        const double s = sh * k / 9.0, h = 1e-7;
        double d1, d2, dp, dm;
        vm_contact_barrier(s, sh, &d1, &d2);
        const double fd1 =
            (vm_contact_barrier(s + h, sh, NULL, NULL) - vm_contact_barrier(s - h, sh, NULL, NULL)) /
            (2 * h);
        vm_contact_barrier(s + h, sh, &dp, NULL);
        vm_contact_barrier(s - h, sh, &dm, NULL);
        const double fd2 = (dp - dm) / (2 * h);
        CHECK(fabs(d1 - fd1) <= 1e-6 * fmax(1.0, fabs(d1)), "s = %g: b' %.10g, fd %.10g", s, d1,
              fd1);
        CHECK(fabs(d2 - fd2) <= 1e-5 * fmax(1.0, fabs(d2)), "s = %g: b'' %.10g, fd %.10g", s, d2,
              fd2);
    }
    double dn, d2n;
    vm_contact_barrier(sh * (1 - 1e-4), sh, &dn, &d2n);
    CHECK(fabs(dn) < 1e-8 && fabs(d2n) < 1e-3, "b', b'' just inside the gap: %g %g", dn, d2n);
}

/* Gradient and Hessian of one pair against central differences (step h). */
static void check_pair(const char *name, vm_contact_kind kind, const double *x0, double gap)
{
    const double kc = 2.5, h = 1e-6;
    double x[12], E, g[12], H[144];
    memcpy(x, x0, sizeof x);
    vm_error err;
    CHECK(vm_contact_pair(kind, x, gap, kc, &E, g, H, &err) == VM_OK, "%s: %s", name, err.message);
    CHECK(E > 0, "%s: energy %g inside the gap", name, E);
    /* The value: the barrier of the self-check's squared distance. */
    const double d = kind == VM_CONTACT_POINT_TRIANGLE
                         ? vm_point_triangle_distance(x, x + 3, x + 6, x + 9)
                         : vm_segment_distance(x, x + 3, x + 6, x + 9);
    const double Eref = kc * vm_contact_barrier(d * d, gap * gap, NULL, NULL);
    CHECK(fabs(E - Eref) <= 1e-9 * fabs(Eref), "%s: energy %.15g, from the distance %.15g", name,
          E, Eref);
    double gmax = 0, hmax = 0, gerr = 0, herr = 0, asym = 0;
    for (int i = 0; i < 12; i++)
        gmax = fmax(gmax, fabs(g[i]));
    for (int i = 0; i < 144; i++)
        hmax = fmax(hmax, fabs(H[i]));
    for (int i = 0; i < 12; i++) {
        double Ep, Em, gp[12], gm[12];
        x[i] = x0[i] + h;
        vm_contact_pair(kind, x, gap, kc, &Ep, gp, NULL, NULL);
        x[i] = x0[i] - h;
        vm_contact_pair(kind, x, gap, kc, &Em, gm, NULL, NULL);
        x[i] = x0[i];
        gerr = fmax(gerr, fabs((Ep - Em) / (2 * h) - g[i]));
        for (int j = 0; j < 12; j++) {
            herr = fmax(herr, fabs((gp[j] - gm[j]) / (2 * h) - H[12 * j + i]));
            asym = fmax(asym, fabs(H[12 * i + j] - H[12 * j + i]));
        }
    }
    CHECK(gerr <= 1e-6 * gmax, "%s: gradient error %.3g (largest component %.3g)", name, gerr,
          gmax);
    CHECK(herr <= 1e-5 * hmax, "%s: Hessian error %.3g (largest entry %.3g)", name, herr, hmax);
    CHECK(asym <= 1e-12 * hmax, "%s: Hessian asymmetry %.3g", name, asym);
}

static void jitter(double *x, int n, double a)
{
    for (int i = 0; i < n; i++)
        x[i] += a * (urand() - 0.5);
}

static void test_pairs(void)
{
    const double tri[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const double pts[3][3] = {{0.25, 0.25, 0.1}, {0.5, -0.1, 0.1}, {-0.1, -0.1, 0.1}};
    const char *names[3] = {"point-plane", "point-line", "point-point"};
    for (int k = 0; k < 3; k++)
        for (int rep = 0; rep < 3; rep++) {
            double x[12];
            memcpy(x, pts[k], sizeof pts[k]);
            memcpy(x + 3, tri, sizeof tri);
            jitter(x, 12, 0.02);
            check_pair(names[k], VM_CONTACT_POINT_TRIANGLE, x, 0.3);
        }
    const double ee[3][12] = {
        {-0.5, 0, 0, 0.5, 0, 0, 0, -0.5, 0.1, 0, 0.5, 0.12},     /* line-line */
        {0.2, 0, 0, 1, 0, 0, 0, -0.5, 0.1, 0, 0.5, 0.1},         /* end against a line */
        {0.1, 0.1, 0, 1, 1, 0, -0.05, 0, 0.05, -1, 0, 0.05}};    /* two ends */
    const char *enames[3] = {"line-line", "end-line", "end-end"};
    for (int k = 0; k < 3; k++)
        for (int rep = 0; rep < 3; rep++) {
            double x[12];
            memcpy(x, ee[k], sizeof x);
            jitter(x, 12, 0.02);
            check_pair(enames[k], VM_CONTACT_EDGE_EDGE, x, 0.3);
        }
    /* Beyond the gap: nothing; bad arguments and contact: errors. */
    double x[12], E = -1, g[12], H[144];
    memcpy(x, ee[0], sizeof x);
    vm_error err;
    CHECK(vm_contact_pair(VM_CONTACT_EDGE_EDGE, x, 0.05, 1, &E, g, H, &err) == VM_OK && E == 0 &&
              g[0] == 0 && H[0] == 0,
          "beyond the gap: E %g", E);
    CHECK(vm_contact_pair(VM_CONTACT_EDGE_EDGE, x, 0.0, 1, &E, g, H, &err) == VM_ERR_INVALID,
          "gap 0 refused");
    CHECK(vm_contact_pair(VM_CONTACT_EDGE_EDGE, x, 0.3, -1, &E, g, H, &err) == VM_ERR_INVALID,
          "negative stiffness refused");
    x[11] = 0.0;
    x[8] = 0.0; /* edge 2 now crosses edge 1 */
    CHECK(vm_contact_pair(VM_CONTACT_EDGE_EDGE, x, 0.3, 1, &E, g, H, &err) == VM_ERR_NUMERIC,
          "touching edges: %s", err.message);
}

/* The step bound keeps crumpled sheets free of crossings and at least (1 - f) gap apart. */
static void test_step_bound(void)
{
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(11, 5, &m, &err) == VM_OK, "mesh");
    vm_selfcheck *w = NULL;
    CHECK(vm_selfcheck_create(m, &w, &err) == VM_OK, "workspace");
    const int N = m->n_nodes;
    double *x = malloc(sizeof(double) * 3 * N), *p = malloc(sizeof(double) * 3 * N),
           *y = malloc(sizeof(double) * 3 * N);
    int tried = 0, kept = 0;
    for (int k = 0; k < 30; k++) {
        for (int v = 0; v < N; v++) {
            const double X = m->xy[2 * v], Y = m->xy[2 * v + 1];
            x[3 * v] = 0.7 * X + 0.3 * (urand() - 0.5);
            x[3 * v + 1] = 0.7 * Y + 0.3 * (urand() - 0.5);
            x[3 * v + 2] = 2 * sin(0.6 * X) + 0.3 * (urand() - 0.5);
        }
        vm_selfcheck_report r0, r1;
        vm_selfcheck_eval(w, x, NULL, &r0, &err);
        if (r0.crossings > 0)
            continue;
        tried++;
        for (int i = 0; i < 3 * N; i++)
            p[i] = 5 * (urand() - 0.5);
        const double f = 0.9, alpha = vm_contact_step_bound(p, N, r0.min_gap, f);
        for (int i = 0; i < 3 * N; i++)
            y[i] = x[i] + alpha * p[i];
        vm_selfcheck_eval(w, y, NULL, &r1, &err);
        kept += r1.crossings == 0 && r1.min_gap >= (1 - f) * r0.min_gap * (1 - 1e-12) &&
                alpha > 0 && alpha <= 1;
    }
    CHECK(tried >= 10 && kept == tried, "%d of %d bounded steps kept the sheet apart", kept,
          tried);
    double z[6] = {0};
    CHECK(vm_contact_step_bound(z, 2, 0.5, 0.9) == 1.0, "no motion: the full step");
    free(x);
    free(p);
    free(y);
    vm_selfcheck_destroy(w);
    vm_mesh_destroy(m);
}

int main(void)
{
    test_barrier();
    test_pairs();
    test_step_bound();
    return vm_test_summary("contact");
}
