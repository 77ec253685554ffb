/* Flow network: known answers (one RC node, two nodes in closed form, the modal solution),
 * invariants (mass balance, steady state, mirror symmetry), observed convergence orders,
 * docs/model.md §6 reference figures, stiff scenes, and refused parameters. */
#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"
#include "model/flow_internal.h"
#include "vmtest.h"

#include <stdlib.h>
#include <string.h>

/* ---- helpers -------------------------------------------------------------------- */

static double *uniform_r(const vm_mesh *m, double R)
{
    double *r = malloc(sizeof(double) * (size_t)m->n_edges);
    for (int e = 0; e < m->n_edges; e++)
        r[e] = R;
    return r;
}

/* Fork by hand (docs/model.md §3): left-boundary spine plus rows |k| = rows[], two levels
 * under the cost rule with R0 = 0.2 and `ratio`. Kept independent of design.c on purpose. */
static double *fork_r(const vm_mesh *m, const int *rows, int n_rows, double ratio)
{
    unsigned char *maj = calloc((size_t)m->n_edges, 1);
    const int H = m->half_rows, M = m->midline;
    for (int k = -H; k < H; k++)
        maj[vm_mesh_edge(m, vm_mesh_node(m, k, 0), vm_mesh_node(m, k + 1, 0))] = 1;
    for (int j = 0; j < n_rows; j++)
        for (int sg = -1; sg <= 1; sg += 2) {
            const int k = sg * rows[j];
            for (int i = 0; i + 1 < M - abs(k); i++)
                maj[vm_mesh_edge(m, vm_mesh_node(m, k, i), vm_mesh_node(m, k, i + 1))] = 1;
        }
    int n_maj = 0;
    for (int e = 0; e < m->n_edges; e++)
        n_maj += maj[e];
    const double E = m->n_edges, R0 = 0.2;
    const double s = n_maj * sqrt(ratio) + (E - n_maj);
    const double Rmin = R0 * s * s / (E * E), Rmaj = Rmin / ratio;
    double *r = malloc(sizeof(double) * (size_t)m->n_edges);
    double cost = 0;
    for (int e = 0; e < m->n_edges; e++) {
        r[e] = maj[e] ? Rmaj : Rmin;
        cost += 1 / sqrt(r[e]);
    }
    CHECK(fabs(cost - E / sqrt(R0)) < 1e-9 * cost, "cost %g vs %g", cost, E / sqrt(R0));
    free(maj);
    return r;
}

static vm_flow_params params(vm_integrator integ, double dt)
{
    vm_flow_params p = vm_flow_params_default();
    p.integrator = integ;
    p.dt = dt;
    return p;
}

static vm_flow *make(const vm_mesh *m, const double *r, const vm_flow_params *p)
{
    vm_flow *f = NULL;
    vm_error err;
    vm_status s = vm_flow_create(m, r, p, &f, &err);
    CHECK(s == VM_OK, "create (%s): %s", vm_integrator_name(p->integrator), err.message);
    return f;
}

/* Max |w - w_ref| over integer output times 1..t_end between two integrators. */
static double max_diff(const vm_mesh *m, const double *r, vm_flow_params pa, vm_flow_params pb,
                       int t_end)
{
    vm_flow *a = make(m, r, &pa), *b = make(m, r, &pb);
    if (!a || !b) {
        vm_flow_destroy(a);
        vm_flow_destroy(b);
        return INFINITY;
    }
    double worst = 0;
    vm_error err;
    for (int j = 0; j <= t_end; j++) {
        vm_status sa = vm_flow_advance(a, j * pa.output_every, &err);
        CHECK(sa == VM_OK, "advance a: %s", err.message);
        vm_status sb = vm_flow_advance(b, j * pb.output_every, &err);
        CHECK(sb == VM_OK, "advance b: %s", err.message);
        if (sa || sb)
            return INFINITY;
        const double *wa = vm_flow_relative_fluid(a), *wb = vm_flow_relative_fluid(b);
        for (int i = 0; i < m->n_nodes; i++)
            worst = fmax(worst, fabs(wa[i] - wb[i]));
    }
    vm_flow_destroy(a);
    vm_flow_destroy(b);
    return worst;
}

