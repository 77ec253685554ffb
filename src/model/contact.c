/* The contact barrier (see veinmorph/contact.h). Derivatives of the squared distances come
 * from a small second-order forward differentiation over the pair's 12 coordinates: each
 * quantity carries its value, gradient and Hessian through +, -, x and /. */
#include "veinmorph/contact.h"

#include <math.h>
#include <string.h>

#define NV 12

typedef struct hd {
    double v, g[NV], h[NV * NV];
} hd;

static void hd_var(hd *o, double v, int i)
{
    memset(o, 0, sizeof *o);
    o->v = v;
    o->g[i] = 1.0;
}

static void hd_add(hd *o, const hd *a, const hd *b)
{
    o->v = a->v + b->v;
    for (int i = 0; i < NV; i++)
        o->g[i] = a->g[i] + b->g[i];
    for (int i = 0; i < NV * NV; i++)
        o->h[i] = a->h[i] + b->h[i];
}

static void hd_sub(hd *o, const hd *a, const hd *b)
{
    o->v = a->v - b->v;
    for (int i = 0; i < NV; i++)
        o->g[i] = a->g[i] - b->g[i];
    for (int i = 0; i < NV * NV; i++)
        o->h[i] = a->h[i] - b->h[i];
}

/* o = a b (o may alias neither). */
static void hd_mul(hd *o, const hd *a, const hd *b)
{
    o->v = a->v * b->v;
    for (int i = 0; i < NV; i++)
        o->g[i] = a->g[i] * b->v + a->v * b->g[i];
    for (int i = 0; i < NV; i++)
        for (int j = 0; j < NV; j++)
            o->h[NV * i + j] = a->h[NV * i + j] * b->v + a->v * b->h[NV * i + j] +
                               a->g[i] * b->g[j] + a->g[j] * b->g[i];
}

/* o = a / b, b->v != 0 (o may alias neither). */
static void hd_div(hd *o, const hd *a, const hd *b)
{
    /* 1/b: value 1/v, gradient -g/v^2, Hessian -h/v^2 + 2 g g^T / v^3. */
    hd inv;
    const double v = b->v;
    inv.v = 1.0 / v;
    for (int i = 0; i < NV; i++)
        inv.g[i] = -b->g[i] / (v * v);
    for (int i = 0; i < NV; i++)
        for (int j = 0; j < NV; j++)
            inv.h[NV * i + j] = -b->h[NV * i + j] / (v * v) + 2 * b->g[i] * b->g[j] / (v * v * v);
    hd_mul(o, a, &inv);
}

typedef struct hd3 {
    hd c[3];
} hd3;

static void hd3_point(hd3 *o, const double *x, int k)
{
    for (int a = 0; a < 3; a++)
        hd_var(&o->c[a], x[3 * k + a], 3 * k + a);
}

static void hd3_sub(hd3 *o, const hd3 *a, const hd3 *b)
{
    for (int k = 0; k < 3; k++)
        hd_sub(&o->c[k], &a->c[k], &b->c[k]);
}

static void hd3_dot(hd *o, const hd3 *a, const hd3 *b)
{
    hd t;
    hd_mul(o, &a->c[0], &b->c[0]);
    for (int k = 1; k < 3; k++) {
        hd_mul(&t, &a->c[k], &b->c[k]);
        hd_add(o, o, &t);
    }
}

static void hd3_cross(hd3 *o, const hd3 *a, const hd3 *b)
{
    hd t, u;
    for (int k = 0; k < 3; k++) {
        const int i = (k + 1) % 3, j = (k + 2) % 3;
        hd_mul(&t, &a->c[i], &b->c[j]);
        hd_mul(&u, &a->c[j], &b->c[i]);
        hd_sub(&o->c[k], &t, &u);
    }
}

/* Squared distances of the four closest-point types, points given by their index (0..3)
 * among the pair's four. */
static void s_point_point(hd *o, const double *x, int p, int q)
{
    hd3 P, Q, d;
    hd3_point(&P, x, p);
    hd3_point(&Q, x, q);
    hd3_sub(&d, &P, &Q);
    hd3_dot(o, &d, &d);
}

static void s_point_line(hd *o, const double *x, int p, int u, int v)
{
    hd3 P, U, V, pu, vu, c;
    hd3_point(&P, x, p);
    hd3_point(&U, x, u);
    hd3_point(&V, x, v);
    hd3_sub(&pu, &P, &U);
    hd3_sub(&vu, &V, &U);
    hd3_cross(&c, &pu, &vu);
    hd num, den;
    hd3_dot(&num, &c, &c);
    hd3_dot(&den, &vu, &vu);
    hd_div(o, &num, &den);
}

/* (n . r)^2 / (n . n) with n = u x v: the squared distance of r from the plane that u and
 * v span through the origin (a point from a face's plane, or two lines' separation). */
