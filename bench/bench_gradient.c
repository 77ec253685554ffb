/* Benchmark of the gradient inverse design in the edges space (prints figures; never fails on
 * timing). Default mesh (37 x 16), one target time t = 10; the target is K of a two-level
 * layout that no family draws: the spine plus three diagonal veins from it.
 *   --timing      one full-path evaluation, one continuation evaluation, one gradient (vjp),
 *                 medians of repeats on one core, and the ratio gradient / forward;
 *   --recovery    the search from the uniform network (start 0) with each gradient algorithm
 *                 and continuation, --seconds S each (default 120 s), and the full-path error
 *                 of the best layout found; --masks adds the fork family and 4 segments with
 *                 GN_CRS2_LM (2 T starts on --threads T, default 2); --fork-b adds fork_b's
 *                 K at t = 10 as a second target; --csv FILE logs every trial (elapsed,
 *                 objective, verified) for analysis/plot_error_time.py;
 *   --reach       the best error a short search reaches for the presets (bowl, saddle,
 *                 alternating) at five amplitudes 1e-4 .. 1e-2, at t = 10 and 25
 *                 (--seconds S per row, default 60; --reach-t10: t = 10 only);
 *   --from-fork-c the edges searches start at fork_c's layout instead of the uniform one;
 *   --starts S    edges rows: S starts (start s > 0 perturbed by 0.1 of the box) on --threads;
 *   --verify-every V  edges rows: a full path every V evaluations (default 10);
 *   --evals N     at most N evaluations per start (with a large --seconds: a budget that the
 *                 load of a shared machine does not change);
 *   --restart     edges rows: NLopt restarts from the best verified point after a branch
 *                 jump or a stall (vm_search_params.restart);
 *   --escape 0|1  the saddle escape of the shape solver (mechanics.escape), default 1;
 *   --diagnose    the lowest Hessian eigenvalue along the uniform, diagonal and fork_b paths,
 *                 and every failed evaluation of --diagnose-evals N evaluations of LD_MMA
 *                 (fork_b, saddle 1e-3) and LD_CCSAQ (diagonal); N < 0: the objective along
 *                 the steepest descent from the start instead.
 * usage: bench_gradient [--timing] [--recovery] [--reach] [--seconds S] [--threads T]
 *                       [--algorithms A,B,...] [--mesh M H]  (no mode: --timing) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "veinmorph/design.h"
#include "veinmorph/inverse_forward.h"
#include "model/clock.h"

/* CPU time of the process (all threads), for figures on a shared machine. */
static double cpu_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_d(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_d);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void die(const char *what, const vm_error *err)
{
    fprintf(stderr, "bench_gradient: %s: %s\n", what, err ? err->message : "failed");
    exit(1);
}

/* The spine plus three diagonal veins (rows -H/2 and 0 up-right, H/2 down-right). */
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

/* K of the design at time t (a full path), as a target. */
static vm_target *target_of(const vm_mesh *m, const vm_forward_config *fc, const vm_design *d,
                            double t)
{
    const int N = m->n_nodes;
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    for (int v = 0; v < N; v++)
        K[v] = 1;
    vm_target *probe = NULL, *out = NULL;
    vm_error err;
    vm_target_create(m, 1, &t, NULL, K, &probe, NULL);
    const vm_forward_model model = vm_forward_real(fc);
    void *work = NULL;
    vm_forward_out fo = {.K = K, .w = w};
    if (model.create(model.config, m, probe, &work, &err) != VM_OK ||
        model.eval(work, d, &fo, &err) != VM_OK ||
        vm_target_create(m, 1, &t, NULL, K, &out, &err) != VM_OK)
        die("target", &err);
    model.destroy(work);
    vm_target_destroy(probe);
    free(K);
    free(w);
    return out;
}

static vm_space *edges_space(const vm_mesh *m)
{
    vm_space_params sp;
    vm_space_params_default(&sp);
    sp.kind = VM_SPACE_EDGES;
    vm_space *space = NULL;
    vm_error err;
    if (vm_space_create(m, &sp, &space, &err) != VM_OK)
        die("space", &err);
    return space;
}

