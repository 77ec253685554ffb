/* L-BFGS through NLopt (NLOPT_LD_LBFGS), for comparison with Newton.
 *
 * NLopt stops on function-value and step tolerances, not on the gradient, so its result
 * alone proves nothing about stationarity. The objective therefore checks the gradient at
 * every evaluated point: the first point with |g|_inf <= gtol is kept and NLopt is stopped
 * there. One "iteration" of the driver is one NLopt run with tight tolerances; when a run ends
 * without such a point it is restarted from where it ended (fresh curvature memory), and after
 * two runs that do not lower the energy the solve is declared stuck. */
#include "shape_internal.h"

#include <math.h>
#include <string.h>

/* Runs without energy decrease before giving up. */
#define MAX_STALLS 2

static double objective(unsigned n, const double *x, double *grad, void *data)
{
    vm_shape *s = data;
    (void)n;
    s->evals++;
    vm_energy_parts e;
    double *g = grad ? grad : s->gt;
    vm_status st = vm_shape_energy(s, x, &e, g, NULL, &s->eval_err);
    if (st != VM_OK) {
        /* A collapsed edge or face: report an infinite energy so the line search backs off;
         * remember why in case nothing better is ever found. */
        if (s->eval_status == VM_OK)
            s->eval_status = st;
        return HUGE_VAL;
    }
    if (!s->have_conv && vm_inf_norm(g, s->n) <= s->p.gtol) {
        memcpy(s->xbest, x, sizeof(double) * (size_t)s->n);
        s->have_conv = 1;
        nlopt_force_stop(s->opt);
    }
    if (s->evals >= s->p.max_eval)
        nlopt_force_stop(s->opt);
    return e.total;
}

vm_status vm_lbfgs_init(vm_shape *s, vm_error *err)
{
    s->opt = nlopt_create(NLOPT_LD_LBFGS, (unsigned)s->n);
    if (!s->opt)
        return vm_error_set(err, VM_ERR_NOMEM, "nlopt_create(NLOPT_LD_LBFGS, %d) failed", s->n);
    if (nlopt_set_min_objective(s->opt, objective, s) < 0 ||
        nlopt_set_ftol_rel(s->opt, 1e-15) < 0 || nlopt_set_xtol_rel(s->opt, 0.0) < 0 ||
        nlopt_set_vector_storage(s->opt, 10) < 0)
        return vm_error_set(err, VM_ERR_SOLVER, "configuring NLopt failed: %s",
                            nlopt_get_errmsg(s->opt) ? nlopt_get_errmsg(s->opt) : "(no message)");
    return VM_OK;
}

void vm_lbfgs_free(vm_shape *s)
{
    if (s->opt)
        nlopt_destroy(s->opt);
    s->opt = NULL;
}

void vm_lbfgs_begin(vm_shape *s)
{
    s->evals = 0;
    s->have_conv = 0;
    s->stalls = 0;
    s->eval_status = VM_OK;
}

vm_status vm_lbfgs_iterate(vm_shape *s, vm_error *err)
{
    const int left = s->p.max_eval - s->evals;
    if (left <= 0)
        return vm_error_set(err, VM_WARN_STOPPED, "evaluation budget used up");
    nlopt_set_maxeval(s->opt, left);
    const double E0 = s->e.total;
    double f = 0;
    memcpy(s->xt, s->x, sizeof(double) * (size_t)s->n);
    const nlopt_result r = nlopt_optimize(s->opt, s->xt, &f);
    s->rep.nlopt_result = (int)r;
    s->rep.iterations = s->evals;
    if (r == NLOPT_INVALID_ARGS || r == NLOPT_OUT_OF_MEMORY)
        /* Invalid arguments would be our bug (the problem is unconstrained). */
        return vm_error_set(err, r == NLOPT_OUT_OF_MEMORY ? VM_ERR_NOMEM : VM_ERR_INTERNAL,
                            "NLopt L-BFGS failed (result %d: %s)", (int)r,
                            nlopt_get_errmsg(s->opt) ? nlopt_get_errmsg(s->opt) : "no message");
    /* FAILURE, ROUNDOFF_LIMITED, FORCED_STOP and the positive stops all leave a usable point:
     * the gradient test below decides. */
    const double *xn = s->have_conv ? s->xbest : s->xt;
    double *keep = s->x;
    memcpy(keep, xn, sizeof(double) * (size_t)s->n);
    vm_status st = vm_shape_eval_current(s, err);
    if (st != VM_OK) {
        if (s->eval_status != VM_OK && err)
            vm_error_prefix(err, "L-BFGS ended on an invalid state: ");
        return st;
    }
    if (s->ginf <= s->p.gtol)
        return VM_OK;
    if (!(s->e.total < E0)) {
        if (++s->stalls >= MAX_STALLS)
            return vm_error_set(err, VM_WARN_STOPPED,
                                "NLopt L-BFGS made no progress in %d runs (last result %d); "
                                "energy %.12g",
                                MAX_STALLS, (int)r, s->e.total);
    } else {
        s->stalls = 0;
    }
    return VM_OK;
}

static int lbfgs_spent(const vm_shape *s) { return s->evals; }
static int lbfgs_budget(const vm_shape *s) { return s->p.max_eval; }

const vm_minimizer_type vm_minimizer_lbfgs = {
    .name = "lbfgs",
    .budget_unit = "evaluations",
    .spent = lbfgs_spent,
    .budget = lbfgs_budget,
    .bounded_steps = 0, /* NLopt's line search cannot be cut by the collision check */
    .pre_phase = 0,
    .init = vm_lbfgs_init,
    .free = vm_lbfgs_free,
    .begin = vm_lbfgs_begin,
    .iterate = vm_lbfgs_iterate,
};
