/* The metric curvature (src/inverse/metric.c): the angle deficit of the rest-length metric.
 * - an isometric embedding gives the embedded angle deficit: rest lengths that are the chord
 *   lengths of the flat sheet jiggled in its plane give K = 0, and those of the lattice placed
 *   on a sphere (jiggled off it too) give exactly vm_gaussian_curvature of those positions;
 * - rest lengths that make no triangle are refused;
 * - its vector-Jacobian product against central differences;
 * - the metric forward model, plain and scale-free, end to end (x -> R -> flow -> w -> rest
 *   lengths -> K_metric -> objective) against central differences of the objective;
 * - a short gradient search with it lowers its objective.
 * Meshes 11 x 4 and 37 x 16 (the default; cheap here: no shape is solved). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/analysis.h"
#include "veinmorph/design.h"
#include "veinmorph/inverse_forward.h"
#include "vmtest.h"

static double unit_rand(unsigned long long *state)
{
    *state = *state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*state >> 11) * 0x1.0p-53;
}

static void chord_lengths(const vm_mesh *m, const double *x, double *rest)
{
    for (int e = 0; e < m->n_edges; e++) {
        const double *a = x + 3 * m->edges[2 * e], *b = x + 3 * m->edges[2 * e + 1];
        rest[e] = sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                       (a[2] - b[2]) * (a[2] - b[2]));
    }
}

/* Isometric embeddings: flat (K = 0) and on a sphere (K = the embedded angle deficit). */
static void test_embedded(const vm_mesh *m)
{
    const int N = m->n_nodes, E = m->n_edges;
    double *x = malloc(sizeof(double) * 3 * (size_t)N), *rest = malloc(sizeof(double) * E);
    double *K = malloc(sizeof(double) * N), *Ke = malloc(sizeof(double) * N);
    double *A = malloc(sizeof(double) * N), *Ae = malloc(sizeof(double) * N);
    unsigned long long rs = 7;
    vm_error err;
    /* Flat, every node moved in the plane by up to 0.2 of an edge. */
    for (int v = 0; v < N; v++) {
        x[3 * v] = m->xy[2 * v] + 0.2 * (2 * unit_rand(&rs) - 1);
        x[3 * v + 1] = m->xy[2 * v + 1] + 0.2 * (2 * unit_rand(&rs) - 1);
        x[3 * v + 2] = 0;
    }
    chord_lengths(m, x, rest);
    CHECK(vm_metric_curvature(m, rest, K, NULL, &err) == VM_OK, "%s", err.message);
    double worst = 0, scale = 0;
    for (int v = 0; v < N; v++)
        worst = fmax(worst, fabs(K[v]));
    CHECK(worst < 1e-12, "flat metric: max |K| = %g", worst);
    const double flat_worst = worst;
    /* On a sphere of radius a = 60 (vertical projection; the default sheet reaches 40 from
     * its centre), then moved off it by up to 0.1 in
     * every coordinate: any embedding's chord lengths carry its angle deficit. */
    const double a = 60;
    for (int v = 0; v < N; v++) {
        const double px = m->xy[2 * v], py = m->xy[2 * v + 1];
        x[3 * v] = px + 0.1 * (2 * unit_rand(&rs) - 1);
        x[3 * v + 1] = py + 0.1 * (2 * unit_rand(&rs) - 1);
        x[3 * v + 2] = sqrt(a * a - px * px - py * py) + 0.1 * (2 * unit_rand(&rs) - 1);
    }
    chord_lengths(m, x, rest);
    const vm_surface surf = vm_surface_from_mesh(m);
    CHECK(vm_metric_curvature(m, rest, K, A, &err) == VM_OK, "%s", err.message);
    CHECK(vm_gaussian_curvature(&surf, x, Ke, Ae, &err) == VM_OK, "%s", err.message);
    worst = 0;
    double worst_a = 0;
    for (int v = 0; v < N; v++) {
        worst = fmax(worst, fabs(K[v] - Ke[v]));
        scale = fmax(scale, fabs(Ke[v]));
        worst_a = fmax(worst_a, fabs(A[v] - Ae[v]) / Ae[v]);
    }
    CHECK(scale > 1e-4, "sphere: the embedded curvature is not small (max |K| %g)", scale);
    CHECK(worst <= 1e-11 * scale, "%dx%d sphere: max |K_metric - K_embedded| = %g, max |K| %g",
          m->midline, m->half_rows, worst, scale);
    CHECK(worst_a <= 1e-13, "sphere: areas differ by %g relative", worst_a);
    printf("%dx%d: flat max |K_metric| %.2g; sphere max |K_metric - K_embedded| / max |K| "
           "%.2g\n", m->midline, m->half_rows, flat_worst, worst / scale);
    /* A face whose rest lengths break the triangle inequality. */
    rest[0] = 1e3;
    CHECK(vm_metric_curvature(m, rest, K, NULL, &err) == VM_ERR_NUMERIC &&
              strstr(err.message, "make no triangle"),
          "a broken triangle: %s", err.message);
    free(x);
    free(rest);
    free(K);
    free(Ke);
    free(A);
    free(Ae);
}

