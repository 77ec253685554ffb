/* The curvature of the rest-length metric (Theorema Egregium: the Gaussian curvature a thin
 * sheet wants is that of its rest metric): the angle deficit of the mesh computed from the
 * edge rest lengths alone, triangle angles by the law of cosines and areas by Heron's formula,
 * with no shape solve; its exact vector-Jacobian product; and a forward model built on it, the
 * first stage of an edges search (`[search] prestage = metric`). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/inverse_forward.h"

/* One triangle with sides a, b, c: the angle alpha opposite a (at the corner between b and
 * c), and with d non-NULL its derivatives by a, b, c. 16 A^2 = 2 a^2 b^2 + 2 b^2 c^2 +
 * 2 c^2 a^2 - a^4 - b^4 - c^4; alpha = atan2(4 A, b^2 + c^2 - a^2), which keeps full accuracy
 * near 0 and pi. Derivatives: d alpha/da = a / (2 A), d alpha/db = -(a^2 + b^2 - c^2) /
 * (4 A b), d alpha/dc = -(a^2 + c^2 - b^2) / (4 A c). */
static double corner_angle(double a, double b, double c, double A4, double *d)
{
    const double alpha = atan2(A4, b * b + c * c - a * a);
    if (d) {
        d[0] = 2 * a / A4;
        d[1] = -(a * a + b * b - c * c) / (A4 * b);
        d[2] = -(a * a + c * c - b * b) / (A4 * c);
    }
    return alpha;
}

/* 4 A of a triangle with sides a, b, c (Heron, in the stable product form); NaN when the sides
 * break the triangle inequality. */
static double four_area(double a, double b, double c)
{
    const double p = (a + b + c) * (-a + b + c) * (a - b + c) * (a + b - c);
    return p > 0 ? sqrt(p) : NAN;
}

/* The rest lengths of face f's three sides: side k is opposite corner k. */
static int face_sides(const vm_mesh *mesh, const double *rest, int f, int edge[3], double len[3])
{
    const int *n = mesh->faces + 3 * f;
    for (int k = 0; k < 3; k++) {
        edge[k] = vm_mesh_edge(mesh, n[(k + 1) % 3], n[(k + 2) % 3]);
        if (edge[k] < 0)
            return 0;
        len[k] = rest[edge[k]];
    }
    return 1;
}

/* The sum of the metric's corner angles at node v and its area (one third of its faces'),
 * from the rest lengths. */
static vm_status node_angles(const vm_mesh *mesh, const double *rest, int v, double *angles_out,
                             double *a3_out, vm_error *err)
{
    double angles = 0, a3 = 0;
    for (int t = mesh->node_face_ptr[v]; t < mesh->node_face_ptr[v + 1]; t++) {
        const int f = mesh->node_faces[t];
        const int *n = mesh->faces + 3 * f;
        int edge[3];
        double len[3];
        if (!face_sides(mesh, rest, f, edge, len))
            return vm_error_set(err, VM_ERR_INVALID, "face %d has a side that is no edge", f);
        const int k = n[0] == v ? 0 : n[1] == v ? 1 : 2;
        const double A4 = four_area(len[0], len[1], len[2]);
        if (!(A4 > 0) || !isfinite(A4))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "face %d: rest lengths %g, %g, %g make no triangle", f, len[0],
                                len[1], len[2]);
        angles += corner_angle(len[k], len[(k + 1) % 3], len[(k + 2) % 3], A4, NULL);
        a3 += A4 / 12.0; /* one third of the area */
    }
    *angles_out = angles;
    *a3_out = a3;
    return VM_OK;
}

vm_status vm_metric_curvature(const vm_mesh *mesh, const double *rest, double *K, double *area,
                              vm_error *err)
{
    if (!mesh || !rest || !K)
        return vm_error_set(err, VM_ERR_INVALID, "vm_metric_curvature: NULL argument");
    const double two_pi = 6.28318530717958647692;
    for (int v = 0; v < mesh->n_nodes; v++) {
        double angles, a3;
        const vm_status sa = node_angles(mesh, rest, v, &angles, &a3, err);
        if (sa != VM_OK)
            return sa;
        if (area)
            area[v] = a3;
        if (mesh->boundary[v]) {
            K[v] = 0.0;
            continue;
        }
        if (!(a3 > 0))
            return vm_error_set(err, VM_ERR_NUMERIC, "node %d has no area", v);
        K[v] = (two_pi - angles) / a3;
    }
    return VM_OK;
}

