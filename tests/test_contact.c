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
#include "veinmorph/shape.h"
#include "vmtest.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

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

static double vm_test_inf(const double *a, int n)
{
    double r = 0;
    for (int i = 0; i < n; i++)
        r = fmax(r, fabs(a[i]));
    return r;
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

/* A strip folded back over itself: flat for x <= a, a half circle of radius rho, then the
 * upper layer running back at height 2 rho. */
static void fold(const vm_mesh *m, double a, double rho, double *x)
{
    for (int v = 0; v < m->n_nodes; v++) {
        const double X = m->xy[2 * v], Y = m->xy[2 * v + 1], s = X - a;
        x[3 * v + 1] = Y;
        if (s <= 0) {
            x[3 * v] = X;
            x[3 * v + 2] = 0;
        } else if (s < M_PI * rho) {
            x[3 * v] = a + rho * sin(s / rho);
            x[3 * v + 2] = rho * (1 - cos(s / rho));
        } else {
            x[3 * v] = a - (s - M_PI * rho);
            x[3 * v + 2] = 2 * rho;
        }
    }
}

/* The term over a mesh: the left-out pairs (the flat sheet's closest pair the barrier acts
 * on is sqrt(3) apart, so a flat sheet has no contact energy), gradient and Hessian against
 * central differences on a folded strip whose layers are 0.7 apart, gap 0.8655, and the
 * collision check against a step that pushes the upper layer through the lower one. */
static void test_mesh_term(void)
{
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(14, 3, &m, &err) == VM_OK, "mesh");
    const int N = m->n_nodes, n = 3 * N;
    const double gap = 0.8655, kc = 1.3;
    vm_contact *c = NULL;
    CHECK(vm_contact_create(m, 1.0, gap, kc, &c, &err) == VM_OK, "create: %s", err.message);
    CHECK(fabs(vm_contact_flat_distance(c) - sqrt(3.0)) < 1e-12, "flat distance %.15g",
          vm_contact_flat_distance(c));
    vm_contact *bad = NULL;
    CHECK(vm_contact_create(m, 1.0, 1.8, kc, &bad, &err) == VM_ERR_INVALID && !bad &&
              strstr(err.message, "contact_gap = 1.8 must be below 1.73205"),
          "a gap beyond the flat sheet's closest pair: %s", err.message);
    CHECK(vm_contact_create(m, 1.0, -0.5, kc, &bad, &err) == VM_ERR_INVALID && !bad,
          "a negative gap: %s", err.message);

    double *x = malloc(sizeof(double) * n), *g = calloc(n, sizeof(double)),
           *gp = malloc(sizeof(double) * n), *gm = malloc(sizeof(double) * n),
           *v = malloc(sizeof(double) * n), *hv = malloc(sizeof(double) * n),
           *y = malloc(sizeof(double) * n);
    /* Flat: no pair within the gap. */
    for (int i = 0; i < N; i++) {
        x[3 * i] = m->xy[2 * i];
        x[3 * i + 1] = m->xy[2 * i + 1];
        x[3 * i + 2] = 0;
    }
    double E = -1;
    int active = -1;
    CHECK(vm_contact_energy(c, x, &E, g, &active, &err) == VM_OK && E == 0 && active == 0,
          "flat sheet: E %g, %d active", E, active);

    fold(m, 3.0, 0.35, x);
    jitter(x, n, 0.05);
    vm_selfcheck_report r;
    CHECK(vm_self_intersections(m, x, &r, &err) == VM_OK && r.crossings == 0, "fold crosses");
    memset(g, 0, sizeof(double) * n);
    CHECK(vm_contact_energy(c, x, &E, g, &active, &err) == VM_OK, "energy: %s", err.message);
    CHECK(E > 0 && active > 20, "folded: E %g with %d pairs within the gap", E, active);
    const double h = 1e-6;
    double gerr = 0, gmax = vm_test_inf(g, n);
    for (int t = 0; t < 120; t++) {
        const int i = (int)(urand() * n);
        double Ep, Em;
        const double xi = x[i];
        x[i] = xi + h;
        vm_contact_energy(c, x, &Ep, NULL, NULL, NULL);
        x[i] = xi - h;
        vm_contact_energy(c, x, &Em, NULL, NULL, NULL);
        x[i] = xi;
        gerr = fmax(gerr, fabs((Ep - Em) / (2 * h) - g[i]));
    }
    CHECK(gmax > 0 && gerr <= 1e-6 * gmax, "gradient error %.3g (largest %.3g)", gerr, gmax);

    /* Hessian: a pattern grown to hold the contact pairs, then H v against differences of
     * the gradient along random v. */
    vm_hessian *H = NULL;
    CHECK(vm_hessian_create(m, &H, &err) == VM_OK, "hessian");
    int missing = 0;
    double *rest = malloc(sizeof(double) * m->n_edges);
    for (int e = 0; e < m->n_edges; e++)
        rest[e] = 1.0;
    const vm_energy_model none = vm_energy_model_uniform(m, rest, 0.0, 0.0); /* zero moduli */
    CHECK(vm_energy_model_hessian(&none, x, H, NULL, &err) == VM_OK, "eval: %s", err.message);
    CHECK(vm_contact_hessian(c, x, H, &missing, &err) == VM_OK && missing > 0,
          "the mesh pattern lacks the contact pairs (%d missing)", missing);
    const int *np = NULL;
    int nn = 0;
    CHECK(vm_contact_pattern_pairs(c, x, 2 * gap, &np, &nn, &err) == VM_OK && nn > 0,
          "pattern pairs %d", nn);
    vm_hessian_destroy(H);
    H = NULL;
    CHECK(vm_hessian_create_extra(m, np, nn, &H, &err) == VM_OK, "grown: %s", err.message);
    CHECK(vm_energy_model_hessian(&none, x, H, NULL, &err) == VM_OK, "eval: %s", err.message);
    CHECK(vm_contact_hessian(c, x, H, &missing, &err) == VM_OK && missing == 0,
          "grown pattern: %d missing", missing);
    double herr = 0, hmax = 0;
    for (int t = 0; t < 6; t++) {
        for (int i = 0; i < n; i++)
            v[i] = urand() - 0.5;
        vm_hessian_mult(H, v, hv);
        for (int i = 0; i < n; i++)
            y[i] = x[i] + h * v[i];
        memset(gp, 0, sizeof(double) * n);
        vm_contact_energy(c, y, &E, gp, NULL, NULL);
        for (int i = 0; i < n; i++)
            y[i] = x[i] - h * v[i];
        memset(gm, 0, sizeof(double) * n);
        vm_contact_energy(c, y, &E, gm, NULL, NULL);
        for (int i = 0; i < n; i++) {
            herr = fmax(herr, fabs((gp[i] - gm[i]) / (2 * h) - hv[i]));
            hmax = fmax(hmax, fabs(hv[i]));
        }
    }
    CHECK(hmax > 0 && herr <= 1e-5 * hmax, "H v error %.3g (largest %.3g)", herr, hmax);

    /* The barrier as a term of the energy model: the sheet's energy plus the barrier's (its
     * part in .contact), the gradients summed, the pairs within the gap counted; its pattern
     * pairs are those within two gaps; in the mesh's pattern its node pairs are missing, in
     * the grown one the Hessian is the sheet's plus the barrier's (H holds the barrier's). */
    {
        const vm_energy_term term = vm_contact_term(c);
        const vm_energy_model sheet = vm_energy_model_uniform(m, rest, 1.0, 0.093636);
        vm_energy_model full = sheet;
        full.terms = &term;
        full.n_terms = 1;
        double *gs = malloc(sizeof(double) * n), *gf = malloc(sizeof(double) * n);
        double *hvs = malloc(sizeof(double) * n), *hvf = malloc(sizeof(double) * n);
        double Ec = -1;
        memset(g, 0, sizeof(double) * n);
        CHECK(vm_contact_energy(c, x, &Ec, g, &active, &err) == VM_OK, "%s", err.message);
        vm_energy_parts ps, pf;
        CHECK(vm_energy_model_eval(&sheet, x, &ps, gs, &err) == VM_OK &&
                  vm_energy_model_eval(&full, x, &pf, gf, &err) == VM_OK,
              "model energy: %s", err.message);
        CHECK(pf.contact == Ec && Ec > 0 && pf.total == ps.total + Ec &&
                  pf.stretch == ps.stretch && pf.bend == ps.bend && ps.contact == 0,
              "model parts: total %.17g = %.17g + %.17g, contact %.17g", pf.total, ps.total,
              Ec, pf.contact);
        CHECK(vm_contact_active(c) == active && active > 20, "active %d against %d",
              vm_contact_active(c), active);
        double dg = 0;
        for (int i = 0; i < n; i++)
            dg = fmax(dg, fabs(gf[i] - gs[i] - g[i]));
        CHECK(dg <= 1e-14 * vm_test_inf(gf, n), "model gradient off the sum by %.3g", dg);
        const int *tp = NULL;
        int tn = 0;
        CHECK(term.type->pattern_pairs(term.state, x, &tp, &tn, &err) == VM_OK && tn == nn,
              "term pattern pairs %d against %d within two gaps", tn, nn);
        for (int i = 0; i < n; i++)
            v[i] = sin(1.0 + 0.7 * i); /* not urand: the draws of the tests below stay */
        vm_hessian_mult(H, v, hv); /* the barrier's */
        vm_hessian *Hm = NULL, *Hg = NULL;
        CHECK(vm_hessian_create(m, &Hm, &err) == VM_OK &&
                  vm_hessian_create_extra(m, tp, tn, &Hg, &err) == VM_OK,
              "%s", err.message);
        missing = 0;
        CHECK(vm_energy_model_hessian(&full, x, Hm, &missing, &err) == VM_OK && missing > 0,
              "model Hessian in the mesh pattern: %d missing", missing);
        CHECK(vm_energy_model_hessian(&sheet, x, Hg, NULL, &err) == VM_OK, "%s", err.message);
        vm_hessian_mult(Hg, v, hvs);
        CHECK(vm_energy_model_hessian(&full, x, Hg, &missing, &err) == VM_OK && missing == 0,
              "model Hessian in the grown pattern: %d missing", missing);
        vm_hessian_mult(Hg, v, hvf);
        double dh = 0;
        for (int i = 0; i < n; i++)
            dh = fmax(dh, fabs(hvf[i] - hvs[i] - hv[i]));
        CHECK(dh <= 1e-12 * vm_test_inf(hvf, n), "model H v off the sum by %.3g", dh);
        vm_hessian_destroy(Hm);
        vm_hessian_destroy(Hg);
        free(gs);
        free(gf);
        free(hvs);
        free(hvf);
    }

    /* A smooth dent of the upper layer, 1.4 deep, passes through the lower one (0.7 below):
     * the collision check stops the step before the layers meet. (Smooth, so that no
     * triangle folds over its neighbour: the barrier leaves such pairs out.) */
    memset(v, 0, sizeof(double) * n);
    for (int i = 0; i < N; i++)
        if (x[3 * i + 2] > 0.6) {
            const double dx = x[3 * i] - 1.0, dy = x[3 * i + 1];
            v[3 * i + 2] = -1.4 * exp(-(dx * dx + dy * dy) / 2.0);
        }
    for (int i = 0; i < n; i++)
        y[i] = x[i] + v[i];
    CHECK(vm_self_intersections(m, y, &r, &err) == VM_OK && r.crossings > 0,
          "the full step crosses (%d)", r.crossings);
    double tau = -1;
    CHECK(vm_contact_step(c, x, v, &tau, &err) == VM_OK && tau > 0 && tau < 0.5,
          "collision check: tau %g", tau);
    int clean = 1;
    for (int k = 1; k <= 20; k++) {
        for (int i = 0; i < n; i++)
            y[i] = x[i] + tau * k / 20.0 * v[i];
        vm_self_intersections(m, y, &r, &err);
        if (!(r.crossings == 0 && r.min_gap > 0))
            clean = 0;
        if (!(vm_contact_energy(c, y, &E, NULL, NULL, &err) == VM_OK && isfinite(E)))
            clean = 0;
        if (!clean)
            fprintf(stderr, "at %d/20 of the cut step (tau %g): %d crossings, gap %g, E %g\n",
                    k, tau, r.crossings, r.min_gap, E);
    }
    CHECK(clean, "every point of the cut step is free of crossings with a finite barrier");
    free(rest);
    free(x);
    free(g);
    free(gp);
    free(gm);
    free(v);
    free(hv);
    free(y);
    vm_hessian_destroy(H);
    vm_contact_destroy(c);
    vm_mesh_destroy(m);
}