/* The full-path objective of layout x (what `veinmorph run` of the written design gives). */
static double verified_objective(const vm_mesh *m, const vm_space *space,
                                 const vm_forward_config *fc, const vm_target *t,
                                 const double *x)
{
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    vm_space_work *sw = NULL;
    vm_design *d = NULL;
    void *work = NULL;
    vm_error err;
    double *K = malloc(sizeof(double) * (size_t)m->n_nodes);
    double *w = malloc(sizeof(double) * (size_t)m->n_nodes);
    vm_forward_out fo = {.K = K, .w = w};
    vm_eval_result res = {.objective = NAN};
    if (vm_space_work_create(space, &sw, &err) == VM_OK &&
        vm_space_design(space, sw, x, &d, &err) == VM_OK &&
        model.create(model.config, m, t, &work, &err) == VM_OK &&
        model.eval(work, d, &fo, &err) == VM_OK)
        vm_objective_from_fields(t, K, w, &res);
    model.destroy(work);
    vm_design_destroy(d);
    vm_space_work_destroy(sw);
    free(K);
    free(w);
    return res.objective;
}

static void timing(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                   const unsigned char *mask)
{
    vm_space *space = edges_space(m);
    vm_space_work *sw = NULL;
    vm_error err;
    if (vm_space_work_create(space, &sw, &err) != VM_OK)
        die("space work", &err);
    const int N = m->n_nodes, E = m->n_edges;
    double lo, hi;
    vm_space_param_bounds(space, 0, &lo, &hi);
    double *x = malloc(sizeof(double) * (size_t)E), *g = malloc(sizeof(double) * (size_t)E);
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    double *dK = malloc(sizeof(double) * (size_t)N), *dR = malloc(sizeof(double) * (size_t)E);
    unsigned long long rs = 7;
    for (int e = 0; e < E; e++) {
        rs = rs * 6364136223846793005ULL + 1442695040888963407ULL;
        const double u = (double)(rs >> 11) * 0x1.0p-53;
        x[e] = 0.6 * (mask[e] ? hi : lo) + 0.2 * (2 * u - 1);
    }
    vm_forward_config cc = *fc;
    cc.continuation = 1;
    cc.verify_every = 1000000;
    const vm_forward_model model = vm_forward_real(&cc);
    void *work = NULL;
    if (model.create(model.config, m, t, &work, &err) != VM_OK)
        die("model", &err);
    vm_forward_out fo = {.K = K, .w = w};
    enum { R = 5 };
    double t_full[3], t_cont[R], t_grad[R], t_both[R];
    vm_design *d = NULL;
    for (int r = 0; r < 3; r++) {
        model.reset(work);
        vm_space_design(space, sw, x, &d, &err);
        const double t0 = vm_clock_seconds();
        if (model.eval(work, d, &fo, &err) < 0)
            die("full path", &err);
        t_full[r] = vm_clock_seconds() - t0;
        vm_design_destroy(d);
    }
    int solves = 0;
    for (int r = 0; r < R; r++) {
        /* A small step, as between consecutive iterates. */
        for (int e = 0; e < E; e += 7)
            x[e] += 1e-3 * ((r + e) % 3 - 1);
        vm_space_design(space, sw, x, &d, &err);
        double t0 = vm_clock_seconds();
        if (model.eval(work, d, &fo, &err) < 0)
            die("continuation", &err);
        t_cont[r] = vm_clock_seconds() - t0;
        solves += fo.n_solves;
        vm_eval_result res;
        vm_objective_from_fields(t, K, w, &res);
        vm_objective_gradient(t, K, dK);
        t0 = vm_clock_seconds();
        if (model.vjp(work, dK, dR, &err) != VM_OK)
            die("gradient", &err);
        vm_space_resistance_vjp(space, x, dR, g);
        t_grad[r] = vm_clock_seconds() - t0;
        t_both[r] = t_cont[r] + t_grad[r];
        vm_design_destroy(d);
        if (fo.verified)
            printf("(evaluation %d followed the full path: continuation did not converge)\n", r);
    }
    const double mf = median(t_full, 3), mc = median(t_cont, R), mg = median(t_grad, R),
                 mb = median(t_both, R);
    printf("| mesh | full-path evaluation | continuation evaluation | gradient (vjp) | "
           "continuation + gradient | gradient / full path | gradient / continuation |\n");
    printf("|---|---|---|---|---|---|---|\n");
    printf("| %dx%d, t = 10, %d edges | %.3f s | %.3f s | %.3f s | %.3f s | %.2f | %.2f |\n",
           m->midline, m->half_rows, E, mf, mc, mg, mb, mg / mf, mg / mc);
    printf("(medians: 3 full paths, %d continuation evaluations with %d shape solves in all)\n",
           R, solves);
    model.destroy(work);
    vm_space_work_destroy(sw);
    vm_space_destroy(space);
    free(x);
    free(g);
    free(K);
    free(w);
    free(dK);
    free(dR);
}

