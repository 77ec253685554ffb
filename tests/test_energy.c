/* Energy: gradient and Hessian against central finite differences, Hessian symmetry and
 * pattern, rigid-motion invariance, the flat sheet at rest, closed forms for uniform scaling
 * and a single folded hinge, per-edge and per-hinge moduli, a hinge's values independent of
 * its lane in the batched kernel, an optional term through the energy model, and the error
 * paths. */
#include "veinmorph/shape.h"
#include "vmtest.h"

#include <cholmod.h>

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Test-local generator (splitmix64), so the tests do not depend on libc's rand. */
static uint64_t rng_state = 12345;
static double urand(void)
{
    uint64_t z = (rng_state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return (double)(z >> 11) * 0x1.0p-53;
}

static void flat(const vm_mesh *m, double *x)
{
    for (int v = 0; v < m->n_nodes; v++) {
        x[3 * v] = m->xy[2 * v];
        x[3 * v + 1] = m->xy[2 * v + 1];
        x[3 * v + 2] = 0;
    }
}

/* A random deformed sheet: flat plus a 3D jitter of size amp, plus a gentle dome so the
 * hinges are really bent; random rest lengths in [0.8, 1.4]. */
static void random_state(const vm_mesh *m, double *x, double *rest, double amp)
{
    flat(m, x);
    for (int v = 0; v < m->n_nodes; v++) {
        for (int c = 0; c < 3; c++)
            x[3 * v + c] += amp * (2 * urand() - 1);
        x[3 * v + 2] += 0.05 * (x[3 * v] * x[3 * v] + x[3 * v + 1] * x[3 * v + 1]);
    }
    for (int e = 0; e < m->n_edges; e++)
        rest[e] = 0.8 + 0.6 * urand();
}

static double inf_norm(const double *a, int n)
{
    double r = 0;
    for (int i = 0; i < n; i++)
        r = fmax(r, fabs(a[i]));
    return r;
}

/* Gradient of the model `proto` (its mesh, moduli and terms; rest lengths and positions
 * random) against central differences of its energy. */
static void check_gradient_fd(const vm_energy_model *proto, const char *label)
{
    const vm_mesh *m = proto->mesh;
    const int n = 3 * m->n_nodes;
    double *x = malloc(sizeof(double) * n), *rest = malloc(sizeof(double) * m->n_edges);
    double *g = malloc(sizeof(double) * n), *gfd = malloc(sizeof(double) * n);
    random_state(m, x, rest, 0.15);
    vm_energy_model em = *proto;
    em.rest = rest;
    vm_energy_parts ep;
    vm_error err;
    CHECK(vm_energy_model_eval(&em, x, &ep, g, &err) == VM_OK, "%s", err.message);
    const double h = 1e-5;
    for (int i = 0; i < n; i++) {
        const double xi = x[i];
        vm_energy_parts ep1, ep2;
        x[i] = xi + h;
        vm_energy_model_eval(&em, x, &ep1, NULL, NULL);
        x[i] = xi - h;
        vm_energy_model_eval(&em, x, &ep2, NULL, NULL);
        x[i] = xi;
        gfd[i] = (ep1.total - ep2.total) / (2 * h);
    }
    double diff = 0;
    for (int i = 0; i < n; i++)
        diff = fmax(diff, fabs(g[i] - gfd[i]));
    const double rel = diff / inf_norm(g, n);
    CHECK(rel <= 1e-6, "%s: gradient vs finite differences: relative error %.3g", label, rel);
    CHECK(inf_norm(g, n) > 1e-3, "%s: gradient is trivially small (%g)", label, inf_norm(g, n));
    free(x);
    free(rest);
    free(g);
    free(gfd);
}

/* The model's Hessian against central differences of its gradient, the stored pattern and
 * H v, as check_gradient_fd. */
static void check_hessian_fd(const vm_energy_model *proto, const char *label)
{
    const vm_mesh *m = proto->mesh;
    const int n = 3 * m->n_nodes;
    double *x = malloc(sizeof(double) * n), *rest = malloc(sizeof(double) * m->n_edges);
    double *gp = malloc(sizeof(double) * n), *gm = malloc(sizeof(double) * n);
    double *Hfd = malloc(sizeof(double) * n * n);
    random_state(m, x, rest, 0.15);
    vm_energy_model em = *proto;
    em.rest = rest;
    /* A term whose Hessian reaches beyond the mesh's pattern names its node pairs (one
     * such term at most here). */
    const int *extra = NULL;
    int n_extra = 0;
    for (int t = 0; t < em.n_terms; t++)
        if (em.terms[t].type->pattern_pairs)
            em.terms[t].type->pattern_pairs(em.terms[t].state, x, &extra, &n_extra, NULL);
    vm_hessian *H = NULL;
    vm_error err;
    CHECK(vm_hessian_create_extra(m, extra, n_extra, &H, &err) == VM_OK, "%s", err.message);
    CHECK(vm_energy_model_hessian(&em, x, H, NULL, &err) == VM_OK, "%s", err.message);
    const double h = 1e-5;
    for (int j = 0; j < n; j++) {
        const double xj = x[j];
        x[j] = xj + h;
        vm_energy_model_eval(&em, x, NULL, gp, NULL);
        x[j] = xj - h;
        vm_energy_model_eval(&em, x, NULL, gm, NULL);
        x[j] = xj;
        for (int i = 0; i < n; i++)
            Hfd[(size_t)i * n + j] = (gp[i] - gm[i]) / (2 * h);
    }
    double diff = 0, hmax = 0, asym = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            const double a = vm_hessian_entry(H, i, j);
            diff = fmax(diff, fabs(a - Hfd[(size_t)i * n + j]));
            hmax = fmax(hmax, fabs(a));
            /* The finite-difference Hessian is symmetric only if the analytic gradient is
             * a true gradient: this checks the gradient's consistency too. */
            asym = fmax(asym, fabs(Hfd[(size_t)i * n + j] - Hfd[(size_t)j * n + i]));
        }
    CHECK(diff / hmax <= 1e-6, "%s: Hessian vs finite differences: relative error %.3g", label,
          diff / hmax);
    CHECK(asym / hmax <= 1e-6, "%s: finite-difference Hessian asymmetric by %.3g", label,
          asym / hmax);
    /* The stored matrix is CHOLMOD's upper triangle: rows sorted, strictly increasing,
     * never below the diagonal (cholmod_analyze would misread anything else). */
    const cholmod_sparse *A = vm_hessian_matrix(H);
    const int *colp = A->p, *rowi = A->i;
    int bad = 0;
    for (int j = 0; j < n; j++)
        for (int p = colp[j]; p < colp[j + 1]; p++)
            if (rowi[p] > j || (p > colp[j] && rowi[p] <= rowi[p - 1]))
                bad++;
    CHECK(bad == 0 && A->stype == 1, "%d misplaced entries in the stored pattern", bad);
    /* vm_hessian_mult against the dense product of the entries, both triangles, on a
     * vector with every component non-zero (out is filled with garbage first: the product
     * must not depend on what was there). */
    double *v = gp, *hv = gm, mult_err = 0, hv_max = 0;
    for (int i = 0; i < n; i++) {
        v[i] = sin(1.0 + 0.7 * i);
        hv[i] = NAN;
    }
    vm_hessian_mult(H, v, hv);
    for (int i = 0; i < n; i++) {
        double d = 0;
        for (int j = 0; j < n; j++)
            d += vm_hessian_entry(H, i, j) * v[j];
        mult_err = fmax(mult_err, fabs(hv[i] - d));
        hv_max = fmax(hv_max, fabs(d));
    }
    CHECK(mult_err <= 1e-13 * hv_max && hv_max > 0, "%s: H v off the dense product by %.3g "
          "(of %.3g)", label, mult_err, hv_max);
    vm_hessian_destroy(H);
    free(x);
    free(rest);
    free(gp);
    free(gm);
    free(Hfd);
}