/* tau from mean w over integer t = 1..t_end. */
static double fit_tau_of(const vm_mesh *m, const double *r, vm_flow_params p, int t_end)
{
    vm_flow *f = make(m, r, &p);
    if (!f)
        return NAN;
    double *t = malloc(sizeof(double) * (size_t)t_end), *y = malloc(sizeof(double) * (size_t)t_end);
    vm_error err;
    for (int j = 1; j <= t_end; j++) {
        CHECK(vm_flow_advance(f, j, &err) == VM_OK, "%s", err.message);
        const double *w = vm_flow_relative_fluid(f);
        double s = 0;
        for (int i = 0; i < m->n_nodes; i++)
            s += w[i];
        t[j - 1] = j;
        y[j - 1] = s / m->n_nodes;
    }
    vm_tau_fit fit;
    vm_status s = vm_fit_tau(t, y, t_end, &fit, &err);
    CHECK(s == VM_OK, "fit: %s", err.message);
    free(t);
    free(y);
    vm_flow_destroy(f);
    return fit.tau;
}

/* ---- tests ---------------------------------------------------------------------- */

static void test_names(void)
{
    for (int k = 0; k < VM_INTEGRATOR_COUNT; k++) {
        vm_integrator g;
        CHECK(vm_integrator_from_name(vm_integrator_name((vm_integrator)k), &g) == VM_OK &&
                  (int)g == k,
              "integrator %d round trip", k);
        /* Its method table, of the same name: fixed-step integrators (dt) step. */
        const vm_flow_integrator_type *t = vm_flow_integrator_type_of((vm_integrator)k);
        const int fixed = k == VM_INTEGRATOR_EULER || k == VM_INTEGRATOR_BACKWARD_EULER ||
                          k == VM_INTEGRATOR_CRANK_NICOLSON || k == VM_INTEGRATOR_BDF2;
        CHECK(t && strcmp(t->name, vm_integrator_name((vm_integrator)k)) == 0 && t->setup &&
                  t->advance && !t->step == !fixed,
              "integrator %d (%s): no complete method table", k,
              vm_integrator_name((vm_integrator)k));
    }
    CHECK(!vm_flow_integrator_type_of((vm_integrator)VM_INTEGRATOR_COUNT) &&
              !vm_flow_integrator_type_of((vm_integrator)-1),
          "a value without a name has a method table");
    vm_integrator g;
    CHECK(vm_integrator_from_name("rk4", &g) == VM_ERR_INVALID, "unknown integrator accepted");
    vm_initial in;
    CHECK(vm_initial_from_name("zero_pressure", &in) == VM_OK && in == VM_INITIAL_ZERO_PRESSURE,
          "initial name");
    CHECK(vm_initial_from_name("full", &in) == VM_ERR_INVALID, "unknown initial accepted");
}

/* One RC node: with the second node cut off (R = 1e12) the source node is a single RC
 * circuit, V = Pp (1 - exp(-t / (C (Rp + Rc)))). */
static void test_single_rc(void)
{
    vm_mesh *m;
    vm_mesh_create(2, 0, &m, NULL);
    double *r = uniform_r(m, 1e12);
    const vm_integrator which[] = {VM_INTEGRATOR_EXACT, VM_INTEGRATOR_CHEBYSHEV,
                                   VM_INTEGRATOR_BDF2};
    for (int q = 0; q < 3; q++) {
        vm_flow_params p = params(which[q], 0.001);
        p.Rp = 0.5;
        vm_flow *f = make(m, r, &p);
        if (!f)
            continue;
        double worst = 0;
        for (int j = 0; j <= 20; j++) {
            vm_flow_advance(f, j, NULL);
            const double expect = 1 - exp(-j / (p.C * (p.Rp + p.Rc)));
            worst = fmax(worst, fabs(vm_flow_relative_fluid(f)[m->source] - expect));
        }
        /* bdf2 at dt = 1e-3: error ~ dt^2 / tau^2 scale */
        const double tol = which[q] == VM_INTEGRATOR_BDF2 ? 1e-6 : 1e-11;
        CHECK(worst < tol, "single RC (%s): max error %g", vm_integrator_name(which[q]), worst);
        vm_flow_destroy(f);
    }
    free(r);
    vm_mesh_destroy(m);
}