/* --diagnose (a): the path t = 0..t_end of a design as `veinmorph run` follows it, and at
 * each output time the lowest Hessian eigenvalue off the six rigid motions (inverse
 * iteration, vm_shape_lowest_mode), the bending fraction of the energy and max |z|. */
static void diagnose_path(const vm_mesh *m, const vm_forward_config *fc, const char *label,
                          const double *resistance, int t_end)
{
    vm_flow *flow = NULL;
    vm_shape *shape = NULL;
    vm_error err;
    if (vm_flow_create(m, resistance, &fc->flow, &flow, &err) != VM_OK ||
        vm_shape_create(m, &fc->shape, &shape, &err) != VM_OK)
        die("diagnose", &err);
    const int n = 3 * m->n_nodes;
    double *vec = malloc(sizeof(double) * (size_t)n);
    printf("\n%s: path t = 0..%d\n| t | converged | energy | bend / energy | max |z| | "
           "lowest eigenvalue off rigid | residual | stable (adjoint's test) | shift | "
           "inverse iterations | lowest mode's max |dz| / max |d| |\n"
           "|---|---|---|---|---|---|---|---|---|---|---|\n",
           label, t_end);
    for (int t = 0; t <= t_end; t++) {
        if (vm_flow_advance(flow, t, &err) != VM_OK ||
            vm_shape_set_fluid(shape, vm_flow_relative_fluid(flow), &err) != VM_OK)
            die("diagnose flow", &err);
        vm_shape_report rep;
        if (vm_shape_relax(shape, &rep, &err) < 0)
            die("diagnose relax", &err);
        vm_shape_mode_report mr;
        if (vm_shape_lowest_mode(shape, 2000, 1e-5, 0, vec, &mr, &err) != VM_OK)
            die("diagnose mode", &err);
        const double *x = vm_shape_positions(shape);
        double zmax = 0, dmax = 0, dzmax = 0;
        for (int v = 0; v < m->n_nodes; v++) {
            zmax = fmax(zmax, fabs(x[3 * v + 2]));
            dzmax = fmax(dzmax, fabs(vec[3 * v + 2]));
            for (int a = 0; a < 3; a++)
                dmax = fmax(dmax, fabs(vec[3 * v + a]));
        }
        printf("| %d | %d | %.10g | %.3g | %.3g | %.4g | %.2g | %d | %.2g | %d | %.3f |\n", t,
               rep.converged, rep.energy, rep.energy > 0 ? rep.energy_bend / rep.energy : 0.0,
               zmax, mr.lambda, mr.residual, mr.stable, mr.shift, mr.iterations,
               dmax > 0 ? dzmax / dmax : 0.0);
        fflush(stdout);
    }
    free(vec);
    vm_shape_destroy(shape);
    vm_flow_destroy(flow);
}

/* --diagnose (b): the real model, printing every failed evaluation's or gradient's error. */
typedef struct loud_work {
    const vm_forward_model *inner;
    void *work;
    long evals, failed_eval, failed_vjp;
} loud_work;
static const vm_forward_model *loud_inner;
static loud_work *loud_last;

static vm_status loud_create(const void *config, const vm_mesh *mesh, const vm_target *target,
                             void **work, vm_error *err)
{
    (void)config;
    loud_work *l = calloc(1, sizeof *l);
    l->inner = loud_inner;
    vm_status st = l->inner->create(l->inner->config, mesh, target, &l->work, err);
    *work = l;
    loud_last = l;
    return st;
}
static vm_status loud_eval(void *work, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    loud_work *l = work;
    l->evals++;
    vm_status st = l->inner->eval(l->work, d, out, err);
    if (st < 0) {
        l->failed_eval++;
        printf("  evaluation %ld failed: %s\n", l->evals, err->message);
    }
    return st;
}
static vm_status loud_vjp(void *work, const double *dK, double *dR, vm_error *err)
{
    loud_work *l = work;
    vm_status st = l->inner->vjp(l->work, dK, dR, err);
    if (st != VM_OK) {
        l->failed_vjp++;
        printf("  gradient of evaluation %ld failed: %s\n", l->evals, err->message);
    }
    return st;
}
static void loud_destroy(void *work)
{
    loud_work *l = work;
    if (!l)
        return;
    l->inner->destroy(l->work);
    printf("  (%ld evaluations, %ld failed forward, %ld failed gradients)\n", l->evals,
           l->failed_eval, l->failed_vjp);
    free(l);
}
static void loud_reset(void *work)
{
    loud_work *l = work;
    l->inner->reset(l->work);
}

