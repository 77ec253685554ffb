/* The shape workspace: parameters, positions, rest lengths, the seeded start and the
 * set/iterate/test driver that dispatches to a minimiser (newton.c, lbfgs.c). */
#include "shape_internal.h"
#include "model/init.h"
#include "model/params.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

double vm_inf_norm(const double *a, int n)
{
    double r = 0;
    for (int i = 0; i < n; i++) {
        const double v = fabs(a[i]);
        /* NaN must win, so that a broken gradient never passes the test. */
        if (!(v <= r))
            r = v;
    }
    return r;
}

double vm_shape_thickness(double eps, double kappa) { return 2.0 * sqrt(2.0 * kappa / eps); }

/* The minimisers: their names by value of vm_minimizer (the parameter table's list), and
 * their method tables, found by those names. A new minimiser is its file with its
 * vm_minimizer_type, one row in minimizer_types, its name here and its value in
 * vm_minimizer (shape.h); the driver below is unchanged. */
static const char *const minimizer_names[] = {"newton", "lbfgs", NULL};
static const vm_minimizer_type *const minimizer_types[] = {&vm_minimizer_newton,
                                                           &vm_minimizer_lbfgs};
#define N_MINIMIZER_TYPES ((int)(sizeof minimizer_types / sizeof minimizer_types[0]))
static const char *const contact_names[] = {"none", "barrier", NULL};

#define SP(field) offsetof(vm_shape_params, field)
#define GT0 0, VM_PARAM_LO | VM_PARAM_LO_OPEN, NULL
#define GE(lo) lo, VM_PARAM_LO, NULL

/* Every parameter a scene sets (its [mechanics] section), with the paper's values as
 * defaults (docs/model.md §3) and the ranges vm_shape_create checks. */
const vm_param_def vm_shape_param_defs[] = {
    {"eps", VM_PARAM_REAL, SP(eps), VM_PARAM_DEF(1), GT0, "stretching stiffness"},
    {"kappa", VM_PARAM_REAL, SP(kappa), VM_PARAM_DEF(0.093636), GE(0), "bending stiffness"},
    {"rho0", VM_PARAM_REAL, SP(rho0), VM_PARAM_DEF(1), GT0, "rest length without fluid"},
    {"m", VM_PARAM_REAL, SP(m), VM_PARAM_DEF(1), 0, 0, NULL,
     "rest-length growth per unit relative fluid"},
    {"minimizer", VM_PARAM_ENUM, SP(minimizer), VM_MIN_NEWTON, "newton", 0, 0, minimizer_names,
     "energy minimiser"},
    {"gtol", VM_PARAM_REAL, SP(gtol), VM_PARAM_DEF(1e-8), GT0, "gradient-norm tolerance"},
    {"max_iter", VM_PARAM_INT, SP(max_iter), VM_PARAM_DEF(200), GE(1), "iterations per output time"},
    {"seed", VM_PARAM_SEED, SP(seed), VM_PARAM_DEF(1), GE(0),
     "seed of the initial out-of-plane perturbation"},
    {"perturbation", VM_PARAM_REAL, SP(perturbation), VM_PARAM_DEF(1e-3), GE(0),
     "amplitude of the initial out-of-plane perturbation"},
    {"contact", VM_PARAM_ENUM, SP(contact), VM_CONTACT_NONE, "none", 0, 0, contact_names,
     "self-contact: none (the paper's energy) or barrier (Newton only)"},
};
const int vm_shape_n_param_defs = (int)(sizeof vm_shape_param_defs / sizeof vm_shape_param_defs[0]);

_Static_assert(sizeof(vm_minimizer) == sizeof(int), "the table stores enums as int");
_Static_assert(sizeof(vm_contact_model) == sizeof(int), "the table stores enums as int");

vm_shape_params vm_shape_params_default(void)
{
    vm_shape_params p;
    memset(&p, 0, sizeof p);
    vm_params_set_defaults(vm_shape_param_defs, vm_shape_n_param_defs, &p);
    /* A program that calls the library directly gets more Newton iterations per solve than
     * a scene's max_iter (the table's 200): the tests and benchmarks drive single hard
     * solves. */
    p.max_iter = 500;
    p.max_eval = 200000;
    p.factor = VM_FACTOR_SUPERNODAL;
    p.reuse_factor = 2;
    p.extrapolate = 1;
    p.pre_gtol = 1e-3;
    p.escape = 1;
    p.contact = VM_CONTACT_NONE;
    p.contact_gap = vm_shape_thickness(p.eps, p.kappa);
    p.contact_stiffness = 1.0;
    return p;
}

