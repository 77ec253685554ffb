/* The flow network: parameters and their checks, assembly of the Laplacian, the CHOLMOD
 * factorisations, the initial condition and the derived outputs (P, W, w). The time
 * steppers live in flow_integrators.c. */
#include "flow_internal.h"
#include "serial.h"
#include "model/init.h"
#include "model/params.h"

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

/* The integrators: their scene names, "auto" (the default below) and then by value of
 * vm_integrator (the parameter table's list), and their method tables, found by those
 * names. A new integrator is its stepper and vm_flow_integrator_type in
 * flow_integrators.c, one row in integrator_types, its name here and its value in
 * vm_integrator (flow.h); the driver below is unchanged. */
static const char *const integrator_names[] = {
    "auto", "euler", "backward_euler", "crank_nicolson", "bdf2", "exact", "chebyshev", NULL,
};
static const vm_flow_integrator_type *const integrator_types[] = {
    &vm_flow_euler, &vm_flow_backward_euler, &vm_flow_crank_nicolson,
    &vm_flow_bdf2,  &vm_flow_exact,          &vm_flow_chebyshev,
};
static const char *const initial_names[] = {"empty", "zero_pressure", NULL};

#define FP(field) offsetof(vm_flow_params, field)
#define GT0 0, VM_PARAM_LO | VM_PARAM_LO_OPEN, NULL

/* Every parameter a scene sets, with its default and range (docs/model.md §2); the scene's
 * [flow] section reads this table (output_every also fixes the scene's output times). */
const vm_param_def vm_flow_param_defs[] = {
    {"C", VM_PARAM_REAL, FP(C), VM_PARAM_DEF(2), GT0, "capacitance per node"},
    {"Rc", VM_PARAM_REAL, FP(Rc), VM_PARAM_DEF(1), GT0, "resistance from a node to its capacitor"},
    {"Rp", VM_PARAM_REAL, FP(Rp), VM_PARAM_DEF(0.001), GT0,
     "resistance from the pressure source to the source node"},
    {"Pp", VM_PARAM_REAL, FP(Pp), VM_PARAM_DEF(1), GT0, "source pressure"},
    {"integrator", VM_PARAM_ENUM, FP(integrator), VM_INTEGRATOR_CHEBYSHEV, "auto", 0, VM_PARAM_AUTO,
     integrator_names, "time integrator (auto: the flow library's default)"},
    {"dt", VM_PARAM_REAL, FP(dt), VM_PARAM_DEF(0.01), GT0, "time step; must divide output_every"},
    {"initial", VM_PARAM_ENUM, FP(initial), VM_INITIAL_EMPTY, "empty", 0, 0, initial_names,
     "empty: V(0) = 0; zero_pressure: the paper's P(0) = 0"},
    {"output_every", VM_PARAM_REAL, FP(output_every), VM_PARAM_DEF(1), GT0,
     "time between outputs; must divide t_end"},
};
const int vm_flow_n_param_defs = (int)(sizeof vm_flow_param_defs / sizeof vm_flow_param_defs[0]);

_Static_assert(sizeof(vm_integrator) == sizeof(int) && sizeof(vm_initial) == sizeof(int),
               "the table stores enums as int");

static const vm_param_def *integrator_def(void)
{
    return vm_param_find(vm_flow_param_defs, vm_flow_n_param_defs, "integrator");
}

static const vm_param_def *initial_def(void)
{
    return vm_param_find(vm_flow_param_defs, vm_flow_n_param_defs, "initial");
}

const char *vm_integrator_name(vm_integrator integrator)
{
    return vm_param_enum_name(integrator_def(), (int)integrator);
}

vm_status vm_integrator_from_name(const char *name, vm_integrator *integrator)
{
    if (!name || !integrator || strcmp(name, "auto") == 0)
        return VM_ERR_INVALID;
    const int v = vm_param_enum_value(integrator_def(), name);
    if (v < 0)
        return VM_ERR_INVALID;
    *integrator = (vm_integrator)v;
    return VM_OK;
}