static void plane_dist2(hd *o, const hd3 *u, const hd3 *v, const hd3 *r)
{
    hd3 n;
    hd3_cross(&n, u, v);
    hd h, num, den;
    hd3_dot(&h, &n, r);
    hd_mul(&num, &h, &h);
    hd3_dot(&den, &n, &n);
    hd_div(o, &num, &den);
}

static void s_point_plane(hd *o, const double *x, int p, int a, int b, int c)
{
    hd3 P, A, B, C, ab, ac, pa;
    hd3_point(&P, x, p);
    hd3_point(&A, x, a);
    hd3_point(&B, x, b);
    hd3_point(&C, x, c);
    hd3_sub(&ab, &B, &A);
    hd3_sub(&ac, &C, &A);
    hd3_sub(&pa, &P, &A);
    plane_dist2(o, &ab, &ac, &pa);
}

static void s_line_line(hd *o, const double *x)
{
    hd3 P0, P1, Q0, Q1, d1, d2, r;
    hd3_point(&P0, x, 0);
    hd3_point(&P1, x, 1);
    hd3_point(&Q0, x, 2);
    hd3_point(&Q1, x, 3);
    hd3_sub(&d1, &P1, &P0);
    hd3_sub(&d2, &Q1, &Q0);
    hd3_sub(&r, &Q0, &P0);
    plane_dist2(o, &d1, &d2, &r);
}

