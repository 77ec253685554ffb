/* Self-intersections and the smallest gap of the sheet (see veinmorph/selfcheck.h).
 *
 * The search: every triangle's bounding box goes into a uniform grid of cubic cells whose
 * side h is at least the largest box extent (so a box covers at most 2 x 2 x 2 cells),
 * hashed into buckets by a counting sort. A query (an edge's or a node's box, grown by the
 * gap found so far) visits the cells it covers and tests the triangles listed there; a stamp
 * per triangle and per edge keeps a query from testing one twice. The gap is bounded from
 * above before the search by the node-to-triangle distances across every hinge (a node and
 * the triangle on the other side of an interior edge share no node), so queries never grow
 * beyond that bound, and h is at least it. */
#include "veinmorph/selfcheck.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

struct vm_selfcheck {
    const vm_mesh *mesh;
    int *face_edges;    /* n_faces x 3: edge indices of each face's sides */
    int *edge_faces;    /* n_edges x 2: the faces holding each edge, -1 for none */
    double *fbox;       /* n_faces x 6: lo xyz, hi xyz */
    int *start;         /* n_buckets + 1: bucket b's entries are entries[start[b] .. start[b+1]) */
    int *entries;       /* face indices, bucketed; capacity 8 n_faces */
    int *fstamp;        /* n_faces: last query that tested the face */
    int *estamp;        /* n_edges: last query that tested the edge */
    unsigned n_buckets; /* a power of two */
};

/* ---------- geometric tests ---------- */

/* An end point closer to a triangle's plane than this fraction of the configuration's size
 * is on the plane (see the header). Rounding in the orientation is a few 1e-16 of it for
 * triangles of aspect ratio below 1e3. */
#define PLANE_TOL 1e-12

static inline void sub3(const double *a, const double *b, double *out)
{
    out[0] = a[0] - b[0];
    out[1] = a[1] - b[1];
    out[2] = a[2] - b[2];
}

static inline double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline void cross3(const double *a, const double *b, double *out)
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* (b - a) x (c - a) . (d - a): positive when d is on the side the normal of (a, b, c)
 * points to. */
static double orient3(const double *a, const double *b, const double *c, const double *d)
{
    double u[3], v[3], w[3], n[3];
    sub3(b, a, u);
    sub3(c, a, v);
    sub3(d, a, w);
    cross3(u, v, n);
    return dot3(n, w);
}

/* Lexicographic order of two points: the fixed order of a side's end points. */
static int lex_less(const double *a, const double *b)
{
    if (a[0] != b[0])
        return a[0] < b[0];
    if (a[1] != b[1])
        return a[1] < b[1];
    return a[2] < b[2];
}

/* Which way the line p -> q passes the side u -> v, computed with the side's end points in
 * lexicographic order so that the triangle on the other side of it gets the same magnitude
 * with the opposite sign. */
static double side_sign(const double *p, const double *q, const double *u, const double *v)
{
    if (lex_less(v, u))
        return -orient3(p, q, v, u);
    return orient3(p, q, u, v);
}

int vm_segment_crosses_triangle(const double *p, const double *q, const double *a,
                                const double *b, const double *c)
{
    if (lex_less(q, p)) { /* the same answer whichever way round the segment is given */
        const double *t = p;
        p = q;
        q = t;
    }
    double ab[3], ac[3], bc[3], ap[3], aq[3], n[3];
    sub3(b, a, ab);
    sub3(c, a, ac);
    sub3(c, b, bc);
    sub3(p, a, ap);
    sub3(q, a, aq);
    cross3(ab, ac, n);
    const double sp = dot3(n, ap), sq = dot3(n, aq);
    /* On the plane within rounding: |s| / |n| (the distance) <= PLANE_TOL R. */
    const double R = sqrt(fmax(fmax(dot3(ab, ab), dot3(ac, ac)),
                               fmax(dot3(bc, bc), fmax(dot3(ap, ap), dot3(aq, aq)))));
    const double tol = PLANE_TOL * R * sqrt(dot3(n, n));
    if (!((sp > tol && sq < -tol) || (sp < -tol && sq > tol)))
        return 0; /* same side, touching the plane, or in it */
    const double w0 = side_sign(p, q, a, b), w1 = side_sign(p, q, b, c),
                 w2 = side_sign(p, q, c, a);
    return (w0 >= 0 && w1 >= 0 && w2 >= 0) || (w0 <= 0 && w1 <= 0 && w2 <= 0);
}