const vm_flow_integrator_type *vm_flow_integrator_type_of(vm_integrator integrator)
{
    const char *name = vm_integrator_name(integrator);
    for (size_t i = 0; name && i < sizeof integrator_types / sizeof integrator_types[0]; i++)
        if (strcmp(integrator_types[i]->name, name) == 0)
            return integrator_types[i];
    return NULL;
}

const char *vm_initial_name(vm_initial initial)
{
    return vm_param_enum_name(initial_def(), (int)initial);
}

vm_status vm_initial_from_name(const char *name, vm_initial *initial)
{
    if (!name || !initial)
        return VM_ERR_INVALID;
    const int v = vm_param_enum_value(initial_def(), name);
    if (v < 0)
        return VM_ERR_INVALID;
    *initial = (vm_initial)v;
    return VM_OK;
}

vm_flow_params vm_flow_params_default(void)
{
    vm_flow_params p;
    memset(&p, 0, sizeof p);
    vm_params_set_defaults(vm_flow_param_defs, vm_flow_n_param_defs, &p);
    return p;
}

vm_status vm_flow_params_check(const vm_flow_params *p, vm_error *err)
{
    return vm_params_check(vm_flow_param_defs, vm_flow_n_param_defs, "flow", p, err);
}

static vm_status check_network(const vm_mesh *mesh, const double *resistance, vm_error *err)
{
    if (!mesh || !resistance)
        return vm_error_set(err, VM_ERR_INVALID, "flow: mesh or resistance is NULL");
    for (int e = 0; e < mesh->n_edges; e++)
        if (!(isfinite(resistance[e]) && resistance[e] > 0)) {
            const int a = mesh->edges[2 * e], b = mesh->edges[2 * e + 1];
            return vm_error_set(err, VM_ERR_INVALID,
                                "edge %d ((k,i) = (%d,%d)-(%d,%d)) has resistance %g: must be "
                                "positive and finite",
                                e, mesh->lattice[2 * a], mesh->lattice[2 * a + 1],
                                mesh->lattice[2 * b], mesh->lattice[2 * b + 1], resistance[e]);
        }
    return VM_OK;
}

/* Gershgorin: every eigenvalue of L lies below max_i (L_ii + sum_j |L_ij|). */
static double gershgorin(const vm_mesh *mesh, const double *resistance, double Rp)
{
    double best = 0;
    for (int v = 0; v < mesh->n_nodes; v++) {
        double g = 0;
        for (int q = mesh->adj_ptr[v]; q < mesh->adj_ptr[v + 1]; q++)
            g += 1.0 / resistance[mesh->adj_edge[q]];
        double row = 2 * g + (v == mesh->source ? 1.0 / Rp : 0.0);
        if (row > best)
            best = row;
    }
    return best;
}

static double euler_bound(double lambda_g, const vm_flow_params *p)
{
    /* Fastest decay rate g(lambda) = lambda / (C (1 + Rc lambda)) grows with lambda, so
     * the Gershgorin bound on lambda gives an upper bound on the rate. */
    return 2.0 * p->C * (1.0 + p->Rc * lambda_g) / lambda_g;
}

vm_status vm_flow_stability_bound_of(const vm_mesh *mesh, const double *resistance,
                                     const vm_flow_params *params, double *bound,
                                     vm_error *err)
{
    vm_status s;
    if ((s = vm_flow_params_check(params, err)) || (s = check_network(mesh, resistance, err)))
        return s;
    *bound = euler_bound(gershgorin(mesh, resistance, params->Rp), params);
    return VM_OK;
}

double vm_flow_stability_bound(const vm_flow *f)
{
    return euler_bound(f->lambda_g, &f->p);
}

void vm_flow_matvec(vm_flow *f, const double *x, double *y)
{
    for (int r = 0; r < f->n; r++) {
        double s = 0;
        for (int q = f->lp[r]; q < f->lp[r + 1]; q++)
            s += f->lx[q] * x[f->li[q]];
        y[r] = s;
    }
    f->n_matvecs++;
}