/* Two nodes joined by R, closed-form 2x2 eigenvectors. */
static void test_two_nodes(void)
{
    vm_mesh *m;
    vm_mesh_create(2, 0, &m, NULL);
    double *r = uniform_r(m, 0.5);
    vm_flow_params p = params(VM_INTEGRATOR_CHEBYSHEV, 0.01);
    p.Rp = 0.3;
    p.initial = VM_INITIAL_ZERO_PRESSURE;
    const double g = 1 / 0.5, a = 1 / p.Rp + g, b = -g, d = g;
    const double mid = (a + d) / 2, rad = sqrt((a - d) * (a - d) / 4 + b * b);
    const double lam[2] = {mid - rad, mid + rad};
    double q[2][2];
    for (int j = 0; j < 2; j++) {
        const double x = b, y = lam[j] - a, nn = hypot(x, y);
        q[j][0] = x / nn;
        q[j][1] = y / nn;
    }
    /* v(0) = -Pp (1 + Rc L 1); L 1 = (1/Rp, 0). Source is node 0. */
    const double v0[2] = {-(1 + p.Rc / p.Rp), -1};
    for (int pass = 0; pass < 2; pass++) {
        p.integrator = pass ? VM_INTEGRATOR_EXACT : VM_INTEGRATOR_CHEBYSHEV;
        vm_flow *f = make(m, r, &p);
        if (!f)
            continue;
        CHECK(m->source == 0, "source %d", m->source);
        double worst = 0;
        for (int j = 0; j <= 30; j++) {
            const double t = 0.5 * j;
            vm_flow_advance(f, t, NULL);
            for (int i = 0; i < 2; i++) {
                double v = 0;
                for (int k = 0; k < 2; k++) {
                    const double mu = lam[k] / (p.C * (1 + p.Rc * lam[k]));
                    v += q[k][i] * (q[k][0] * v0[0] + q[k][1] * v0[1]) * exp(-mu * t);
                }
                worst = fmax(worst, fabs(vm_flow_relative_fluid(f)[i] - (1 + v)));
            }
        }
        CHECK(worst < 1e-12, "two nodes (%s): max error %g", vm_integrator_name(p.integrator),
              worst);
        vm_flow_destroy(f);
    }
    free(r);
    vm_mesh_destroy(m);
}