/* Rotation about a random axis by a random angle, then a translation. */
static void rigid(const double *x, double *y, int nn, double R[9], double t[3])
{
    double ax[3] = {urand() - 0.5, urand() - 0.5, urand() - 0.5};
    const double l = sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]);
    for (int c = 0; c < 3; c++)
        ax[c] /= l;
    const double th = 2.0 + urand(), cs = cos(th), sn = sin(th);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            const int k = 3 - i - j;
            double cr = 0;
            if (i != j)
                cr = ((j == (i + 1) % 3) ? -1.0 : 1.0) * ax[k % 3];
            R[3 * i + j] = cs * (i == j) + (1 - cs) * ax[i] * ax[j] + sn * cr;
        }
    for (int c = 0; c < 3; c++)
        t[c] = 10 * (urand() - 0.5);
    for (int v = 0; v < nn; v++)
        for (int i = 0; i < 3; i++)
            y[3 * v + i] = R[3 * i] * x[3 * v] + R[3 * i + 1] * x[3 * v + 1] +
                           R[3 * i + 2] * x[3 * v + 2] + t[i];
}

static void check_rigid(const vm_mesh *m)
{
    const int n = 3 * m->n_nodes;
    double *x = malloc(sizeof(double) * n), *y = malloc(sizeof(double) * n);
    double *rest = malloc(sizeof(double) * m->n_edges);
    double *gx = malloc(sizeof(double) * n), *gy = malloc(sizeof(double) * n);
    random_state(m, x, rest, 0.2);
    double R[9], t[3];
    rigid(x, y, m->n_nodes, R, t);
    /* R is orthonormal with det +1 (a proper rotation): otherwise the test proves little. */
    double orth = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0;
            for (int k = 0; k < 3; k++)
                s += R[3 * i + k] * R[3 * j + k];
            orth = fmax(orth, fabs(s - (i == j)));
        }
    const double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                       R[2] * (R[3] * R[7] - R[4] * R[6]);
    CHECK(orth < 1e-14 && fabs(det - 1) < 1e-14, "rotation not proper: %g %g", orth, det);
    vm_energy_parts ex, ey;
    const vm_energy_model em = vm_energy_model_uniform(m, rest, 1.0, 0.3);
    vm_energy_model_eval(&em, x, &ex, gx, NULL);
    vm_energy_model_eval(&em, y, &ey, gy, NULL);
    CHECK_NEAR(ey.stretch, ex.stretch, 1e-12 * ex.stretch);
    CHECK_NEAR(ey.bend, ex.bend, 1e-12 * ex.bend);
    CHECK(ex.bend > 1e-3 && ex.stretch > 1e-3, "trivial state: %g %g", ex.bend, ex.stretch);
    double diff = 0;
    for (int v = 0; v < m->n_nodes; v++)
        for (int i = 0; i < 3; i++) {
            const double rg = R[3 * i] * gx[3 * v] + R[3 * i + 1] * gx[3 * v + 1] +
                              R[3 * i + 2] * gx[3 * v + 2];
            diff = fmax(diff, fabs(rg - gy[3 * v + i]));
        }
    CHECK(diff <= 1e-12 * inf_norm(gx, n), "gradient not rotated with the sheet: %g", diff);
    /* Net force and torque vanish: translations and rotations are zero modes. */
    double F[3] = {0, 0, 0}, T[3] = {0, 0, 0};
    for (int v = 0; v < m->n_nodes; v++) {
        const double *p = x + 3 * v, *g = gx + 3 * v;
        for (int c = 0; c < 3; c++)
            F[c] += g[c];
        T[0] += p[1] * g[2] - p[2] * g[1];
        T[1] += p[2] * g[0] - p[0] * g[2];
        T[2] += p[0] * g[1] - p[1] * g[0];
    }
    CHECK(inf_norm(F, 3) < 1e-12 && inf_norm(T, 3) < 1e-11, "net force %g, torque %g",
          inf_norm(F, 3), inf_norm(T, 3));
    free(x);
    free(y);
    free(rest);
    free(gx);
    free(gy);
}