vm_status vm_flow_solve(vm_flow *f, cholmod_factor *factor, const double *x, double *y,
                        vm_error *err)
{
    memcpy(f->rhs->x, x, sizeof(double) * (size_t)f->n);
    /* solve2 reuses sol, ywork and ework once allocated: no allocation after the first. */
    const vm_serial one = vm_serial_enter(); /* see serial.h */
    int ok = cholmod_solve2(CHOLMOD_A, factor, f->rhs, NULL, &f->sol, NULL, &f->ywork,
                            &f->ework, &f->cm);
    vm_serial_leave(one);
    if (!ok || f->cm.status != CHOLMOD_OK)
        return vm_error_set(err, VM_ERR_SOLVER, "flow: CHOLMOD solve failed (status %d)",
                            f->cm.status);
    memcpy(y, f->sol->x, sizeof(double) * (size_t)f->n);
    f->n_solves++;
    return VM_OK;
}

vm_status vm_flow_factor(vm_flow *f, double alpha, cholmod_factor **out, vm_error *err)
{
    /* Column j of the lower triangle is row j of the CSR restricted to i >= j. */
    int *cp = f->kmat->p, *ci = f->kmat->i;
    double *cx = f->kmat->x;
    int nz = 0;
    for (int j = 0; j < f->n; j++) {
        cp[j] = nz;
        for (int q = f->lp[j]; q < f->lp[j + 1]; q++) {
            const int i = f->li[q];
            if (i < j)
                continue;
            ci[nz] = i;
            cx[nz] = alpha * f->lx[q] + (i == j ? 1.0 : 0.0);
            nz++;
        }
    }
    cp[f->n] = nz;
    cholmod_factor *fac = cholmod_copy_factor(f->fsym, &f->cm);
    if (!fac)
        return vm_error_set(err, VM_ERR_NOMEM, "flow: CHOLMOD could not copy the analysis");
    const vm_serial one = vm_serial_enter();
    int ok = cholmod_factorize(f->kmat, fac, &f->cm);
    vm_serial_leave(one);
    if (!ok || f->cm.status != CHOLMOD_OK) {
        const int st = f->cm.status;
        cholmod_free_factor(&fac, &f->cm);
        return vm_error_set(err, VM_ERR_SOLVER,
                            "flow: CHOLMOD factorisation of I + %g L failed (status %d%s)",
                            alpha, st,
                            st == CHOLMOD_NOT_POSDEF ? ", not positive definite: check that "
                                                       "every resistance is positive"
                                                     : "");
    }
    *out = fac;
    return VM_OK;
}

void vm_flow_destroy(vm_flow *f)
{
    if (!f)
        return;
    if (f->cm_started) {
        cholmod_free_sparse(&f->kmat, &f->cm);
        cholmod_free_factor(&f->fsym, &f->cm);
        cholmod_free_factor(&f->fa, &f->cm);
        cholmod_free_factor(&f->fk, &f->cm);
        cholmod_free_factor(&f->fk1, &f->cm);
        cholmod_free_dense(&f->rhs, &f->cm);
        cholmod_free_dense(&f->sol, &f->cm);
        cholmod_free_dense(&f->ywork, &f->cm);
        cholmod_free_dense(&f->ework, &f->cm);
        cholmod_finish(&f->cm);
    }
    free(f->lp);
    free(f->li);
    free(f->lx);
    free(f->v);
    free(f->v_prev);
    free(f->tmp);
    free(f->tmp2);
    free(f->P);
    free(f->W);
    free(f->w);
    free(f->q);
    free(f->lambda);
    free(f->mu);
    free(f->c);
    free(f->ework_exact);
    free(f->basis);
    free(f->bessel);
    free(f);
}