/* Invariants on a small mesh: mass balance, steady state, mirror symmetry. */
static void test_invariants(void)
{
    vm_mesh *m;
    vm_mesh_create(9, 4, &m, NULL);
    const int rows[] = {0, 2};
    double *r = fork_r(m, rows, 2, 1000);
    vm_error err;

    /* Stored fluid sum W(t) - sum W(0) equals the inflow through Rp integrated in time
     * (Simpson on a fine grid; the quadrature error is ~h^4 |f''''|). */
    {
        vm_flow_params p = params(VM_INTEGRATOR_CHEBYSHEV, 0.01);
        p.Rp = 0.2;
        vm_flow *f = make(m, r, &p);
        const int N = 2000;
        const double h = 0.005;
        double w0 = 0, integral = 0;
        for (int i = 0; i < m->n_nodes; i++)
            w0 += vm_flow_fluid(f)[i];
        for (int j = 0; j <= N; j++) {
            vm_flow_advance(f, j * h, NULL);
            const double c = (j == 0 || j == N) ? 1 : (j % 2 ? 4 : 2);
            integral += c * h / 3 * vm_flow_inflow(f);
        }
        double w1 = 0;
        for (int i = 0; i < m->n_nodes; i++)
            w1 += vm_flow_fluid(f)[i];
        CHECK(fabs((w1 - w0) - integral) < 1e-9 * fabs(integral),
              "mass balance: stored %.15g, inflow %.15g", w1 - w0, integral);
        vm_flow_destroy(f);
    }
    /* Backward Euler conserves exactly in discrete form: C sum (v' - v) = dt inflow'. */
    {
        vm_flow_params p = params(VM_INTEGRATOR_BACKWARD_EULER, 0.05);
        vm_flow *f = make(m, r, &p);
        double worst = 0;
        double prev = 0;
        for (int i = 0; i < m->n_nodes; i++)
            prev += vm_flow_fluid(f)[i];
        for (int j = 1; j <= 100; j++) {
            vm_flow_advance(f, j * p.dt, NULL);
            double now = 0;
            for (int i = 0; i < m->n_nodes; i++)
                now += vm_flow_fluid(f)[i];
            worst = fmax(worst, fabs((now - prev) - p.dt * vm_flow_inflow(f)) /
                                    fabs(p.dt * vm_flow_inflow(f)));
            prev = now;
        }
        CHECK(worst < 1e-9, "backward euler discrete balance: rel error %g", worst);
        vm_flow_destroy(f);
    }
    /* Steady state: w -> 1 everywhere, P -> Pp. */
    {
        const vm_integrator which[] = {VM_INTEGRATOR_CHEBYSHEV, VM_INTEGRATOR_BDF2,
                                       VM_INTEGRATOR_EXACT};
        for (int q = 0; q < 3; q++) {
            vm_flow_params p = params(which[q], 10);
            p.output_every = 10;
            vm_flow *f = make(m, r, &p);
            CHECK(vm_flow_advance(f, 20000, &err) == VM_OK, "%s", err.message);
            double worst = 0, worst_p = 0;
            for (int i = 0; i < m->n_nodes; i++) {
                worst = fmax(worst, fabs(vm_flow_relative_fluid(f)[i] - 1));
                worst_p = fmax(worst_p, fabs(vm_flow_pressure(f)[i] - p.Pp));
            }
            CHECK(worst < 1e-9 && worst_p < 1e-9, "steady state (%s): |w - 1| %g, |P - Pp| %g",
                  vm_integrator_name(which[q]), worst, worst_p);
            vm_flow_destroy(f);
        }
    }
    /* Mirror symmetry of a symmetric design: node (k, i) and (-k, i) alike. */
    {
        const vm_integrator which[] = {VM_INTEGRATOR_CHEBYSHEV, VM_INTEGRATOR_BDF2};
        for (int q = 0; q < 2; q++) {
            vm_flow_params p = params(which[q], 0.05);
            vm_flow *f = make(m, r, &p);
            double worst = 0;
            for (int j = 1; j <= 20; j++) {
                vm_flow_advance(f, j, NULL);
                const double *w = vm_flow_relative_fluid(f);
                for (int v = 0; v < m->n_nodes; v++) {
                    const int mv = vm_mesh_node(m, -m->lattice[2 * v], m->lattice[2 * v + 1]);
                    worst = fmax(worst, fabs(w[v] - w[mv]));
                }
            }
            CHECK(worst < 1e-12, "mirror symmetry (%s): %g", vm_integrator_name(which[q]), worst);
            vm_flow_destroy(f);
        }
    }
    free(r);
    vm_mesh_destroy(m);
}

