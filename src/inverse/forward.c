/* The real forward model of the inverse design: flow network -> shapes along the path ->
 * Gaussian curvature at the target times, with one shape workspace per thread reused for
 * every evaluation (the flow network depends on the design, so it is built per evaluation). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/analysis.h"
#include "veinmorph/inverse_forward.h"
#include "veinmorph/selfcheck.h"
#include "model/clock.h"

typedef struct real_work {
    const vm_forward_config *cfg;
    const vm_mesh *mesh;
    const vm_target *target;
    vm_surface surf;
    vm_shape *shape;
    vm_selfcheck *check; /* self-intersections of the shapes at the target times */
    int n_steps;       /* solve times in `steps` */
    double *steps;     /* output times at which shapes are solved, increasing */
    int *target_of;    /* n_steps: index of the target time solved there, or -1 */
    /* The last evaluation, kept for its gradient and for continuation. */
    vm_flow *flow;     /* its network */
    double *xs;        /* n_times x 3 n_nodes: the equilibria at the target times */
    double *rest;      /* n_times x n_edges: their rest lengths */
    double *Kc;        /* n_times x n_nodes: scratch for a continuation pass */
    double *dx, *drest, *lambda; /* vjp scratch */
    int have_state;    /* xs and rest hold the last evaluation's equilibria */
    double *axs;       /* n_times x 3 n_nodes: the anchor's equilibria (unless
                          continuation_last) */
    double anchor_J;   /* its objective */
    int since_verify;  /* continuation evaluations since the last full path */
    vm_forward_stats st; /* this workspace's counts, added to cfg->stats on destroy */
} real_work;

void vm_forward_stats_add(vm_forward_stats *a, const vm_forward_stats *b)
{
    a->n_evals += b->n_evals;
    a->n_continuation += b->n_continuation;
    a->n_verify += b->n_verify;
    a->n_fallback += b->n_fallback;
    a->n_fresh += b->n_fresh;
    a->n_jumps += b->n_jumps;
    a->n_vjp += b->n_vjp;
    a->cpu_flow += b->cpu_flow;
    a->cpu_continuation += b->cpu_continuation;
    a->cpu_verify_continuation += b->cpu_verify_continuation;
    a->cpu_full_verify += b->cpu_full_verify;
    a->cpu_full_fallback += b->cpu_full_fallback;
    a->cpu_full_fresh += b->cpu_full_fresh;
    a->cpu_full_setup += b->cpu_full_setup;
    a->cpu_vjp_shape += b->cpu_vjp_shape;
    a->cpu_vjp_flow += b->cpu_vjp_flow;
    a->cpu_check += b->cpu_check;
    a->newton_continuation += b->newton_continuation;
    a->newton_full += b->newton_full;
    a->factor_continuation += b->factor_continuation;
    a->factor_full += b->factor_full;
    a->escapes += b->escapes;
}

/* CPU seconds since c0 less the flow's share of them (flow0: st.cpu_flow at c0). */
static double cpu_since(const real_work *r, double c0, double flow0)
{
    return vm_clock_thread_cpu() - c0 - (r->st.cpu_flow - flow0);
}

/* The flow advanced to t, its time counted as the flow's. */
static vm_status advance(real_work *r, double t, vm_error *err)
{
    const double c0 = vm_clock_thread_cpu();
    const vm_status st = vm_flow_advance(r->flow, t, err);
    r->st.cpu_flow += vm_clock_thread_cpu() - c0;
    return st;
}

static void count_solve(real_work *r, const vm_shape_report *rep, int full)
{
    *(full ? &r->st.newton_full : &r->st.newton_continuation) += rep->iterations;
    *(full ? &r->st.factor_full : &r->st.factor_continuation) += rep->n_factorizations;
    r->st.escapes += rep->escapes;
}