static const vm_param_def *minimizer_def(void)
{
    return vm_param_find(vm_shape_param_defs, vm_shape_n_param_defs, "minimizer");
}

const char *vm_minimizer_name(vm_minimizer m)
{
    return vm_param_enum_name(minimizer_def(), (int)m);
}

vm_status vm_minimizer_from_name(const char *name, vm_minimizer *out, vm_error *err)
{
    const int v = vm_param_enum_value(minimizer_def(), name);
    if (v >= 0 && out) {
        *out = (vm_minimizer)v;
        return VM_OK;
    }
    char list[128];
    size_t len = 0;
    list[0] = '\0';
    for (int i = 0; minimizer_names[i] && len + 2 < sizeof list; i++)
        len += (size_t)snprintf(list + len, sizeof list - len, "%s%s", i ? ", " : "", minimizer_names[i]);
    return vm_error_set(err, VM_ERR_INVALID, "minimizer '%s' is unknown (allowed: %s)",
                        name ? name : "(null)", list);
}

const vm_minimizer_type *vm_minimizer_type_of(vm_minimizer m)
{
    const char *name = vm_minimizer_name(m);
    for (int i = 0; name && i < N_MINIMIZER_TYPES; i++)
        if (strcmp(minimizer_types[i]->name, name) == 0)
            return minimizer_types[i];
    return NULL;
}

static const vm_param_def *contact_def(void)
{
    return vm_param_find(vm_shape_param_defs, vm_shape_n_param_defs, "contact");
}

const char *vm_contact_model_name(vm_contact_model c)
{
    return vm_param_enum_name(contact_def(), (int)c);
}

vm_status vm_contact_model_from_name(const char *name, vm_contact_model *out, vm_error *err)
{
    const int v = vm_param_enum_value(contact_def(), name);
    if (v >= 0 && out) {
        *out = (vm_contact_model)v;
        return VM_OK;
    }
    return vm_error_set(err, VM_ERR_INVALID, "contact '%s' is unknown (allowed: none, barrier)",
                        name ? name : "(null)");
}

static vm_status check_params(const vm_shape_params *p, vm_error *err)
{
    vm_status st = vm_params_check(vm_shape_param_defs, vm_shape_n_param_defs, "mechanics", p, err);
    if (st != VM_OK)
        return st;
    const vm_minimizer_type *min = vm_minimizer_type_of(p->minimizer);
    if (!min)
        return vm_error_set(err, VM_ERR_INTERNAL, "minimizer %s has no method table",
                            vm_minimizer_name(p->minimizer));
    if (p->max_eval < 1)
        return vm_error_set(err, VM_ERR_INVALID, "max_eval = %d must be >= 1", p->max_eval);
    if (!(p->pre_gtol >= 0) || !isfinite(p->pre_gtol))
        return vm_error_set(err, VM_ERR_INVALID,
                            "pre_gtol = %g must be finite and >= 0 (0: no L-BFGS pre-phase)",
                            p->pre_gtol);
    if (p->escape != 0 && p->escape != 1)
        return vm_error_set(err, VM_ERR_INVALID, "escape = %d must be 0 or 1", p->escape);
    if (p->factor != VM_FACTOR_SIMPLICIAL && p->factor != VM_FACTOR_SUPERNODAL &&
        p->factor != VM_FACTOR_AUTO)
        return vm_error_set(err, VM_ERR_INVALID, "factor kind %d is unknown", (int)p->factor);
    if (!vm_contact_model_name(p->contact))
        return vm_error_set(err, VM_ERR_INVALID, "contact %d is unknown (none, barrier)",
                            (int)p->contact);
    if (p->contact == VM_CONTACT_BARRIER) {
        if (!min->bounded_steps) {
            char list[128];
            size_t len = 0;
            list[0] = '\0';
            for (int i = 0; i < N_MINIMIZER_TYPES && len + 2 < sizeof list; i++)
                if (minimizer_types[i]->bounded_steps)
                    len += (size_t)snprintf(list + len, sizeof list - len, "%s%s",
                                            len ? " or " : "", minimizer_types[i]->name);
            return vm_error_set(err, VM_ERR_INVALID,
                                "mechanics.contact = barrier needs minimizer = %s: %s takes "
                                "steps that the collision check cannot bound, so it could step "
                                "through the sheet",
                                list, min->name);
        }
        if (!(p->contact_gap > 0) || !isfinite(p->contact_gap))
            return vm_error_set(err, VM_ERR_INVALID,
                                "mechanics.contact_gap = %g: the contact gap must be finite and "
                                "> 0%s",
                                p->contact_gap,
                                p->kappa == 0 && p->contact_gap == 0
                                    ? " (kappa = 0 gives the sheet no thickness: set the gap)"
                                    : "");
        if (!(p->contact_stiffness > 0) || !isfinite(p->contact_stiffness))
            return vm_error_set(err, VM_ERR_INVALID,
                                "contact_stiffness = %g must be finite and > 0",
                                p->contact_stiffness);
    }
    return VM_OK;
}