static double dist3(const double *a, const double *b)
{
    double d[3];
    sub3(a, b, d);
    return sqrt(dot3(d, d));
}

double vm_segment_distance(const double *p0, const double *p1, const double *q0,
                           const double *q1)
{
    /* Closest points p0 + s d1 and q0 + t d2 with s, t in [0, 1]: minimise over s for the
     * unconstrained t, clamp, and recompute the other parameter after each clamp. */
    double d1[3], d2[3], r[3];
    sub3(p1, p0, d1);
    sub3(q1, q0, d2);
    sub3(p0, q0, r);
    const double a = dot3(d1, d1), e = dot3(d2, d2), f = dot3(d2, r);
    double s, t;
    if (a <= 0 && e <= 0)
        return sqrt(dot3(r, r));
    if (a <= 0) {
        s = 0;
        t = fmin(fmax(f / e, 0.0), 1.0);
    } else {
        const double c = dot3(d1, r);
        if (e <= 0) {
            t = 0;
            s = fmin(fmax(-c / a, 0.0), 1.0);
        } else {
            const double b = dot3(d1, d2), denom = a * e - b * b;
            /* Parallel segments (denom 0): any s works; take the start. */
            s = denom > 0 ? fmin(fmax((b * f - c * e) / denom, 0.0), 1.0) : 0.0;
            t = (b * s + f) / e;
            if (t < 0) {
                t = 0;
                s = fmin(fmax(-c / a, 0.0), 1.0);
            } else if (t > 1) {
                t = 1;
                s = fmin(fmax((b - c) / a, 0.0), 1.0);
            }
        }
    }
    double cp[3], cq[3];
    for (int k = 0; k < 3; k++) {
        cp[k] = p0[k] + s * d1[k];
        cq[k] = q0[k] + t * d2[k];
    }
    return dist3(cp, cq);
}

double vm_point_triangle_distance(const double *p, const double *a, const double *b,
                                  const double *c)
{
    double ab[3], ac[3], ap[3], n[3];
    sub3(b, a, ab);
    sub3(c, a, ac);
    cross3(ab, ac, n);
    if (dot3(n, n) <= 0) { /* zero area: the nearest of its sides */
        const double d0 = vm_segment_distance(p, p, a, b), d1 = vm_segment_distance(p, p, b, c),
                     d2 = vm_segment_distance(p, p, c, a);
        return fmin(d0, fmin(d1, d2));
    }
    /* The Voronoi region of p among the corners, sides and face (barycentric tests). */
    sub3(p, a, ap);
    const double d1 = dot3(ab, ap), d2 = dot3(ac, ap);
    if (d1 <= 0 && d2 <= 0)
        return dist3(p, a);
    double bp[3];
    sub3(p, b, bp);
    const double d3 = dot3(ab, bp), d4 = dot3(ac, bp);
    if (d3 >= 0 && d4 <= d3)
        return dist3(p, b);
    double cp[3];
    sub3(p, c, cp);
    const double d5 = dot3(ab, cp), d6 = dot3(ac, cp);
    if (d6 >= 0 && d5 <= d6)
        return dist3(p, c);
    double q[3];
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        const double v = d1 / (d1 - d3);
        for (int k = 0; k < 3; k++)
            q[k] = a[k] + v * ab[k];
        return dist3(p, q);
    }
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        const double w = d2 / (d2 - d6);
        for (int k = 0; k < 3; k++)
            q[k] = a[k] + w * ac[k];
        return dist3(p, q);
    }
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
        const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int k = 0; k < 3; k++)
            q[k] = b[k] + w * (c[k] - b[k]);
        return dist3(p, q);
    }
    /* Inside: the distance to the plane. */
    return fabs(dot3(n, ap)) / sqrt(dot3(n, n));
}