static void real_destroy(void *p)
{
    real_work *r = p;
    if (!r)
        return;
    if (r->cfg && r->cfg->stats) {
#pragma omp critical(vm_forward_stats)
        vm_forward_stats_add(r->cfg->stats, &r->st);
    }
    vm_shape_destroy(r->shape);
    vm_selfcheck_destroy(r->check);
    vm_flow_destroy(r->flow);
    free(r->steps);
    free(r->target_of);
    free(r->xs);
    free(r->axs);
    free(r->rest);
    free(r->Kc);
    free(r->dx);
    free(r->drest);
    free(r->lambda);
    free(r);
}

static void real_reset(void *p)
{
    real_work *r = p;
    r->have_state = 0;
    r->since_verify = 0;
}

static vm_status real_create(const void *config, const vm_mesh *mesh, const vm_target *target,
                             void **out, vm_error *err)
{
    const vm_forward_config *cfg = config;
    *out = NULL;
    if (!(cfg->output_every > 0) || cfg->warm_every < 1)
        return vm_error_set(err, VM_ERR_INVALID,
                            "forward model: output_every = %g must be > 0 and warm_every = %d "
                            ">= 1",
                            cfg->output_every, cfg->warm_every);
    real_work *r = calloc(1, sizeof *r);
    if (!r)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    r->cfg = cfg;
    r->mesh = mesh;
    r->target = target;
    r->surf = vm_surface_from_mesh(mesh);
    const double dt = cfg->output_every * cfg->warm_every;
    const double t_last = target->times[target->n_times - 1];
    const int n_warm = (int)floor(t_last / dt + 1e-9) + 1;
    r->steps = malloc(sizeof(double) * (size_t)(n_warm + target->n_times));
    r->target_of = malloc(sizeof(int) * (size_t)(n_warm + target->n_times));
    vm_status st = VM_OK;
    const size_t N = (size_t)mesh->n_nodes, E = (size_t)mesh->n_edges,
                 T = (size_t)target->n_times;
    r->xs = malloc(sizeof(double) * 3 * N * T);
    r->axs = malloc(sizeof(double) * 3 * N * T);
    r->rest = malloc(sizeof(double) * E * T);
    r->Kc = malloc(sizeof(double) * N * T);
    r->dx = malloc(sizeof(double) * 3 * N);
    r->drest = malloc(sizeof(double) * E);
    r->lambda = malloc(sizeof(double) * N * T);
    if (!r->steps || !r->target_of || !r->xs || !r->axs || !r->rest || !r->Kc || !r->dx ||
        !r->drest || !r->lambda) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto fail;
    }
    if (cfg->continuation && cfg->verify_every < 1) {
        st = vm_error_set(err, VM_ERR_INVALID, "forward model: verify_every = %d must be >= 1",
                          cfg->verify_every);
        goto fail;
    }
    /* Merge the warm-start times with the target times (a target time that is also a warm
     * time is solved once). */
    int j = 0, w = 0;
    while (w < n_warm || j < target->n_times) {
        const double tw = w < n_warm ? w * dt : INFINITY;
        const double tt = j < target->n_times ? target->times[j] : INFINITY;
        const double slack = 1e-9 * fmax(1.0, fabs(tt));
        if (fabs(tw - tt) <= slack) {
            r->steps[r->n_steps] = tt;
            r->target_of[r->n_steps++] = j++;
            w++;
        } else if (tw < tt) {
            r->steps[r->n_steps] = tw;
            r->target_of[r->n_steps++] = -1;
            w++;
        } else {
            r->steps[r->n_steps] = tt;
            r->target_of[r->n_steps++] = j++;
        }
    }
    if ((st = vm_selfcheck_create(mesh, &r->check, err)) != VM_OK)
        goto fail;
    /* Checks the shape parameters now, so a bad scene fails before the search starts. */
    if ((st = vm_shape_create(mesh, &cfg->shape, &r->shape, err)) != VM_OK)
        goto fail;
    *out = r;
    return VM_OK;
fail:
    real_destroy(r);
    return st;
}