static void check_flat_and_scaling(const vm_mesh *m)
{
    const int n = 3 * m->n_nodes;
    double *x = malloc(sizeof(double) * n), *g = malloc(sizeof(double) * n);
    double *rest = malloc(sizeof(double) * m->n_edges), *w = malloc(sizeof(double) * m->n_nodes);
    flat(m, x);
    for (int v = 0; v < m->n_nodes; v++)
        w[v] = 0;
    vm_error err;
    CHECK(vm_rest_lengths(m, w, 1.0, 1.0, rest, &err) == VM_OK, "%s", err.message);
    /* One model per pair of moduli; they read the rest lengths as they are at each call. */
    const vm_energy_model paper = vm_energy_model_uniform(m, rest, 1.0, 0.093636);
    const vm_energy_model two = vm_energy_model_uniform(m, rest, 2.0, 0.5);
    const vm_energy_model flat_k = vm_energy_model_uniform(m, rest, 1.0, 0.0);
    const vm_energy_model bent = vm_energy_model_uniform(m, rest, 1.0, 0.7);
    const vm_energy_model soft = vm_energy_model_uniform(m, rest, 0.0, 0.7);
    const vm_energy_model negative = vm_energy_model_uniform(m, rest, -1.0, 0.1);
    const vm_energy_model plain = vm_energy_model_uniform(m, rest, 1.0, 0.1);
    vm_energy_parts ep;
    CHECK(vm_energy_model_eval(&paper, x, &ep, g, &err) == VM_OK, "%s", err.message);
    CHECK(fabs(ep.total) < 1e-28, "flat sheet at rest: energy %g", ep.total);
    CHECK(inf_norm(g, n) < 1e-14, "flat sheet at rest: gradient %g", inf_norm(g, n));

    /* w = 0.3 everywhere, m = 1: rest 1.3, flat unit sheet: stretch E/2 * 0.3^2 exactly. */
    for (int v = 0; v < m->n_nodes; v++)
        w[v] = 0.3;
    vm_rest_lengths(m, w, 1.0, 1.0, rest, NULL);
    CHECK_NEAR(rest[0], 1.3, 1e-15);
    vm_energy_model_eval(&two, x, &ep, g, NULL);
    CHECK_NEAR(ep.stretch, 0.5 * 2.0 * m->n_edges * 0.09, 1e-12);
    CHECK(ep.bend == 0.0, "flat sheet: bend %g", ep.bend);
    CHECK_NEAR(ep.total, ep.stretch + ep.bend, 0);
    /* The scaled flat sheet is at rest. */
    for (int i = 0; i < n; i++)
        x[i] *= 1.3;
    vm_energy_model_eval(&two, x, &ep, g, NULL);
    CHECK(ep.total < 1e-26 && inf_norm(g, n) < 1e-13, "scaled flat sheet: E %g, |g| %g",
          ep.total, inf_norm(g, n));

    /* kappa = 0: bend part is 0 on a deformed sheet, stretch unchanged. */
    random_state(m, x, rest, 0.2);
    vm_energy_parts e0, e1;
    vm_energy_model_eval(&flat_k, x, &e0, NULL, NULL);
    vm_energy_model_eval(&bent, x, &e1, NULL, NULL);
    CHECK(e0.bend == 0.0 && e1.bend > 0, "kappa = 0 gives bend %g (kappa 0.7: %g)", e0.bend,
          e1.bend);
    CHECK_NEAR(e0.stretch, e1.stretch, 0);
    /* eps = 0: stretch part is 0. */
    vm_energy_model_eval(&soft, x, &e0, NULL, NULL);
    CHECK(e0.stretch == 0.0, "eps = 0 gives stretch %g", e0.stretch);
    CHECK_NEAR(e0.bend, e1.bend, 0);

    /* Bad input. */
    w[3] = NAN;
    CHECK(vm_rest_lengths(m, w, 1.0, 1.0, rest, &err) == VM_ERR_NUMERIC, "NaN in w accepted");
    CHECK(strstr(err.message, "w[3]") != NULL, "message does not name the node: %s", err.message);
    w[3] = -5;
    CHECK(vm_rest_lengths(m, w, 1.0, 1.0, rest, &err) == VM_ERR_INVALID,
          "negative rest length accepted");
    CHECK(vm_energy_model_eval(&negative, x, &ep, NULL, &err) == VM_ERR_INVALID,
          "negative eps accepted");
    for (int e = 0; e < m->n_edges; e++)
        rest[e] = 1;
    x[0] = NAN;
    CHECK(vm_energy_model_eval(&plain, x, &ep, g, &err) == VM_ERR_NUMERIC,
          "NaN position accepted");
    /* Two nodes on top of each other. */
    flat(m, x);
    const int a = m->edges[0], b = m->edges[1];
    for (int c = 0; c < 3; c++)
        x[3 * b + c] = x[3 * a + c];
    CHECK(vm_energy_model_eval(&plain, x, &ep, g, &err) == VM_ERR_NUMERIC,
          "zero-length edge accepted");
    free(x);
    free(g);
    free(rest);
    free(w);
}