void vm_shape_destroy(vm_shape *s)
{
    if (!s)
        return;
    for (int i = 0; i < N_MINIMIZER_TYPES; i++) /* Newton's pre-phase makes L-BFGS state */
        minimizer_types[i]->free(s);
    vm_adjoint_free(s);
    vm_contact_destroy(s->contact);
    free(s->extra);
    free(s->xpre);
    free(s->x);
    free(s->g);
    free(s->rest);
    free(s->xt);
    free(s->gt);
    free(s->step);
    free(s->xbest);
    free(s->hp);
    free(s->pr);
    free(s->pz);
    free(s->pd);
    free(s->xk);
    free(s->xk1);
    free(s->xk2);
    free(s);
}

/* splitmix64: a small, well-mixed generator with a 64-bit state; our own so the start is the
 * same on every platform and thread. */
static uint64_t splitmix64(uint64_t *state)
{
    uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

void vm_shape_reset(vm_shape *s)
{
    if (!s)
        return;
    uint64_t state = (uint64_t)s->p.seed;
    const vm_mesh *m = s->mesh;
    for (int v = 0; v < m->n_nodes; v++) {
        const double u = (double)(splitmix64(&state) >> 11) * 0x1.0p-53; /* [0, 1) */
        s->x[3 * v] = s->p.rho0 * m->xy[2 * v];
        s->x[3 * v + 1] = s->p.rho0 * m->xy[2 * v + 1];
        s->x[3 * v + 2] = s->p.perturbation * (2.0 * u - 1.0);
    }
    s->started = 0;
    s->hist = 0;
    s->untouched = 0;
}

vm_status vm_shape_create(const vm_mesh *mesh, const vm_shape_params *params, vm_shape **out,
                          vm_error *err)
{
    if (!out)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_create: out is NULL");
    *out = NULL;
    if (!mesh || mesh->n_nodes < 2 || mesh->n_edges < 1)
        return vm_error_set(err, VM_ERR_INVALID,
                            "vm_shape_create: the mesh needs at least one edge");
    const vm_shape_params p = params ? *params : vm_shape_params_default();
    vm_status st = check_params(&p, err);
    if (st != VM_OK)
        return st;
    if ((st = vm_require_init("vm_shape_create", err)) != VM_OK)
        return st;

    vm_shape *s = calloc(1, sizeof *s);
    if (!s)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory creating the shape workspace");
    s->mesh = mesh;
    s->p = p;
    s->min = vm_minimizer_type_of(p.minimizer);
    s->n = 3 * mesh->n_nodes;
    const size_t n = (size_t)s->n;
    s->x = malloc(sizeof(double) * n);
    s->g = calloc(n, sizeof(double));
    s->xt = malloc(sizeof(double) * n);
    s->gt = malloc(sizeof(double) * n);
    s->step = malloc(sizeof(double) * n);
    s->xbest = malloc(sizeof(double) * n);
    s->hp = malloc(sizeof(double) * n);
    s->pr = malloc(sizeof(double) * n);
    s->pz = malloc(sizeof(double) * n);
    s->pd = malloc(sizeof(double) * n);
    s->xk = malloc(sizeof(double) * n);
    s->xk1 = malloc(sizeof(double) * n);
    s->xk2 = malloc(sizeof(double) * n);
    s->rest = malloc(sizeof(double) * (size_t)mesh->n_edges);
    if (!s->x || !s->g || !s->xt || !s->gt || !s->step || !s->xbest || !s->hp || !s->pr || !s->pz || !s->pd || !s->xk || !s->xk1 || !s->xk2 || !s->rest) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory creating the shape workspace");
        goto fail;
    }
    for (int e = 0; e < mesh->n_edges; e++)
        s->rest[e] = p.rho0;
    if (p.contact == VM_CONTACT_BARRIER) {
        st = vm_contact_create(mesh, p.rho0, p.contact_gap,
                               p.contact_stiffness * p.eps / (p.contact_gap * p.contact_gap),
                               &s->contact, err);
        if (st != VM_OK)
            goto fail;
        if (!(s->xpre = malloc(sizeof(double) * n))) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory creating the shape workspace");
            goto fail;
        }
    }
    s->model = vm_energy_model_uniform(mesh, s->rest, p.eps, p.kappa);
    if (s->contact) {
        s->terms[0] = vm_contact_term(s->contact);
        s->model.terms = s->terms;
        s->model.n_terms = 1;
    }
    vm_shape_reset(s);
    st = s->min->init(s, err);
    if (st != VM_OK)
        goto fail;
    *out = s;
    return VM_OK;