static void diagnose_search(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                            const char *label, const char *alg, int max_evals,
                            const double *x0)
{
    vm_space *space = edges_space(m);
    vm_forward_config cc = *fc;
    cc.continuation = 1;
    cc.verify_every = 10;
    const vm_forward_model real = vm_forward_real(&cc);
    loud_inner = &real;
    const vm_forward_model model = {loud_create, loud_eval, loud_destroy, &cc, loud_vjp,
                                    loud_reset};
    vm_search_params p;
    vm_search_params_default(&p);
    snprintf(p.algorithm, sizeof p.algorithm, "%s", alg);
    p.n_starts = 1;
    p.max_evals = max_evals;
    p.n_threads = 1;
    p.xtol_rel = 0;
    p.start_x = x0;
    printf("\n%s, %s, %d evaluations from %s:\n", label, alg, max_evals,
           x0 ? "fork_c's layout" : "the uniform network");
    vm_search_summary s;
    vm_error err;
    if (vm_search(space, t, &model, &p, NULL, &s, &err) < 0)
        die(alg, &err);
    printf("  best verified %.4f, %ld evaluations, %ld failed, %.1f s\n", s.best_objective,
           s.n_evals, s.n_failed, s.wall);
    vm_search_summary_free(&s);
    vm_space_destroy(space);
}

/* --diagnose (c): objective and gradient at x (full path), then the full-path objective
 * along the steepest-descent direction, steps scaled so the largest change is `frac` of the
 * box half-width. */
static void diagnose_line(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                          const char *label, const double *x_in)
{
    vm_space *space = edges_space(m);
    vm_space_work *sw = NULL;
    vm_error err;
    if (vm_space_work_create(space, &sw, &err) != VM_OK)
        die("space work", &err);
    const int N = m->n_nodes, E = m->n_edges;
    double lo, hi;
    vm_space_param_bounds(space, 0, &lo, &hi);
    double *x = calloc((size_t)E, sizeof(double)), *g = malloc(sizeof(double) * (size_t)E);
    double *xt = malloc(sizeof(double) * (size_t)E);
    double *K = malloc(sizeof(double) * (size_t)N), *w = malloc(sizeof(double) * (size_t)N);
    double *dK = malloc(sizeof(double) * (size_t)N), *dR = malloc(sizeof(double) * (size_t)E);
    if (x_in)
        memcpy(x, x_in, sizeof(double) * (size_t)E);
    vm_forward_config full = *fc;
    full.continuation = 0;
    const vm_forward_model model = vm_forward_real(&full);
    void *work = NULL;
    if (model.create(model.config, m, t, &work, &err) != VM_OK)
        die("model", &err);
    vm_forward_out fo = {.K = K, .w = w};
    vm_design *d = NULL;
    vm_space_design(space, sw, x, &d, &err);
    if (model.eval(work, d, &fo, &err) < 0)
        die("eval", &err);
    vm_design_destroy(d);
    vm_eval_result res;
    vm_objective_from_fields(t, K, w, &res);
    double kn = 0, ktn = 0, wmin = 1e300, wmax = -1e300;
    for (int v = 0; v < N; v++) {
        kn += K[v] * K[v];
        ktn += t->K[v] * t->K[v];
        wmin = fmin(wmin, w[v]);
        wmax = fmax(wmax, w[v]);
    }
    vm_objective_gradient(t, K, dK);
    if (model.vjp(work, dK, dR, &err) != VM_OK)
        die("vjp", &err);
    vm_space_resistance_vjp(space, x, dR, g);
    double gn = 0, gi = 0;
    for (int e = 0; e < E; e++) {
        gn += g[e] * g[e];
        gi = fmax(gi, fabs(g[e]));
    }
    printf("\n%s: objective %.6f, |K| %.3g, |K*| %.3g, w in [%.3g, %.3g], |grad| %.3g, "
           "|grad|_inf %.3g\n| step (largest change / box half-width) | objective | "
           "predicted |\n|---|---|---|\n",
           label, res.objective, sqrt(kn), sqrt(ktn), wmin, wmax, sqrt(gn), gi);
    const double fracs[5] = {0.01, 0.03, 0.1, 0.3, 1.0};
    for (int k = 0; k < 5; k++) {
        const double a = fracs[k] * 0.5 * (hi - lo) / gi;
        for (int e = 0; e < E; e++) {
            const double v = x[e] - a * g[e];
            xt[e] = v < lo ? lo : v > hi ? hi : v;
        }
        vm_space_design(space, sw, xt, &d, &err);
        vm_eval_result r2 = {.objective = NAN};
        if (model.eval(work, d, &fo, &err) >= 0)
            vm_objective_from_fields(t, K, w, &r2);
        vm_design_destroy(d);
        printf("| %.2f | %.6f | %.6f |\n", fracs[k], r2.objective, res.objective - a * gn);
        fflush(stdout);
    }
    model.destroy(work);
    vm_space_work_destroy(sw);
    vm_space_destroy(space);
    free(x);
    free(g);
    free(xt);
    free(K);
    free(w);
    free(dK);
    free(dR);
}