/* Two triangles sharing one edge, folded by angle theta about it: bend = kappa (1 - cos). */
static void check_fold(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(2, 1, &m, NULL);
    CHECK(m && m->n_nodes == 4 && m->n_hinges == 1, "two-triangle mesh");
    if (!m)
        return;
    double x[12], rest[5];
    flat(m, x);
    for (int e = 0; e < m->n_edges; e++)
        rest[e] = 1;
    const int *q = m->hinges;
    /* Rotate tip d about the hinge axis a-b by theta. */
    const double th = 0.7;
    const double *pa = x + 3 * q[0], *pb = x + 3 * q[1];
    double ax[3] = {pb[0] - pa[0], pb[1] - pa[1], 0};
    const double l = hypot(ax[0], ax[1]);
    ax[0] /= l;
    ax[1] /= l;
    double *pd = x + 3 * q[3];
    double r[3] = {pd[0] - pa[0], pd[1] - pa[1], 0};
    const double along = r[0] * ax[0] + r[1] * ax[1];
    double perp[3] = {r[0] - along * ax[0], r[1] - along * ax[1], 0};
    /* axis x perp is out of plane. */
    const double pl = hypot(perp[0], perp[1]);
    pd[0] = pa[0] + along * ax[0] + cos(th) * perp[0];
    pd[1] = pa[1] + along * ax[1] + cos(th) * perp[1];
    pd[2] = sin(th) * pl;
    vm_energy_parts ep;
    vm_error err;
    const vm_energy_model em = vm_energy_model_uniform(m, rest, 1.0, 0.25);
    CHECK(vm_energy_model_eval(&em, x, &ep, NULL, &err) == VM_OK, "%s", err.message);
    CHECK_NEAR(ep.bend, 0.25 * (1 - cos(th)), 1e-14);
    CHECK(ep.stretch < 1e-28, "fold keeps lengths: stretch %g", ep.stretch);
    vm_mesh_destroy(m);
}