/* Keeps target time j's equilibrium for the gradient and for continuation. */
static void keep_state(real_work *r, int j)
{
    const size_t N = (size_t)r->mesh->n_nodes, E = (size_t)r->mesh->n_edges;
    memcpy(r->xs + (size_t)j * 3 * N, vm_shape_positions(r->shape), sizeof(double) * 3 * N);
    memcpy(r->rest + (size_t)j * E, vm_shape_rest(r->shape), sizeof(double) * E);
}

/* Crossings of every target time's kept shape into out->self_intersections. */
static vm_status count_crossings(real_work *r, vm_forward_out *out, vm_error *err)
{
    const size_t N = (size_t)r->mesh->n_nodes;
    const double c0 = vm_clock_thread_cpu();
    vm_status st = VM_OK;
    out->self_intersections = 0;
    for (int j = 0; j < r->target->n_times && st == VM_OK; j++) {
        vm_selfcheck_report rep;
        st = vm_selfcheck_eval(r->check, r->xs + (size_t)j * 3 * N, NULL, &rep, err);
        if (st == VM_OK)
            out->self_intersections += rep.crossings;
    }
    r->st.cpu_check += vm_clock_thread_cpu() - c0;
    return st;
}

/* The full path from the seeded flat sheet, as `veinmorph run` follows it. */
static vm_status full_path(real_work *r, vm_forward_out *out, vm_error *err)
{
    const int N = r->mesh->n_nodes;
    /* A fresh shape workspace per evaluation: a reused one carries solver state (factor
     * reuse, shifts) from earlier designs, and the result of an evaluation must depend on
     * its design alone, or the search would depend on the thread count. The set-up
     * (pattern, symbolic analysis) is small beside the solves. */
    const double c0 = vm_clock_thread_cpu();
    vm_shape_destroy(r->shape);
    r->shape = NULL;
    vm_status st = vm_shape_create(r->mesh, &r->cfg->shape, &r->shape, err);
    r->st.cpu_full_setup += vm_clock_thread_cpu() - c0;
    if (st != VM_OK)
        return st;
    out->converged = 1;
    out->n_solves = 0;
    for (int s = 0; s < r->n_steps; s++) {
        const double t = r->steps[s];
        if ((st = advance(r, t, err)) != VM_OK)
            return st;
        const double *w = vm_flow_relative_fluid(r->flow);
        if ((st = vm_shape_set_fluid(r->shape, w, err)) != VM_OK)
            return st;
        vm_shape_report rep;
        st = vm_shape_relax(r->shape, &rep, err);
        if (st < 0) {
            vm_error_prefix(err, "t = %g: ", t);
            return st;
        }
        st = VM_OK;
        count_solve(r, &rep, 1);
        out->n_solves++;
        out->converged &= rep.converged;
        const int j = r->target_of[s];
        if (j >= 0) {
            memcpy(out->w + (size_t)j * N, w, sizeof(double) * (size_t)N);
            if ((st = vm_gaussian_curvature(&r->surf, vm_shape_positions(r->shape),
                                            out->K + (size_t)j * N, NULL, err)) != VM_OK)
                return st;
            keep_state(r, j);
        }
    }
    r->have_state = 1;
    r->since_verify = 0;
    return VM_OK;
}

/* One equilibrium per target time, each from the last evaluation's equilibrium there.
 * VM_WARN_NOT_CONVERGED (state unchanged for the times not reached) when a solve does not
 * converge: the caller then follows the full path. */