static double dot(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void dif(const double *a, const double *b, double *o)
{
    for (int k = 0; k < 3; k++)
        o[k] = a[k] - b[k];
}

/* The type of point p's closest point on segment u-v: the line, or an end. */
static void point_segment(hd *o, const double *x, int p, int u, int v, double *d2)
{
    double uv[3], up[3];
    dif(x + 3 * v, x + 3 * u, uv);
    dif(x + 3 * p, x + 3 * u, up);
    const double L = dot(uv, uv), t = L > 0 ? dot(up, uv) / L : 0.0;
    if (t <= 0)
        s_point_point(o, x, p, u);
    else if (t >= 1)
        s_point_point(o, x, p, v);
    else
        s_point_line(o, x, p, u, v);
    *d2 = o->v;
}

/* Point 0 against triangle (1, 2, 3): the Voronoi region decides the type. */
static void type_point_triangle(hd *o, const double *x)
{
    const double *p = x, *a = x + 3, *b = x + 6, *c = x + 9;
    double ab[3], ac[3], ap[3], bp[3], cp[3], n[3];
    dif(b, a, ab);
    dif(c, a, ac);
    n[0] = ab[1] * ac[2] - ab[2] * ac[1];
    n[1] = ab[2] * ac[0] - ab[0] * ac[2];
    n[2] = ab[0] * ac[1] - ab[1] * ac[0];
    if (dot(n, n) <= 0) { /* zero area: the nearest side */
        hd t;
        double best, d;
        point_segment(o, x, 0, 1, 2, &best);
        point_segment(&t, x, 0, 2, 3, &d);
        if (d < best) {
            *o = t;
            best = d;
        }
        point_segment(&t, x, 0, 3, 1, &d);
        if (d < best)
            *o = t;
        return;
    }
    dif(p, a, ap);
    dif(p, b, bp);
    dif(p, c, cp);
    const double d1 = dot(ab, ap), d2 = dot(ac, ap), d3 = dot(ab, bp), d4 = dot(ac, bp),
                 d5 = dot(ab, cp), d6 = dot(ac, cp);
    if (d1 <= 0 && d2 <= 0)
        s_point_point(o, x, 0, 1);
    else if (d3 >= 0 && d4 <= d3)
        s_point_point(o, x, 0, 2);
    else if (d6 >= 0 && d5 <= d6)
        s_point_point(o, x, 0, 3);
    else if (d1 * d4 - d3 * d2 <= 0 && d1 >= 0 && d3 <= 0)
        s_point_line(o, x, 0, 1, 2);
    else if (d5 * d2 - d1 * d6 <= 0 && d2 >= 0 && d6 <= 0)
        s_point_line(o, x, 0, 1, 3);
    else if (d3 * d6 - d5 * d4 <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0)
        s_point_line(o, x, 0, 2, 3);
    else
        s_point_plane(o, x, 0, 1, 2, 3);
}

/* Edge (0, 1) against edge (2, 3). */
static void type_edge_edge(hd *o, const double *x)
{
    const double *p0 = x, *p1 = x + 3, *q0 = x + 6, *q1 = x + 9;
    double d1[3], d2[3], r[3], n[3];
    dif(p1, p0, d1);
    dif(q1, q0, d2);
    dif(p0, q0, r);
    n[0] = d1[1] * d2[2] - d1[2] * d2[1];
    n[1] = d1[2] * d2[0] - d1[0] * d2[2];
    n[2] = d1[0] * d2[1] - d1[1] * d2[0];
    const double a = dot(d1, d1), e = dot(d2, d2), f = dot(d2, r), c = dot(d1, r),
                 b = dot(d1, d2), denom = a * e - b * b;
    if (dot(n, n) > 1e-10 * a * e && a > 0 && e > 0) {
        const double s = (b * f - c * e) / denom, t = (a * f - b * c) / denom;
        if (s > 0 && s < 1 && t > 0 && t < 1) {
            s_line_line(o, x);
            return;
        }
    }
    /* Otherwise an end point is closest: the nearest of the four point-segment pairs. */
    hd t;
    double best, d;
    point_segment(o, x, 0, 2, 3, &best);
    point_segment(&t, x, 1, 2, 3, &d);
    if (d < best) {
        *o = t;
        best = d;
    }
    point_segment(&t, x, 2, 0, 1, &d);
    if (d < best) {
        *o = t;
        best = d;
    }
    point_segment(&t, x, 3, 0, 1, &d);
    if (d < best)
        *o = t;
}

double vm_contact_barrier(double s, double s_hat, double *db, double *d2b)
{
    if (s >= s_hat) {
        if (db)
            *db = 0.0;
        if (d2b)
            *d2b = 0.0;
        return 0.0;
    }
    if (s <= 0) {
        if (db)
            *db = -INFINITY;
        if (d2b)
            *d2b = INFINITY;
        return INFINITY;
    }
    const double u = s - s_hat, L = log(s / s_hat);
    if (db)
        *db = -2 * u * L - u * u / s;
    if (d2b)
        *d2b = -2 * L - 4 * u / s + u * u / (s * s);
    return -u * u * L;
}

vm_status vm_contact_pair(vm_contact_kind kind, const double *x, double contact_gap,
                          double kappa_c, double *energy, double *g, double *H, vm_error *err)
{
    if (!x || !(contact_gap > 0) || !(kappa_c >= 0) || !isfinite(contact_gap))
        return vm_error_set(err, VM_ERR_INVALID,
                            "vm_contact_pair: contact_gap = %g must be > 0 and kappa_c = %g >= 0",
                            contact_gap, kappa_c);
    hd s;
    if (kind == VM_CONTACT_POINT_TRIANGLE)
        type_point_triangle(&s, x);
    else
        type_edge_edge(&s, x);
    const double s_hat = contact_gap * contact_gap;
    if (s.v <= 0)
        return vm_error_set(err, VM_ERR_NUMERIC,
                            "contact pair at distance 0: the barrier is infinite");
    double db, d2b;
    const double b = vm_contact_barrier(s.v, s_hat, &db, &d2b);
    if (energy)
        *energy = kappa_c * b;
    if (g)
        for (int i = 0; i < NV; i++)
            g[i] = kappa_c * db * s.g[i];
    if (H)
        for (int i = 0; i < NV; i++)
            for (int j = 0; j < NV; j++)
                H[NV * i + j] = kappa_c * (d2b * s.g[i] * s.g[j] + db * s.h[NV * i + j]);
    return VM_OK;
}

double vm_contact_step_bound(const double *p, int n_nodes, double gap, double fraction)
{
    double m = 0.0;
    for (int v = 0; v < n_nodes; v++)
        m = fmax(m, sqrt(dot(p + 3 * v, p + 3 * v)));
    if (!(m > 0))
        return 1.0;
    return fmin(1.0, fraction * gap / (2 * m));
}

/* ---------- the contact term over a mesh ---------- */

#include "selfcheck_internal.h"
#include "veinmorph/shape.h"

#include <stdlib.h>

/* One candidate pair: kind, and its four nodes in vm_contact_pair's order. */
typedef struct cpair {
    vm_contact_kind kind;
    int v[4];
    double dref; /* its distance at the cache's xref */
} cpair;

typedef struct pair_list {
    cpair *p;
    int n, cap;
} pair_list;

struct vm_contact {
    const vm_mesh *mesh;
    double gap, kappa_c;
    vm_selfcheck *sc;
    pair_list cache; /* candidates within gap + margin at xref (below) */
    pair_list other; /* candidates of the other walks (a swept step, a pattern, the flat
                        sheet) */
    pair_list *target; /* where the walk under way stores */
    int *node_pairs; /* vm_contact_pattern_pairs's result */
    int n_node_pairs, cap_node_pairs;
    vm_status oom; /* VM_ERR_NOMEM when a candidate could not be stored */
    double flat_distance;
    /* The candidates as a cache: when have_ref, pairs holds every pair within gap + margin
     * at xref, so it serves any x whose nodes moved by at most margin / 2 from xref (two
     * elements approach by at most twice the largest node motion). */
    double *xref, margin;
    int have_ref;
    /* Per face f, the faces g (sorted) whose element pairs with f the barrier all leaves
     * out: skip[skip_ptr[f] .. skip_ptr[f + 1]). Near in space and in the mesh, they are
     * most of what a walk meets. */
    int *skip_ptr, *skip;
    int active; /* pairs within the gap at the last evaluation through the energy term */
};

/* The cache's margin, in gaps: a walk costs more with a larger radius but is redone less
 * often. */
#define CACHE_MARGIN 0.5

static double max_motion(const vm_contact *c, const double *x)
{
    double m = 0.0;
    for (int v = 0; v < c->mesh->n_nodes; v++) {
        const double d[3] = {x[3 * v] - c->xref[3 * v], x[3 * v + 1] - c->xref[3 * v + 1],
                             x[3 * v + 2] - c->xref[3 * v + 2]};
        const double l = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        if (!(l <= m))
            m = l;
    }
    return sqrt(m);
}

/* Nodes u, v equal or joined by an edge. */
static int near_nodes(const vm_mesh *m, int u, int v)
{
    return u == v || vm_mesh_edge(m, u, v) >= 0;
}

/* The barrier leaves out node v against face g. */
static int out_node_face(const vm_mesh *m, int v, int g)
{
    for (int k = 0; k < 3; k++)
        if (near_nodes(m, v, m->faces[3 * g + k]))
            return 1;
    return 0;
}

/* ... and edges (p0, p1), (q0, q1). */
static int out_edge_edge(const vm_mesh *m, int p0, int p1, int q0, int q1)
{
    return near_nodes(m, p0, q0) || near_nodes(m, p0, q1) || near_nodes(m, p1, q0) ||
           near_nodes(m, p1, q1);
}

/* Every element pair of faces f and g left out. */
static int out_faces(const vm_mesh *m, int f, int g)
{
    const int *a = m->faces + 3 * f, *b = m->faces + 3 * g;
    for (int k = 0; k < 3; k++)
        if (!out_node_face(m, a[k], g) || !out_node_face(m, b[k], f))
            return 0;
    for (int k = 0; k < 3; k++)
        for (int l = 0; l < 3; l++)
            if (!out_edge_edge(m, a[k], a[(k + 1) % 3], b[l], b[(l + 1) % 3]))
                return 0;
    return 1;
}

static int cmp_int(const void *pa, const void *pb)
{
    const int a = *(const int *)pa, b = *(const int *)pb;
    return (a > b) - (a < b);
}

/* The skip lists. A face g left out entirely has every corner of f near one of its
 * corners, so it touches a node of f or a neighbour of one: only those faces are tried. */
static vm_status build_skip(vm_contact *c, vm_error *err)
{
    const vm_mesh *m = c->mesh;
    const int F = m->n_faces;
    int cap = 64, *buf = malloc(sizeof(int) * (size_t)cap);
    size_t total = 0, total_cap = (size_t)(F > 0 ? F : 1) * 32;
    c->skip_ptr = malloc(sizeof(int) * ((size_t)F + 1));
    c->skip = malloc(sizeof(int) * total_cap);
    if (!buf || !c->skip_ptr || !c->skip) {
        free(buf);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory creating the contact term");
    }
    for (int f = 0; f < F; f++) {
        c->skip_ptr[f] = (int)total;
        int nb = 0;
        for (int k = 0; k < 3; k++) {
            const int u = m->faces[3 * f + k];
            for (int t = m->adj_ptr[u] - 1; t < m->adj_ptr[u + 1]; t++) {
                const int v = t < m->adj_ptr[u] ? u : m->adj[t];
                for (int q = m->node_face_ptr[v]; q < m->node_face_ptr[v + 1]; q++) {
                    if (nb == cap) {
                        int *b2 = realloc(buf, sizeof(int) * 2 * (size_t)cap);
                        if (!b2) {
                            free(buf);
                            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                        }
                        buf = b2;
                        cap *= 2;
                    }
                    buf[nb++] = m->node_faces[q];
                }
            }
        }
        qsort(buf, (size_t)nb, sizeof(int), cmp_int);
        for (int i = 0; i < nb; i++) {
            const int g = buf[i];
            if ((i > 0 && buf[i - 1] == g) || g == f || !out_faces(m, f, g))
                continue;
            if (total == total_cap) {
                int *s2 = realloc(c->skip, sizeof(int) * 2 * total_cap);
                if (!s2) {
                    free(buf);
                    return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                }
                c->skip = s2;
                total_cap *= 2;
            }
            c->skip[total++] = g;
        }
    }
    c->skip_ptr[F] = (int)total;
    free(buf);
    return VM_OK;
}

static int skip_faces(void *data, int f, int g)
{
    const vm_contact *c = data;
    int lo = c->skip_ptr[f], hi = c->skip_ptr[f + 1] - 1;
    while (lo <= hi) {
        const int mid = (lo + hi) / 2;
        if (c->skip[mid] == g)
            return 1;
        if (c->skip[mid] < g)
            lo = mid + 1;
        else
            hi = mid - 1;
    }
    return 0;
}

/* The walk's callback: keeps the pairs the barrier acts on (no node of one element equal
 * or joined by an edge to a node of the other) with their nodes. */
static void keep_candidate(void *data, vm_gap_kind kind, int a, int b)
{
    vm_contact *c = data;
    const vm_mesh *m = c->mesh;
    cpair q;
    if (kind == VM_GAP_POINT_TRIANGLE) {
        q.kind = VM_CONTACT_POINT_TRIANGLE;
        q.v[0] = a;
        for (int k = 0; k < 3; k++)
            q.v[1 + k] = m->faces[3 * b + k];
        for (int k = 1; k < 4; k++)
            if (near_nodes(m, q.v[0], q.v[k]))
                return;
    } else {
        q.kind = VM_CONTACT_EDGE_EDGE;
        q.v[0] = m->edges[2 * a];
        q.v[1] = m->edges[2 * a + 1];
        q.v[2] = m->edges[2 * b];
        q.v[3] = m->edges[2 * b + 1];
        for (int i = 0; i < 2; i++)
            for (int j = 2; j < 4; j++)
                if (near_nodes(m, q.v[i], q.v[j]))
                    return;
    }
    pair_list *l = c->target;
    if (l->n == l->cap) {
        const int cap = l->cap ? 2 * l->cap : 1024;
        cpair *p = realloc(l->p, sizeof *p * (size_t)cap);
        if (!p) {
            c->oom = VM_ERR_NOMEM;
            return;
        }
        l->p = p;
        l->cap = cap;
    }
    l->p[l->n++] = q;
}

static vm_status collect(vm_contact *c, const double *x, const double *x2, double r,
                         pair_list *list, vm_error *err)
{
    if (list == &c->cache)
        c->have_ref = 0;
    list->n = 0;
    c->target = list;

    c->oom = VM_OK;
    vm_status st = vm_selfcheck_candidates(c->sc, x, x2, r, keep_candidate, skip_faces, c);
    if (st == VM_OK && c->oom != VM_OK)
        st = c->oom;
    if (st != VM_OK)
        return vm_error_set(err, st, st == VM_ERR_NOMEM ? "out of memory for contact pairs"
                                                        : "contact: candidate search failed");
    return VM_OK;
}

static void gather(const struct cpair *q, const double *x, const double *p, double t,
                   double *y);
static double pair_distance(const struct cpair *q, const double *y);

/* The cache made valid at x (for node motions up to `reach` beyond x; 0: at x only): kept
 * when it covers that, else a new walk at x. *ok = 0 when no cache can (a reach beyond
 * margin / 2). */
static vm_status candidates_at(vm_contact *c, const double *x, double reach, int *ok,
                               vm_error *err)
{
    *ok = 1;
    if (c->have_ref && 2 * (max_motion(c, x) + reach) <= c->margin)
        return VM_OK;
    if (2 * reach > c->margin) {
        *ok = 0;
        return VM_OK;
    }
    vm_status st = collect(c, x, NULL, c->gap + c->margin, &c->cache, err);
    if (st != VM_OK)
        return st;
    memcpy(c->xref, x, sizeof(double) * 3 * (size_t)c->mesh->n_nodes);
    c->have_ref = 1;
    for (int i = 0; i < c->cache.n; i++) {
        double y[12];
        gather(&c->cache.p[i], x, NULL, 0.0, y);
        c->cache.p[i].dref = pair_distance(&c->cache.p[i], y);
    }
    return VM_OK;
}

/* The pair's 12 coordinates at x + t p (p may be NULL). */
static void gather(const cpair *q, const double *x, const double *p, double t, double *y)
{
    for (int k = 0; k < 4; k++)
        for (int a = 0; a < 3; a++)
            y[3 * k + a] = x[3 * q->v[k] + a] + (p ? t * p[3 * q->v[k] + a] : 0.0);
}

static double pair_distance(const cpair *q, const double *y)
{
    return q->kind == VM_CONTACT_POINT_TRIANGLE
               ? vm_point_triangle_distance(y, y + 3, y + 6, y + 9)
               : vm_segment_distance(y, y + 3, y + 6, y + 9);
}

void vm_contact_destroy(vm_contact *c)
{
    if (!c)
        return;
    vm_selfcheck_destroy(c->sc);
    free(c->cache.p);
    free(c->other.p);
    free(c->node_pairs);
    free(c->xref);
    free(c->skip_ptr);
    free(c->skip);
    free(c);
}

vm_status vm_contact_create(const vm_mesh *mesh, double rho0, double contact_gap, double kappa_c,
                            vm_contact **out, vm_error *err)
{
    if (!out)
        return vm_error_set(err, VM_ERR_INVALID, "vm_contact_create: out is NULL");
    *out = NULL;
    if (!mesh || !(rho0 > 0) || !isfinite(rho0))
        return vm_error_set(err, VM_ERR_INVALID, "vm_contact_create: no mesh, or rho0 = %g",
                            rho0);
    if (!(contact_gap > 0) || !isfinite(contact_gap))
        return vm_error_set(err, VM_ERR_INVALID,
                            "mechanics.contact_gap = %g: the contact gap must be finite and > 0",
                            contact_gap);
    if (!(kappa_c > 0) || !isfinite(kappa_c))
        return vm_error_set(err, VM_ERR_INVALID,
                            "contact stiffness %g must be finite and > 0", kappa_c);
    vm_contact *c = calloc(1, sizeof *c);
    if (!c)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory creating the contact term");
    c->mesh = mesh;
    c->gap = contact_gap;
    c->kappa_c = kappa_c;
    c->margin = CACHE_MARGIN * contact_gap;
    c->xref = malloc(sizeof(double) * 3 * (size_t)(mesh->n_nodes > 0 ? mesh->n_nodes : 1));
    if (!c->xref) {
        vm_contact_destroy(c);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory creating the contact term");
    }
    vm_status st = vm_selfcheck_create(mesh, &c->sc, err);
    if (st == VM_OK)
        st = build_skip(c, err);
    if (st != VM_OK) {
        vm_contact_destroy(c);
        return st;
    }
    /* The flat sheet at rest lengths rho0: its closest pair the barrier acts on. */
    const int N = mesh->n_nodes;
    double *x = malloc(sizeof(double) * 3 * (size_t)(N > 0 ? N : 1));
    if (!x) {
        vm_contact_destroy(c);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory creating the contact term");
    }
    for (int v = 0; v < N; v++) {
        x[3 * v] = rho0 * mesh->xy[2 * v];
        x[3 * v + 1] = rho0 * mesh->xy[2 * v + 1];
        x[3 * v + 2] = 0.0;
    }
    c->flat_distance = INFINITY;
    st = collect(c, x, NULL, 2.5 * rho0, &c->other, err);
    for (int i = 0; st == VM_OK && i < c->other.n; i++) {
        double y[12];
        gather(&c->other.p[i], x, NULL, 0.0, y);
        c->flat_distance = fmin(c->flat_distance, pair_distance(&c->other.p[i], y));
    }
    free(x);
    if (st == VM_OK && !(contact_gap < c->flat_distance))
        st = vm_error_set(err, VM_ERR_INVALID,
                          "mechanics.contact_gap = %g must be below %g, the smallest distance in "
                          "the flat sheet between elements the barrier acts on (sqrt(3) rho0 on "
                          "the lattice): a larger gap pushes the flat sheet apart",
                          contact_gap, c->flat_distance);
    if (st != VM_OK) {
        vm_contact_destroy(c);
        return st;
    }
    *out = c;
    return VM_OK;
}

double vm_contact_flat_distance(const vm_contact *c)
{
    return c ? c->flat_distance : NAN;
}

vm_status vm_contact_energy(vm_contact *c, const double *x, double *energy, double *grad,
                            int *active, vm_error *err)
{
    if (!c || !x || !energy)
        return vm_error_set(err, VM_ERR_INVALID, "vm_contact_energy: NULL argument");
    int ok;
    vm_status st = candidates_at(c, x, 0.0, &ok, err);
    if (st != VM_OK)
        return st;
    double E = 0.0;
    int n_active = 0;
    const double moved = 2 * max_motion(c, x);
    for (int i = 0; i < c->cache.n; i++) {
        const cpair *q = &c->cache.p[i];
        if (q->dref - moved >= c->gap)
            continue; /* still beyond the gap */
        double y[12], e, g[12];
        gather(q, x, NULL, 0.0, y);
        if (!(pair_distance(q, y) < c->gap))
            continue;
        st = vm_contact_pair(q->kind, y, c->gap, c->kappa_c, &e, grad ? g : NULL, NULL, err);
        if (st != VM_OK)
            return st;
        if (e == 0.0)
            continue;
        n_active++;
        E += e;
        if (grad)
            for (int k = 0; k < 4; k++)
                for (int a = 0; a < 3; a++)
                    grad[3 * q->v[k] + a] += g[3 * k + a];
    }
    if (!isfinite(E))
        return vm_error_set(err, VM_ERR_NUMERIC, "contact energy is not finite (%g)", E);
    *energy = E;
    if (active)
        *active = n_active;
    return VM_OK;
}

vm_status vm_contact_min_distance(vm_contact *c, const double *x, double *d, vm_error *err)
{
    if (!c || !x || !d)
        return vm_error_set(err, VM_ERR_INVALID, "vm_contact_min_distance: NULL argument");
    int ok;
    vm_status st = candidates_at(c, x, 0.0, &ok, err);
    if (st != VM_OK)
        return st;
    const double moved = 2 * max_motion(c, x);
    double best = INFINITY;
    for (int i = 0; i < c->cache.n; i++) {
        const cpair *q = &c->cache.p[i];
        if (q->dref - moved >= c->gap)
            continue;
        double y[12];
        gather(q, x, NULL, 0.0, y);
        const double dq = pair_distance(q, y);
        if (dq < c->gap && dq < best)
            best = dq;
    }
    *d = best;
    return VM_OK;
}

vm_status vm_contact_hessian(vm_contact *c, const double *x, vm_hessian *H, int *missing,
                             vm_error *err)
{
    if (!c || !x || !H || !missing)
        return vm_error_set(err, VM_ERR_INVALID, "vm_contact_hessian: NULL argument");
    *missing = 0;
    int ok;
    vm_status st = candidates_at(c, x, 0.0, &ok, err);
    if (st != VM_OK)
        return st;
    /* First every active pair's node pairs must be in the pattern: else add nothing. */
    const double moved = 2 * max_motion(c, x);
    for (int i = 0; i < c->cache.n; i++) {
        const cpair *q = &c->cache.p[i];
        if (q->dref - moved >= c->gap)
            continue;
        double y[12];
        gather(q, x, NULL, 0.0, y);
        if (!(pair_distance(q, y) < c->gap))
            continue;
        for (int k = 0; k < 4; k++)
            for (int l = k + 1; l < 4; l++)
                if (!vm_hessian_has_pair(H, q->v[k], q->v[l]))
                    (*missing)++;
    }
    if (*missing)
        return VM_OK;
    for (int i = 0; i < c->cache.n; i++) {
        const cpair *q = &c->cache.p[i];
        if (q->dref - moved >= c->gap)
            continue;
        double y[12], e, Hp[144];
        gather(q, x, NULL, 0.0, y);
        if (!(pair_distance(q, y) < c->gap))
            continue;
        st = vm_contact_pair(q->kind, y, c->gap, c->kappa_c, &e, NULL, Hp, err);
        if (st != VM_OK)
            return st;
        for (int k = 0; k < 4; k++)
            for (int l = k; l < 4; l++)
                vm_hessian_add_pair_block(H, q->v[k], q->v[l], Hp + 12 * 3 * k + 3 * l, 12);
    }
    return VM_OK;
}

static int cmp_node_pair(const void *pa, const void *pb)
{
    const int *a = pa, *b = pb;
    if (a[0] != b[0])
        return a[0] < b[0] ? -1 : 1;
    return (a[1] > b[1]) - (a[1] < b[1]);
}

vm_status vm_contact_pattern_pairs(vm_contact *c, const double *x, double r, const int **pairs,
                                   int *n, vm_error *err)
{
    if (!c || !x || !pairs || !n)
        return vm_error_set(err, VM_ERR_INVALID, "vm_contact_pattern_pairs: NULL argument");
    vm_status st = collect(c, x, NULL, r, &c->other, err);
    if (st != VM_OK)
        return st;
    c->n_node_pairs = 0;
    for (int i = 0; i < c->other.n; i++) {
        const cpair *q = &c->other.p[i];
        double y[12];
        gather(q, x, NULL, 0.0, y);
        if (!(pair_distance(q, y) < r))
            continue;
        if (c->n_node_pairs + 6 > c->cap_node_pairs) {
            const int cap = c->cap_node_pairs ? 2 * c->cap_node_pairs : 1024;
            int *p = realloc(c->node_pairs, sizeof(int) * 2 * (size_t)cap);
            if (!p)
                return vm_error_set(err, VM_ERR_NOMEM, "out of memory for contact pairs");
            c->node_pairs = p;
            c->cap_node_pairs = cap;
        }
        for (int k = 0; k < 4; k++)
            for (int l = k + 1; l < 4; l++) {
                const int u = q->v[k], v = q->v[l];
                int *o = c->node_pairs + 2 * c->n_node_pairs++;
                o[0] = u < v ? u : v;
                o[1] = u < v ? v : u;
            }
    }
    /* Sorted and without repeats. */
    qsort(c->node_pairs, (size_t)c->n_node_pairs, 2 * sizeof(int), cmp_node_pair);
    int m = 0;
    for (int i = 0; i < c->n_node_pairs; i++)
        if (m == 0 || cmp_node_pair(c->node_pairs + 2 * i, c->node_pairs + 2 * (m - 1)) != 0) {
            c->node_pairs[2 * m] = c->node_pairs[2 * i];
            c->node_pairs[2 * m + 1] = c->node_pairs[2 * i + 1];
            m++;
        }
    c->n_node_pairs = m;
    *pairs = c->node_pairs;
    *n = m;
    return VM_OK;
}

/* Conservative advancement keeps this fraction of the distance at each step. */
#define CCD_FRACTION 0.9
#define CCD_MAX_STEPS 40

vm_status vm_contact_step(vm_contact *c, const double *x, const double *p, double *tau,
                          vm_error *err)
{
    if (!c || !x || !p || !tau)
        return vm_error_set(err, VM_ERR_INVALID, "vm_contact_step: NULL argument");
    *tau = 1.0;
    const int n = 3 * c->mesh->n_nodes;
    double pmax = 0.0;
    for (int v = 0; v < c->mesh->n_nodes; v++) {
        const double l = sqrt(dot(p + 3 * v, p + 3 * v));
        if (!(l <= pmax))
            pmax = l;
    }
    if (!isfinite(pmax))
        return vm_error_set(err, VM_ERR_NUMERIC, "contact step: the step is not finite");
    /* A pair that meets on the step is within 2 pmax at x, so within 2 (motion + pmax) at
     * xref: the cached candidates hold it when that is below gap + margin; else a walk on
     * the boxes swept by the step finds it. */
    int ok;
    vm_status st = candidates_at(c, x, 0.0, &ok, err);
    if (st != VM_OK)
        return st;
    const double moved = 2 * (max_motion(c, x) + pmax);
    const pair_list *list = &c->cache;
    if (!(moved < c->gap + c->margin)) {
        double *x2 = malloc(sizeof(double) * (size_t)n);
        if (!x2)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory for the contact step bound");
        for (int i = 0; i < n; i++)
            x2[i] = x[i] + p[i];
        st = collect(c, x, x2, 0.0, &c->other, err);
        free(x2);
        if (st != VM_OK)
            return st;
        list = &c->other;
    }
    double t_all = 1.0;
    for (int i = 0; i < list->n; i++) {
        const cpair *q = &list->p[i];
        if (list == &c->cache && q->dref - moved > 0)
            continue; /* cannot meet on this step */
        if (q->dref - moved > 0)
            continue; /* cannot meet on this step */
        /* Bound on how fast the two elements approach: their nodes' motions relative to one
         * node's, largest on each side. */
        const double *ref = p + 3 * q->v[0];
        double mA = 0, mB = 0;
        for (int k = 0; k < 4; k++) {
            const double *pk = p + 3 * q->v[k];
            const double d[3] = {pk[0] - ref[0], pk[1] - ref[1], pk[2] - ref[2]};
            const double len = sqrt(dot(d, d));
            const int in_a = q->kind == VM_CONTACT_POINT_TRIANGLE ? k == 0 : k < 2;
            if (in_a)
                mA = fmax(mA, len);
            else
                mB = fmax(mB, len);
        }
        const double M = mA + mB;
        if (!(M > 0))
            continue;
        double t = 0.0;
        for (int it = 0; it < CCD_MAX_STEPS; it++) {
            double y[12];
            gather(q, x, p, t, y);
            const double d = pair_distance(q, y);
            const double dt = CCD_FRACTION * d / M;
            if (t + dt >= t_all) {
                t = t_all;
                break;
            }
            t += dt;
        }
        t_all = fmin(t_all, t);
    }
    *tau = t_all;
    return VM_OK;
}

/* ---------- the barrier as a term of the energy model ---------- */

/* Node pairs of the contact pairs within this many gaps join a grown Hessian pattern, so
 * that pairs about to enter the gap find their entries there. */
#define PATTERN_REACH 2.0

static vm_status term_energy(void *state, const double *x, vm_energy_parts *e, double *grad,
                             vm_error *err)
{
    vm_contact *c = state;
    double ec = 0.0;
    c->active = 0;
    vm_status st = vm_contact_energy(c, x, &ec, grad, &c->active, err);
    if (st != VM_OK)
        return st;
    e->contact += ec;
    e->total += ec;
    return VM_OK;
}

static vm_status term_hessian(void *state, const double *x, vm_hessian *h, int *missing,
                              vm_error *err)
{
    return vm_contact_hessian(state, x, h, missing, err);
}

static vm_status term_pattern_pairs(void *state, const double *x, const int **pairs, int *n,
                                    vm_error *err)
{
    vm_contact *c = state;
    return vm_contact_pattern_pairs(c, x, PATTERN_REACH * c->gap, pairs, n, err);
}

static const vm_energy_term_type contact_term_type = {
    .name = "contact",
    .energy = term_energy,
    .hessian = term_hessian,
    .pattern_pairs = term_pattern_pairs,
};

vm_energy_term vm_contact_term(vm_contact *c)
{
    const vm_energy_term t = {&contact_term_type, c};
    return t;
}

int vm_contact_active(const vm_contact *c) { return c ? c->active : 0; }