/* Observed orders from dt halvings, against exact at t = 2 (all nodes, max norm). */
static void test_orders(void)
{
    vm_mesh *m;
    vm_mesh_create(9, 4, &m, NULL);
    double *r = uniform_r(m, 0.2);
    vm_flow_params pe = params(VM_INTEGRATOR_EXACT, 0.1);
    pe.Rp = 0.2;
    vm_flow *ex = make(m, r, &pe);
    vm_flow_advance(ex, 2.0, NULL);
    const double *wex = vm_flow_relative_fluid(ex);
    const vm_integrator which[] = {VM_INTEGRATOR_EULER, VM_INTEGRATOR_BACKWARD_EULER,
                                   VM_INTEGRATOR_CRANK_NICOLSON, VM_INTEGRATOR_BDF2};
    const double order[] = {1, 1, 2, 2};
    for (int q = 0; q < 4; q++) {
        double e[5];
        for (int h = 0; h < 5; h++) {
            vm_flow_params p = pe;
            p.integrator = which[q];
            p.dt = 0.1 / (1 << h);
            vm_flow *f = make(m, r, &p);
            vm_flow_advance(f, 2.0, NULL);
            e[h] = 0;
            for (int i = 0; i < m->n_nodes; i++)
                e[h] = fmax(e[h], fabs(vm_flow_relative_fluid(f)[i] - wex[i]));
            vm_flow_destroy(f);
        }
        for (int h = 1; h < 5; h++) {
            const double obs = log2(e[h - 1] / e[h]);
            CHECK(fabs(obs - order[q]) < 0.1, "%s: observed order %g at dt %g (errors %g, %g)",
                  vm_integrator_name(which[q]), obs, 0.1 / (1 << h), e[h - 1], e[h]);
        }
        /* Agreement with exact as dt -> 0: the finest error is small. */
        CHECK(e[4] < (order[q] == 1 ? 2e-3 : 2e-6), "%s: error %g at dt = %g",
              vm_integrator_name(which[q]), e[4], 0.1 / 16);
    }
    vm_flow_destroy(ex);
    free(r);
    vm_mesh_destroy(m);
}

/* The default integrator against exact on the paper's mesh, t = 0..100. */
static void test_default_vs_exact(const vm_mesh *m)
{
    const int rows[] = {0, 8, 16};
    /* One dense eigendecomposition of 949 nodes takes seconds with GSL: fork_c (the
     * stiffer, 1000:1 design) here, uniform on a smaller mesh. */
    vm_mesh *small;
    vm_mesh_create(21, 9, &small, NULL);
    double *ru = uniform_r(small, 0.2), *rf = fork_r(m, rows, 3, 1000);
    const double du = max_diff(small, ru, params(VM_INTEGRATOR_CHEBYSHEV, 0.01),
                               params(VM_INTEGRATOR_EXACT, 0.01), 100);
    vm_mesh_destroy(small);
    const double df = max_diff(m, rf, params(VM_INTEGRATOR_CHEBYSHEV, 0.01),
                               params(VM_INTEGRATOR_EXACT, 0.01), 100);
    CHECK(du < 1e-9, "chebyshev vs exact, uniform R = 0.2 (mesh 21/9): %g", du);
    CHECK(df < 1e-9, "chebyshev vs exact, fork_c: %g", df);
    printf("chebyshev vs exact, t = 0..100: uniform (mesh 21/9) %.3g, fork_c %.3g\n", du, df);
    free(ru);
    free(rf);
}

/* docs/model.md §6 figures (independent implementation). Tolerance 2% where the figure has
 * four digits; the fork figures have two digits (rounding alone is up to 2%), so 4%. */
