/* Search spaces of the inverse design: continuous parameters mapped onto a major-edge mask
 * of the lattice. Families reuse the generators' structure (spine, midline, rows, 60-degree
 * branches) with real-valued spacings, offsets, angle and length; segments are free straight
 * veins. Every mask becomes a design through vm_design_from_mask, so the vein cost is the
 * uniform network's whatever the parameters. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "veinmorph/inverse_space.h"

#define SQRT3_2 0.86602540378443864676
#define VM_PI 3.14159265358979323846

typedef struct param_info {
    char name[24];
    double lo, hi;          /* allowed range */
    double blo, bhi;        /* current bounds */
} param_info;

struct vm_space {
    const vm_mesh *mesh;
    vm_space_params p;
    int dim;
    int ratio_index;        /* -1 when the ratio is fixed */
    param_info *par;        /* dim entries (cap allocated) */
    int cap;
    double cost_c;          /* edges: n_edges / sqrt(R0), the cost every layout keeps */
};

struct vm_space_work {
    int n_nodes;
    int *queue, *parent_edge;
    unsigned char *in_net, *seen;
};

static const char *const kind_names[] = {[VM_SPACE_FAMILY] = "family",
                                         [VM_SPACE_SEGMENTS] = "segments",
                                         [VM_SPACE_EDGES] = "edges"};
#define N_KINDS 3
static const char *const connect_names[] = {[VM_CONNECT_PATH] = "path",
                                            [VM_CONNECT_NONE] = "none"};

const char *vm_space_kind_name(vm_space_kind kind)
{
    return (unsigned)kind < N_KINDS ? kind_names[kind] : NULL;
}

vm_status vm_space_kind_from_name(const char *name, vm_space_kind *out)
{
    for (int j = 0; name && j < N_KINDS; j++)
        if (strcmp(name, kind_names[j]) == 0) {
            *out = (vm_space_kind)j;
            return VM_OK;
        }
    return VM_ERR_INVALID;
}

const char *vm_connect_name(vm_connect connect)
{
    return (unsigned)connect < 2 ? connect_names[connect] : NULL;
}

vm_status vm_connect_from_name(const char *name, vm_connect *out)
{
    for (int j = 0; name && j < 2; j++)
        if (strcmp(name, connect_names[j]) == 0) {
            *out = (vm_connect)j;
            return VM_OK;
        }
    return VM_ERR_INVALID;
}

void vm_space_params_default(vm_space_params *p)
{
    memset(p, 0, sizeof *p);
    p->kind = VM_SPACE_FAMILY;
    p->family = VM_FAMILY_FORK;
    p->n_segments = 4;
    p->connect = VM_CONNECT_PATH;
    p->R0 = 0.2;
    p->ratio = 1000.0;
    p->ratio_lo = p->ratio_hi = 1000.0;
}

static void add_param(vm_space *s, const char *name, double lo, double hi)
{
    if (s->dim == s->cap)
        return; /* cannot happen: cap is the dimension the kind needs */
    param_info *q = &s->par[s->dim++];
    snprintf(q->name, sizeof q->name, "%s", name);
    q->lo = q->blo = lo;
    q->hi = q->bhi = hi;
}