/* P = Pp + (I + Rc L)^{-1} v, W = C (Pp + v), w = 1 + v / Pp; and the finiteness check. */
static vm_status update_outputs(vm_flow *f, vm_error *err)
{
    const int n = f->n;
    for (int i = 0; i < n; i++)
        if (!isfinite(f->v[i]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "flow: non-finite capacitor voltage at node %d at t = %g "
                                "(integrator %s, dt = %g); use an implicit integrator "
                                "(bdf2) or the default chebyshev",
                                i, f->t, f->type->name, f->p.dt);
    vm_status s = vm_flow_solve(f, f->fa, f->v, f->P, err);
    if (s)
        return s;
    const double Pp = f->p.Pp, C = f->p.C;
    for (int i = 0; i < n; i++) {
        f->P[i] += Pp;
        f->W[i] = C * (Pp + f->v[i]);
        f->w[i] = 1.0 + f->v[i] / Pp;
        if (!isfinite(f->P[i]))
            return vm_error_set(err, VM_ERR_NUMERIC, "flow: non-finite pressure at node %d at "
                                "t = %g", i, f->t);
    }
    return VM_OK;
}

#define ALLOC(ptr, count)                                                          \
    do {                                                                           \
        (ptr) = calloc((size_t)(count), sizeof *(ptr));                            \
        if (!(ptr)) {                                                              \
            s = vm_error_set(err, VM_ERR_NOMEM, "flow: out of memory (%s)", #ptr); \
            goto fail;                                                             \
        }                                                                          \
    } while (0)

vm_status vm_flow_create(const vm_mesh *mesh, const double *resistance,
                         const vm_flow_params *params, vm_flow **out, vm_error *err)
{
    vm_status s = vm_require_init("vm_flow_create", err);
    if (s != VM_OK)
        return s;
    vm_flow *f = NULL;
    if (!out)
        return vm_error_set(err, VM_ERR_INVALID, "flow: out is NULL");
    *out = NULL;
    if ((s = vm_flow_params_check(params, err)) || (s = check_network(mesh, resistance, err)))
        return s;

    const vm_flow_integrator_type *type = vm_flow_integrator_type_of(params->integrator);
    if (!type)
        return vm_error_set(err, VM_ERR_INTERNAL, "flow: integrator %s has no method table",
                            vm_integrator_name(params->integrator));
    const double lambda_g = gershgorin(mesh, resistance, params->Rp);

    f = calloc(1, sizeof *f);
    if (!f)
        return vm_error_set(err, VM_ERR_NOMEM, "flow: out of memory");
    f->p = *params;
    f->type = type;
    f->n = mesh->n_nodes;
    f->source = mesh->source;
    f->lambda_g = lambda_g;
    const int n = f->n;

    /* Laplacian in CSR: the mesh's adjacency is sorted, so inserting the diagonal at its
     * place keeps every row sorted. */
    const int nnz = mesh->adj_ptr[n] + n;
    ALLOC(f->lp, n + 1);
    ALLOC(f->li, nnz);
    ALLOC(f->lx, nnz);
    {
        int z = 0;
        for (int v = 0; v < n; v++) {
            f->lp[v] = z;
            double diag = v == mesh->source ? 1.0 / params->Rp : 0.0;
            int diag_at = -1;
            for (int q = mesh->adj_ptr[v]; q < mesh->adj_ptr[v + 1]; q++) {
                const int u = mesh->adj[q];
                if (u > v && diag_at < 0) {
                    diag_at = z++;
                }
                const double g = 1.0 / resistance[mesh->adj_edge[q]];
                f->li[z] = u;
                f->lx[z] = -g;
                diag += g;
                z++;
            }
            if (diag_at < 0)
                diag_at = z++;
            f->li[diag_at] = v;
            f->lx[diag_at] = diag;
        }
        f->lp[n] = z;
    }

    ALLOC(f->v, n);
    ALLOC(f->v_prev, n);
    ALLOC(f->tmp, n);
    ALLOC(f->tmp2, n);
    ALLOC(f->P, n);
    ALLOC(f->W, n);
    ALLOC(f->w, n);

    cholmod_start(&f->cm);
    f->cm_started = 1;
    /* Few nodes per row and many solves per factorisation: let CHOLMOD pick the ordering
     * (AMD or METIS); results must not depend on how many threads BLAS uses. */
    f->kmat = cholmod_allocate_sparse((size_t)n, (size_t)n, (size_t)(mesh->adj_ptr[n] / 2 + n),
                                      1, 1, -1, CHOLMOD_REAL, &f->cm);
    f->rhs = cholmod_allocate_dense((size_t)n, 1, (size_t)n, CHOLMOD_REAL, &f->cm);
    if (!f->kmat || !f->rhs) {
        s = vm_error_set(err, VM_ERR_NOMEM, "flow: CHOLMOD could not allocate (status %d)",
                         f->cm.status);
        goto fail;
    }
    /* The pattern is that of L + I whatever alpha is: fill it once and analyse it once. */
    {
        int *cp = f->kmat->p, *ci = f->kmat->i;
        double *cx = f->kmat->x;
        int z = 0;
        for (int j = 0; j < n; j++) {
            cp[j] = z;
            for (int q = f->lp[j]; q < f->lp[j + 1]; q++)
                if (f->li[q] >= j) {
                    ci[z] = f->li[q];
                    cx[z] = f->lx[q];
                    z++;
                }
        }
        cp[n] = z;
        /* METIS, which CHOLMOD may call for the ordering, keeps its random-number state
         * in globals: two threads ordering at once would draw from one stream and get
         * orderings (so rounding) that depend on timing. One analysis at a time. */
#pragma omp critical(vm_cholmod_analyze)
        f->fsym = cholmod_analyze(f->kmat, &f->cm);
        if (!f->fsym || f->cm.status != CHOLMOD_OK) {
            s = vm_error_set(err, VM_ERR_SOLVER, "flow: CHOLMOD analysis failed (status %d)",
                             f->cm.status);
            goto fail;
        }
    }
    if ((s = vm_flow_factor(f, params->Rc, &f->fa, err)))
        goto fail;

    /* Initial condition in v = V - Pp. empty: V = 0, v = -Pp. zero_pressure: P = 0, so
     * u = P - Pp = -Pp and v = (I + Rc L) u = -Pp (1 + Rc L 1). */
    for (int i = 0; i < n; i++)
        f->v[i] = -params->Pp;
    if (params->initial == VM_INITIAL_ZERO_PRESSURE) {
        vm_flow_matvec(f, f->v, f->tmp);
        for (int i = 0; i < n; i++)
            f->v[i] += params->Rc * f->tmp[i];
    }
    f->t = 0;
    f->step = 0;

    if ((s = f->type->setup(f, err)))
        goto fail;
    if ((s = update_outputs(f, err)))
        goto fail;
    *out = f;
    return VM_OK;
fail:
    vm_flow_destroy(f);
    return s;
}

vm_status vm_flow_advance(vm_flow *f, double t, vm_error *err)
{
    if (!f)
        return vm_error_set(err, VM_ERR_INVALID, "flow: NULL");
    if (!isfinite(t) || t < f->t)
        return vm_error_set(err, VM_ERR_INVALID,
                            "flow: cannot advance to t = %g from t = %g (time only moves "
                            "forward)",
                            t, f->t);
    vm_status s = f->type->advance(f, t, err);
    if (s)
        return s;
    return update_outputs(f, err);
}

double vm_flow_time(const vm_flow *f) { return f->t; }
int vm_flow_n_nodes(const vm_flow *f) { return f->n; }
const double *vm_flow_pressure(const vm_flow *f) { return f->P; }
const double *vm_flow_fluid(const vm_flow *f) { return f->W; }
const double *vm_flow_relative_fluid(const vm_flow *f) { return f->w; }
const vm_flow_params *vm_flow_get_params(const vm_flow *f) { return &f->p; }

double vm_flow_inflow(const vm_flow *f)
{
    return (f->p.Pp - f->P[f->source]) / f->p.Rp;
}

void vm_flow_work(const vm_flow *f, long *n_solves, long *n_matvecs)
{
    if (n_solves)
        *n_solves = f->n_solves;
    if (n_matvecs)
        *n_matvecs = f->n_matvecs;
}