typedef struct progress {
    double first_hit_t;
    long n, first_hit_n;
    long verified, jumps;
    FILE *csv;            /* one row per trial, or NULL */
    const char *label, *space, *alg;
} progress;

static vm_status on_trial(void *user, const vm_trial *tr, vm_error *err)
{
    (void)err;
    progress *p = user;
    p->n++;
    p->verified += tr->res->verified;
    p->jumps += tr->res->branch_jump;
    if (p->csv)
        fprintf(p->csv, "%s,%s,%s,%d,%d,%.4f,%.10g,%d\n", p->label, p->space, p->alg, tr->start,
                tr->eval, tr->elapsed, tr->res->objective, tr->res->verified);
    if (p->first_hit_t < 0 && tr->res->verified && tr->res->objective <= 0.05) {
        p->first_hit_t = tr->elapsed;
        p->first_hit_n = p->n;
    }
    return VM_OK;
}

/* One search from the uniform network; prints a table row. */
static FILE *csv_out;
static const double *start_x; /* edges rows: the first start (NULL: the uniform network) */
static int edges_starts = 1;  /* edges rows: starts (start s > 0 perturbed), --starts */
static int verify_every = 10; /* edges rows: --verify-every */
static int restart = 0;       /* edges rows: --restart (vm_search_params.restart) */
static int max_evals = 100000; /* every row: --evals (with a large --seconds, a noise-free
                                  budget on a loaded machine) */

/* One search; prints a table row. kind: the edges space (continuation on, start 0 the
 * uniform network) or a mask space (fork family or 4 segments, full paths, uniform random
 * starts, verified by construction). */