/* Per-edge and per-hinge moduli. (a) Arrays that hold the scalar give the scalar model's
 * energy, gradient and Hessian bit for bit, with the scalars they replace set to NaN to show
 * that they are not read. (b) Moduli spread over two decades: the stretch and bend parts
 * against their sums written out here from the lengths and the face normals, and the
 * gradient and Hessian against central differences. */
static void check_per_element_moduli(const vm_mesh *m)
{
    const int n = 3 * m->n_nodes, E = m->n_edges, NH = m->n_hinges;
    double *x = malloc(sizeof(double) * n), *rest = malloc(sizeof(double) * E);
    double *g1 = malloc(sizeof(double) * n), *g2 = malloc(sizeof(double) * n);
    double *ke = malloc(sizeof(double) * E), *kh = malloc(sizeof(double) * NH);
    random_state(m, x, rest, 0.15);
    vm_hessian *H1 = NULL, *H2 = NULL;
    vm_error err;
    CHECK(vm_hessian_create(m, &H1, &err) == VM_OK && vm_hessian_create(m, &H2, &err) == VM_OK,
          "%s", err.message);
    const cholmod_sparse *A1 = vm_hessian_matrix(H1), *A2 = vm_hessian_matrix(H2);
    const size_t nnz = (size_t)((const int *)A1->p)[n];

    const double moduli[2][2] = {{1.7, 0.31}, {0.9, 0.0}};
    for (int c = 0; c < 2; c++)
        for (int which = 1; which <= 3; which++) { /* 1: edges, 2: hinges, 3: both */
            const double eps = moduli[c][0], kappa = moduli[c][1];
            for (int e = 0; e < E; e++)
                ke[e] = eps;
            for (int h = 0; h < NH; h++)
                kh[h] = kappa;
            const vm_energy_model u = vm_energy_model_uniform(m, rest, eps, kappa);
            vm_energy_model a = u;
            if (which & 1) {
                a.eps_edge = ke;
                a.eps = NAN;
            }
            if (which & 2) {
                a.kappa_hinge = kh;
                a.kappa = NAN;
            }
            vm_energy_parts pu, pa;
            CHECK(vm_energy_model_eval(&u, x, &pu, g1, &err) == VM_OK, "%s", err.message);
            CHECK(vm_energy_model_eval(&a, x, &pa, g2, &err) == VM_OK, "%s", err.message);
            CHECK(memcmp(&pu, &pa, sizeof pu) == 0 &&
                      memcmp(g1, g2, sizeof(double) * (size_t)n) == 0,
                  "arrays %d of eps %g, kappa %g: energy %.17g against %.17g, or the gradient, "
                  "differs",
                  which, eps, kappa, pa.total, pu.total);
            CHECK(vm_energy_model_hessian(&u, x, H1, NULL, &err) == VM_OK, "%s", err.message);
            CHECK(vm_energy_model_hessian(&a, x, H2, NULL, &err) == VM_OK, "%s", err.message);
            CHECK(memcmp(A1->x, A2->x, sizeof(double) * nnz) == 0,
                  "arrays %d of eps %g, kappa %g: the Hessian differs", which, eps, kappa);
        }

    /* (b) Varying moduli. */
    for (int e = 0; e < E; e++)
        ke[e] = 0.1 * pow(100.0, urand());
    for (int h = 0; h < NH; h++)
        kh[h] = 0.01 * pow(100.0, urand());
    vm_energy_model v = vm_energy_model_uniform(m, rest, NAN, NAN);
    v.eps_edge = ke;
    v.kappa_hinge = kh;
    vm_energy_parts pv;
    CHECK(vm_energy_model_eval(&v, x, &pv, NULL, &err) == VM_OK, "%s", err.message);
    double es = 0;
    for (int e = 0; e < E; e++) {
        const double *p = x + 3 * m->edges[2 * e], *q = x + 3 * m->edges[2 * e + 1];
        const double L = sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                              (p[2] - q[2]) * (p[2] - q[2]));
        es += 0.5 * ke[e] * (L - rest[e]) * (L - rest[e]);
    }
    CHECK_NEAR(pv.stretch, es, 1e-13 * es);
    double eb = 0;
    for (int h = 0; h < NH; h++) {
        /* Faces (a, b, c) and (b, a, d), normals (x1 - x0) x (x2 - x0): kappa (1 - n . n). */
        const int *q = m->hinges + 4 * h;
        const int tri[2][3] = {{q[0], q[1], q[2]}, {q[1], q[0], q[3]}};
        double nrm[2][3];
        for (int f = 0; f < 2; f++) {
            const double *p0 = x + 3 * tri[f][0], *p1 = x + 3 * tri[f][1], *p2 = x + 3 * tri[f][2];
            const double u[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
            const double w[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
            const double c[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                                 u[0] * w[1] - u[1] * w[0]};
            const double l = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
            for (int k = 0; k < 3; k++)
                nrm[f][k] = c[k] / l;
        }
        eb += kh[h] * (1.0 - (nrm[0][0] * nrm[1][0] + nrm[0][1] * nrm[1][1] +
                              nrm[0][2] * nrm[1][2]));
    }
    CHECK_NEAR(pv.bend, eb, 1e-12 * eb);
    CHECK(pv.bend > 1e-3 && pv.stretch > 1e-3, "trivial state: %g %g", pv.bend, pv.stretch);
    v.rest = NULL; /* the checks draw their own state */
    check_gradient_fd(&v, "per-edge and per-hinge moduli");
    check_hessian_fd(&v, "per-edge and per-hinge moduli");

    /* Bad moduli, named. */
    v.rest = rest;
    ke[3] = -1.0;
    CHECK(vm_energy_model_eval(&v, x, &pv, NULL, &err) == VM_ERR_INVALID &&
              strstr(err.message, "eps_edge[3]"),
          "negative edge modulus: %s", err.message);
    CHECK(vm_energy_model_hessian(&v, x, H1, NULL, &err) == VM_ERR_INVALID &&
              strstr(err.message, "eps_edge[3]"),
          "negative edge modulus (Hessian): %s", err.message);
    ke[3] = 1.0;
    kh[2] = NAN;
    CHECK(vm_energy_model_eval(&v, x, &pv, NULL, &err) == VM_ERR_INVALID &&
              strstr(err.message, "kappa_hinge[2]"),
          "NaN hinge modulus: %s", err.message);
    kh[2] = 1.0;
    v.kappa_hinge = NULL; /* back to the scalar, which is NaN */
    CHECK(vm_energy_model_eval(&v, x, &pv, NULL, &err) == VM_ERR_INVALID,
          "NaN scalar kappa accepted");
    vm_hessian_destroy(H1);
    vm_hessian_destroy(H2);
    free(x);
    free(rest);
    free(g1);
    free(g2);
    free(ke);
    free(kh);
}

/* A hinge of modulus 0 is left out: a face of zero area there is no error, as with kappa = 0,
 * while a positive modulus on it is. */
static void check_zero_hinge_modulus(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(2, 1, &m, NULL);
    CHECK(m && m->n_hinges == 1, "two-triangle mesh");
    if (!m)
        return;
    double x[12], rest[5], kh[1] = {0.0};
    flat(m, x);
    for (int e = 0; e < m->n_edges; e++)
        rest[e] = 1;
    const int *q = m->hinges; /* face (a, b, c): c to the middle of a-b */
    for (int c = 0; c < 3; c++)
        x[3 * q[2] + c] = 0.5 * (x[3 * q[0] + c] + x[3 * q[1] + c]);
    vm_energy_model mm = vm_energy_model_uniform(m, rest, 1.0, 0.5);
    mm.kappa_hinge = kh;
    vm_energy_parts ep;
    vm_error err;
    CHECK(vm_energy_model_eval(&mm, x, &ep, NULL, &err) == VM_OK && ep.bend == 0,
          "zero modulus on a degenerate hinge: %s", err.message);
    kh[0] = 0.5;
    CHECK(vm_energy_model_eval(&mm, x, &ep, NULL, &err) == VM_ERR_NUMERIC,
          "degenerate hinge of modulus 0.5 accepted");
    vm_mesh_destroy(m);
}

/* A test term: a zero-length spring of stiffness k between nodes p and q, which the mesh
 * does not join, so its Hessian lies outside the mesh's pattern. */
typedef struct tether {
    int pq[2];
    double k;
} tether;

static vm_status tether_energy(void *state, const double *x, vm_energy_parts *e, double *grad,
                               vm_error *err)
{
    (void)err;
    const tether *t = state;
    const double *a = x + 3 * t->pq[0], *b = x + 3 * t->pq[1];
    double d2 = 0;
    for (int c = 0; c < 3; c++) {
        d2 += (a[c] - b[c]) * (a[c] - b[c]);
        if (grad) {
            grad[3 * t->pq[0] + c] += t->k * (a[c] - b[c]);
            grad[3 * t->pq[1] + c] -= t->k * (a[c] - b[c]);
        }
    }
    e->total += 0.5 * t->k * d2;
    return VM_OK;
}

static vm_status tether_hessian(void *state, const double *x, vm_hessian *h, int *missing,
                                vm_error *err)
{
    (void)x;
    (void)err;
    const tether *t = state;
    *missing = !vm_hessian_has_pair(h, t->pq[0], t->pq[1]);
    if (*missing)
        return VM_OK;
    const double B[9] = {t->k, 0, 0, 0, t->k, 0, 0, 0, t->k};
    const double M[9] = {-t->k, 0, 0, 0, -t->k, 0, 0, 0, -t->k};
    vm_hessian_add_pair_block(h, t->pq[0], t->pq[0], B, 3);
    vm_hessian_add_pair_block(h, t->pq[1], t->pq[1], B, 3);
    vm_hessian_add_pair_block(h, t->pq[0], t->pq[1], M, 3);
    return VM_OK;
}

static vm_status tether_pairs(void *state, const double *x, const int **pairs, int *n,
                              vm_error *err)
{
    (void)x;
    (void)err;
    const tether *t = state;
    *pairs = t->pq;
    *n = 1;
    return VM_OK;
}

static const vm_energy_term_type tether_type = {"tether", tether_energy, tether_hessian,
                                                tether_pairs};

/* An optional term through the model: its energy adds to the total, the gradient and
 * Hessian with it pass the finite-difference checks, its pairs outside the pattern are
 * reported as missing (or refused with missing = NULL), and a term without its methods is
 * refused. */
static void check_term(const vm_mesh *m)
{
    tether t = {{0, m->n_nodes - 1}, 0.7};
    const vm_energy_term term = {&tether_type, &t};
    vm_energy_model mm = vm_energy_model_uniform(m, NULL, 1.0, 0.093636);
    mm.terms = &term;
    mm.n_terms = 1;
    check_gradient_fd(&mm, "with a tether term");
    check_hessian_fd(&mm, "with a tether term");

    const int n = 3 * m->n_nodes;
    double *x = malloc(sizeof(double) * n), *rest = malloc(sizeof(double) * m->n_edges);
    random_state(m, x, rest, 0.15);
    mm.rest = rest;
    vm_energy_model sheet = mm;
    sheet.n_terms = 0;
    vm_energy_parts pt, ps;
    vm_error err;
    CHECK(vm_energy_model_eval(&mm, x, &pt, NULL, &err) == VM_OK &&
              vm_energy_model_eval(&sheet, x, &ps, NULL, &err) == VM_OK,
          "%s", err.message);
    double d2 = 0;
    for (int c = 0; c < 3; c++)
        d2 += (x[c] - x[n - 3 + c]) * (x[c] - x[n - 3 + c]);
    CHECK(pt.stretch == ps.stretch && pt.bend == ps.bend && pt.contact == 0 && d2 > 1,
          "the term changed the sheet's parts");
    CHECK_NEAR(pt.total, ps.total + 0.35 * d2, 1e-13 * pt.total);
    vm_hessian *H = NULL;
    CHECK(vm_hessian_create(m, &H, &err) == VM_OK, "%s", err.message);
    int missing = -1;
    CHECK(vm_energy_model_hessian(&mm, x, H, &missing, &err) == VM_OK && missing == 1,
          "pair outside the pattern: missing %d", missing);
    CHECK(vm_energy_model_hessian(&mm, x, H, NULL, &err) == VM_ERR_INVALID &&
              strstr(err.message, "tether"),
          "pair outside the pattern without missing: %s", err.message);
    const vm_energy_term_type broken = {"broken", tether_energy, NULL, NULL};
    const vm_energy_term bad = {&broken, &t};
    mm.terms = &bad;
    CHECK(vm_energy_model_eval(&mm, x, &pt, NULL, &err) == VM_ERR_INVALID &&
              strstr(err.message, "broken"),
          "a term without a Hessian: %s", err.message);
    mm.terms = NULL;
    CHECK(vm_energy_model_eval(&mm, x, &pt, NULL, &err) == VM_ERR_INVALID,
          "one term and no array accepted");
    /* A Hessian of another mesh. */
    vm_mesh *small = NULL;
    vm_hessian *Hs = NULL;
    CHECK(vm_mesh_create(2, 1, &small, &err) == VM_OK && vm_hessian_create(small, &Hs, &err) == VM_OK,
          "%s", err.message);
    CHECK(vm_energy_model_hessian(&sheet, x, Hs, NULL, &err) == VM_ERR_INVALID,
          "a Hessian of another mesh accepted");
    vm_hessian_destroy(Hs);
    vm_mesh_destroy(small);
    vm_hessian_destroy(H);
    free(x);
    free(rest);
}

/* The hinges are evaluated four at a time, one per lane (energy.c): a hinge's gradient and
 * Hessian must be the same bits whichever lane it lands in and whatever shares its batch.
 * Bend only, with per-hinge moduli that switch hinges on: hinge k alone (lane 0 of a batch
 * padded with copies of it), then k after 1, 2 and 3 hinges whose nodes are disjoint from
 * k's (lanes 1, 2, 3), then k first with such hinges after it. Only hinge k touches its
 * nodes' entries, so they must be equal bit for bit. */
static void check_batch_lanes(const vm_mesh *m)
{
    const int n = 3 * m->n_nodes, NH = m->n_hinges;
    double *x = malloc(sizeof(double) * n), *rest = malloc(sizeof(double) * m->n_edges);
    double *g0 = malloc(sizeof(double) * n), *g1 = malloc(sizeof(double) * n);
    double *kh = calloc((size_t)NH, sizeof(double));
    double H0[144];
    random_state(m, x, rest, 0.15);
    vm_hessian *H = NULL;
    vm_error err;
    CHECK(vm_hessian_create(m, &H, &err) == VM_OK, "%s", err.message);
    vm_energy_model v = vm_energy_model_uniform(m, rest, 0.0, NAN);
    v.kappa_hinge = kh;
    const int ks[2] = {NH / 2, NH - 1};
    int compared = 0;
    for (int t = 0; t < 2; t++) {
        const int k = ks[t], *qk = m->hinges + 4 * k;
        /* hinges disjoint from k, before it and after it */
        int before[3], nb = 0, after[3], na = 0;
        for (int j = 0; j < NH; j++) {
            const int *qj = m->hinges + 4 * j;
            int shared = 0;
            for (int a = 0; a < 4; a++)
                for (int b = 0; b < 4; b++)
                    shared |= qj[a] == qk[b];
            if (shared)
                continue;
            if (j < k && nb < 3)
                before[nb++] = j;
            else if (j > k && na < 3)
                after[na++] = j;
        }
        for (int variant = 0; variant <= nb + (na > 0); variant++) {
            memset(kh, 0, sizeof(double) * (size_t)NH);
            kh[k] = 0.37;
            if (variant >= 1 && variant <= nb)
                for (int i = 0; i < variant; i++)
                    kh[before[i]] = 0.5 + 0.1 * i;
            if (variant == nb + 1)
                for (int i = 0; i < na; i++)
                    kh[after[i]] = 0.5 + 0.1 * i;
            vm_energy_parts ep;
            double *g = variant == 0 ? g0 : g1;
            CHECK(vm_energy_model_eval(&v, x, &ep, g, &err) == VM_OK, "%s", err.message);
            CHECK(vm_energy_model_hessian(&v, x, H, NULL, &err) == VM_OK, "%s", err.message);
            int diff = 0;
            for (int a = 0; a < 12; a++) {
                const int ia = 3 * qk[a / 3] + a % 3;
                if (variant > 0)
                    diff += memcmp(g0 + ia, g1 + ia, sizeof(double)) != 0;
                for (int b = 0; b < 12; b++) {
                    const int ib = 3 * qk[b / 3] + b % 3;
                    const double hv = vm_hessian_entry(H, ia, ib);
                    if (variant == 0)
                        H0[12 * a + b] = hv;
                    else
                        diff += memcmp(&hv, H0 + 12 * a + b, sizeof(double)) != 0;
                }
            }
            CHECK(diff == 0, "hinge %d, variant %d (lane %d): %d gradient or Hessian entries "
                  "differ from the hinge alone", k, variant, variant <= nb ? variant : 0, diff);
            compared += variant > 0;
        }
        CHECK(inf_norm(g0, n) > 1e-3, "hinge %d: trivial gradient", k);
    }
    CHECK(compared >= 6, "only %d batch variants compared", compared);
    vm_hessian_destroy(H);
    free(x), free(rest), free(g0), free(g1), free(kh);
}

int main(void)
{
    vm_init();
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(7, 3, &m, &err) == VM_OK, "%s", err.message);
    if (!m)
        return vm_test_summary("energy");
    const vm_energy_model paper = vm_energy_model_uniform(m, NULL, 1.0, 0.093636);
    const vm_energy_model stiff = vm_energy_model_uniform(m, NULL, 1.0, 5.0);
    const vm_energy_model bend = vm_energy_model_uniform(m, NULL, 0.0, 1.0);
    const vm_energy_model stretch = vm_energy_model_uniform(m, NULL, 1.0, 0.0);
    check_gradient_fd(&paper, "eps 1, kappa 0.094");
    check_gradient_fd(&stiff, "eps 1, kappa 5");
    check_gradient_fd(&bend, "bend only");
    check_hessian_fd(&paper, "eps 1, kappa 0.094");
    check_hessian_fd(&bend, "bend only");
    check_hessian_fd(&stretch, "stretch only");
    check_rigid(m);
    check_flat_and_scaling(m);
    check_fold();
    check_per_element_moduli(m);
    check_batch_lanes(m);
    check_zero_hinge_modulus();
    check_term(m);
    vm_mesh_destroy(m);
    return vm_test_summary("energy");
}