/* The vjp against fourth-order central differences on random directions (rest lengths of a
 * grown sheet: 1 + (w_j + w_k) / 2 with random w in [0, 1]). */
static void test_vjp(const vm_mesh *m)
{
    const int N = m->n_nodes, E = m->n_edges;
    double *rest = malloc(sizeof(double) * E), *rp = malloc(sizeof(double) * E);
    double *w = malloc(sizeof(double) * N), *g = malloc(sizeof(double) * N);
    double *K = malloc(sizeof(double) * N), *dr = malloc(sizeof(double) * E);
    double *dir = malloc(sizeof(double) * E);
    unsigned long long rs = 11;
    vm_error err;
    for (int v = 0; v < N; v++) {
        w[v] = unit_rand(&rs);
        g[v] = 2 * unit_rand(&rs) - 1;
    }
    CHECK(vm_rest_lengths(m, w, 1.0, 1.0, rest, &err) == VM_OK, "%s", err.message);
    CHECK(vm_metric_curvature_vjp(m, rest, g, dr, &err) == VM_OK, "%s", err.message);
    double worst = 0;
    for (int trial = 0; trial < 4; trial++) {
        double pred = 0;
        for (int e = 0; e < E; e++) {
            dir[e] = trial < 3 ? 2 * unit_rand(&rs) - 1 : (e == trial * 7 % E);
            pred += dir[e] * dr[e];
        }
        const double h = 1e-3, steps[4] = {2 * h, h, -h, -2 * h}, coef[4] = {-1, 8, -8, 1};
        double fd = 0;
        for (int q = 0; q < 4; q++) {
            for (int e = 0; e < E; e++)
                rp[e] = rest[e] + steps[q] * dir[e];
            vm_metric_curvature(m, rp, K, NULL, NULL);
            double J = 0;
            for (int v = 0; v < N; v++)
                J += g[v] * K[v];
            fd += coef[q] * J;
        }
        fd /= 12 * h;
        const double rel = fabs(fd - pred) / fmax(fabs(pred), 1e-300);
        worst = fmax(worst, rel);
        CHECK(rel <= 1e-7, "%dx%d metric vjp direction %d: %.12g against differences %.12g",
              m->midline, m->half_rows, trial, pred, fd);
    }
    printf("%dx%d: metric curvature vjp against central differences: worst relative %.2g\n",
           m->midline, m->half_rows, worst);
    free(rest);
    free(rp);
    free(w);
    free(g);
    free(K);
    free(dr);
    free(dir);
}