vm_status vm_metric_curvature_vjp(const vm_mesh *mesh, const double *rest, const double *dJ_dK,
                                  double *dJ_drest, vm_error *err)
{
    if (!mesh || !rest || !dJ_dK || !dJ_drest)
        return vm_error_set(err, VM_ERR_INVALID, "vm_metric_curvature_vjp: NULL argument");
    const double two_pi = 6.28318530717958647692;
    memset(dJ_drest, 0, sizeof(double) * (size_t)mesh->n_edges);
    for (int v = 0; v < mesh->n_nodes; v++) {
        if (mesh->boundary[v] || dJ_dK[v] == 0.0)
            continue;
        if (!isfinite(dJ_dK[v]))
            return vm_error_set(err, VM_ERR_NUMERIC, "dJ/dK at node %d is %g", v, dJ_dK[v]);
        /* K_v and A_v as vm_metric_curvature computes them. */
        double angles, a3;
        const vm_status sa = node_angles(mesh, rest, v, &angles, &a3, err);
        if (sa != VM_OK)
            return sa;
        if (!(a3 > 0))
            return vm_error_set(err, VM_ERR_NUMERIC, "node %d has no area", v);
        const double Kv = (two_pi - angles) / a3;
        /* dK_v = -(sum d alpha) / A_v - K_v dA_v / A_v. */
        const double ga = -dJ_dK[v] / a3, gA = -dJ_dK[v] * Kv / a3;
        for (int t = mesh->node_face_ptr[v]; t < mesh->node_face_ptr[v + 1]; t++) {
            const int f = mesh->node_faces[t];
            const int *n = mesh->faces + 3 * f;
            int edge[3];
            double len[3];
            face_sides(mesh, rest, f, edge, len);
            const int k = n[0] == v ? 0 : n[1] == v ? 1 : 2;
            const double a = len[k], b = len[(k + 1) % 3], c = len[(k + 2) % 3];
            const double A4 = four_area(a, b, c);
            double d[3];
            corner_angle(a, b, c, A4, d);
            /* A = A4 / 4, dA/da = a (b^2 + c^2 - a^2) / (8 A) = a (b^2 + c^2 - a^2) / (2 A4);
             * A_v takes a third of it. */
            const double dA[3] = {a * (b * b + c * c - a * a) / (6 * A4),
                                  b * (a * a + c * c - b * b) / (6 * A4),
                                  c * (a * a + b * b - c * c) / (6 * A4)};
            for (int q = 0; q < 3; q++)
                dJ_drest[edge[(k + q) % 3]] += ga * d[q] + gA * dA[q];
        }
    }
    return VM_OK;
}

/* ---------- the metric forward model ---------- */

typedef struct metric_work {
    const vm_forward_metric_config *cfg;
    const vm_mesh *mesh;
    const vm_target *target;
    vm_flow *flow;     /* the last evaluation's network */
    double *rest;      /* n_times x n_edges: its rest lengths */
    double *Km;        /* n_times x n_nodes: its metric curvature, smoothed, before any scale */
    double *tmp;       /* n_nodes: smoothing scratch */
    double *alpha;     /* n_times: the scale applied (1 without scale_free) */
    double *drest, *dK, *lambda; /* vjp scratch */
    int have_state;
} metric_work;

static void metric_destroy(void *p)
{
    metric_work *r = p;
    if (!r)
        return;
    vm_flow_destroy(r->flow);
    free(r->rest);
    free(r->Km);
    free(r->tmp);
    free(r->alpha);
    free(r->drest);
    free(r->dK);
    free(r->lambda);
    free(r);
}