static vm_status continuation_pass(real_work *r, double *K, vm_forward_out *out,
                                   vm_error *err)
{
    const int N = r->mesh->n_nodes;
    const vm_target *t = r->target;
    vm_status st;
    out->n_solves = 0;
    for (int j = 0; j < t->n_times; j++) {
        if ((st = advance(r, t->times[j], err)) != VM_OK)
            return st;
        const double *w = vm_flow_relative_fluid(r->flow);
        /* From the anchor (or, with continuation_last, the last evaluation). */
        const double *from = (r->cfg->continuation_last ? r->xs : r->axs) + (size_t)j * 3 * N;
        if ((st = vm_shape_set_fluid(r->shape, w, err)) != VM_OK ||
            (st = vm_shape_set_positions(r->shape, from, err)) != VM_OK)
            return st;
        vm_shape_report rep;
        st = vm_shape_relax(r->shape, &rep, err);
        count_solve(r, &rep, 0);
        out->n_solves++;
        if (st < 0 || !rep.converged)
            return VM_WARN_NOT_CONVERGED;
        memcpy(out->w + (size_t)j * N, w, sizeof(double) * (size_t)N);
        if ((st = vm_gaussian_curvature(&r->surf, vm_shape_positions(r->shape),
                                        K + (size_t)j * N, NULL, err)) != VM_OK)
            return st;
        keep_state(r, j);
    }
    return VM_OK;
}

static vm_status new_flow(real_work *r, const vm_design *d, vm_error *err)
{
    const double c0 = vm_clock_thread_cpu();
    vm_flow_destroy(r->flow);
    r->flow = NULL;
    const vm_status st = vm_flow_create(r->mesh, d->resistance, &r->cfg->flow, &r->flow, err);
    r->st.cpu_flow += vm_clock_thread_cpu() - c0;
    return st;
}

/* Unless continuation_last: the kept state becomes the anchor when its objective is the lowest
 * since the last full path, or always (`full`: the full path's state is the true branch). */
static void anchor_update(real_work *r, const vm_forward_out *out, int full)
{
    if (r->cfg->continuation_last)
        return;
    vm_eval_result res;
    vm_objective_from_fields(r->target, out->K, out->w, &res);
    if (full || res.objective < r->anchor_J) {
        r->anchor_J = res.objective;
        memcpy(r->axs, r->xs,
               sizeof(double) * 3 * (size_t)r->mesh->n_nodes * (size_t)r->target->n_times);
    }
}

static vm_status real_eval(void *p, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    real_work *r = p;
    const vm_target *t = r->target;
    const int N = r->mesh->n_nodes;
    out->verified = 0;
    out->branch_jump = 0;
    out->self_intersections = -1;
    r->st.n_evals++;
    vm_status st = new_flow(r, d, err);
    if (st != VM_OK)
        return st;
    const int cont = r->cfg->continuation && r->have_state;
    double c0 = vm_clock_thread_cpu(), f0 = r->st.cpu_flow;
    if (cont) {
        const int verify = r->since_verify + 1 >= r->cfg->verify_every;
        double *K = verify ? r->Kc : out->K;
        vm_error cerr;
        vm_error_clear(&cerr);
        const vm_status cst = continuation_pass(r, K, out, &cerr);
        *(cst == VM_OK && !verify ? &r->st.cpu_continuation : &r->st.cpu_verify_continuation) +=
            cpu_since(r, c0, f0);
        if (cst < 0) {
            if (err)
                *err = cerr;
            return cst;
        }
        if (cst == VM_OK && !verify) {
            out->converged = 1;
            r->since_verify++;
            r->st.n_continuation++;
            anchor_update(r, out, 0);
            return count_crossings(r, out, err);
        }
        /* A verification (or a continuation solve that failed): the full path decides. */
        c0 = vm_clock_thread_cpu();
        f0 = r->st.cpu_flow;
        if ((st = new_flow(r, d, err)) != VM_OK || (st = full_path(r, out, err)) != VM_OK)
            return st;
        *(cst == VM_OK ? &r->st.cpu_full_verify : &r->st.cpu_full_fallback) +=
            cpu_since(r, c0, f0);
        *(cst == VM_OK ? &r->st.n_verify : &r->st.n_fallback) += 1;
        out->verified = 1;
        if (cst == VM_OK)
            for (int j = 0; j < t->n_times; j++)
                if (fabs(vm_target_relative_error(t, j, r->Kc + (size_t)j * N) -
                         vm_target_relative_error(t, j, out->K + (size_t)j * N)) > 1e-6)
                    out->branch_jump = 1;
        r->st.n_jumps += out->branch_jump;
        anchor_update(r, out, 1);
        return count_crossings(r, out, err);
    }
    st = full_path(r, out, err);
    r->st.cpu_full_fresh += cpu_since(r, c0, f0);
    r->st.n_fresh++;
    if (st == VM_OK) {
        out->verified = 1;
        anchor_update(r, out, 1);
        st = count_crossings(r, out, err);
    }
    return st;
}