/* The spine and three diagonal veins (the layout bench_gradient's target uses). */
static void diagonal_mask(const vm_mesh *m, unsigned char *mask)
{
    memset(mask, 0, (size_t)m->n_edges);
    for (int k = -m->half_rows; k < m->half_rows; k++)
        mask[vm_mesh_edge(m, vm_mesh_node(m, k, 0), vm_mesh_node(m, k + 1, 0))] = 1;
    const int rows[3] = {-m->half_rows / 2, 0, m->half_rows / 2};
    for (int r = 0; r < 3; r++)
        vm_lattice_draw_segment(m, 0.5 * abs(rows[r]), rows[r] * 0.86602540378443864676,
                                r == 2 ? -60 : 60, 0.6 * m->midline, mask);
}

typedef struct problem {
    vm_space *space;
    vm_space_work *sw;
    vm_target *target;
    vm_forward_model model;
    void *work;
    double *K, *w, *dJ_dK, *dJ_dR;
} problem;

static vm_status objective(problem *p, const double *x, double *obj, double *grad)
{
    vm_error err;
    vm_design *d = NULL;
    vm_status st = vm_space_design(p->space, p->sw, x, &d, &err);
    if (st != VM_OK)
        return st;
    vm_forward_out fo = {.K = p->K, .w = p->w};
    st = p->model.eval(p->work, d, &fo, &err);
    vm_design_destroy(d);
    if (st != VM_OK) {
        fprintf(stderr, "eval: %s\n", err.message);
        return st;
    }
    vm_eval_result res;
    vm_objective_from_fields(p->target, p->K, p->w, &res);
    *obj = res.objective;
    if (!grad)
        return VM_OK;
    vm_objective_gradient(p->target, p->K, p->dJ_dK);
    if ((st = p->model.vjp(p->work, p->dJ_dK, p->dJ_dR, &err)) != VM_OK) {
        fprintf(stderr, "vjp: %s\n", err.message);
        return st;
    }
    vm_space_resistance_vjp(p->space, x, p->dJ_dR, grad);
    return VM_OK;
}

/* Trust region (vm_search_params.move_limit) seen through the trial hook: the largest
 * |x - x0| of the first round's trials (x0 = 0, the uniform network), in units of the bound
 * interval, and every trial's objective in order. */
typedef struct move_probe {
    double width, first_round_max;
    int n;
    double obj[64];
} move_probe;

static vm_status on_move_trial(void *user, const vm_trial *tr, vm_error *err)
{
    (void)err;
    move_probe *p = user;
    if (tr->eval < VM_SEARCH_ROUND)
        for (int j = 0; j < tr->dim; j++)
            p->first_round_max = fmax(p->first_round_max, fabs(tr->x[j]) / p->width);
    if (p->n < 64)
        p->obj[p->n++] = tr->res->objective;
    return VM_OK;
}

/* The target: the metric curvature of the diagonal layout at t, plus a smooth field, so the
 * objective is neither 0 nor flat at the test point. */
