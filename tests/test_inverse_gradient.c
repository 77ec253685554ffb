/* The inverse design's exact gradient, end to end: the objective of the edges space through
 * the real forward model (flow network, equilibrium shapes, curvature, relative L2 error),
 * differentiated by the model's vjp and the space's chain rule, against central finite
 * differences of the same objective on random directions and on single edges; then the
 * design-space continuation: an unchanged design reproduces the full path's K, verifications
 * come one in verify_every, and a short gradient search lowers the objective.
 *
 * Meshes: 11 x 4 and (unless VM_TEST_LIGHT is set, as under the sanitizers) the default
 * 37 x 16. Shapes are solved to gtol 1e-11 so that differences of the objective are not
 * drowned in the solver's tolerance. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/design.h"
#include "veinmorph/inverse_forward.h"
#include "vmtest.h"

static double unit_rand(unsigned long long *state)
{
    *state = *state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*state >> 11) * 0x1.0p-53;
}

typedef struct problem {
    const vm_mesh *mesh;
    vm_space *space;
    vm_space_work *sw;
    vm_target *target;
    vm_forward_model model;
    void *work;
    double *K, *w, *dJ_dK, *dJ_dR;
} problem;

/* Objective at x, and (grad != NULL) its gradient dJ/dx. */
static vm_status objective(problem *p, const double *x, double *obj, double *grad,
                           vm_forward_out *fo_out)
{
    vm_error err;
    vm_design *d = NULL;
    vm_status st = vm_space_design(p->space, p->sw, x, &d, &err);
    if (st != VM_OK)
        return st;
    vm_forward_out fo = {.K = p->K, .w = p->w};
    st = p->model.eval(p->work, d, &fo, &err);
    vm_design_destroy(d);
    if (st < 0) {
        fprintf(stderr, "eval: %s\n", err.message);
        return st;
    }
    if (fo_out)
        *fo_out = fo;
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

/* The target: K at time t of a two-level layout no family draws (a few diagonal veins from
 * the spine), so that the objective is nonzero and smooth at the test points. */
static vm_target *diagonal_target(const vm_mesh *m, const vm_forward_config *fc, double t,
                                  unsigned char *mask)
{
    const int E = m->n_edges;
    memset(mask, 0, (size_t)E);
    for (int k = -m->half_rows; k < m->half_rows; k++)
        mask[vm_mesh_edge(m, vm_mesh_node(m, k, 0), vm_mesh_node(m, k + 1, 0))] = 1;
    /* Diagonals up-right from the spine at rows -H/2 and 0, and down-right from H/2. */
    const int rows[3] = {-m->half_rows / 2, 0, m->half_rows / 2};
    for (int r = 0; r < 3; r++)
        vm_lattice_draw_segment(m, 0.5 * abs(rows[r]), rows[r] * 0.86602540378443864676,
                                r == 2 ? -60 : 60, 0.6 * m->midline, mask);
    vm_design *d = NULL;
    vm_error err;
    vm_target *target = NULL;
    if (vm_design_from_mask(m, mask, 0.2, 1000, &d, &err) != VM_OK) {
        fprintf(stderr, "%s\n", err.message);
        return NULL;
    }
    const vm_forward_model model = vm_forward_real(fc);
    const int N = m->n_nodes;
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    for (int v = 0; v < N; v++)
        K[v] = 1;
    vm_target *probe = NULL;
    vm_target_create(m, 1, &t, NULL, K, &probe, NULL);
    void *work = NULL;
    vm_forward_out fo = {.K = K, .w = w};
    if (model.create(model.config, m, probe, &work, &err) == VM_OK &&
        model.eval(work, d, &fo, &err) == VM_OK)
        vm_target_create(m, 1, &t, NULL, K, &target, &err);
    model.destroy(work);
    vm_target_destroy(probe);
    vm_design_destroy(d);
    free(K);
    free(w);
    return target;
}

static void test_mesh(int midline, int half_rows, double t, int n_single, double contrast,
                      double noise)
{
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create(midline, half_rows, &m, &err) != VM_OK)
        return;
    vm_forward_config fc = {.flow = vm_flow_params_default(),
                            .shape = vm_shape_params_default(),
                            .output_every = 1,
                            .warm_every = 1};
    fc.shape.gtol = 1e-11;
    fc.shape.max_iter = 2000;
    problem p = {.mesh = m, .model = vm_forward_real(&fc)};
    unsigned char *mask = malloc((size_t)m->n_edges);
    p.target = diagonal_target(m, &fc, t, mask);
    CHECK(p.target != NULL, "%dx%d: no target", midline, half_rows);
    vm_space_params sp;
    vm_space_params_default(&sp);
    sp.kind = VM_SPACE_EDGES;
    CHECK(vm_space_create(m, &sp, &p.space, &err) == VM_OK, "%s", err.message);
    if (!p.target || !p.space)
        goto out;
    CHECK(vm_space_work_create(p.space, &p.sw, &err) == VM_OK, "%s", err.message);
    CHECK(p.model.create(p.model.config, m, p.target, &p.work, &err) == VM_OK, "%s",
          err.message);
    const int N = m->n_nodes, E = m->n_edges;
    p.K = malloc(sizeof(double) * (size_t)N);
    p.w = malloc(sizeof(double) * (size_t)N);
    p.dJ_dK = malloc(sizeof(double) * (size_t)N);
    p.dJ_dR = malloc(sizeof(double) * (size_t)E);
    double *x = malloc(sizeof(double) * (size_t)E), *xp = malloc(sizeof(double) * (size_t)E);
    double *g = malloc(sizeof(double) * (size_t)E), *dir = malloc(sizeof(double) * (size_t)E);
    unsigned long long rs = 99;
    /* A buckled test point off any symmetry, and not the answer: the target's layout at a
     * fraction of the box's contrast, plus noise. (Near the uniform network the sheet stays
     * nearly flat at these times, where K and its gradient vanish; on the small mesh a
     * weaker contrast leaves the sheet on the flat, unstable equilibrium, whose gradient is
     * refused.) */
    {
        double lo, hi;
        vm_space_param_bounds(p.space, 0, &lo, &hi);
        for (int e = 0; e < E; e++)
            x[e] = contrast * (mask[e] ? hi : lo) + noise * (2 * unit_rand(&rs) - 1);
    }
    double J0;
    CHECK(objective(&p, x, &J0, g, NULL) == VM_OK, "objective and gradient at x");
    CHECK(J0 > 0.05 && isfinite(J0), "%dx%d: objective %g at the test point", midline,
          half_rows, J0);
    double gnorm = 0;
    for (int e = 0; e < E; e++)
        gnorm += g[e] * g[e];
    gnorm = sqrt(gnorm);
    CHECK(gnorm > 0 && isfinite(gnorm), "gradient norm %g", gnorm);
    /* Directions: random unit vectors, and single edges with the largest gradients (a small
     * component would test only the finite difference's noise). */
    int *top = malloc(sizeof(int) * (size_t)n_single);
    for (int j = 0; j < n_single; j++) {
        top[j] = -1;
        for (int e = 0; e < E; e++) {
            int taken = 0;
            for (int q = 0; q < j; q++)
                taken |= top[q] == e;
            if (!taken && (top[j] < 0 || fabs(g[e]) > fabs(g[top[j]])))
                top[j] = e;
        }
    }
    double worst = 0;
    for (int trial = 0; trial < 3 + n_single; trial++) {
        /* Random directions about the gradient (g/|g| plus a random unit vector: a random
         * direction alone sees |g|/sqrt(E), below the differences' noise), and single
         * edges. */
        double rn = 0, dn = 0;
        for (int e = 0; e < E; e++) {
            dir[e] = 2 * unit_rand(&rs) - 1;
            rn += dir[e] * dir[e];
        }
        for (int e = 0; e < E; e++) {
            dir[e] = trial < 3 ? g[e] / gnorm + dir[e] / sqrt(rn) : (e == top[trial - 3]);
            dn += dir[e] * dir[e];
        }
        for (int e = 0; e < E; e++)
            dir[e] /= sqrt(dn);
        /* Fourth-order central differences: truncation ~h^4, and the solver's 1e-13 noise
         * in J over h stays below 1e-9 of the derivatives tested. */
        const double h = 1e-3, steps[4] = {2 * h, h, -h, -2 * h}, coef[4] = {-1, 8, -8, 1};
        double fd = 0;
        for (int q = 0; q < 4; q++) {
            double Jq = NAN;
            for (int e = 0; e < E; e++)
                xp[e] = x[e] + steps[q] * dir[e];
            objective(&p, xp, &Jq, NULL, NULL);
            fd += coef[q] * Jq / (12 * h);
        }
        double an = 0;
        for (int e = 0; e < E; e++)
            an += g[e] * dir[e];
        /* Relative to the gradient's norm (dir is a unit vector), not to this derivative:
         * the difference's error is absolute, J's noise over h (J varies by about 1e-12
         * from one solve of the path to the next), and does not shrink with the component.
         * On a single edge of 37 x 16, 0.2 of |g|, the quotient by the derivative itself
         * swung with h as noise does (5.1e-7, 1.0e-6, 2.9e-7 and 5.8e-6 at h = 2e-3, 1e-3,
         * 5e-4 and 2.5e-4, on an AMD EPYC whose OpenBLAS kernels moved the last bits),
         * while a missing or wrong term in a component is of the component's size. */
        const double rel = fabs(fd - an) / gnorm;
        worst = fmax(worst, rel);
        CHECK(rel <= 1e-6, "%dx%d t = %g, %s %d: analytic %.12g, central difference %.12g, "
              "difference %.2e of |grad|",
              midline, half_rows, t, trial < 3 ? "random direction" : "edge",
              trial < 3 ? trial : top[trial - 3], an, fd, rel);
    }
    printf("gradient check %dx%d (%d edges), t = %g: objective %.6f, |grad| %.4g, worst "
           "difference to central differences %.2e of |grad| over %d directions\n",
           midline, half_rows, E, t, J0, gnorm, worst, 3 + n_single);
    free(top);

    /* Continuation: after a full path, the same design again reproduces K (the Newton
     * solve starts at the equilibrium), a nearby design lands near the full path's answer,
     * and the full path comes back one evaluation in verify_every. */
    {
        vm_forward_config fcc = fc;
        vm_forward_stats fst;
        memset(&fst, 0, sizeof fst);
        fcc.continuation = 1;
        fcc.verify_every = 3;
        fcc.stats = &fst;
        problem q = p;
        q.model = vm_forward_real(&fcc);
        q.work = NULL;
        CHECK(q.model.create(q.model.config, m, p.target, &q.work, &err) == VM_OK, "%s",
              err.message);
        double Jf, Jc, Jn, Jfull;
        vm_forward_out fo;
        q.model.reset(q.work);
        objective(&q, x, &Jf, NULL, &fo);
        CHECK(fo.verified == 1, "first evaluation after a reset follows the full path");
        objective(&q, x, &Jc, NULL, &fo);
        CHECK(fo.verified == 0 && fabs(Jc - Jf) <= 1e-9 * Jf,
              "continuation at the same design: %.12g vs full path %.12g (verified %d)", Jc,
              Jf, fo.verified);
        for (int e = 0; e < E; e++)
            xp[e] = x[e] + 0.01 * dir[e];
        objective(&q, xp, &Jn, NULL, &fo);
        CHECK(fo.verified == 0, "second continuation evaluation");
        objective(&p, xp, &Jfull, NULL, NULL);
        CHECK(fabs(Jn - Jfull) <= 1e-7 * Jfull,
              "continuation to a nearby design: %.12g vs its full path %.12g", Jn, Jfull);
        objective(&q, xp, &Jn, NULL, &fo);
        CHECK(fo.verified == 1 && fo.branch_jump == 0,
              "third evaluation after the full path is a verification (verified %d, jump %d)",
              fo.verified, fo.branch_jump);
        /* The gradient after a continuation evaluation is the full path's gradient. */
        double *g2 = malloc(sizeof(double) * (size_t)E);
        double J2;
        objective(&q, x, &J2, g2, &fo);
        double dmax = 0, gmax = 0;
        for (int e = 0; e < E; e++) {
            dmax = fmax(dmax, fabs(g2[e] - g[e]));
            gmax = fmax(gmax, fabs(g[e]));
        }
        CHECK(fo.verified == 0 && dmax <= 1e-6 * gmax,
              "gradient after continuation: max difference %.3g of max %.3g", dmax, gmax);
        free(g2);
        q.model.destroy(q.work);
        /* The counts the workspace added on destroy: one fresh full path, three continuation
         * evaluations, one verification (its continuation pass and full path), one gradient. */
        CHECK(fst.n_evals == 5 && fst.n_fresh == 1 && fst.n_continuation == 3 &&
                  fst.n_verify == 1 && fst.n_fallback == 0 && fst.n_jumps == 0 &&
                  fst.n_vjp == 1,
              "forward stats: %ld evaluations (%ld fresh, %ld continuation, %ld verify, %ld "
              "fallback, %ld jumps), %ld gradients",
              fst.n_evals, fst.n_fresh, fst.n_continuation, fst.n_verify, fst.n_fallback,
              fst.n_jumps, fst.n_vjp);
        /* Newton's counts: the same design again converges at once (no iteration at all);
         * a full path solves every output time up to t. */
        CHECK(fst.newton_full >= (long)t && fst.factor_full > 0 && fst.newton_continuation >= 1,
              "forward stats: %ld Newton iterations on full paths (%ld factorisations), %ld in "
              "continuation passes", fst.newton_full, fst.factor_full, fst.newton_continuation);
        const double parts[] = {fst.cpu_flow,        fst.cpu_continuation,
                                fst.cpu_verify_continuation, fst.cpu_full_verify,
                                fst.cpu_full_fallback, fst.cpu_full_fresh,
                                fst.cpu_full_setup,  fst.cpu_vjp_shape,
                                fst.cpu_vjp_flow,    fst.cpu_check};
        int ok = fst.cpu_full_fresh > 0 && fst.cpu_full_verify > 0 && fst.cpu_vjp_shape > 0 &&
                 fst.cpu_full_fallback == 0;
        for (size_t k = 0; k < sizeof parts / sizeof parts[0]; k++)
            ok = ok && parts[k] >= 0 && isfinite(parts[k]);
        CHECK(ok, "forward stats: CPU fresh %.3g, verify %.3g, fallback %.3g, gradient %.3g s",
              fst.cpu_full_fresh, fst.cpu_full_verify, fst.cpu_full_fallback, fst.cpu_vjp_shape);
        /* The anchor (continuation_last = 0, the default): after a step to a worse design, the next continuation solve
         * starts from the best state since the full path, not from the worse one. Back at x
         * that start is x's own equilibrium, so Newton needs no step at all (from the worse
         * design's state, without the anchor, it does). */
        for (int anchor = 0; anchor <= 1; anchor++) {
            vm_forward_config fca = fcc;
            fca.verify_every = 100;
            fca.continuation_last = !anchor;
            problem qa = p;
            qa.model = vm_forward_real(&fca);
            long its[2];
            double Ja = 0, Jb = 0, Jback = 0;
            /* Twice from a fresh workspace (the counts are added on destroy): full path at x,
             * a step away, and (the second time) back at x. */
            for (int pass = 0; pass < 2; pass++) {
                vm_forward_stats ast;
                memset(&ast, 0, sizeof ast);
                fca.stats = &ast;
                qa.work = NULL;
                CHECK(qa.model.create(qa.model.config, m, p.target, &qa.work, &err) == VM_OK,
                      "%s", err.message);
                objective(&qa, x, &Ja, NULL, &fo);
                /* uphill: along the gradient, 0.3 in its largest component */
                double gm = 0;
                for (int e = 0; e < E; e++)
                    gm = fmax(gm, fabs(g[e]));
                for (int e = 0; e < E; e++)
                    xp[e] = x[e] + 0.3 * g[e] / gm;
                objective(&qa, xp, &Jb, NULL, &fo);
                if (pass)
                    objective(&qa, x, &Jback, NULL, &fo);
                qa.model.destroy(qa.work);
                its[pass] = ast.newton_continuation;
            }
            const long its_back = its[1] - its[0];
            CHECK(Jb > Ja, "the anchor test needs a worse design: %.6g after the step, %.6g at x",
                  Jb, Ja);
            CHECK(anchor ? its_back == 0 && fabs(Jback - Ja) <= 1e-12 * Ja : its_back > 0,
                  "anchor %d: back at x after a worse step (%.6g > %.6g): %ld Newton "
                  "iterations, objective %.12g vs %.12g",
                  anchor, Jb, Ja, its_back, Jback, Ja);
        }
        /* Two workspaces add up. */
        vm_forward_stats sum2 = fst;
        vm_forward_stats_add(&sum2, &fst);
        CHECK(sum2.n_evals == 10 && sum2.newton_full == 2 * fst.newton_full &&
                  sum2.cpu_full_fresh == 2 * fst.cpu_full_fresh,
              "vm_forward_stats_add");
    }
    free(x);
    free(xp);
    free(g);
    free(dir);
out:
    p.model.destroy(p.work);
    vm_space_work_destroy(p.sw);
    vm_space_destroy(p.space);
    vm_target_destroy(p.target);
    free(p.K);
    free(p.w);
    free(p.dJ_dK);
    free(p.dJ_dR);
    free(mask);
    vm_mesh_destroy(m);
}

int main(void)
{
    vm_init();
    if (!getenv("VM_GRAD_ONLY_BIG"))
        test_mesh(11, 4, 8, 3, 1.0, 0.4);
    if (!getenv("VM_TEST_LIGHT"))
        test_mesh(37, 16, 10, 2, 0.6, 0.2);
    return vm_test_summary("inverse_gradient");
}