static void search_row(const vm_mesh *m, const vm_forward_config *fc, const vm_target *t,
                       const char *label, const char *alg, double seconds, int threads,
                       int starts, vm_space_kind kind)
{
    vm_space *space = NULL;
    vm_forward_config cc = *fc;
    if (kind == VM_SPACE_EDGES) {
        space = edges_space(m);
        cc.continuation = 1;
        cc.verify_every = verify_every;
        starts = edges_starts;
    } else {
        vm_space_params spp;
        vm_space_params_default(&spp);
        spp.kind = kind;
        vm_error e;
        if (vm_space_create(m, &spp, &space, &e) != VM_OK)
            die("space", &e);
    }
    const vm_forward_model model = vm_forward_real(&cc);
    vm_search_params p;
    vm_search_params_default(&p);
    snprintf(p.algorithm, sizeof p.algorithm, "%s", alg);
    p.n_starts = starts;
    p.max_evals = max_evals;
    p.max_time = seconds;
    p.n_threads = threads;
    p.xtol_rel = 0;
    if (kind == VM_SPACE_EDGES) {
        p.start_x = start_x;
        p.restart = restart;
    }
    progress pr = {.first_hit_t = -1,
                   .csv = csv_out,
                   .label = label,
                   .space = vm_space_kind_name(kind),
                   .alg = alg};
    vm_search_hooks h = {.trial = on_trial, .user = &pr};
    vm_search_summary s;
    vm_error err;
    const double cpu0 = cpu_seconds();
    const vm_status st = vm_search(space, t, &model, &p, &h, &s, &err);
    const double cpu = cpu_seconds() - cpu0;
    if (st < 0)
        die(alg, &err);
    const double ver = kind == VM_SPACE_EDGES ? verified_objective(m, space, fc, t, s.best_x)
                                              : s.best_objective;
    char first[48] = "never";
    if (pr.first_hit_t >= 0)
        snprintf(first, sizeof first, "%.1f s (%ld evals)", pr.first_hit_t, pr.first_hit_n);
    printf("| %-22s | %-8s | %-10s | %8.4f | %8.4f | %5ld (%ld full path, %ld branch jumps, "
           "%ld failed, %ld restarts) | %6.1f s (CPU %.1f s) | %s |\n",
           label, vm_space_kind_name(kind), alg, s.best_objective, ver, s.n_evals, pr.verified,
           pr.jumps, s.n_failed, s.n_restarts, s.wall, cpu, first);
    fflush(stdout);
    vm_search_summary_free(&s);
    vm_space_destroy(space);
}