static vm_status metric_create(const void *config, const vm_mesh *mesh, const vm_target *target,
                               void **out, vm_error *err)
{
    const vm_forward_metric_config *cfg = config;
    *out = NULL;
    if (!cfg || !cfg->base)
        return vm_error_set(err, VM_ERR_INVALID, "metric forward model: no base configuration");
    if (cfg->smooth_steps < 0 || cfg->smooth_steps > 10000)
        return vm_error_set(err, VM_ERR_INVALID,
                            "metric forward model: smoothing steps %d (allowed: 0 .. 10000)",
                            cfg->smooth_steps);
    metric_work *r = calloc(1, sizeof *r);
    if (!r)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    r->cfg = cfg;
    r->mesh = mesh;
    r->target = target;
    const size_t N = (size_t)mesh->n_nodes, E = (size_t)mesh->n_edges,
                 T = (size_t)target->n_times;
    r->rest = malloc(sizeof(double) * E * T);
    r->Km = malloc(sizeof(double) * N * T);
    r->alpha = malloc(sizeof(double) * T);
    r->tmp = malloc(sizeof(double) * N);
    r->drest = malloc(sizeof(double) * E);
    r->dK = malloc(sizeof(double) * N);
    r->lambda = malloc(sizeof(double) * N * T);
    if (!r->rest || !r->Km || !r->alpha || !r->tmp || !r->drest || !r->dK || !r->lambda) {
        metric_destroy(r);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    *out = r;
    return VM_OK;
}

/* <a, b> over the target's interior nodes. */
static double interior_dot(const vm_target *t, const double *a, const double *b)
{
    double s = 0;
    for (int v = 0; v < t->n_nodes; v++)
        if (t->interior[v])
            s += a[v] * b[v];
    return s;
}

/* `steps` explicit diffusion steps f <- f + (1/8) L f on the interior nodes (L the graph
 * Laplacian of the edges between interior nodes; boundary nodes stay 0). L is symmetric, so
 * the smoother is its own transpose and the vjp applies it unchanged. 1/8 keeps every step a
 * contraction (at most 6 neighbours). */
static void smooth(const vm_mesh *m, int steps, double *f, double *tmp)
{
    const int N = m->n_nodes;
    for (int s = 0; s < steps; s++) {
        for (int v = 0; v < N; v++) {
            tmp[v] = 0.0;
            if (m->boundary[v])
                continue;
            double lap = 0.0;
            for (int q = m->adj_ptr[v]; q < m->adj_ptr[v + 1]; q++)
                if (!m->boundary[m->adj[q]])
                    lap += f[m->adj[q]] - f[v];
            tmp[v] = f[v] + 0.125 * lap;
        }
        memcpy(f, tmp, sizeof(double) * (size_t)N);
    }
}

static vm_status metric_eval(void *p, const vm_design *d, vm_forward_out *out, vm_error *err)
{
    metric_work *r = p;
    const vm_target *t = r->target;
    const vm_shape_params *sp = &r->cfg->base->shape;
    const size_t N = (size_t)r->mesh->n_nodes, E = (size_t)r->mesh->n_edges;
    r->have_state = 0;
    out->converged = 1;
    out->n_solves = 0;
    out->verified = 1; /* exact for this model: there is no path to follow */
    out->branch_jump = 0;
    out->self_intersections = -1; /* no shapes */
    vm_flow_destroy(r->flow);
    r->flow = NULL;
    vm_status st = vm_flow_create(r->mesh, d->resistance, &r->cfg->base->flow, &r->flow, err);
    if (st != VM_OK)
        return st;
    for (int j = 0; j < t->n_times; j++) {
        if ((st = vm_flow_advance(r->flow, t->times[j], err)) != VM_OK)
            return st;
        const double *w = vm_flow_relative_fluid(r->flow);
        double *rest = r->rest + (size_t)j * E, *Km = r->Km + (size_t)j * N;
        memcpy(out->w + (size_t)j * N, w, sizeof(double) * N);
        if ((st = vm_rest_lengths(r->mesh, w, sp->rho0, sp->m, rest, err)) != VM_OK ||
            (st = vm_metric_curvature(r->mesh, rest, Km, NULL, err)) != VM_OK) {
            vm_error_prefix(err, "t = %g: ", t->times[j]);
            return st;
        }
        smooth(r->mesh, r->cfg->smooth_steps, Km, r->tmp);
        /* scale_free: alpha = <K, K*> / <K, K> minimises ||alpha K - K*||. */
        double alpha = 1.0;
        if (r->cfg->scale_free) {
            const double kk = interior_dot(t, Km, Km);
            alpha = kk > 0 ? interior_dot(t, Km, t->K + (size_t)j * N) / kk : 0.0;
        }
        r->alpha[j] = alpha;
        for (size_t v = 0; v < N; v++)
            out->K[(size_t)j * N + v] = alpha * Km[v];
    }
    r->have_state = 1;
    return VM_OK;
}

static vm_status metric_vjp(void *p, const double *dJ_dK, double *dJ_dR, vm_error *err)
{
    metric_work *r = p;
    const vm_target *t = r->target;
    const size_t N = (size_t)r->mesh->n_nodes, E = (size_t)r->mesh->n_edges;
    if (!r->have_state || !r->flow)
        return vm_error_set(err, VM_ERR_INVALID, "metric forward model: vjp before an evaluation");
    vm_status st;
    for (int j = 0; j < t->n_times; j++) {
        const double *g = dJ_dK + (size_t)j * N, *Km = r->Km + (size_t)j * N;
        const double alpha = r->alpha[j];
        /* K~ = alpha(K) K: dJ/dK = alpha g + <g, K> d alpha/dK, and with alpha = <K, K*> /
         * <K, K>, d alpha/dK = (K* - 2 alpha K) / <K, K> on interior nodes. (At the optimum
         * <g, K> = 0 analytically; the term is kept so the product is exact anywhere.) */
        const double kk = r->cfg->scale_free ? interior_dot(t, Km, Km) : 0.0;
        const double gk = kk > 0 ? interior_dot(t, g, Km) : 0.0;
        for (size_t v = 0; v < N; v++) {
            double dv = (r->cfg->scale_free ? alpha : 1.0) * g[v];
            if (kk > 0 && t->interior[v])
                dv += gk * (t->K[(size_t)j * N + v] - 2 * alpha * Km[v]) / kk;
            r->dK[v] = dv;
        }
        smooth(r->mesh, r->cfg->smooth_steps, r->dK, r->tmp);
        if ((st = vm_metric_curvature_vjp(r->mesh, r->rest + (size_t)j * E, r->dK, r->drest,
                                          err)) != VM_OK) {
            vm_error_prefix(err, "t = %g: ", t->times[j]);
            return st;
        }
        vm_rest_lengths_vjp(r->mesh, r->cfg->base->shape.m, r->drest, r->lambda + (size_t)j * N);
    }
    return vm_flow_sensitivity_resistance(r->flow, r->mesh, t->n_times, t->times, r->lambda,
                                          dJ_dR, err);
}

vm_forward_model vm_forward_metric(const vm_forward_metric_config *config)
{
    vm_forward_model m = {metric_create, metric_eval, metric_destroy, config, metric_vjp, NULL};
    return m;
}