static void test_reference_figures(const vm_mesh *m)
{
    const double Rs[3] = {0.05, 0.1, 0.2};
    const double tau_empty[3] = {100.5, 196.4, 382.0}, tau_zp[3] = {193, 382, 748};
    for (int j = 0; j < 3; j++) {
        double *r = uniform_r(m, Rs[j]);
        vm_flow_params p = params(VM_INTEGRATOR_CHEBYSHEV, 0.01);
        const double t1 = fit_tau_of(m, r, p, 500);
        /* The reference figures came labelled "Rp = 0.2"; with Rp = 0.2 we get 477 and 571
         * for R = 0.05 and 0.1 (748 for R = 0.2), while Rp = R reproduces all three (192.5,
         * 381.7, 747.7): the reference evidently set Rp = R, as docs/model.md §6 now
         * states them. Checked as Rp = R, which is the same case for R = 0.2. */
        p.Rp = Rs[j];
        p.initial = VM_INITIAL_ZERO_PRESSURE;
        const double t2 = fit_tau_of(m, r, p, 500);
        printf("uniform R = %g: tau %.2f (ref %.1f), zero_pressure Rp = R: %.1f (ref %.0f)\n",
               Rs[j], t1, tau_empty[j], t2, tau_zp[j]);
        CHECK(fabs(t1 / tau_empty[j] - 1) < 0.02, "uniform R = %g: tau %g vs %g", Rs[j], t1,
              tau_empty[j]);
        CHECK(fabs(t2 / tau_zp[j] - 1) < 0.02, "uniform zero_pressure R = %g: tau %g vs %g",
              Rs[j], t2, tau_zp[j]);
        free(r);
    }
    const int rows_c[] = {0, 8, 16}, rows_b[] = {0, 4, 8, 12, 16},
              rows_a[] = {0, 2, 4, 6, 8, 10, 12, 14, 16};
    const int *rows[3] = {rows_c, rows_b, rows_a};
    const int nrows[3] = {3, 5, 9};
    const double tau_f[3] = {25, 29, 48};
    const char *label[3] = {"0,8,16", "every 4th", "every 2nd"};
    for (int j = 0; j < 3; j++) {
        double *r = fork_r(m, rows[j], nrows[j], 1000);
        const double t = fit_tau_of(m, r, params(VM_INTEGRATOR_CHEBYSHEV, 0.01), 100);
        printf("fork rows %s: tau %.2f (ref %.0f)\n", label[j], t, tau_f[j]);
        CHECK(fabs(t / tau_f[j] - 1) < 0.04, "fork rows %s: tau %g vs %g", label[j], t,
              tau_f[j]);
        free(r);
    }
}

/* Paper's Euler dt = 0.01 vs the exact solution, zero_pressure Rp = 0.2 R = 0.2,
 * t <= 500: docs/model.md §6 says about 5e-3; accept a factor 2 either way. */
static void test_euler_reference(const vm_mesh *m)
{
    double *r = uniform_r(m, 0.2);
    vm_flow_params pe = params(VM_INTEGRATOR_EULER, 0.01), pc = params(VM_INTEGRATOR_CHEBYSHEV, 0.01);
    pe.Rp = pc.Rp = 0.2;
    pe.initial = pc.initial = VM_INITIAL_ZERO_PRESSURE;
    const double d = max_diff(m, r, pe, pc, 500);
    printf("euler dt = 0.01 vs exact, zero_pressure Rp = 0.2, t <= 500: %.3g\n", d);
    CHECK(d > 2.5e-3 && d < 1e-2, "euler max error %g, expected about 5e-3", d);
    free(r);
}

/* Stiff and extreme scenes on a small mesh: accurate or refused with a message. */
static void test_extremes(void)
{
    vm_mesh *m;
    vm_mesh_create(9, 4, &m, NULL);
    const int rows[] = {0, 2};
    double *ru = uniform_r(m, 0.2);
    double *rf6 = fork_r(m, rows, 2, 1e6);
    vm_error err;
    struct {
        const char *name;
        double C, Rc, Rp;
        const double *r;
    } cases[] = {
        {"Rc = 1e-6", 2, 1e-6, 0.001, ru},
        {"ratio = 1e6", 2, 1, 0.001, rf6},
        {"Rp = 1e-9", 2, 1, 1e-9, ru},
    };
    for (int c = 0; c < 3; c++) {
        vm_flow_params a = params(VM_INTEGRATOR_CHEBYSHEV, 0.01), b = params(VM_INTEGRATOR_EXACT, 0.01);
        a.C = b.C = cases[c].C;
        a.Rc = b.Rc = cases[c].Rc;
        a.Rp = b.Rp = cases[c].Rp;
        const double d = max_diff(m, cases[c].r, a, b, 50);
        CHECK(d < 1e-8, "%s: chebyshev vs exact %g", cases[c].name, d);
        /* bdf2 stays finite and close */
        b.integrator = VM_INTEGRATOR_BDF2;
        const double d2 = max_diff(m, cases[c].r, a, b, 50);
        CHECK(d2 < 1e-3, "%s: bdf2 dt = 0.01 vs chebyshev %g", cases[c].name, d2);
    }
    /* C = 1e-6: chebyshev refuses (too stiff), naming bdf2; bdf2 and exact both find the
     * network full (w = 1) at t = 1, since everything relaxes within ~1e-3. */
    {
        vm_flow_params p = params(VM_INTEGRATOR_CHEBYSHEV, 0.01);
        p.C = 1e-6;
        vm_flow *f = NULL;
        vm_status s = vm_flow_create(m, ru, &p, &f, &err);
        CHECK(s == VM_ERR_INVALID && strstr(err.message, "bdf2") && !f, "C = 1e-6 chebyshev: %d %s",
              s, err.message);
        vm_flow_params b = p;
        b.integrator = VM_INTEGRATOR_BDF2;
        vm_flow_params e = p;
        e.integrator = VM_INTEGRATOR_EXACT;
        const double d = max_diff(m, ru, b, e, 10);
        CHECK(d < 1e-8, "C = 1e-6: bdf2 vs exact %g", d);
    }
    free(ru);
    free(rf6);
    vm_mesh_destroy(m);
}