vm_status vm_space_create(const vm_mesh *mesh, const vm_space_params *p, vm_space **out,
                          vm_error *err)
{
    if (!out || !mesh || !p)
        return vm_error_set(err, VM_ERR_INVALID, "vm_space_create: NULL argument");
    *out = NULL;
    if (!(isfinite(p->R0) && p->R0 > 0))
        return vm_error_set(err, VM_ERR_INVALID, "design.R0 = %g must be positive and finite",
                            p->R0);
    if (!(isfinite(p->ratio) && p->ratio >= 1))
        return vm_error_set(err, VM_ERR_INVALID, "design.ratio = %g must be finite and >= 1",
                            p->ratio);
    if (!(isfinite(p->ratio_lo) && isfinite(p->ratio_hi) && p->ratio_lo >= 1 &&
          p->ratio_hi >= p->ratio_lo))
        return vm_error_set(err, VM_ERR_INVALID,
                            "ratio bounds [%g, %g]: need 1 <= lo <= hi, both finite",
                            p->ratio_lo, p->ratio_hi);
    if ((unsigned)p->connect > VM_CONNECT_NONE)
        return vm_error_set(err, VM_ERR_INVALID, "search.connect: unknown value %d",
                            (int)p->connect);
    vm_space *s = calloc(1, sizeof *s);
    if (s) {
        s->cap = p->kind == VM_SPACE_EDGES ? mesh->n_edges + 1 : VM_SPACE_MAX_DIM;
        s->par = calloc((size_t)s->cap, sizeof *s->par);
    }
    if (!s || !s->par) {
        vm_space_destroy(s);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    s->mesh = mesh;
    s->p = *p;
    const double M = mesh->midline, H = mesh->half_rows;
    if (p->kind == VM_SPACE_FAMILY) {
        switch (p->family) {
        case VM_FAMILY_FORK:
            add_param(s, "row_spacing", 1, H + 1);
            add_param(s, "row_offset", 0, 1);
            add_param(s, "row_extent", 0, 1);
            break;
        case VM_FAMILY_LEAF:
        case VM_FAMILY_LOOP:
            add_param(s, "spacing", 1, fmax(1, M - 1));
            add_param(s, "offset", 0, 1);
            add_param(s, "angle", 30, 150);
            add_param(s, "length", 0, 1);
            if (p->family == VM_FAMILY_LOOP) {
                add_param(s, "row_spacing", 1, H + 1);
                add_param(s, "row_offset", 0, 1);
                add_param(s, "row_extent", 0, 1);
            }
            break;
        default:
            vm_space_destroy(s);
            return vm_error_set(err, VM_ERR_INVALID,
                                "search.family = %s: the family space takes fork, leaf or loop",
                                vm_family_name(p->family) ? vm_family_name(p->family) : "?");
        }
    } else if (p->kind == VM_SPACE_SEGMENTS) {
        if (p->n_segments < 1 || p->n_segments > VM_SPACE_MAX_SEGMENTS) {
            vm_space_destroy(s);
            return vm_error_set(err, VM_ERR_INVALID, "search.segments = %d (allowed: 1 .. %d)",
                                p->n_segments, VM_SPACE_MAX_SEGMENTS);
        }
        for (int j = 1; j <= p->n_segments; j++) {
            char name[24];
            snprintf(name, sizeof name, "x_%d", j);
            add_param(s, name, 0, M - 1);
            snprintf(name, sizeof name, "y_%d", j);
            add_param(s, name, -H * SQRT3_2, H * SQRT3_2);
            snprintf(name, sizeof name, "angle_%d", j);
            add_param(s, name, -180, 180);
            snprintf(name, sizeof name, "length_%d", j);
            add_param(s, name, 0, M - 1);
        }
    } else if (p->kind == VM_SPACE_EDGES) {
        if (p->ratio_hi > p->ratio_lo) {
            vm_space_destroy(s);
            return vm_error_set(err, VM_ERR_INVALID,
                                "[bounds] ratio: the edges space sets every resistance itself; "
                                "the ratio is not a parameter there");
        }
        const double half = 0.5 * log(p->ratio);
        for (int e = 0; e < mesh->n_edges; e++) {
            char name[24];
            snprintf(name, sizeof name, "log_g_%d", e);
            add_param(s, name, -20, 20);
            s->par[e].blo = -half;
            s->par[e].bhi = half;
        }
        s->cost_c = mesh->n_edges / sqrt(p->R0);
        s->ratio_index = -1;
        *out = s;
        return VM_OK;
    } else {
        vm_space_destroy(s);
        return vm_error_set(err, VM_ERR_INVALID, "search.space: unknown kind %d", (int)p->kind);
    }
    s->ratio_index = -1;
    if (p->ratio_hi > p->ratio_lo) {
        s->ratio_index = s->dim;
        add_param(s, "ratio", 1, 1e12);
        s->par[s->ratio_index].blo = p->ratio_lo;
        s->par[s->ratio_index].bhi = p->ratio_hi;
    }
    *out = s;
    return VM_OK;
}

void vm_space_destroy(vm_space *s)
{
    if (!s)
        return;
    free(s->par);
    free(s);
}

int vm_space_differentiable(const vm_space *s)
{
    return s->p.kind == VM_SPACE_EDGES;
}

/* x clamped to the bounds (non-finite values to the lower bound), as every map reads it. */
static double param_value(const vm_space *s, const double *x, int j)
{
    const param_info *q = &s->par[j];
    const double v = isfinite(x[j]) ? x[j] : q->blo;
    return v < q->blo ? q->blo : v > q->bhi ? q->bhi : v;
}

/* The edges map: t_e = exp(x_e/2), S = sum t, sqrt(g_e) = c t_e / S, so
 * R_e = (S / (c t_e))^2 and sum_e 1/sqrt(R_e) = c exactly. The exponent is taken about the
 * largest x so that no term overflows. */
void vm_space_resistance(const vm_space *s, const double *x, double *R)
{
    const int E = s->mesh->n_edges;
    double xmax = -INFINITY;
    for (int e = 0; e < E; e++)
        xmax = fmax(xmax, param_value(s, x, e));
    double S = 0.0;
    for (int e = 0; e < E; e++)
        S += exp(0.5 * (param_value(s, x, e) - xmax));
    for (int e = 0; e < E; e++) {
        const double r = S / (s->cost_c * exp(0.5 * (param_value(s, x, e) - xmax)));
        R[e] = r * r;
    }
}

/* ln R_e = 2 ln S - 2 ln c - x_e, so d ln R_e / d x_k = q_k - delta_ek with q_k = t_k / S. */
void vm_space_resistance_vjp(const vm_space *s, const double *x, const double *dJ_dR,
                             double *dJ_dx)
{
    const int E = s->mesh->n_edges;
    double xmax = -INFINITY;
    for (int e = 0; e < E; e++)
        xmax = fmax(xmax, param_value(s, x, e));
    double S = 0.0, RdR = 0.0;
    for (int e = 0; e < E; e++)
        S += exp(0.5 * (param_value(s, x, e) - xmax));
    /* R_e dJ/dR_e, with R_e from the same formula as vm_space_resistance. */
    for (int e = 0; e < E; e++) {
        const double r = S / (s->cost_c * exp(0.5 * (param_value(s, x, e) - xmax)));
        dJ_dx[e] = r * r * dJ_dR[e];
        RdR += dJ_dx[e];
    }
    for (int e = 0; e < E; e++) {
        const double q = exp(0.5 * (param_value(s, x, e) - xmax)) / S;
        const param_info *p = &s->par[e];
        const int pinned = isfinite(x[e]) && (x[e] < p->blo || x[e] > p->bhi);
        dJ_dx[e] = pinned ? 0.0 : q * RdR - dJ_dx[e];
    }
}

int vm_space_dim(const vm_space *s)
{
    return s->dim;
}

const char *vm_space_param_name(const vm_space *s, int j)
{
    return j >= 0 && j < s->dim ? s->par[j].name : NULL;
}

void vm_space_bounds(const vm_space *s, double *lo, double *hi)
{
    for (int j = 0; j < s->dim; j++) {
        lo[j] = s->par[j].blo;
        hi[j] = s->par[j].bhi;
    }
}

void vm_space_param_bounds(const vm_space *s, int j, double *lo, double *hi)
{
    *lo = s->par[j].blo;
    *hi = s->par[j].bhi;
}

const vm_mesh *vm_space_mesh(const vm_space *s)
{
    return s->mesh;
}

const vm_space_params *vm_space_get_params(const vm_space *s)
{
    return &s->p;
}

/* "x" names x_1 .. x_n; any full name names itself. */
static int name_matches(const char *pname, const char *name)
{
    if (strcmp(pname, name) == 0)
        return 1;
    const size_t n = strlen(name);
    return strncmp(pname, name, n) == 0 && pname[n] == '_' && pname[n + 1] >= '0' &&
           pname[n + 1] <= '9';
}

vm_status vm_space_set_bounds(vm_space *s, const char *name, double lo, double hi,
                              vm_error *err)
{
    if (!isfinite(lo) || !isfinite(hi) || lo > hi)
        return vm_error_set(err, VM_ERR_INVALID,
                            "bounds of %s = [%g, %g]: need finite numbers with lo <= hi", name,
                            lo, hi);
    int found = 0;
    for (int j = 0; j < s->dim; j++) {
        param_info *q = &s->par[j];
        if (!name_matches(q->name, name))
            continue;
        if (lo < q->lo || hi > q->hi)
            return vm_error_set(err, VM_ERR_INVALID,
                                "bounds of %s = [%g, %g] leave the allowed range [%g, %g]", name,
                                lo, hi, q->lo, q->hi);
        q->blo = lo;
        q->bhi = hi;
        found = 1;
    }
    if (!found) {
        char list[512] = "";
        size_t len = 0;
        for (int j = 0; j < s->dim && len + 20 < sizeof list; j++)
            len += (size_t)snprintf(list + len, sizeof list - len, "%s%s", j ? ", " : "",
                                    s->par[j].name);
        return vm_error_set(err, VM_ERR_INVALID,
                            "bounds: %s is not a parameter of this search space (parameters: %s)",
                            name, list);
    }
    return VM_OK;
}

vm_status vm_space_work_create(const vm_space *s, vm_space_work **out, vm_error *err)
{
    *out = NULL;
    const int N = s->mesh->n_nodes;
    vm_space_work *w = calloc(1, sizeof *w);
    if (!w)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    w->n_nodes = N;
    w->queue = malloc(sizeof(int) * (size_t)N);
    w->parent_edge = malloc(sizeof(int) * (size_t)N);
    w->in_net = malloc((size_t)N);
    w->seen = malloc((size_t)N);
    if (!w->queue || !w->parent_edge || !w->in_net || !w->seen) {
        vm_space_work_destroy(w);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    *out = w;
    return VM_OK;
}

void vm_space_work_destroy(vm_space_work *w)
{
    if (!w)
        return;
    free(w->queue);
    free(w->parent_edge);
    free(w->in_net);
    free(w->seen);
    free(w);
}

/* ---------- drawing on the lattice ---------- */

/* The mesh node nearest to (x, y), or -1 when the nearest node of the infinite lattice is
 * not on the mesh (the point has left the sheet). */
static int nearest_node(const vm_mesh *mesh, double x, double y)
{
    const int k0 = (int)lround(y / SQRT3_2);
    int best = -1;
    double bd = INFINITY;
    for (int k = k0 - 1; k <= k0 + 1; k++) {
        const double off = 0.5 * abs(k);
        const long i = lround(x - off);
        const double dx = x - ((double)i + off), dy = y - k * SQRT3_2;
        const double d = dx * dx + dy * dy;
        if (d < bd) {
            bd = d;
            best = (i < 0 || i > 1000000) ? -2 : vm_mesh_node(mesh, k, (int)i);
            if (best < 0)
                best = -2; /* nearest lattice point is off the mesh */
        }
    }
    return best < 0 ? -1 : best;
}

/* Marks the edge a-b, or, when the two are second neighbours (the line crossed a corner of
 * the hexagonal cells), the path through a common neighbour. Returns edges marked. */
static int join(const vm_mesh *mesh, int a, int b, unsigned char *mask)
{
    const int e = vm_mesh_edge(mesh, a, b);
    if (e >= 0) {
        mask[e] = 1;
        return 1;
    }
    for (int p = mesh->adj_ptr[a]; p < mesh->adj_ptr[a + 1]; p++) {
        const int c = mesh->adj[p];
        const int e2 = vm_mesh_edge(mesh, c, b);
        if (e2 >= 0) {
            mask[mesh->adj_edge[p]] = 1;
            mask[e2] = 1;
            return 2;
        }
    }
    return 0;
}

int vm_lattice_draw_segment(const vm_mesh *mesh, double x0, double y0, double angle,
                            double length, unsigned char *mask)
{
    /* Sampling at 1/20 of a lattice step: the nearest-node (hexagonal) cells along a straight
     * line then change between neighbours, or between second neighbours at a cell corner. */
    const double step = 0.05;
    const double c = cos(angle * (VM_PI / 180.0)), s = sin(angle * (VM_PI / 180.0));
    int prev = nearest_node(mesh, x0, y0);
    if (prev < 0)
        return 0;
    int marked = 0;
    const long n = (long)floor(length / step);
    for (long j = 1; j <= n + 1; j++) {
        const double t = j <= n ? j * step : length;
        const int v = nearest_node(mesh, x0 + t * c, y0 + t * s);
        if (v < 0)
            break;
        if (v != prev) {
            marked += join(mesh, prev, v, mask);
            prev = v;
        }
    }
    return marked;
}

/* Every edge of row k between consecutive columns. */
static void mark_row(const vm_mesh *mesh, unsigned char *mask, int k)
{
    for (int i = 0;; i++) {
        const int a = vm_mesh_node(mesh, k, i), b = vm_mesh_node(mesh, k, i + 1);
        if (a < 0 || b < 0)
            return;
        mask[vm_mesh_edge(mesh, a, b)] = 1;
    }
}

/* Rows |k| = first, first + S, ... up to max_k, both signs. */
static void mark_rows(const vm_mesh *mesh, unsigned char *mask, double spacing, double offset,
                      double extent)
{
    const int S = (int)lround(spacing) < 1 ? 1 : (int)lround(spacing);
    int first = (int)floor(offset * S);
    if (first >= S)
        first = S - 1;
    const int max_k = (int)lround(extent * mesh->half_rows);
    for (int k = first; k <= max_k; k += S) {
        mark_row(mesh, mask, k);
        mark_row(mesh, mask, -k);
    }
}

static double clampd(double v, double lo, double hi)
{
    return v < lo ? lo : v > hi ? hi : v;
}

/* Leaf structure: major midline, branches from columns first, first + S, ... (< M - 1) at
 * `angle` above the midline and mirrored below, reaching |y| <= length * H sqrt(3)/2. */
static void mark_leaf(const vm_mesh *mesh, unsigned char *mask, const double *x)
{
    mark_row(mesh, mask, 0);
    const int S = (int)lround(x[0]) < 1 ? 1 : (int)lround(x[0]);
    int shift = (int)floor(x[1] * S);
    if (shift >= S)
        shift = S - 1;
    const double angle = x[2];
    const double sn = sin(angle * (VM_PI / 180.0));
    /* A little beyond the target row so that length = 1 reaches the last row despite
     * rounding. */
    const double len = x[3] * mesh->half_rows * SQRT3_2 / sn + 0.25 * (x[3] > 0);
    for (int i = S + shift; i < mesh->midline - 1; i += S) {
        vm_lattice_draw_segment(mesh, i, 0.0, angle, len, mask);
        vm_lattice_draw_segment(mesh, i, 0.0, -angle, len, mask);
    }
}

/* Joins every major piece that does not reach the source to the source's network by a
 * shortest lattice path (breadth-first over all edges), nearest pieces first. */
static void connect_to_source(const vm_mesh *mesh, vm_space_work *w, unsigned char *mask)
{
    const int N = mesh->n_nodes;
    memset(w->in_net, 0, (size_t)N);
    /* Grow the network from `seed` nodes through major edges. */
    int head = 0, tail = 0;
    w->queue[tail++] = mesh->source;
    w->in_net[mesh->source] = 1;
    for (;;) {
        while (head < tail) {
            const int v = w->queue[head++];
            for (int p = mesh->adj_ptr[v]; p < mesh->adj_ptr[v + 1]; p++) {
                const int u = mesh->adj[p];
                if (mask[mesh->adj_edge[p]] && !w->in_net[u]) {
                    w->in_net[u] = 1;
                    w->queue[tail++] = u;
                }
            }
        }
        /* Any major edge outside the network? */
        int loose = -1;
        for (int e = 0; e < mesh->n_edges && loose < 0; e++)
            if (mask[e] && !w->in_net[mesh->edges[2 * e]])
                loose = e;
        if (loose < 0)
            return;
        /* Breadth-first from the network over all edges until a node of a loose piece is
         * met; the path found is a shortest one from the network to some loose piece. */
        memset(w->seen, 0, (size_t)N);
        int qh = 0, qt = 0;
        for (int v = 0; v < N; v++)
            if (w->in_net[v]) {
                w->seen[v] = 1;
                w->parent_edge[v] = -1;
                w->queue[qt++] = v;
            }
        int hit = -1;
        while (qh < qt && hit < 0) {
            const int v = w->queue[qh++];
            for (int p = mesh->adj_ptr[v]; p < mesh->adj_ptr[v + 1] && hit < 0; p++) {
                const int u = mesh->adj[p];
                if (w->seen[u])
                    continue;
                w->seen[u] = 1;
                w->parent_edge[u] = mesh->adj_edge[p];
                /* u touches a major edge: it is on a loose piece. */
                for (int q = mesh->adj_ptr[u]; q < mesh->adj_ptr[u + 1]; q++)
                    if (mask[mesh->adj_edge[q]]) {
                        hit = u;
                        break;
                    }
                if (hit < 0)
                    w->queue[qt++] = u;
            }
        }
        if (hit < 0)
            return; /* cannot happen on a connected mesh */
        /* Mark the path and restart the growth from its far end. */
        int v = hit;
        while (w->parent_edge[v] >= 0) {
            const int e = w->parent_edge[v];
            mask[e] = 1;
            const int a = mesh->edges[2 * e], b = mesh->edges[2 * e + 1];
            const int u = a == v ? b : a;
            w->in_net[v] = 1;
            v = u;
        }
        head = tail = 0;
        for (int n = 0; n < N; n++)
            if (w->in_net[n])
                w->queue[tail++] = n;
    }
}

void vm_space_mask(const vm_space *s, vm_space_work *w, const double *x_in, unsigned char *mask,
                   double *ratio)
{
    const vm_mesh *mesh = s->mesh;
    if (s->p.kind == VM_SPACE_EDGES) {
        for (int e = 0; e < mesh->n_edges; e++)
            mask[e] = param_value(s, x_in, e) > 0.5 * (s->par[e].blo + s->par[e].bhi);
        if (s->p.connect == VM_CONNECT_PATH)
            connect_to_source(mesh, w, mask);
        *ratio = s->p.ratio;
        return;
    }
    double x[VM_SPACE_MAX_DIM];
    for (int j = 0; j < s->dim; j++)
        x[j] = clampd(isfinite(x_in[j]) ? x_in[j] : s->par[j].blo, s->par[j].blo, s->par[j].bhi);
    memset(mask, 0, (size_t)mesh->n_edges);
    if (s->p.kind == VM_SPACE_FAMILY) {
        switch (s->p.family) {
        case VM_FAMILY_FORK:
            for (int k = -mesh->half_rows; k < mesh->half_rows; k++)
                mask[vm_mesh_edge(mesh, vm_mesh_node(mesh, k, 0), vm_mesh_node(mesh, k + 1, 0))] =
                    1;
            mark_rows(mesh, mask, x[0], x[1], x[2]);
            break;
        case VM_FAMILY_LEAF:
            mark_leaf(mesh, mask, x);
            break;
        case VM_FAMILY_LOOP:
            mark_leaf(mesh, mask, x);
            mark_rows(mesh, mask, x[4], x[5], x[6]);
            break;
        default:
            break;
        }
    } else {
        for (int j = 0; j < s->p.n_segments; j++) {
            const double *q = x + 4 * j;
            /* A start outside the hexagon moves to the nearest row and column on it. */
            int k = (int)lround(q[1] / SQRT3_2);
            k = k < -mesh->half_rows ? -mesh->half_rows : k > mesh->half_rows ? mesh->half_rows : k;
            const double off = 0.5 * abs(k);
            long i = lround(q[0] - off);
            const long imax = mesh->midline - 1 - abs(k);
            i = i < 0 ? 0 : i > imax ? imax : i;
            const double px = (double)i + off, py = k * SQRT3_2;
            vm_lattice_draw_segment(mesh, px, py, q[2], q[3], mask);
        }
    }
    if (s->p.connect == VM_CONNECT_PATH)
        connect_to_source(mesh, w, mask);
    *ratio = s->ratio_index >= 0 ? x[s->ratio_index] : s->p.ratio;
}

vm_status vm_space_design_masked(const vm_space *s, const double *x, const unsigned char *mask,
                                 double ratio, vm_design **out, vm_error *err)
{
    if (s->p.kind != VM_SPACE_EDGES)
        return vm_design_from_mask(s->mesh, mask, s->p.R0, ratio, out, err);
    double *R = malloc(sizeof(double) * (size_t)s->mesh->n_edges);
    if (!R)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    vm_space_resistance(s, x, R);
    vm_design_params dp;
    vm_design_params_default(&dp);
    dp.family = VM_FAMILY_EXPLICIT;
    dp.R0 = s->p.R0;
    dp.ratio = s->p.ratio;
    dp.edge_resistance = R;
    const vm_status st = vm_design_build(s->mesh, &dp, out, err);
    if (st == VM_OK) {
        (*out)->n_major = 0;
        for (int e = 0; e < s->mesh->n_edges; e++)
            (*out)->n_major += (*out)->major[e] = mask[e];
    }
    free(R);
    return st;
}

vm_status vm_space_design(const vm_space *s, vm_space_work *w, const double *x, vm_design **out,
                          vm_error *err)
{
    unsigned char *mask = malloc((size_t)s->mesh->n_edges);
    if (!mask)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    double ratio;
    vm_space_mask(s, w, x, mask, &ratio);
    const vm_status st = vm_space_design_masked(s, x, mask, ratio, out, err);
    free(mask);
    return st;
}
