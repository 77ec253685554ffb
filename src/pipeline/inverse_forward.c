/* The real forward model of the inverse design: flow network -> shapes along the path ->
 * Gaussian curvature at the target times, with one shape workspace per thread reused for
 * every evaluation (the flow network depends on the design, so it is built per evaluation). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/analysis.h"
#include "veinmorph/inverse_forward.h"

typedef struct real_work {
    const vm_forward_config *cfg;
    const vm_mesh *mesh;
    const vm_target *target;
    vm_surface surf;
    vm_shape *shape;
    int n_steps;       /* solve times in `steps` */
    double *steps;     /* output times at which shapes are solved, increasing */
    int *target_of;    /* n_steps: index of the target time solved there, or -1 */
} real_work;

static void real_destroy(void *p)
{
    real_work *r = p;
    if (!r)
        return;
    vm_shape_destroy(r->shape);
    free(r->steps);
    free(r->target_of);
    free(r);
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
    if (!r->steps || !r->target_of) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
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
    /* Checks the shape parameters now, so a bad scene fails before the search starts. */
    if ((st = vm_shape_create(mesh, &cfg->shape, &r->shape, err)) != VM_OK)
        goto fail;
    *out = r;
    return VM_OK;
fail:
    real_destroy(r);
    return st;
}

static vm_status real_eval(void *p, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    real_work *r = p;
    const int N = r->mesh->n_nodes;
    vm_flow *flow = NULL;
    vm_status st = vm_flow_create(r->mesh, d->resistance, &r->cfg->flow, &flow, err);
    if (st != VM_OK)
        return st;
    /* A fresh shape workspace per evaluation: a reused one carries solver state (factor
     * reuse, shifts) from earlier designs, and the result of an evaluation must depend on
     * its design alone, or the search would depend on the thread count. The set-up
     * (pattern, symbolic analysis) is small beside the solves. */
    vm_shape_destroy(r->shape);
    r->shape = NULL;
    if ((st = vm_shape_create(r->mesh, &r->cfg->shape, &r->shape, err)) != VM_OK) {
        vm_flow_destroy(flow);
        return st;
    }
    out->converged = 1;
    out->n_solves = 0;
    for (int s = 0; s < r->n_steps; s++) {
        const double t = r->steps[s];
        if ((st = vm_flow_advance(flow, t, err)) != VM_OK)
            break;
        const double *w = vm_flow_relative_fluid(flow);
        if ((st = vm_shape_set_fluid(r->shape, w, err)) != VM_OK)
            break;
        vm_shape_report rep;
        st = vm_shape_relax(r->shape, &rep, err);
        if (st < 0) {
            vm_error_prefix(err, "t = %g: ", t);
            break;
        }
        st = VM_OK;
        out->n_solves++;
        out->converged &= rep.converged;
        const int j = r->target_of[s];
        if (j >= 0) {
            memcpy(out->w + (size_t)j * N, w, sizeof(double) * (size_t)N);
            if ((st = vm_gaussian_curvature(&r->surf, vm_shape_positions(r->shape),
                                            out->K + (size_t)j * N, NULL, err)) != VM_OK)
                break;
        }
    }
    vm_flow_destroy(flow);
    return st;
}

vm_forward_model vm_forward_real(const vm_forward_config *config)
{
    vm_forward_model m = {real_create, real_eval, real_destroy, config};
    return m;
}