/* ---------- workspace ---------- */

void vm_selfcheck_destroy(vm_selfcheck *w)
{
    if (!w)
        return;
    free(w->face_edges);
    free(w->edge_faces);
    free(w->fbox);
    free(w->start);
    free(w->entries);
    free(w->fstamp);
    free(w->estamp);
    free(w);
}

vm_status vm_selfcheck_create(const vm_mesh *mesh, vm_selfcheck **out, vm_error *err)
{
    if (!out)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_create: NULL argument");
    *out = NULL;
    if (!mesh)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_create: NULL mesh");
    const int F = mesh->n_faces, E = mesh->n_edges;
    if (F > INT32_MAX / 8)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_create: %d faces is too many", F);
    vm_selfcheck *w = calloc(1, sizeof *w);
    if (!w)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    w->mesh = mesh;
    /* About four buckets per face: few collisions between the <= 8 cells of each box. */
    w->n_buckets = 1;
    while (w->n_buckets < 4u * (unsigned)(F > 0 ? F : 1) && w->n_buckets < (1u << 30))
        w->n_buckets <<= 1;
    const size_t nf = (size_t)(F > 0 ? F : 1), ne = (size_t)(E > 0 ? E : 1);
    w->face_edges = malloc(sizeof(int) * 3 * nf);
    w->edge_faces = malloc(sizeof(int) * 2 * ne);
    w->fbox = malloc(sizeof(double) * 6 * nf);
    w->start = malloc(sizeof(int) * ((size_t)w->n_buckets + 1));
    w->entries = malloc(sizeof(int) * 8 * nf);
    w->fstamp = malloc(sizeof(int) * nf);
    w->estamp = malloc(sizeof(int) * ne);
    if (!w->face_edges || !w->edge_faces || !w->fbox || !w->start || !w->entries || !w->fstamp ||
        !w->estamp) {
        vm_selfcheck_destroy(w);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    for (int e = 0; e < 2 * E; e++)
        w->edge_faces[e] = -1;
    for (int f = 0; f < F; f++)
        for (int k = 0; k < 3; k++) {
            const int a = mesh->faces[3 * f + k], b = mesh->faces[3 * f + (k + 1) % 3];
            const int e = vm_mesh_edge(mesh, a, b);
            if (e < 0) {
                vm_selfcheck_destroy(w);
                return vm_error_set(err, VM_ERR_INTERNAL,
                                    "face %d: side %d-%d is not a mesh edge", f, a, b);
            }
            w->face_edges[3 * f + k] = e;
            w->edge_faces[2 * e + (w->edge_faces[2 * e] >= 0)] = f;
        }
    *out = w;
    return VM_OK;
}

/* ---------- the search ---------- */

/* The grid of one call. */
typedef struct grid {
    double lo[3], h;
    int n[3]; /* cells per axis */
} grid;

static inline unsigned bucket_of(const vm_selfcheck *w, int i, int j, int k)
{
    return ((unsigned)i * 73856093u ^ (unsigned)j * 19349663u ^ (unsigned)k * 83492791u) &
           (w->n_buckets - 1);
}

/* Cell range [c0, c1] per axis of the box [blo - r, bhi + r], clipped to the grid. */
static void cell_range(const grid *g, const double *blo, const double *bhi, double r, int *c0,
                       int *c1)
{
    for (int a = 0; a < 3; a++) {
        const double x0 = floor((blo[a] - r - g->lo[a]) / g->h),
                     x1 = floor((bhi[a] + r - g->lo[a]) / g->h);
        c0[a] = x0 < 0 ? 0 : x0 > g->n[a] - 1 ? g->n[a] - 1 : (int)x0;
        c1[a] = x1 < 0 ? 0 : x1 > g->n[a] - 1 ? g->n[a] - 1 : (int)x1;
    }
}

/* Boxes a and b (lo xyz, hi xyz) within r of each other along every axis. */
static inline int boxes_near(const double *a, const double *b, double r)
{
    return a[0] - b[3] <= r && b[0] - a[3] <= r && a[1] - b[4] <= r && b[1] - a[4] <= r &&
           a[2] - b[5] <= r && b[2] - a[5] <= r;
}

static inline void seg_box(const double *p, const double *q, double *box)
{
    for (int a = 0; a < 3; a++) {
        box[a] = fmin(p[a], q[a]);
        box[3 + a] = fmax(p[a], q[a]);
    }
}

static inline int face_has(const int *f, int v)
{
    return f[0] == v || f[1] == v || f[2] == v;
}

/* The current closest pair. */
typedef struct gap_state {
    double best;
    vm_gap_kind kind;
    int a, b;
} gap_state;

static inline void gap_offer(gap_state *g, double d, vm_gap_kind kind, int a, int b)
{
    if (d < g->best) {
        g->best = d;
        g->kind = kind;
        g->a = a;
        g->b = b;
    }
}

/* Fills the grid with the faces' boxes. */
static vm_status build_grid(vm_selfcheck *w, const double *x, double bound, grid *g,
                            vm_error *err)
{
    const vm_mesh *m = w->mesh;
    const int F = m->n_faces, N = m->n_nodes;
    double glo[3] = {INFINITY, INFINITY, INFINITY}, ghi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int v = 0; v < N; v++)
        for (int a = 0; a < 3; a++) {
            glo[a] = fmin(glo[a], x[3 * v + a]);
            ghi[a] = fmax(ghi[a], x[3 * v + a]);
        }
    double hf = 0.0;
    for (int f = 0; f < F; f++) {
        double *bx = w->fbox + 6 * f;
        const int *fc = m->faces + 3 * f;
        for (int a = 0; a < 3; a++) {
            const double p = x[3 * fc[0] + a], q = x[3 * fc[1] + a], r = x[3 * fc[2] + a];
            bx[a] = fmin(p, fmin(q, r));
            bx[3 + a] = fmax(p, fmax(q, r));
            hf = fmax(hf, bx[3 + a] - bx[a]);
        }
    }
    /* The margin keeps rounding from spreading a box of extent hf over a third cell. */
    double h = fmax(hf * (1 + 1e-6), bound);
    double extent = 0.0;
    for (int a = 0; a < 3; a++)
        extent = fmax(extent, ghi[a] - glo[a]);
    if (!(h > 0))
        h = extent > 0 ? extent : 1.0;
    /* At most 2^20 cells per axis, so cell indices stay small integers. */
    if (extent / h > 1048576.0)
        h = extent / 1048576.0;
    g->h = h;
    for (int a = 0; a < 3; a++) {
        g->lo[a] = glo[a];
        g->n[a] = (int)floor((ghi[a] - glo[a]) / h) + 1;
    }
    /* Counting sort of (face, cell) entries into buckets. */
    const unsigned nb = w->n_buckets;
    memset(w->start, 0, sizeof(int) * ((size_t)nb + 1));
    long total = 0;
    for (int f = 0; f < F; f++) {
        int c0[3], c1[3];
        cell_range(g, w->fbox + 6 * f, w->fbox + 6 * f + 3, 0.0, c0, c1);
        for (int i = c0[0]; i <= c1[0]; i++)
            for (int j = c0[1]; j <= c1[1]; j++)
                for (int k = c0[2]; k <= c1[2]; k++) {
                    w->start[bucket_of(w, i, j, k)]++;
                    total++;
                }
    }
    if (total > 8L * F)
        return vm_error_set(err, VM_ERR_INTERNAL,
                            "self-check grid: %ld cell entries for %d faces (more than 8 each)",
                            total, F);
    for (unsigned b = 1; b <= nb; b++)
        w->start[b] += w->start[b - 1];
    for (int f = 0; f < F; f++) {
        int c0[3], c1[3];
        cell_range(g, w->fbox + 6 * f, w->fbox + 6 * f + 3, 0.0, c0, c1);
        for (int i = c0[0]; i <= c1[0]; i++)
            for (int j = c0[1]; j <= c1[1]; j++)
                for (int k = c0[2]; k <= c1[2]; k++)
                    w->entries[--w->start[bucket_of(w, i, j, k)]] = f;
    }
    return VM_OK;
}