static void test_model(const vm_mesh *m, int scale_free, double t)
{
    const int N = m->n_nodes, E = m->n_edges;
    vm_forward_config fc = {.flow = vm_flow_params_default(),
                            .shape = vm_shape_params_default(),
                            .output_every = 1,
                            .warm_every = 1};
    vm_forward_metric_config mc = {.base = &fc, .scale_free = scale_free};
    problem p = {.model = vm_forward_metric(&mc)};
    vm_error err;
    unsigned char *mask = malloc((size_t)E);
    diagonal_mask(m, mask);
    vm_design *d = NULL;
    double *Kt = malloc(sizeof(double) * N);
    p.K = malloc(sizeof(double) * N);
    p.w = malloc(sizeof(double) * N);
    p.dJ_dK = malloc(sizeof(double) * N);
    p.dJ_dR = malloc(sizeof(double) * E);
    for (int v = 0; v < N; v++)
        Kt[v] = 1;
    vm_target *probe = NULL;
    CHECK(vm_target_create(m, 1, &t, NULL, Kt, &probe, &err) == VM_OK, "%s", err.message);
    CHECK(vm_design_from_mask(m, mask, 0.2, 1000, &d, &err) == VM_OK, "%s", err.message);
    CHECK(p.model.create(p.model.config, m, probe, &p.work, &err) == VM_OK, "%s", err.message);
    vm_forward_out fo = {.K = p.K, .w = p.w};
    CHECK(p.model.eval(p.work, d, &fo, &err) == VM_OK, "%s", err.message);
    double kmax = 0;
    for (int v = 0; v < N; v++) {
        kmax = fmax(kmax, fabs(p.K[v]));
        Kt[v] = (scale_free ? 1.0 : 0.5) * p.K[v] + 0.001 * cos(0.3 * m->xy[2 * v]);
    }
    CHECK(kmax > 1e-3, "the diagonal layout's metric is curved (max |K| %g)", kmax);
    p.model.destroy(p.work);
    p.work = NULL;
    vm_target_destroy(probe);
    vm_design_destroy(d);
    CHECK(vm_target_create(m, 1, &t, NULL, Kt, &p.target, &err) == VM_OK, "%s", err.message);
    vm_space_params sp;
    vm_space_params_default(&sp);
    sp.kind = VM_SPACE_EDGES;
    CHECK(vm_space_create(m, &sp, &p.space, &err) == VM_OK, "%s", err.message);
    CHECK(vm_space_work_create(p.space, &p.sw, &err) == VM_OK, "%s", err.message);
    CHECK(p.model.create(p.model.config, m, p.target, &p.work, &err) == VM_OK, "%s",
          err.message);
    double *x = malloc(sizeof(double) * E), *xp = malloc(sizeof(double) * E);
    double *g = malloc(sizeof(double) * E), *dir = malloc(sizeof(double) * E);
    unsigned long long rs = 5;
    double lo, hi;
    vm_space_param_bounds(p.space, 0, &lo, &hi);
    /* Half the box's contrast of the diagonal layout, plus noise. */
    for (int e = 0; e < E; e++)
        x[e] = 0.5 * (mask[e] ? hi : lo) + 0.3 * (2 * unit_rand(&rs) - 1);
    double J0 = NAN;
    CHECK(objective(&p, x, &J0, g) == VM_OK, "objective at x");
    CHECK(J0 > 0.01 && isfinite(J0), "objective %g at the test point", J0);
    double gn = 0;
    for (int e = 0; e < E; e++)
        gn += g[e] * g[e];
    gn = sqrt(gn);
    CHECK(gn > 0 && isfinite(gn), "gradient norm %g", gn);
    double worst = 0;
    for (int trial = 0; trial < 5; trial++) {
        double rn = 0, dn = 0;
        for (int e = 0; e < E; e++) {
            dir[e] = 2 * unit_rand(&rs) - 1;
            rn += dir[e] * dir[e];
        }
        int top = 0;
        for (int e = 0; e < E; e++)
            if (fabs(g[e]) > fabs(g[top]) && (trial < 4 || e != 0))
                top = e;
        for (int e = 0; e < E; e++) {
            dir[e] = trial < 4 ? g[e] / gn + dir[e] / sqrt(rn) : (e == top);
            dn += dir[e] * dir[e];
        }
        double pred = 0;
        for (int e = 0; e < E; e++) {
            dir[e] /= sqrt(dn);
            pred += dir[e] * g[e];
        }
        const double h = 1e-3, steps[4] = {2 * h, h, -h, -2 * h}, coef[4] = {-1, 8, -8, 1};
        double fd = 0;
        for (int q = 0; q < 4; q++) {
            double Jq = NAN;
            for (int e = 0; e < E; e++)
                xp[e] = x[e] + steps[q] * dir[e];
            objective(&p, xp, &Jq, NULL);
            fd += coef[q] * Jq;
        }
        fd /= 12 * h;
        const double rel = fabs(fd - pred) / fmax(fabs(pred), 1e-300);
        worst = fmax(worst, rel);
        CHECK(rel <= 1e-6, "%dx%d %s model, direction %d: gradient %.12g, differences %.12g",
              m->midline, m->half_rows, scale_free ? "scale-free" : "plain", trial, pred, fd);
    }
    printf("%dx%d %s metric model, t = %g: objective %.4f, |grad| %.3g, worst relative "
           "difference against central differences %.2g (4 random + 1 edge)\n",
           m->midline, m->half_rows, scale_free ? "scale-free" : "plain", t, J0, gn, worst);
    /* A short gradient search lowers the objective from the uniform network. */
    vm_search_params sp2;
    vm_search_params_default(&sp2);
    snprintf(sp2.algorithm, sizeof sp2.algorithm, "LD_MMA");
    sp2.n_starts = 1;
    sp2.max_evals = 30;
    sp2.xtol_rel = 0;
    vm_search_summary sum;
    CHECK(vm_search(p.space, p.target, &p.model, &sp2, NULL, &sum, &err) == VM_OK, "%s",
          err.message);
    double J_uniform = NAN;
    memset(x, 0, sizeof(double) * E);
    objective(&p, x, &J_uniform, NULL);
    CHECK(sum.best_objective < 0.8 * J_uniform,
          "30 LD_MMA evaluations: %g, against %g at the uniform network", sum.best_objective,
          J_uniform);
    vm_search_summary_free(&sum);
    /* move_limit = 0.05: the first round stays within 0.05 of the box about x = 0, where
     * MMA's first round without it moves 0.19 to 0.43 of the box (more than twice the limit
     * is asserted); the trust-region search still descends. */
    for (int lim = 0; lim < 2; lim++) {
        move_probe mp = {.width = hi - lo};
        vm_search_hooks hk = {.trial = on_move_trial, .user = &mp};
        sp2.move_limit = lim ? 0.05 : 0;
        sp2.max_evals = 30;
        CHECK(vm_search(p.space, p.target, &p.model, &sp2, &hk, &sum, &err) == VM_OK, "%s",
              err.message);
        if (lim) {
            CHECK(mp.first_round_max <= 0.05 + 1e-12,
                  "move_limit 0.05: the first round moved %g of the box", mp.first_round_max);
            CHECK(sum.best_objective < J_uniform, "move_limit: %g, uniform %g",
                  sum.best_objective, J_uniform);
            CHECK(mp.n == 30, "move_limit: %d evaluations of 30", mp.n);
        } else {
            CHECK(mp.first_round_max > 2 * 0.05,
                  "without move_limit MMA's first round moved only %g of the box",
                  mp.first_round_max);
        }
        printf("%dx%d %s: move_limit %g, first round's largest move %.3g of the box, best "
               "%.4f\n", m->midline, m->half_rows, scale_free ? "scale-free" : "plain",
               sp2.move_limit, mp.first_round_max, sum.best_objective);
        vm_search_summary_free(&sum);
    }
    p.model.destroy(p.work);
    vm_space_work_destroy(p.sw);
    vm_space_destroy(p.space);
    vm_target_destroy(p.target);
    free(mask);
    free(Kt);
    free(p.K);
    free(p.w);
    free(p.dJ_dK);
    free(p.dJ_dR);
    free(x);
    free(xp);
    free(g);
    free(dir);
}

int main(void)
{
    vm_init();
    const int sizes[2][2] = {{11, 4}, {37, 16}};
    for (int k = 0; k < 2; k++) {
        vm_mesh *m = NULL;
        vm_error err;
        if (vm_mesh_create(sizes[k][0], sizes[k][1], &m, &err) != VM_OK) {
            CHECK(0, "%s", err.message);
            continue;
        }
        test_embedded(m);
        test_vjp(m);
        test_model(m, 0, 8);
        test_model(m, 1, 8);
        vm_mesh_destroy(m);
    }
    return vm_test_summary("metric");
}