fail:
    vm_shape_destroy(s);
    return st;
}

vm_status vm_shape_set_fluid(vm_shape *s, const double *w, vm_error *err)
{
    if (!s || !w)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_set_fluid: NULL argument");
    /* Checked before anything is written, so a bad w leaves the rest lengths unchanged. */
    const vm_mesh *m = s->mesh;
    for (int v = 0; v < m->n_nodes; v++)
        if (!isfinite(w[v]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "relative fluid w[%d] (lattice k = %d, i = %d) is %g; the fluid "
                                "field must be finite everywhere",
                                v, m->lattice[2 * v], m->lattice[2 * v + 1], w[v]);
    for (int e = 0; e < m->n_edges; e++) {
        const int a = m->edges[2 * e], b = m->edges[2 * e + 1];
        if (!(s->p.rho0 + 0.5 * s->p.m * (w[a] + w[b]) > 0))
            return vm_error_set(err, VM_ERR_INVALID,
                                "rest length of edge %d (nodes %d, %d) would be %g = rho0 + m "
                                "(w_a + w_b)/2 with w = %g, %g; it must be > 0",
                                e, a, b, s->p.rho0 + 0.5 * s->p.m * (w[a] + w[b]), w[a], w[b]);
    }
    s->started = 0;
    return vm_rest_lengths(m, w, s->p.rho0, s->p.m, s->rest, err);
}

vm_status vm_shape_set_rest(vm_shape *s, const double *rest, vm_error *err)
{
    if (!s || !rest)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_set_rest: NULL argument");
    for (int e = 0; e < s->mesh->n_edges; e++)
        if (!(rest[e] > 0) || !isfinite(rest[e]))
            return vm_error_set(err, isnan(rest[e]) ? VM_ERR_NUMERIC : VM_ERR_INVALID,
                                "rest length of edge %d is %g; it must be finite and > 0", e,
                                rest[e]);
    memcpy(s->rest, rest, sizeof(double) * (size_t)s->mesh->n_edges);
    s->started = 0;
    return VM_OK;
}

const double *vm_shape_rest(const vm_shape *s) { return s ? s->rest : NULL; }
const double *vm_shape_positions(const vm_shape *s) { return s ? s->x : NULL; }

vm_status vm_shape_set_positions(vm_shape *s, const double *x, vm_error *err)
{
    if (!s || !x)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_set_positions: NULL argument");
    for (int i = 0; i < s->n; i++)
        if (!isfinite(x[i]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "position %d (node %d, coordinate %d) is %g; positions must be "
                                "finite",
                                i, i / 3, i % 3, x[i]);
    memcpy(s->x, x, sizeof(double) * (size_t)s->n);
    s->started = 0;
    s->hist = 0;
    s->untouched = 0;
    return VM_OK;
}

vm_status vm_shape_energy(vm_shape *s, const double *x, vm_energy_parts *e, double *grad,
                          int *active, vm_error *err)
{
    s->rep.n_energy++;
    vm_status st = vm_energy_model_eval(&s->model, x, e, grad, err);
    if (active)
        *active = st == VM_OK && s->contact ? vm_contact_active(s->contact) : 0;
    return st;
}

vm_status vm_shape_eval_current(vm_shape *s, vm_error *err)
{
    vm_status st = vm_shape_energy(s, s->x, &s->e, s->g, &s->rep.contact_pairs, err);
    if (st != VM_OK)
        return st;
    s->ginf = vm_inf_norm(s->g, s->n);
    return VM_OK;
}

static void fill_report(vm_shape *s)
{
    s->rep.energy = s->e.total;
    s->rep.energy_stretch = s->e.stretch;
    s->rep.energy_bend = s->e.bend;
    s->rep.energy_contact = s->contact ? s->e.contact : 0.0;
    s->rep.grad_inf = s->ginf;
    s->rep.converged = s->ginf <= s->p.gtol;
}

vm_status vm_shape_start(vm_shape *s, vm_error *err)
{
    if (!s)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_start: NULL workspace");
    memset(&s->rep, 0, sizeof s->rep);
    s->rep.lowest_eigenvalue = NAN;
    s->rep.stable = -1;
    vm_status st = vm_shape_eval_current(s, err);
    /* Predictors along the solution path, linear 2 x_k - x_{k-1} and, with three shapes,
     * quadratic 3 x_k - 3 x_{k-1} + x_{k-2}: the start is whichever of them and the current
     * shape has the least energy under the new rest lengths. */
    for (int q = 1; st == VM_OK && s->p.extrapolate && s->untouched && q < s->hist;
         q++) {
        for (int i = 0; i < s->n; i++)
            s->xt[i] = q == 1 ? 2.0 * s->xk[i] - s->xk1[i]
                              : 3.0 * (s->xk[i] - s->xk1[i]) + s->xk2[i];
        vm_energy_parts et;
        int active = 0;
        /* With contact, only a predictor reached from the current shape without any two
         * elements meeting on the way. */
        double tau = 1.0;
        if (s->contact) {
            for (int i = 0; i < s->n; i++)
                s->gt[i] = s->xt[i] - s->x[i];
            if (vm_contact_step(s->contact, s->x, s->gt, &tau, NULL) != VM_OK)
                tau = 0.0;
        }
        if (tau >= 1.0 &&
            vm_shape_energy(s, s->xt, &et, s->gt, &active, NULL) == VM_OK &&
            et.total < s->e.total) {
            double *t = s->x;
            s->x = s->xt;
            s->xt = t;
            t = s->g;
            s->g = s->gt;
            s->gt = t;
            s->e = et;
            s->ginf = vm_inf_norm(s->g, s->n);
            s->rep.extrapolated = q;
            s->rep.contact_pairs = active;
        }
    }
    s->untouched = 0;
    if (st != VM_OK) {
        vm_error_prefix(err, "at the start of the shape solve: ");
        return st;
    }
    s->min->begin(s);
    s->started = 1;
    fill_report(s);
    return VM_OK;
}

vm_status vm_shape_iterate(vm_shape *s, vm_error *err)
{
    if (!s)
        return vm_error_set(err, VM_ERR_INVALID, "vm_shape_iterate: NULL workspace");
    if (!s->started) {
        vm_status st = vm_shape_start(s, err);
        if (st != VM_OK)
            return st;
    }
    vm_status st = s->min->iterate(s, err);
    fill_report(s);
    return st;
}

vm_status vm_shape_test(const vm_shape *s)
{
    return s && s->started && s->ginf <= s->p.gtol ? VM_OK : VM_WARN_NOT_CONVERGED;
}

void vm_shape_get_report(const vm_shape *s, vm_shape_report *rep)
{
    if (s && rep)
        *rep = s->rep;
}

/* The L-BFGS pre-phase of a Newton solve starts when |g|_inf exceeds this many pre_gtol. */
#define PRE_TRIGGER 100.0
/* A start whose bending energy is below this fraction of its energy is flat. */
#define PRE_FLAT 1e-6
/* Its evaluation budget: each costs a few per cent of a factorisation. */
#define PRE_MAX_EVALS 2000

/* L-BFGS from a start far from stationary down to |g|_inf <= pre_gtol, then Newton goes on
 * from there. Far from a minimum (the shape of one output time under the much longer rest
 * lengths of the next while the fluid fills fast) H is indefinite and each Newton step pays
 * one or more failed factorisations to find its shift; an L-BFGS evaluation (energy and
 * gradient, 0.41 ms on the paper's mesh under load) costs a few per cent of one. Measured
 * on fork_c t = 0..100: t = 2 takes 28 Newton iterations and 16 factorisations after
 * L-BFGS instead of 46 and 39; the whole run 197 factorisations instead of 241, every
 * energy the same to 14 digits. A pre-phase that stalls or runs out of evaluations leaves
 * its best point to Newton. */
static vm_status pre_phase(vm_shape *s, vm_error *err)
{
    /* Not from a flat start: the first buckling is where the sheet picks its branch from
     * the seeded perturbation, and L-BFGS amplifies that perturbation differently from
     * Newton's shifted steps (measured: with it fork_b's shape at t = 1 and loop_a's at
     * t = 1..2 were other buckled states, 1.8e-5 and 6.9e-3 away in energy, before
     * rejoining the old path); there the old Newton path is kept. */
    if (!s->min->pre_phase || !(s->p.pre_gtol > s->p.gtol) ||
        !(s->ginf > PRE_TRIGGER * s->p.pre_gtol) || !(s->e.bend > PRE_FLAT * s->e.total))
        return VM_OK;
    vm_status st = VM_OK;
    if (!s->opt && (st = vm_lbfgs_init(s, err)) != VM_OK)
        return st;
    const double gtol = s->p.gtol;
    const int max_eval = s->p.max_eval, iterations = s->rep.iterations;
    if (s->contact)
        memcpy(s->xpre, s->x, sizeof(double) * (size_t)s->n);
    s->p.gtol = s->p.pre_gtol;
    s->p.max_eval = PRE_MAX_EVALS;
    vm_lbfgs_begin(s);
    while (st == VM_OK && s->ginf > s->p.gtol)
        st = vm_lbfgs_iterate(s, err);
    s->p.gtol = gtol;
    s->p.max_eval = max_eval;
    s->rep.pre_evals = s->evals;
    s->rep.iterations = iterations;
    s->rep.nlopt_result = 0;
    if (st == VM_WARN_STOPPED)
        st = VM_OK; /* stalled or out of evaluations: Newton goes on from the best point */
    if (st != VM_OK) {
        vm_error_prefix(err, "in the L-BFGS pre-phase: ");
        return st;
    }
    if (s->contact) {
        /* L-BFGS's steps are not bounded by the collision check: keep its result only when
         * the straight path from the start to it is free of contact, else go on from the
         * start. */
        double tau = 0.0;
        for (int i = 0; i < s->n; i++)
            s->gt[i] = s->x[i] - s->xpre[i];
        st = vm_contact_step(s->contact, s->xpre, s->gt, &tau, err);
        if (st != VM_OK)
            return st;
        if (tau < 1.0) {
            memcpy(s->x, s->xpre, sizeof(double) * (size_t)s->n);
            s->rep.pre_rejected = 1;
            if ((st = vm_shape_eval_current(s, err)) != VM_OK)
                return st;
        }
    }
    s->min->begin(s); /* the positions moved */
    fill_report(s);
    return VM_OK;
}

/* One solve from the current positions: start, pre-phase, iterate to the gradient test. */
static vm_status relax_core(vm_shape *s, int *early, vm_error *err)
{
    vm_status st = vm_shape_start(s, err);
    if (st == VM_OK)
        st = pre_phase(s, err);
    *early = st != VM_OK;
    if (st != VM_OK)
        return st;
    while (vm_shape_test(s) != VM_OK) {
        const int budget = s->min->budget(s);
        if (s->min->spent(s) >= budget) {
            st = vm_error_set(err, VM_WARN_NOT_CONVERGED,
                              "%s did not converge in %d %s: gradient inf-norm %.3g > gtol %.3g "
                              "(energy %.10g); raise max_iter/max_eval or gtol",
                              s->min->name, budget, s->min->budget_unit, s->ginf, s->p.gtol,
                              s->e.total);
            break;
        }
        st = vm_shape_iterate(s, err);
        if (st == VM_WARN_STOPPED) {
            vm_error_prefix(err, "%s stopped without converging (gradient inf-norm %.3g > gtol "
                                 "%.3g): ",
                            s->min->name, s->ginf, s->p.gtol);
            st = VM_WARN_NOT_CONVERGED;
            if (err)
                err->status = st;
            break;
        }
        if (st < 0)
            break;
        st = VM_OK;
    }
    s->rep.iterations = s->min->spent(s);
    return st;
}

/* Saddle escape (params.escape). An eigenvalue below -ESC_LAMBDA_REL of the modulus off the
 * rigid motions is negative curvature: far above the rounding of v . H v (~1e-15) and of the
 * rotations' O(|g|) curvature, which the projection removes anyway. */
#define ESC_LAMBDA_REL 1e-9
#define ESC_MAX 3
#define ESC_ITERS 300
#define ESC_TOL 1e-3
/* Largest coordinate change of the step along the negative mode, in rho0: well inside the
 * basin of the buckled states (max |z| of order 1 on the default mesh), well above the
 * rounding of the saddle. */
#define ESC_STEP_RHO0 0.05

static void add_counts(vm_shape_report *acc, const vm_shape_report *r)
{
    acc->iterations += r->iterations;
    acc->n_factorizations += r->n_factorizations;
    acc->n_reused += r->n_reused;
    acc->cg_iterations += r->cg_iterations;
    acc->factor_seconds += r->factor_seconds;
    acc->max_shift = fmax(acc->max_shift, r->max_shift);
    acc->pre_evals += r->pre_evals;
    acc->n_solves += r->n_solves;
    acc->n_hessians += r->n_hessians;
    acc->n_energy += r->n_energy;
}

vm_status vm_shape_escape_start(vm_shape *s, const double *x0, const double *step, double *x,
                                double *tau, vm_error *err)
{
    *tau = 1.0;
    if (s->contact) {
        const vm_status st = vm_contact_step(s->contact, x0, step, tau, err);
        if (st != VM_OK)
            return st;
    }
    for (int i = 0; i < s->n; i++)
        x[i] = x0[i] + *tau * step[i];
    return VM_OK;
}

/* After a converged solve: the stability test and, with params.escape, the escape. The
 * test is the minimiser's shortcut (known_stable in its method table: Newton's when its last
 * factorisation proves it, no factorisation) when there is one, else vm_shape_lowest_mode
 * with skip_definite (one factorisation when H + mu I is positive definite at the smallest
 * shift). That factor, of H at the converged shape, becomes the minimiser's held factor for
 * the next solve (hold_factor in its table). On negative curvature, with
 * escape, steps of ESC_STEP_RHO0 along the lowest mode in both directions (with contact,
 * cut by the continuous collision check so that the start of the new solve is reached from
 * the saddle without two elements meeting, inside the barrier's domain), each solved again;
 * the lower converged energy below the saddle's wins. A state that no escape lowers, or any
 * saddle with escape off, is returned as it is, flagged unstable. */
static vm_status stability_and_escape(vm_shape *s, vm_error *err)
{
    vm_shape_report acc = s->rep;
    acc.lowest_eigenvalue = NAN;
    acc.stable = -1;
    acc.unstable = 0;
    acc.stability_shortcut = 0;
    const int n = s->n;
    const double scale = fmax(s->p.eps, s->p.kappa);
    double *x0 = NULL, *xb = NULL;
    vm_status st = VM_OK;
    for (int k = 0;; k++) {
        acc.lowest_eigenvalue = NAN;
        acc.stability_shortcut = 0;
        if (s->min->known_stable) {
            int known = 0;
            if ((st = s->min->known_stable(s, ESC_LAMBDA_REL * scale, &known, err)) != VM_OK)
                break;
            if (known) {
                acc.stability_shortcut = 1;
                acc.stable = 1;
                acc.unstable = 0;
                break;
            }
        }
        vm_shape_mode_report mr;
        /* s->step is the Newton scratch, free between solves. */
        vm_error e3;
        vm_error_clear(&e3);
        st = vm_shape_lowest_mode(s, ESC_ITERS, ESC_TOL, 1, s->step, &mr, &e3);
        acc.stability_factorizations += mr.n_factorizations;
        if (st == VM_ERR_NUMERIC) {
            /* The test itself broke down (no shift up to 1e4 of the modulus factors, or the
             * inverse iteration failed): the shape stays, marked not tested, and the run
             * goes on, as it did before every shape was tested. */
            acc.stable = -1;
            st = VM_OK;
            break;
        }
        if (st != VM_OK) {
            if (err)
                *err = e3;
            break;
        }
        if (mr.definite || !(mr.lambda < -ESC_LAMBDA_REL * scale)) {
            if (!mr.definite)
                acc.lowest_eigenvalue = mr.lambda;
            /* The test's factor is of H at the converged shape: a fresher guide for the next
             * solve of a time series than the one the minimiser holds from its last step. */
            if (mr.definite && s->min->hold_factor &&
                (st = s->min->hold_factor(s, vm_adjoint_held_factor(s), err)) != VM_OK)
                break;
            acc.stable = 1;
            acc.unstable = 0;
            break;
        }
        acc.lowest_eigenvalue = mr.lambda;
        acc.stable = 0;
        acc.unstable = 1;
        if (!s->p.escape || k == ESC_MAX)
            break;
        if (!x0) {
            x0 = malloc(sizeof(double) * (size_t)n);
            xb = malloc(sizeof(double) * (size_t)n);
            if (!x0 || !xb) {
                st = vm_error_set(err, VM_ERR_NOMEM, "out of memory for the saddle escape");
                break;
            }
        }
        memcpy(x0, s->x, sizeof(double) * (size_t)n);
        const double E0 = s->e.total;
        const double vmax = vm_inf_norm(s->step, n);
        const double a = vmax > 0 ? ESC_STEP_RHO0 * s->p.rho0 / vmax : 0.0;
        memcpy(xb, s->step, sizeof(double) * (size_t)n); /* the mode; relax overwrites step */
        double *mode = xb;
        double E_best = E0;
        int have = 0;
        double *xs = malloc(sizeof(double) * (size_t)n);
        if (!xs) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory for the saddle escape");
            break;
        }
        for (int sign = 1; sign >= -1; sign -= 2) {
            for (int i = 0; i < n; i++)
                s->gt[i] = sign * a * mode[i];
            double tau = 1.0;
            if ((st = vm_shape_escape_start(s, x0, s->gt, s->x, &tau, err)) != VM_OK)
                break;
            if (tau < 1.0)
                acc.n_step_cut++;
            if (!(tau > 0))
                continue; /* no room on this side */
            s->started = 0;
            s->untouched = 0;
            vm_error e2;
            vm_error_clear(&e2);
            int early;
            const vm_status s2 = relax_core(s, &early, &e2);
            add_counts(&acc, &s->rep);
            if (s2 < 0 && s2 != VM_ERR_NUMERIC) {
                st = s2;
                if (err)
                    *err = e2;
                break;
            }
            if (s2 == VM_OK && s->ginf <= s->p.gtol && s->e.total < E_best) {
                E_best = s->e.total;
                memcpy(xs, s->x, sizeof(double) * (size_t)n);
                have = 1;
            }
        }
        if (st < 0) {
            free(xs);
            break;
        }
        memcpy(s->x, have ? xs : x0, sizeof(double) * (size_t)n);
        free(xs);
        if ((st = vm_shape_eval_current(s, err)) != VM_OK)
            break;
        acc.contact_pairs = s->rep.contact_pairs;
        s->started = 1;
        if (!have)
            break; /* no lower state found: returned as it is, flagged */
        acc.escapes++;
    }
    free(x0);
    free(xb);
    s->rep = acc;
    return st;
}

vm_status vm_shape_relax(vm_shape *s, vm_shape_report *rep, vm_error *err)
{
    int early;
    vm_status st = relax_core(s, &early, err);
    if (early)
        return st;
    s->rep.lowest_eigenvalue = NAN;
    s->rep.stable = -1;
    if (st == VM_OK && s->ginf <= s->p.gtol)
        st = stability_and_escape(s, err);
    fill_report(s);
    s->rep.contact_distance = INFINITY;
    if (s->contact && st >= 0) {
        vm_status sd = vm_contact_min_distance(s->contact, s->x, &s->rep.contact_distance, err);
        if (sd != VM_OK)
            st = sd;
    }
    if (st == VM_OK && s->rep.converged) {
        double *t = s->xk2;
        s->xk2 = s->xk1;
        s->xk1 = s->xk;
        s->xk = t;
        memcpy(s->xk, s->x, sizeof(double) * (size_t)s->n);
        s->hist = s->hist < 3 ? s->hist + 1 : 3;
        s->untouched = 1;
    } else {
        s->hist = 0;
    }
    if (rep)
        *rep = s->rep;
    return st;
}