vm_status vm_selfcheck_eval(vm_selfcheck *w, const double *x, unsigned char *involved,
                            vm_selfcheck_report *rep, vm_error *err)
{
    if (!w || !x || !rep)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_eval: NULL argument");
    const vm_mesh *m = w->mesh;
    const int N = m->n_nodes, E = m->n_edges, F = m->n_faces;
    for (int i = 0; i < 3 * N; i++)
        if (!isfinite(x[i]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "self-check: coordinate %d of node %d is %g", i % 3, i / 3, x[i]);
    memset(rep, 0, sizeof *rep);
    rep->gap_a = rep->gap_b = -1;
    if (involved)
        memset(involved, 0, (size_t)F);
    if (F == 0) {
        rep->min_gap = INFINITY;
        return VM_OK;
    }
    long tests = 0;
    /* Upper bound of the gap: across each hinge (a, b, c, d), node d and face (a, b, c). */
    gap_state gs = {INFINITY, VM_GAP_NONE, -1, -1};
    for (int hh = 0; hh < m->n_hinges; hh++) {
        const int *hn = m->hinges + 4 * hh;
        const int f = w->edge_faces[2 * m->hinge_edge[hh]];
        const int *fc = m->faces + 3 * f;
        /* The hinge's face that holds a, b but not d; the other corner is opposite d. */
        const int face = face_has(fc, hn[3]) ? w->edge_faces[2 * m->hinge_edge[hh] + 1] : f;
        const int *fa = m->faces + 3 * face;
        gap_offer(&gs,
                  vm_point_triangle_distance(x + 3 * hn[3], x + 3 * fa[0], x + 3 * fa[1],
                                             x + 3 * fa[2]),
                  VM_GAP_POINT_TRIANGLE, hn[3], face);
        tests++;
    }
    grid g;
    vm_status st = build_grid(w, x, isfinite(gs.best) ? gs.best : 0.0, &g, err);
    if (st != VM_OK)
        return st;
    /* Without a hinge there is no bound: let queries cover the whole grid. */
    const double reach_cap = isfinite(gs.best) ? gs.best : g.h * (g.n[0] + g.n[1] + g.n[2]);
    for (int f = 0; f < F; f++)
        w->fstamp[f] = -1;
    for (int e = 0; e < E; e++)
        w->estamp[e] = -1;

    int crossings = 0, first_e = -1, first_f = -1;
    /* Queries 0 .. E-1: the edges (crossings and edge-edge gaps). */
    for (int e = 0; e < E; e++) {
        const int p = m->edges[2 * e], q = m->edges[2 * e + 1];
        const double *xp = x + 3 * p, *xq = x + 3 * q;
        double eb[6];
        seg_box(xp, xq, eb);
        const double r = fmin(gs.best, reach_cap);
        int c0[3], c1[3];
        cell_range(&g, eb, eb + 3, r, c0, c1);
        for (int i = c0[0]; i <= c1[0]; i++)
            for (int j = c0[1]; j <= c1[1]; j++)
                for (int k = c0[2]; k <= c1[2]; k++) {
                    const unsigned b = bucket_of(w, i, j, k);
                    for (int t = w->start[b]; t < w->start[b + 1]; t++) {
                        const int f = w->entries[t];
                        if (w->fstamp[f] == e)
                            continue;
                        w->fstamp[f] = e;
                        const double *fb = w->fbox + 6 * f;
                        if (!boxes_near(eb, fb, fmin(gs.best, reach_cap)))
                            continue;
                        const int *fc = m->faces + 3 * f;
                        if (!face_has(fc, p) && !face_has(fc, q) && boxes_near(eb, fb, 0.0)) {
                            tests++;
                            if (vm_segment_crosses_triangle(xp, xq, x + 3 * fc[0], x + 3 * fc[1],
                                                            x + 3 * fc[2])) {
                                if (crossings++ == 0) {
                                    first_e = e;
                                    first_f = f;
                                }
                                if (involved) {
                                    involved[f] = 1;
                                    for (int s = 0; s < 2; s++)
                                        if (w->edge_faces[2 * e + s] >= 0)
                                            involved[w->edge_faces[2 * e + s]] = 1;
                                }
                            }
                        }
                        /* Each pair of edges once: from the lower index. */
                        for (int s = 0; s < 3; s++) {
                            const int e2 = w->face_edges[3 * f + s];
                            if (e2 <= e || w->estamp[e2] == e)
                                continue;
                            w->estamp[e2] = e;
                            const int u = m->edges[2 * e2], v = m->edges[2 * e2 + 1];
                            if (u == p || u == q || v == p || v == q)
                                continue;
                            double b2[6];
                            seg_box(x + 3 * u, x + 3 * v, b2);
                            if (!boxes_near(eb, b2, gs.best))
                                continue;
                            tests++;
                            gap_offer(&gs, vm_segment_distance(xp, xq, x + 3 * u, x + 3 * v),
                                      VM_GAP_EDGE_EDGE, e, e2);
                        }
                    }
                }
    }
    /* Queries E .. E+N-1: the nodes (node-triangle gaps). */
    for (int v = 0; v < N; v++) {
        const int qid = E + v;
        const double *xv = x + 3 * v;
        const double vb[6] = {xv[0], xv[1], xv[2], xv[0], xv[1], xv[2]};
        int c0[3], c1[3];
        cell_range(&g, vb, vb + 3, fmin(gs.best, reach_cap), c0, c1);
        for (int i = c0[0]; i <= c1[0]; i++)
            for (int j = c0[1]; j <= c1[1]; j++)
                for (int k = c0[2]; k <= c1[2]; k++) {
                    const unsigned b = bucket_of(w, i, j, k);
                    for (int t = w->start[b]; t < w->start[b + 1]; t++) {
                        const int f = w->entries[t];
                        if (w->fstamp[f] == qid)
                            continue;
                        w->fstamp[f] = qid;
                        const int *fc = m->faces + 3 * f;
                        if (face_has(fc, v) || !boxes_near(vb, w->fbox + 6 * f, gs.best))
                            continue;
                        tests++;
                        gap_offer(&gs,
                                  vm_point_triangle_distance(xv, x + 3 * fc[0], x + 3 * fc[1],
                                                             x + 3 * fc[2]),
                                  VM_GAP_POINT_TRIANGLE, v, f);
                    }
                }
    }
    rep->crossings = crossings;
    rep->n_tests = tests;
    if (crossings > 0) {
        rep->min_gap = 0.0;
        rep->gap_kind = VM_GAP_CROSSING;
        rep->gap_a = first_e;
        rep->gap_b = first_f;
    } else {
        rep->min_gap = gs.best;
        rep->gap_kind = gs.kind;
        rep->gap_a = gs.a;
        rep->gap_b = gs.b;
    }
    return VM_OK;
}

vm_status vm_self_intersections(const vm_mesh *mesh, const double *x, vm_selfcheck_report *rep,
                                vm_error *err)
{
    vm_selfcheck *w = NULL;
    vm_status st = vm_selfcheck_create(mesh, &w, err);
    if (st == VM_OK)
        st = vm_selfcheck_eval(w, x, NULL, rep, err);
    vm_selfcheck_destroy(w);
    return st;
}
