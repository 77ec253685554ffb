/* The inverse design's objective (relative L2 error of K against the target, summed over the
 * target times with weights, plus the K-on-w regression per time) and the mock forward
 * model that tests of the driver use in place of the flow and shape solvers. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/inverse_search.h"

/* Least squares K = slope w + intercept over the interior nodes, with Pearson r. A field
 * with no spread in w (or K) gives r = NaN and, for w, slope = NaN. */
static void fit_line(const vm_target *t, const double *w, const double *K, double *slope,
                     double *intercept, double *r)
{
    double n = 0, sw = 0, sk = 0;
    for (int v = 0; v < t->n_nodes; v++)
        if (t->interior[v]) {
            n += 1;
            sw += w[v];
            sk += K[v];
        }
    const double mw = sw / n, mk = sk / n;
    double sww = 0, skk = 0, swk = 0;
    for (int v = 0; v < t->n_nodes; v++)
        if (t->interior[v]) {
            const double dw = w[v] - mw, dk = K[v] - mk;
            sww += dw * dw;
            skk += dk * dk;
            swk += dw * dk;
        }
    *slope = sww > 0 ? swk / sww : NAN;
    *intercept = sww > 0 ? mk - *slope * mw : NAN;
    *r = sww > 0 && skk > 0 ? swk / sqrt(sww * skk) : NAN;
}

void vm_objective_from_fields(const vm_target *t, const double *K, const double *w,
                              vm_eval_result *res)
{
    const size_t N = (size_t)t->n_nodes;
    double obj = 0.0;
    for (int j = 0; j < t->n_times; j++) {
        res->error[j] = vm_target_relative_error(t, j, K + j * N);
        obj += t->weights[j] * res->error[j];
        fit_line(t, w + j * N, K + j * N, &res->slope[j], &res->intercept[j], &res->r[j]);
    }
    for (int j = t->n_times; j < VM_TARGET_MAX_TIMES; j++)
        res->error[j] = res->slope[j] = res->intercept[j] = res->r[j] = NAN;
    /* A non-finite K (a solver gone wrong) must never look like a good fit. */
    res->objective = isfinite(obj) ? obj : INFINITY;
}

void vm_objective_gradient(const vm_target *t, const double *K, double *dJ_dK)
{
    const int N = t->n_nodes;
    for (int j = 0; j < t->n_times; j++) {
        const double *Kj = K + (size_t)j * N, *Ks = t->K + (size_t)j * N;
        double *g = dJ_dK + (size_t)j * N;
        const double dist = vm_target_relative_error(t, j, Kj) * t->norm[j];
        const double scale = dist > 0 ? t->weights[j] / (dist * t->norm[j]) : 0.0;
        for (int v = 0; v < N; v++)
            g[v] = t->interior[v] ? scale * (Kj[v] - Ks[v]) : 0.0;
    }
}

/* ---------- mock forward model ---------- */

typedef struct mock_work {
    const vm_mock_config *cfg;
    const vm_mesh *mesh;
    const vm_target *target;
    double *dist;
    unsigned char *done;
} mock_work;

static void mock_destroy(void *p)
{
    mock_work *m = p;
    if (!m)
        return;
    free(m->dist);
    free(m->done);
    free(m);
}

static vm_status mock_create(const void *config, const vm_mesh *mesh, const vm_target *target,
                             void **out, vm_error *err)
{
    const vm_mock_config *cfg = config;
    *out = NULL;
    if (!(cfg->length > 0))
        return vm_error_set(err, VM_ERR_INVALID, "mock length %g must be > 0", cfg->length);
    mock_work *m = calloc(1, sizeof *m);
    if (!m)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    m->cfg = cfg;
    m->mesh = mesh;
    m->target = target;
    m->dist = malloc(sizeof(double) * (size_t)mesh->n_nodes);
    m->done = malloc((size_t)mesh->n_nodes);
    if (!m->dist || !m->done) {
        mock_destroy(m);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    *out = m;
    return VM_OK;
}

static vm_status mock_eval(void *p, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    (void)err;
    mock_work *m = p;
    const vm_mesh *mesh = m->mesh;
    const int N = mesh->n_nodes;
    for (int v = 0; v < N; v++) {
        m->dist[v] = INFINITY;
        m->done[v] = 0;
    }
    m->dist[mesh->source] = 0.0;
    /* Dense Dijkstra: N is small and this runs only in tests. */
    for (int it = 0; it < N; it++) {
        int u = -1;
        for (int v = 0; v < N; v++)
            if (!m->done[v] && (u < 0 || m->dist[v] < m->dist[u]))
                u = v;
        m->done[u] = 1;
        for (int q = mesh->adj_ptr[u]; q < mesh->adj_ptr[u + 1]; q++) {
            const int v = mesh->adj[q];
            const double len = sqrt(d->resistance[mesh->adj_edge[q]] / d->R0);
            if (m->dist[u] + len < m->dist[v])
                m->dist[v] = m->dist[u] + len;
        }
    }
    for (int j = 0; j < m->target->n_times; j++) {
        double *w = out->w + (size_t)j * N, *K = out->K + (size_t)j * N;
        double mean = 0.0;
        for (int v = 0; v < N; v++) {
            w[v] = exp(-m->dist[v] / (m->cfg->length * m->target->times[j]));
            mean += w[v];
        }
        mean /= N;
        for (int v = 0; v < N; v++)
            K[v] = m->cfg->gain * (w[v] - mean);
    }
    out->converged = 1;
    out->n_solves = 0;
    out->verified = 1; /* exact: no continuation */
    out->branch_jump = 0;
    out->self_intersections = -1; /* the mock has no shapes */
    return VM_OK;
}

vm_forward_model vm_forward_mock(const vm_mock_config *config)
{
    vm_forward_model m = {mock_create, mock_eval, mock_destroy, config, NULL, NULL};
    return m;
}