static void test_refusals(void)
{
    vm_mesh *m;
    vm_mesh_create(5, 2, &m, NULL);
    double *r = uniform_r(m, 0.2);
    vm_flow *f = NULL;
    vm_error err;
    vm_flow_params p = vm_flow_params_default();
    p.C = -1;
    CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_ERR_INVALID && !f && strstr(err.message, "C = -1"),
          "negative C: %s", err.message);
    p = vm_flow_params_default();
    p.Rc = NAN;
    CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_ERR_INVALID && strstr(err.message, "Rc"),
          "NaN Rc: %s", err.message);
    p = vm_flow_params_default();
    p.Pp = 0;
    CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_ERR_INVALID && strstr(err.message, "Pp"),
          "Pp = 0: %s", err.message);
    p = vm_flow_params_default();
    p.dt = 0;
    CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_ERR_INVALID, "dt = 0: %s", err.message);
    p = vm_flow_params_default();
    r[3] = -0.1;
    CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_ERR_INVALID && strstr(err.message, "edge 3"),
          "negative R: %s", err.message);
    r[3] = 0.2;
    /* Euler beyond the bound; the bound sits between docs/model.md's 2 C Rc and a bit above. */
    p = params(VM_INTEGRATOR_EULER, 0.01);
    double bound = 0;
    CHECK(vm_flow_stability_bound_of(m, r, &p, &bound, &err) == VM_OK, "%s", err.message);
    CHECK(bound >= 2 * p.C * p.Rc && bound < 2 * p.C * p.Rc * 1.01, "bound %g", bound);
    p.dt = bound * 1.01;
    vm_status s = vm_flow_create(m, r, &p, &f, &err);
    CHECK(s == VM_ERR_UNSTABLE && !f && strstr(err.message, "bdf2"), "euler beyond bound: %s",
          err.message);
    /* ... and just below it Euler is stable: it converges to w = 1. */
    p.dt = bound * 0.999;
    p.output_every = p.dt;
    f = make(m, r, &p);
    if (f) {
        CHECK(vm_flow_advance(f, 4000 * p.dt, &err) == VM_OK, "%s", err.message);
        CHECK(fabs(vm_flow_relative_fluid(f)[0] - 1) < 1e-6, "euler at 0.999 bound: w %g",
              vm_flow_relative_fluid(f)[0]);
        vm_flow_destroy(f);
    }
    /* Time only moves forward; fixed-step times are whole steps. */
    p = params(VM_INTEGRATOR_BDF2, 0.01);
    f = make(m, r, &p);
    if (f) {
        CHECK(vm_flow_advance(f, 1.0, &err) == VM_OK, "%s", err.message);
        CHECK(vm_flow_advance(f, 0.5, &err) == VM_ERR_INVALID, "backward in time accepted");
        CHECK(vm_flow_advance(f, 1.005, &err) == VM_ERR_INVALID, "half step accepted");
        /* 0.01 * 100 steps: no drift, t reported exactly as asked. */
        CHECK(vm_flow_advance(f, 3.0, &err) == VM_OK && vm_flow_time(f) == 3.0, "t = %g",
              vm_flow_time(f));
        vm_flow_destroy(f);
    }
    free(r);
    vm_mesh_destroy(m);
    /* exact refuses meshes too big for dense linear algebra. */
    vm_mesh_create(100, 40, &m, NULL);
    r = uniform_r(m, 0.2);
    p = params(VM_INTEGRATOR_EXACT, 0.01);
    CHECK(vm_flow_create(m, r, &p, &f, &err) == VM_ERR_INVALID && strstr(err.message, "chebyshev"),
          "exact on %d nodes: %s", m->n_nodes, err.message);
    free(r);
    vm_mesh_destroy(m);
    /* The fit refuses a constant series. */
    double t[5] = {1, 2, 3, 4, 5}, y[5] = {1, 1, 1, 1, 1};
    vm_tau_fit fit;
    CHECK(vm_fit_tau(t, y, 5, &fit, &err) != VM_OK, "constant series fitted: tau %g", fit.tau);
}