/* The shape solve with contact: a strip folded with its layers 0.6 apart (inside the gap)
 * opens under its bending stiffness; every Newton step lowers the energy (barrier
 * included), no iterate crosses itself, and it converges. */
static void test_solve(void)
{
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(14, 3, &m, &err) == VM_OK, "mesh");
    const int n = 3 * m->n_nodes;
    vm_shape_params p = vm_shape_params_default();
    p.contact = VM_CONTACT_BARRIER;
    p.pre_gtol = 0;
    vm_shape *s = NULL;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_OK, "create: %s", err.message);
    double *x = malloc(sizeof(double) * n);
    fold(m, 3.0, 0.3, x);
    jitter(x, n, 0.02);
    CHECK(vm_shape_set_positions(s, x, &err) == VM_OK, "positions");
    CHECK(vm_shape_start(s, &err) == VM_OK, "start: %s", err.message);
    vm_shape_report rep;
    vm_shape_get_report(s, &rep);
    CHECK(rep.energy_contact > 0 && rep.contact_pairs > 0, "contact at the start: %g, %d",
          rep.energy_contact, rep.contact_pairs);
    double E = rep.energy;
    int mono = 1, clean = 1, it = 0;
    vm_selfcheck_report r;
    while (vm_shape_test(s) != VM_OK && it < 300) {
        vm_status st = vm_shape_iterate(s, &err);
        if (st < 0 || st == VM_WARN_STOPPED)
            break;
        vm_shape_get_report(s, &rep);
        mono &= rep.energy <= E;
        E = rep.energy;
        vm_self_intersections(m, vm_shape_positions(s), &r, &err);
        clean &= r.crossings == 0;
        it++;
    }
    CHECK(vm_shape_test(s) == VM_OK, "converged in %d iterations (|g| %g)", it, rep.grad_inf);
    CHECK(mono, "the energy never rose over %d steps", it);
    CHECK(clean, "no iterate crossed itself");
    CHECK(rep.n_analyses >= 1, "the pattern grew %d times", rep.n_analyses);
    CHECK(vm_shape_adjoint(s, x, x, &err) == VM_ERR_INVALID &&
              strstr(err.message, "contact term"),
          "the adjoint refuses contact: %s", err.message);
    vm_shape_destroy(s);

    /* Parameters refused. */
    p.minimizer = VM_MIN_LBFGS;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_ERR_INVALID && strstr(err.message, "newton"),
          "barrier with L-BFGS: %s", err.message);
    p.minimizer = VM_MIN_NEWTON;
    p.contact_gap = -0.1;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_ERR_INVALID &&
              strstr(err.message, "contact_gap = -0.1"),
          "negative gap: %s", err.message);
    p.contact_gap = 2.0;
    CHECK(vm_shape_create(m, &p, &s, &err) == VM_ERR_INVALID && strstr(err.message, "below"),
          "gap beyond the sheet: %s", err.message);
    free(x);
    vm_mesh_destroy(m);
}

int main(void)
{
    vm_init();
    test_barrier();
    test_pairs();
    test_step_bound();
    test_mesh_term();
    test_solve();
    return vm_test_summary("contact");
}