int main(int argc, char **argv)
{
    vm_init();
    int do_timing = 0, do_recovery = 0, do_reach = 0, threads = 2, midline = 37, half = 16;
    int with_masks = 0, two_targets = 0, reach_times = 2, from_fork_c = 0, do_diagnose = 0;
    int diagnose_evals = 30, escape = 1;
    double seconds = -1;
    const char *algs = "LD_MMA,LD_CCSAQ,LD_LBFGS,LD_SLSQP";
    for (int a = 1; a < argc; a++) {
        if (!strcmp(argv[a], "--timing"))
            do_timing = 1;
        else if (!strcmp(argv[a], "--recovery"))
            do_recovery = 1;
        else if (!strcmp(argv[a], "--reach"))
            do_reach = 1;
        else if (!strcmp(argv[a], "--seconds") && a + 1 < argc)
            seconds = atof(argv[++a]);
        else if (!strcmp(argv[a], "--threads") && a + 1 < argc)
            threads = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--algorithms") && a + 1 < argc)
            algs = argv[++a];
        else if (!strcmp(argv[a], "--masks"))
            with_masks = 1;
        else if (!strcmp(argv[a], "--fork-b"))
            two_targets = 1;
        else if (!strcmp(argv[a], "--reach-t10"))
            reach_times = 1;
        else if (!strcmp(argv[a], "--from-fork-c"))
            from_fork_c = 1;
        else if (!strcmp(argv[a], "--escape") && a + 1 < argc)
            escape = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--restart"))
            restart = 1;
        else if (!strcmp(argv[a], "--evals") && a + 1 < argc)
            max_evals = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--starts") && a + 1 < argc)
            edges_starts = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--verify-every") && a + 1 < argc)
            verify_every = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--diagnose"))
            do_diagnose = 1;
        else if (!strcmp(argv[a], "--diagnose-evals") && a + 1 < argc)
            diagnose_evals = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--csv") && a + 1 < argc) {
            csv_out = fopen(argv[++a], "w");
            if (!csv_out) {
                fprintf(stderr, "bench_gradient: cannot write %s\n", argv[a]);
                return 1;
            }
            fprintf(csv_out, "target,space,algorithm,start,eval,elapsed,objective,verified\n");
        }
        else if (!strcmp(argv[a], "--mesh") && a + 2 < argc) {
            midline = atoi(argv[++a]);
            half = atoi(argv[++a]);
        } else {
            fprintf(stderr, "usage: bench_gradient [--timing] [--recovery [--masks] [--fork-b]] "
                            "[--reach [--reach-t10]] [--from-fork-c] [--seconds S] [--threads T] "
                            "[--algorithms A,B] [--mesh M H] [--csv FILE] [--starts S] "
                            "[--verify-every V] [--evals N] [--restart] [--escape 0|1] [--diagnose] "
                            "[--diagnose-evals N]\n");
            return 2;
        }
    }
    if (!do_timing && !do_recovery && !do_reach && !do_diagnose)
        do_timing = 1;
    if (threads < 1 || midline < 3 || half < 1 || edges_starts < 1 || verify_every < 1 ||
        max_evals < 1 ||
        (escape != 0 && escape != 1)) {
        fprintf(stderr, "bench_gradient: bad --threads or --mesh\n");
        return 2;
    }
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create(midline, half, &m, &err) != VM_OK)
        die("mesh", &err);
    vm_forward_config fc = {.flow = vm_flow_params_default(),
                            .shape = vm_shape_params_default(),
                            .output_every = 1,
                            .warm_every = 1};
    /* The saddle escape (mechanics.escape) on unless --escape 0: the target's own path too. */
    fc.shape.escape = escape;
    unsigned char *mask = malloc((size_t)m->n_edges);
    diagonal_mask(m, mask);
    vm_design *d = NULL;
    if (vm_design_from_mask(m, mask, 0.2, 1000, &d, &err) != VM_OK)
        die("design", &err);
    vm_target *t = target_of(m, &fc, d, 10);
    /* --from-fork-c: the edges searches start at fork_c's layout (spine, rows 0 +-8 +-16) on
     * the corners of the box, a sheet that buckles, instead of the near-flat uniform one. */
    double *x_fork = NULL;
    if (from_fork_c) {
        vm_design_params fp;
        vm_design_params_default(&fp);
        fp.family = VM_FAMILY_FORK;
        fp.spine = 1;
        fp.n_rows = 0;
        for (int k = 0; k <= m->half_rows; k += 8)
            fp.rows[fp.n_rows++] = k;
        vm_design *dfc = NULL;
        if (vm_design_build(m, &fp, &dfc, &err) != VM_OK)
            die("fork_c", &err);
        const double half = 0.5 * log(1000.0);
        x_fork = malloc(sizeof(double) * (size_t)m->n_edges);
        for (int e = 0; e < m->n_edges; e++)
            x_fork[e] = dfc->major[e] ? half : -half;
        vm_design_destroy(dfc);
        start_x = x_fork;
    }
    if (do_timing)
        timing(m, &fc, t, mask);
    if (do_diagnose) {
        vm_space *space = edges_space(m);
        vm_space_work *sw = NULL;
        vm_design *du = NULL;
        double *x0 = calloc((size_t)m->n_edges, sizeof(double));
        if (vm_space_work_create(space, &sw, &err) != VM_OK ||
            vm_space_design(space, sw, x0, &du, &err) != VM_OK)
            die("uniform", &err);
        if (diagnose_evals >= 0) {
            diagnose_path(m, &fc, "uniform network (edges x = 0)", du->resistance, 10);
            diagnose_path(m, &fc, "diagonal veins", d->resistance, 10);
        }
        vm_design_params fb;
        vm_design_params_default(&fb);
        fb.family = VM_FAMILY_FORK;
        fb.spine = 1;
        fb.n_rows = 0;
        for (int k = 0; k <= m->half_rows; k += 4)
            fb.rows[fb.n_rows++] = k;
        vm_design *dfb = NULL;
        if (vm_design_build(m, &fb, &dfb, &err) != VM_OK)
            die("fork_b", &err);
        if (diagnose_evals >= 0)
            diagnose_path(m, &fc, "fork_b", dfb->resistance, 10);
        vm_target *tfb = target_of(m, &fc, dfb, 10);
        if (diagnose_evals < 0) {
            diagnose_line(m, &fc, tfb, "fork_b t=10 from the start", start_x);
            diagnose_line(m, &fc, t, "diagonal veins t=10 from the start", start_x);
            goto diagnosed;
        }
        diagnose_search(m, &fc, tfb, "fork_b t=10", "LD_MMA", diagnose_evals, start_x);
        diagnose_search(m, &fc, t, "diagonal veins t=10", "LD_CCSAQ", diagnose_evals, start_x);
        vm_target *pt = NULL;
        const double t10 = 10;
        if (vm_target_from_preset(m, VM_PRESET_SADDLE, 1e-3, 1.5, 1, &t10, NULL, &pt, &err) !=
            VM_OK)
            die("preset", &err);
        diagnose_search(m, &fc, pt, "saddle 1e-3 t=10", "LD_MMA", diagnose_evals, start_x);
        vm_target_destroy(pt);
    diagnosed:
        vm_target_destroy(tfb);
        vm_design_destroy(dfb);
        vm_design_destroy(du);
        vm_space_work_destroy(sw);
        vm_space_destroy(space);
        free(x0);
    }
    if (do_recovery) {
        printf("\nRecovery of the diagonal layout's K at t = 10 (%dx%d), edges space, start "
               "0 = %s, %d start%s, continuation (verify_every %d), escape %d, %g s limit, "
               "%d thread%s\n",
               midline, half, from_fork_c ? "fork_c's layout" : "uniform network",
               edges_starts, edges_starts > 1 ? "s" : "", verify_every, escape,
               seconds > 0 ? seconds : 120, threads, threads > 1 ? "s" : "");
        printf("| target | space | algorithm | best | full path | evaluations | wall | first "
               "verified <= 5 %% |\n|---|---|---|---|---|---|---|---|\n");
        vm_design_params fb;
        vm_design_params_default(&fb);
        fb.family = VM_FAMILY_FORK;
        fb.spine = 1;
        fb.n_rows = 0;
        for (int k = 0; k <= m->half_rows; k += 4)
            fb.rows[fb.n_rows++] = k; /* fork_b: rows every 4th */
        vm_design *dfb = NULL;
        if (vm_design_build(m, &fb, &dfb, &err) != VM_OK)
            die("fork_b", &err);
        vm_target *tfb = target_of(m, &fc, dfb, 10);
        const vm_target *targets[2] = {t, tfb};
        const char *labels[2] = {"diagonal veins t=10", "fork_b t=10"};
        for (int k = 0; k < 2; k++) {
            if (with_masks) {
                search_row(m, &fc, targets[k], labels[k], "GN_CRS2_LM",
                           seconds > 0 ? seconds : 120, threads, 2 * threads, VM_SPACE_FAMILY);
                search_row(m, &fc, targets[k], labels[k], "GN_CRS2_LM",
                           seconds > 0 ? seconds : 120, threads, 2 * threads,
                           VM_SPACE_SEGMENTS);
            }
            char list[256];
            snprintf(list, sizeof list, "%s", algs);
            for (char *save = NULL, *a = strtok_r(list, ",", &save); a;
                 a = strtok_r(NULL, ",", &save))
                search_row(m, &fc, targets[k], labels[k], a, seconds > 0 ? seconds : 120,
                           threads, 1, VM_SPACE_EDGES);
            if (!two_targets)
                break;
        }
        vm_target_destroy(tfb);
        vm_design_destroy(dfb);
    }
    if (do_reach) {
        printf("\nPresets: best error of an edges-space search (LD_MMA, continuation, %g s per "
               "row, %dx%d, start: %s)\n",
               seconds > 0 ? seconds : 60, midline, half,
               from_fork_c ? "fork_c's layout" : "the uniform network");
        printf("| target | space | algorithm | best | full path | evaluations | wall | first "
               "verified <= 5 %% |\n|---|---|---|---|---|---|---|---|\n");
        const vm_target_preset presets[3] = {VM_PRESET_BOWL, VM_PRESET_SADDLE,
                                             VM_PRESET_ALTERNATING};
        const double amps[5] = {1e-4, 3e-4, 1e-3, 3e-3, 1e-2}, times[2] = {10, 25};
        for (int ti = 0; ti < reach_times; ti++)
            for (int pi = 0; pi < 3; pi++)
                for (int ai = 0; ai < 5; ai++) {
                    vm_target *pt = NULL;
                    if (vm_target_from_preset(m, presets[pi], amps[ai], 1.5, 1, &times[ti],
                                              NULL, &pt, &err) != VM_OK)
                        die("preset", &err);
                    char label[64];
                    snprintf(label, sizeof label, "%s %.0e t=%g",
                             vm_target_preset_name(presets[pi]), amps[ai], times[ti]);
                    search_row(m, &fc, pt, label, "LD_MMA", seconds > 0 ? seconds : 60,
                               threads, 1, VM_SPACE_EDGES);
                    vm_target_destroy(pt);
                }
    }
    vm_target_destroy(t);
    vm_design_destroy(d);
    free(x_fork);
    free(mask);
    vm_mesh_destroy(m);
    if (csv_out)
        fclose(csv_out);
    return 0;
}