/* The fit recovers a known exponential. */
static void test_fit(void)
{
    double t[100], y[100];
    for (int i = 0; i < 100; i++) {
        t[i] = i + 1;
        y[i] = 0.9 - 0.7 * exp(-t[i] / 37.0) + 1e-4 * sin(3.0 * i);
    }
    vm_tau_fit fit;
    vm_error err;
    CHECK(vm_fit_tau(t, y, 100, &fit, &err) == VM_OK, "%s", err.message);
    CHECK_NEAR(fit.tau, 37.0, 0.05);
    CHECK_NEAR(fit.a, 0.9, 1e-3);
    CHECK_NEAR(fit.B, 0.7, 1e-3);
    CHECK(fit.residual < 1e-4 && fit.residual > 5e-5, "residual %g", fit.residual);
}

/* Before vm_init the functions that call GSL refuse to run (GSL's default handler would abort
 * the process on an error); afterwards they work. Must run first. */
static void test_init(void)
{
    vm_mesh *m = NULL;
    vm_mesh_create(5, 2, &m, NULL);
    const int n_edges = m ? m->n_edges : 0;
    double *R = malloc(sizeof(double) * (size_t)(n_edges > 0 ? n_edges : 1));
    for (int e = 0; e < n_edges; e++)
        R[e] = 0.2;
    const vm_flow_params p = vm_flow_params_default();
    vm_flow *f = NULL;
    vm_error err;
    vm_error_clear(&err);
    vm_status st = vm_flow_create(m, R, &p, &f, &err);
    CHECK(st == VM_ERR_INVALID && !f && strstr(err.message, "vm_init()"),
          "before vm_init: status %d, '%s'", (int)st, err.message);
    const double t[4] = {1, 2, 3, 4}, y[4] = {0.1, 0.2, 0.25, 0.27};
    vm_tau_fit fit;
    st = vm_fit_tau(t, y, 4, &fit, &err);
    CHECK(st == VM_ERR_INVALID && strstr(err.message, "vm_fit_tau"), "vm_fit_tau before vm_init: %d",
          (int)st);
    vm_init();
    vm_init(); /* a second call changes nothing */
    st = vm_flow_create(m, R, &p, &f, &err);
    CHECK(st == VM_OK && f, "after vm_init: status %d, '%s'", (int)st, err.message);
    vm_flow_destroy(f);
    free(R);
    vm_mesh_destroy(m);
}

int main(void)
{
    test_init();
    test_names();
    test_fit();
    test_single_rc();
    test_two_nodes();
    test_invariants();
    test_orders();
    test_extremes();
    test_refusals();
    vm_mesh *m;
    vm_mesh_create(37, 16, &m, NULL);
    test_default_vs_exact(m);
    test_reference_figures(m);
    test_euler_reference(m);
    vm_mesh_destroy(m);
    return vm_test_summary("flow");
}