/* The chain back from dJ/dK at the target times to dJ/dR_e: at each target time the
 * curvature's vector-Jacobian product, the implicit function theorem at the equilibrium (one
 * solve with the Hessian) and the rest-length map give dJ/dw(t_j); the flow network's
 * adjoint turns these into dJ/dR_e. */
static vm_status real_vjp(void *p, const double *dJ_dK, double *dJ_dR, vm_error *err)
{
    real_work *r = p;
    const vm_target *t = r->target;
    const size_t N = (size_t)r->mesh->n_nodes, E = (size_t)r->mesh->n_edges;
    if (!r->have_state || !r->flow)
        return vm_error_set(err, VM_ERR_INVALID, "forward model: vjp before an evaluation");
    vm_status st;
    r->st.n_vjp++;
    const double c0 = vm_clock_thread_cpu();
    for (int j = 0; j < t->n_times; j++) {
        const double *x = r->xs + (size_t)j * 3 * N;
        if ((st = vm_shape_set_rest(r->shape, r->rest + (size_t)j * E, err)) != VM_OK ||
            (st = vm_shape_set_positions(r->shape, x, err)) != VM_OK ||
            (st = vm_gaussian_curvature_vjp(&r->surf, x, dJ_dK + (size_t)j * N, r->dx, err)) !=
                VM_OK)
            return st;
        st = vm_shape_adjoint(r->shape, r->dx, r->drest, err);
        if (st == VM_ERR_NUMERIC && err) {
            /* Say how unstable: the lowest eigenvalue off the rigid motions, and how flat. */
            vm_shape_mode_report mr;
            vm_error e2;
            double zmax = 0;
            for (size_t v = 0; v < N; v++)
                zmax = fmax(zmax, fabs(x[3 * v + 2]));
            if (vm_shape_lowest_mode(r->shape, 300, 1e-6, 0, NULL, &mr, &e2) == VM_OK) {
                char tail[160];
                snprintf(tail, sizeof tail,
                         " [lowest eigenvalue off the rigid motions %.3g after %d inverse "
                         "iterations; max |z| %.3g]",
                         mr.lambda, mr.iterations, zmax);
                const size_t len = strlen(err->message);
                snprintf(err->message + len, sizeof err->message - len, "%s", tail);
            }
        }
        if (st != VM_OK) {
            vm_error_prefix(err, "t = %g: ", t->times[j]);
            r->st.cpu_vjp_shape += vm_clock_thread_cpu() - c0;
            return st < 0 ? st : VM_ERR_NUMERIC;
        }
        vm_rest_lengths_vjp(r->mesh, r->cfg->shape.m, r->drest, r->lambda + (size_t)j * N);
    }
    const double c1 = vm_clock_thread_cpu();
    r->st.cpu_vjp_shape += c1 - c0;
    st = vm_flow_sensitivity_resistance(r->flow, r->mesh, t->n_times, t->times, r->lambda,
                                        dJ_dR, err);
    r->st.cpu_vjp_flow += vm_clock_thread_cpu() - c1;
    return st;
}

vm_forward_model vm_forward_real(const vm_forward_config *config)
{
    vm_forward_model m = {real_create, real_eval, real_destroy, config, real_vjp, real_reset};
    return m;
}
