/* Self-intersections and the smallest gap of the sheet (see veinmorph/selfcheck.h).
 *
 * The tree: a bounding-volume hierarchy of the triangles, built once per mesh by median
 * splits of the flat sheet, its boxes refitted to the positions at every call (any tree is
 * correct once refitted; the flat sheet's makes it quick, because mesh neighbours stay
 * neighbours however the sheet deforms). Each edge belongs to its first face and each node
 * to its first face, so every (edge, triangle), (node, triangle) and (edge, edge) pair
 * belongs to exactly one pair of faces (face_pair's rule).
 *
 * The contact candidates (vm_selfcheck_candidates) walk the tree against itself, face pair
 * by face pair.
 *
 * The check (vm_selfcheck_eval) splits the face pairs in two. Local pairs (faces that share
 * a node, or whose nodes are joined by an edge) are listed once per mesh: for faces that
 * share a node, their element pairs that share no node; for the others, the face pairs.
 * These set the gap on a sheet without folds (a node and the triangles across its
 * opposite edges, an edge and its nearest non-adjacent edges), and are measured first from
 * the lists, crossings first. Then the tree is walked for the other face pairs, with the
 * gap found so far as the radius; its blocks (nodes of up to CHECK_LEAF faces) are met face
 * by face, skipping the local pairs by a mask per pair of blocks. Bounds (boxes apart along
 * an axis, box and ball distances) drop a pair only when it cannot come within the gap,
 * with a margin for the rounding of coordinates, so the crossings and the gap are those of
 * all pairs, bit for bit, whatever the order. */
#include "selfcheck_internal.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Leaves hold up to this many faces. */
#define LEAF_SIZE 2

/* The check's walk meets nodes of up to this many faces (its blocks) face by face; at most
 * 8, so that a 64-bit mask covers the face pairs of two blocks. */
#define CHECK_LEAF 8
_Static_assert(LEAF_SIZE <= CHECK_LEAF && CHECK_LEAF <= 8, "block masks hold 8 x 8 pairs");

struct vm_selfcheck {
    const vm_mesh *mesh;
    int *face_edges;  /* n_faces x 3: edge indices of each face's sides */
    int *edge_faces;  /* n_edges x 2: the faces holding each edge, -1 for none */
    unsigned char *owns; /* n_faces: bit s (s < 3) when the face owns its side s (it is the
                            edge's first face), bit 3 + s when it owns its corner s (the
                            node's first face) */
    double *fbox;     /* n_faces x 6: lo xyz, hi xyz */
    double *ebox;     /* n_edges x 6 */
    double *fsph, *esph; /* n_faces x 4, n_edges x 4: a ball around each (centre, radius) */
    /* The tree, nodes in preorder (children after their parent): child[2 i], child[2 i + 1]
     * of an inner node; a leaf (child[2 i] < 0) holds order[first[i] .. first[i] + count[i]). */
    int n_tree;
    int *child, *first, *count, *order;
    double *tbox;     /* n_tree x 6 */
    /* The check's lists (vm_selfcheck_eval): the sides and corners each face owns, packed
     * first (own_edge[3 f .. 3 f + n_own_edge[f]), likewise nodes); each edge's direction
     * q - p and its squared length, per call. */
    unsigned char *n_own_edge, *n_own_node;
    int *own_edge, *own_node;
    double *edir;     /* n_edges x 4 */
    /* The element pairs of faces that share a node (touching faces, always within any gap of
     * each other), listed once per mesh without the adjacent ones: edge-face (crossings),
     * node-face and edge-edge (lower edge first), 2 ints each. The walk skips such faces. */
    int n_tef, n_tnf, n_tee;
    int *tef, *tnf, *tee;
    /* The check's faces in tree order (position i holds face order[i], so a node's faces are
     * consecutive in memory): pos[face], their corners (3 per position, in the face's
     * order), the sides and corners each owns, and per call their boxes and balls. The lists
     * above name faces by position. */
    int *pos, *pcorner, *pown_edge, *pown_node;
    unsigned char *pn_own_edge, *pn_own_node;
    double *pbox, *psph;
    /* Local face pairs: faces that share a node or have nodes joined by an edge. Those that
     * do not touch are listed once (positions, near[2 i], near[2 i + 1]) and measured from
     * the list like the touching ones; the walk skips all local pairs: block bid[node] >= 0
     * (a node the walk meets face by face) keeps, for each block holding faces local to its
     * own, a mask of those pairs (bit 8 i + j: its i-th face and the other's j-th),
     * mblk/mmask[mptr[b] .. mptr[b + 1]). */
    int n_near;
    int *near;
    int n_block;
    int *bid, *mptr, *mblk;
    uint64_t *mmask;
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
    if (!((sp > 0 && sq < 0) || (sp < 0 && sq > 0)))
        return 0; /* the common case, decided before the tolerance's square roots */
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

static inline double dist2(const double *a, const double *b)
{
    double d[3];
    sub3(a, b, d);
    return dot3(d, d);
}

static double dist3(const double *a, const double *b)
{
    return sqrt(dist2(a, b));
}

/* x clamped to [0, 1] (x finite). */
static inline double clamp01(double x)
{
    return x < 0.0 ? 0.0 : x > 1.0 ? 1.0 : x;
}

/* The squared distances: the search compares these and takes one square root per
 * improvement; the public functions are their square roots, so both give the same bits. */
static inline double segment_dist2_dir(const double *p0, const double *d1, double a,
                                       const double *q0, const double *d2, double e)
{
    /* Closest points p0 + s d1 and q0 + t d2 with s, t in [0, 1]: minimise over s for the
     * unconstrained t, clamp, and recompute the other parameter after each clamp. */
    double r[3];
    sub3(p0, q0, r);
    const double f = dot3(d2, r);
    double s, t;
    if (a <= 0 && e <= 0)
        return dot3(r, r);
    if (a <= 0) {
        s = 0;
        t = clamp01(f / e);
    } else {
        const double c = dot3(d1, r);
        if (e <= 0) {
            t = 0;
            s = clamp01(-c / a);
        } else {
            const double b = dot3(d1, d2), denom = a * e - b * b;
            /* Parallel segments (denom 0): any s works; take the start. */
            s = denom > 0 ? clamp01((b * f - c * e) / denom) : 0.0;
            t = (b * s + f) / e;
            if (t < 0) {
                t = 0;
                s = clamp01(-c / a);
            } else if (t > 1) {
                t = 1;
                s = clamp01((b - c) / a);
            }
        }
    }
    double cp[3], cq[3];
    for (int k = 0; k < 3; k++) {
        cp[k] = p0[k] + s * d1[k];
        cq[k] = q0[k] + t * d2[k];
    }
    return dist2(cp, cq);
}

/* The same from the end points (the search passes each edge's direction and squared length,
 * computed once per call with the same operations, so both give the same bits). */
static inline double segment_dist2(const double *p0, const double *p1, const double *q0,
                                   const double *q1)
{
    double d1[3], d2[3];
    sub3(p1, p0, d1);
    sub3(q1, q0, d2);
    return segment_dist2_dir(p0, d1, dot3(d1, d1), q0, d2, dot3(d2, d2));
}

double vm_segment_distance(const double *p0, const double *p1, const double *q0,
                           const double *q1)
{
    return sqrt(segment_dist2(p0, p1, q0, q1));
}

static inline double point_triangle_dist2(const double *p, const double *a, const double *b,
                                          const double *c)
{
    double ab[3], ac[3], ap[3], n[3];
    sub3(b, a, ab);
    sub3(c, a, ac);
    cross3(ab, ac, n);
    if (dot3(n, n) <= 0) { /* zero area: the nearest of its sides */
        const double d0 = segment_dist2(p, p, a, b), d1 = segment_dist2(p, p, b, c),
                     d2 = segment_dist2(p, p, c, a);
        return fmin(d0, fmin(d1, d2));
    }
    /* The Voronoi region of p among the corners, sides and face (barycentric tests). */
    sub3(p, a, ap);
    const double d1 = dot3(ab, ap), d2 = dot3(ac, ap);
    if (d1 <= 0 && d2 <= 0)
        return dist2(p, a);
    double bp[3];
    sub3(p, b, bp);
    const double d3 = dot3(ab, bp), d4 = dot3(ac, bp);
    if (d3 >= 0 && d4 <= d3)
        return dist2(p, b);
    double cp[3];
    sub3(p, c, cp);
    const double d5 = dot3(ab, cp), d6 = dot3(ac, cp);
    if (d6 >= 0 && d5 <= d6)
        return dist2(p, c);
    double q[3];
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        const double v = d1 / (d1 - d3);
        for (int k = 0; k < 3; k++)
            q[k] = a[k] + v * ab[k];
        return dist2(p, q);
    }
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        const double w = d2 / (d2 - d6);
        for (int k = 0; k < 3; k++)
            q[k] = a[k] + w * ac[k];
        return dist2(p, q);
    }
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
        const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int k = 0; k < 3; k++)
            q[k] = b[k] + w * (c[k] - b[k]);
        return dist2(p, q);
    }
    /* Inside: the distance to the plane. */
    const double h = dot3(n, ap);
    return h * h / dot3(n, n);
}

double vm_point_triangle_distance(const double *p, const double *a, const double *b,
                                  const double *c)
{
    return sqrt(point_triangle_dist2(p, a, b, c));
}

/* ---------- workspace ---------- */

void vm_selfcheck_destroy(vm_selfcheck *w)
{
    if (!w)
        return;
    free(w->face_edges);
    free(w->edge_faces);
    free(w->owns);
    free(w->fbox);
    free(w->ebox);
    free(w->fsph);
    free(w->esph);
    free(w->child);
    free(w->first);
    free(w->count);
    free(w->order);
    free(w->tbox);
    free(w->n_own_edge);
    free(w->n_own_node);
    free(w->own_edge);
    free(w->own_node);
    free(w->edir);
    free(w->tef);
    free(w->tnf);
    free(w->tee);
    free(w->pos);
    free(w->pcorner);
    free(w->pown_edge);
    free(w->pown_node);
    free(w->pn_own_edge);
    free(w->pn_own_node);
    free(w->pbox);
    free(w->psph);
    free(w->near);
    free(w->bid);
    free(w->mptr);
    free(w->mblk);
    free(w->mmask);
    free(w);
}

/* Moves the faces of order[lo .. hi) so that the one with the k-th smallest key (key[j] for
 * order[j], moved along) sits at k, smaller keys before it and larger after (quickselect,
 * middle pivot; ties need no care). */
static void select_kth(int *order, double *key, int lo, int hi, int k)
{
    while (hi - lo > 1) {
        const double pivot = key[lo + (hi - lo) / 2];
        int i = lo, j = hi - 1;
        while (i <= j) {
            while (key[i] < pivot)
                i++;
            while (key[j] > pivot)
                j--;
            if (i <= j) {
                const double tk = key[i];
                key[i] = key[j];
                key[j] = tk;
                const int to = order[i];
                order[i] = order[j];
                order[j] = to;
                i++;
                j--;
            }
        }
        if (k <= j)
            hi = j + 1;
        else if (k >= i)
            lo = i;
        else
            return;
    }
}

/* Builds the subtree over order[lo .. hi) from the faces' flat centroids c (2 per face),
 * splitting at the median along the wider axis; returns its node index. */
static int build_tree(vm_selfcheck *w, const double *c, double *key, int lo, int hi)
{
    const int id = w->n_tree++;
    if (hi - lo <= LEAF_SIZE) {
        w->child[2 * id] = w->child[2 * id + 1] = -1;
        w->first[id] = lo;
        w->count[id] = hi - lo;
        return id;
    }
    double mn[2] = {INFINITY, INFINITY}, mx[2] = {-INFINITY, -INFINITY};
    for (int j = lo; j < hi; j++)
        for (int a = 0; a < 2; a++) {
            mn[a] = fmin(mn[a], c[2 * w->order[j] + a]);
            mx[a] = fmax(mx[a], c[2 * w->order[j] + a]);
        }
    const int axis = mx[1] - mn[1] > mx[0] - mn[0];
    for (int j = lo; j < hi; j++)
        key[j] = c[2 * w->order[j] + axis];
    const int mid = lo + (hi - lo) / 2;
    select_kth(w->order, key, lo, hi, mid);
    w->first[id] = lo;
    w->count[id] = hi - lo;
    w->child[2 * id] = build_tree(w, c, key, lo, mid);
    w->child[2 * id + 1] = build_tree(w, c, key, mid, hi);
    return id;
}

static inline int face_has(const int *f, int v);

/* The touching lists (see struct vm_selfcheck): each pair of faces sharing a node once (at
 * the lowest node they share), the element pairs it owns (face_pair's rule) that share no
 * node. Counts on the first pass (lists NULL), fills on the second. */
static void touching_lists(vm_selfcheck *w, int fill)
{
    const vm_mesh *m = w->mesh;
    w->n_tef = w->n_tnf = w->n_tee = 0;
    for (int v = 0; v < m->n_nodes; v++)
        for (int i = m->node_face_ptr[v]; i < m->node_face_ptr[v + 1]; i++)
            for (int j = i + 1; j < m->node_face_ptr[v + 1]; j++) {
                const int f = m->node_faces[i], g = m->node_faces[j];
                const int *fc = m->faces + 3 * f, *gc = m->faces + 3 * g;
                int low = v;
                for (int s = 0; s < 3; s++)
                    if (face_has(gc, fc[s]) && fc[s] < low)
                        low = fc[s];
                if (low != v)
                    continue;
                for (int side = 0; side < 2; side++) {
                    const int a = side ? g : f, b = side ? f : g;
                    const int *bc = m->faces + 3 * b;
                    for (int s = 0; s < w->n_own_edge[a]; s++) {
                        const int e = w->own_edge[3 * a + s];
                        if (face_has(bc, m->edges[2 * e]) || face_has(bc, m->edges[2 * e + 1]))
                            continue;
                        if (fill) {
                            w->tef[2 * w->n_tef] = e;
                            w->tef[2 * w->n_tef + 1] = b;
                        }
                        w->n_tef++;
                    }
                    for (int s = 0; s < w->n_own_node[a]; s++) {
                        const int u = w->own_node[3 * a + s];
                        if (face_has(bc, u))
                            continue;
                        if (fill) {
                            w->tnf[2 * w->n_tnf] = u;
                            w->tnf[2 * w->n_tnf + 1] = b;
                        }
                        w->n_tnf++;
                    }
                }
                for (int s = 0; s < w->n_own_edge[f]; s++)
                    for (int t = 0; t < w->n_own_edge[g]; t++) {
                        const int e1 = w->own_edge[3 * f + s], e2 = w->own_edge[3 * g + t];
                        const int p = m->edges[2 * e1], q = m->edges[2 * e1 + 1],
                                  x = m->edges[2 * e2], y = m->edges[2 * e2 + 1];
                        if (x == p || x == q || y == p || y == q)
                            continue;
                        if (fill) {
                            w->tee[2 * w->n_tee] = e1 < e2 ? e1 : e2;
                            w->tee[2 * w->n_tee + 1] = e1 < e2 ? e2 : e1;
                        }
                        w->n_tee++;
                    }
            }
}

/* One bit of a block-pair mask while they are collected. */
typedef struct mask_bit {
    int a, b, bit;
} mask_bit;

static int cmp_mask_bit(const void *p, const void *q)
{
    const mask_bit *x = p, *y = q;
    if (x->a != y->a)
        return x->a < y->a ? -1 : 1;
    return (x->b > y->b) - (x->b < y->b);
}

/* The local pairs and the blocks' masks (see struct vm_selfcheck); VM_ERR_NOMEM or VM_OK. */
static vm_status local_pairs(vm_selfcheck *w)
{
    const vm_mesh *m = w->mesh;
    const int F = m->n_faces;
    vm_status st = VM_ERR_NOMEM;
    int *parent = malloc(sizeof(int) * (size_t)(w->n_tree > 0 ? w->n_tree : 1));
    int *blk = malloc(sizeof(int) * (size_t)(F > 0 ? F : 1)); /* the block of each position */
    int *seen = malloc(sizeof(int) * (size_t)(F > 0 ? F : 1));
    w->bid = malloc(sizeof(int) * (size_t)(w->n_tree > 0 ? w->n_tree : 1));
    int *bnode = malloc(sizeof(int) * (size_t)(w->n_tree > 0 ? w->n_tree : 1));
    mask_bit *bits = NULL;
    size_t n_bits = 0, cap_bits = 0;
    int cap_near = 0;
    if (!parent || !blk || !seen || !w->bid || !bnode)
        goto done;
    for (int i = 0; i < w->n_tree; i++)
        parent[i] = -1;
    for (int i = 0; i < w->n_tree; i++)
        if (w->child[2 * i] >= 0)
            parent[w->child[2 * i]] = parent[w->child[2 * i + 1]] = i;
    w->n_block = 0;
    for (int i = 0; i < w->n_tree; i++) {
        const int meet = w->child[2 * i] < 0 || w->count[i] <= CHECK_LEAF;
        const int above = parent[i] < 0 || !(w->count[parent[i]] <= CHECK_LEAF);
        w->bid[i] = meet && above ? w->n_block++ : -1;
        if (w->bid[i] >= 0) {
            bnode[w->bid[i]] = i;
            for (int j = 0; j < w->count[i]; j++)
                blk[w->first[i] + j] = w->bid[i];
        }
    }
    for (int f = 0; f < F; f++)
        seen[f] = -1;
    for (int f = 0; f < F; f++) {
        const int *fc = m->faces + 3 * f;
        for (int c = 0; c < 3; c++) {
            const int v = fc[c];
            for (int t = m->adj_ptr[v] - 1; t < m->adj_ptr[v + 1]; t++) {
                const int u = t < m->adj_ptr[v] ? v : m->adj[t]; /* v, then its neighbours */
                for (int h = m->node_face_ptr[u]; h < m->node_face_ptr[u + 1]; h++) {
                    const int g = m->node_faces[h];
                    if (g <= f || seen[g] == f)
                        continue;
                    seen[g] = f;
                    const int pf = w->pos[f], pg = w->pos[g];
                    const int *gc = m->faces + 3 * g;
                    if (!(face_has(gc, fc[0]) || face_has(gc, fc[1]) || face_has(gc, fc[2]))) {
                        if (w->n_near == cap_near) {
                            cap_near = cap_near ? 2 * cap_near : 4096;
                            int *q = realloc(w->near, sizeof(int) * 2 * (size_t)cap_near);
                            if (!q)
                                goto done;
                            w->near = q;
                        }
                        w->near[2 * w->n_near] = pf;
                        w->near[2 * w->n_near + 1] = pg;
                        w->n_near++;
                    }
                    if (n_bits + 2 > cap_bits) {
                        cap_bits = cap_bits ? 2 * cap_bits : 8192;
                        mask_bit *q = realloc(bits, sizeof *q * cap_bits);
                        if (!q)
                            goto done;
                        bits = q;
                    }
                    const int A = blk[pf], B = blk[pg];
                    const int i = pf - w->first[bnode[A]], j = pg - w->first[bnode[B]];
                    bits[n_bits++] = (mask_bit){A, B, 8 * i + j};
                    bits[n_bits++] = (mask_bit){B, A, 8 * j + i};
                }
            }
        }
    }
    if (n_bits > 0)
        qsort(bits, n_bits, sizeof *bits, cmp_mask_bit);
    w->mptr = calloc((size_t)w->n_block + 1, sizeof(int));
    w->mblk = malloc(sizeof(int) * (n_bits > 0 ? n_bits : 1));
    w->mmask = malloc(sizeof(uint64_t) * (n_bits > 0 ? n_bits : 1));
    if (!w->mptr || !w->mblk || !w->mmask)
        goto done;
    int n = 0;
    for (size_t i = 0; i < n_bits; i++) {
        if (i == 0 || bits[i].a != bits[i - 1].a || bits[i].b != bits[i - 1].b) {
            w->mblk[n] = bits[i].b;
            w->mmask[n] = 0;
            w->mptr[bits[i].a + 1] = ++n;
        }
        w->mmask[n - 1] |= (uint64_t)1 << bits[i].bit;
    }
    for (int b = 0; b < w->n_block; b++)
        if (w->mptr[b + 1] < w->mptr[b])
            w->mptr[b + 1] = w->mptr[b]; /* blocks without local pairs elsewhere */
    st = VM_OK;
done:
    free(parent);
    free(blk);
    free(seen);
    free(bnode);
    free(bits);
    return st;
}

vm_status vm_selfcheck_create(const vm_mesh *mesh, vm_selfcheck **out, vm_error *err)
{
    if (!out)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_create: NULL argument");
    *out = NULL;
    if (!mesh)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_create: NULL mesh");
    const int F = mesh->n_faces, E = mesh->n_edges;
    if (F > INT32_MAX / 4)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_create: %d faces is too many", F);
    vm_selfcheck *w = calloc(1, sizeof *w);
    if (!w)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    w->mesh = mesh;
    const size_t nf = (size_t)(F > 0 ? F : 1), ne = (size_t)(E > 0 ? E : 1),
                 nt = 2 * nf;
    w->face_edges = malloc(sizeof(int) * 3 * nf);
    w->edge_faces = malloc(sizeof(int) * 2 * ne);
    w->owns = calloc(nf, 1);
    w->fbox = malloc(sizeof(double) * 6 * nf);
    w->ebox = malloc(sizeof(double) * 6 * ne);
    w->fsph = malloc(sizeof(double) * 4 * nf);
    w->esph = malloc(sizeof(double) * 4 * ne);
    w->child = malloc(sizeof(int) * 2 * nt);
    w->first = malloc(sizeof(int) * nt);
    w->count = malloc(sizeof(int) * nt);
    w->order = malloc(sizeof(int) * nf);
    w->tbox = malloc(sizeof(double) * 6 * nt);
    w->n_own_edge = calloc(nf, 1);
    w->n_own_node = calloc(nf, 1);
    w->own_edge = calloc(3 * nf, sizeof(int)); /* unused slots 0: copied, never read */
    w->own_node = calloc(3 * nf, sizeof(int));
    w->edir = malloc(sizeof(double) * 4 * ne);
    double *c = malloc(sizeof(double) * 2 * nf), *key = malloc(sizeof(double) * nf);
    if (!w->face_edges || !w->edge_faces || !w->owns || !w->fbox || !w->ebox || !w->fsph ||
        !w->esph || !w->child || !w->first ||
        !w->count || !w->order || !w->tbox || !w->n_own_edge || !w->n_own_node ||
        !w->own_edge || !w->own_node || !w->edir || !c || !key) {
        free(c);
        free(key);
        vm_selfcheck_destroy(w);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    for (int e = 0; e < 2 * E; e++)
        w->edge_faces[e] = -1;
    for (int f = 0; f < F; f++) {
        c[2 * f] = c[2 * f + 1] = 0.0;
        for (int k = 0; k < 3; k++) {
            const int a = mesh->faces[3 * f + k], b = mesh->faces[3 * f + (k + 1) % 3];
            const int e = vm_mesh_edge(mesh, a, b);
            if (e < 0) {
                free(c);
                free(key);
                vm_selfcheck_destroy(w);
                return vm_error_set(err, VM_ERR_INTERNAL,
                                    "face %d: side %d-%d is not a mesh edge", f, a, b);
            }
            w->face_edges[3 * f + k] = e;
            w->edge_faces[2 * e + (w->edge_faces[2 * e] >= 0)] = f;
            c[2 * f] += mesh->xy[2 * a] / 3;
            c[2 * f + 1] += mesh->xy[2 * a + 1] / 3;
        }
        w->order[f] = f;
    }
    for (int f = 0; f < F; f++)
        for (int k = 0; k < 3; k++) {
            if (w->edge_faces[2 * w->face_edges[3 * f + k]] == f)
                w->owns[f] |= (unsigned char)(1u << k);
            const int v = mesh->faces[3 * f + k];
            if (mesh->node_face_ptr[v] < mesh->node_face_ptr[v + 1] &&
                mesh->node_faces[mesh->node_face_ptr[v]] == f)
                w->owns[f] |= (unsigned char)(8u << k);
        }
    for (int f = 0; f < F; f++)
        for (int k = 0; k < 3; k++) {
            if (w->owns[f] & (1u << k))
                w->own_edge[3 * f + w->n_own_edge[f]++] = w->face_edges[3 * f + k];
            if (w->owns[f] & (8u << k))
                w->own_node[3 * f + w->n_own_node[f]++] = mesh->faces[3 * f + k];
        }
    if (F > 0)
        build_tree(w, c, key, 0, F);
    free(c);
    free(key);
    touching_lists(w, 0);
    w->tef = malloc(sizeof(int) * 2 * (size_t)(w->n_tef > 0 ? w->n_tef : 1));
    w->tnf = malloc(sizeof(int) * 2 * (size_t)(w->n_tnf > 0 ? w->n_tnf : 1));
    w->tee = malloc(sizeof(int) * 2 * (size_t)(w->n_tee > 0 ? w->n_tee : 1));
    if (!w->tef || !w->tnf || !w->tee) {
        vm_selfcheck_destroy(w);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    touching_lists(w, 1);
    w->pos = malloc(sizeof(int) * nf);
    w->pcorner = malloc(sizeof(int) * 3 * nf);
    w->pown_edge = malloc(sizeof(int) * 3 * nf);
    w->pown_node = malloc(sizeof(int) * 3 * nf);
    w->pn_own_edge = malloc(nf);
    w->pn_own_node = malloc(nf);
    w->pbox = malloc(sizeof(double) * 6 * nf);
    w->psph = malloc(sizeof(double) * 4 * nf);
    if (!w->pos || !w->pcorner || !w->pown_edge || !w->pown_node || !w->pn_own_edge ||
        !w->pn_own_node || !w->pbox || !w->psph) {
        vm_selfcheck_destroy(w);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    for (int i = 0; i < F; i++) {
        const int f = w->order[i];
        w->pos[f] = i;
        w->pn_own_edge[i] = w->n_own_edge[f];
        w->pn_own_node[i] = w->n_own_node[f];
        for (int k = 0; k < 3; k++) {
            w->pcorner[3 * i + k] = mesh->faces[3 * f + k];
            w->pown_edge[3 * i + k] = w->own_edge[3 * f + k];
            w->pown_node[3 * i + k] = w->own_node[3 * f + k];
        }
    }
    for (int i = 0; i < w->n_tef; i++)
        w->tef[2 * i + 1] = w->pos[w->tef[2 * i + 1]];
    for (int i = 0; i < w->n_tnf; i++)
        w->tnf[2 * i + 1] = w->pos[w->tnf[2 * i + 1]];
    if (local_pairs(w) != VM_OK) {
        vm_selfcheck_destroy(w);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    *out = w;
    return VM_OK;
}

/* ---------- the search ---------- */

static inline double min2(double a, double b)
{
    return a < b ? a : b;
}

static inline double max2(double a, double b)
{
    return a > b ? a : b;
}

/* Boxes a and b (lo xyz, hi xyz) within r of each other along every axis. */
static inline int boxes_near(const double *a, const double *b, double r)
{
    return a[0] - b[3] <= r && b[0] - a[3] <= r && a[1] - b[4] <= r && b[1] - a[4] <= r &&
           a[2] - b[5] <= r && b[2] - a[5] <= r;
}

/* Balls a and b (centre, radius) within r of each other; a slack of 1e-12 relative keeps
 * rounding from dropping a pair at distance exactly r. */
static inline int balls_near(const double *a, const double *b, double r)
{
    const double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
    const double reach = (a[3] + b[3] + r) * (1 + 1e-12);
    return d0 * d0 + d1 * d1 + d2 * d2 <= reach * reach;
}

static inline void seg_box(const double *p, const double *q, double *box)
{
    for (int a = 0; a < 3; a++) {
        box[a] = min2(p[a], q[a]);
        box[3 + a] = max2(p[a], q[a]);
    }
}

static inline int face_has(const int *f, int v)
{
    return f[0] == v || f[1] == v || f[2] == v;
}

/* The current closest pair. */
typedef struct gap_state {
    double best, best2; /* the smallest distance so far and its square */
    vm_gap_kind kind;
    int a, b;
} gap_state;

static void refit_tree(vm_selfcheck *w);

/* Edge and face boxes, then the tree's boxes. */
static void refit(vm_selfcheck *w, const double *x)
{
    const vm_mesh *m = w->mesh;
    for (int e = 0; e < m->n_edges; e++) {
        const double *p = x + 3 * m->edges[2 * e], *q = x + 3 * m->edges[2 * e + 1];
        seg_box(p, q, w->ebox + 6 * e);
        double *b = w->esph + 4 * e;
        for (int a = 0; a < 3; a++)
            b[a] = 0.5 * (p[a] + q[a]);
        b[3] = 0.5 * dist3(p, q) * (1 + 1e-12);
    }
    for (int f = 0; f < m->n_faces; f++) {
        const int *fc = m->faces + 3 * f;
        double *b = w->fsph + 4 * f;
        for (int a = 0; a < 3; a++)
            b[a] = (x[3 * fc[0] + a] + x[3 * fc[1] + a] + x[3 * fc[2] + a]) / 3;
        /* The farthest corner from the centroid, with a margin for its rounding. */
        b[3] = max2(dist3(b, x + 3 * fc[0]), max2(dist3(b, x + 3 * fc[1]), dist3(b, x + 3 * fc[2]))) *
               (1 + 1e-12);
    }
    for (int f = 0; f < m->n_faces; f++) {
        double *bx = w->fbox + 6 * f;
        const int *fc = m->faces + 3 * f;
        for (int a = 0; a < 3; a++) {
            const double p = x[3 * fc[0] + a], q = x[3 * fc[1] + a], r = x[3 * fc[2] + a];
            bx[a] = min2(p, min2(q, r));
            bx[3 + a] = max2(p, max2(q, r));
        }
    }
    refit_tree(w);
}

/* The tree's boxes from the face boxes, bottom up (children come after their parent). */
static void refit_tree(vm_selfcheck *w)
{
    for (int i = w->n_tree - 1; i >= 0; i--) {
        double *tb = w->tbox + 6 * i;
        if (w->child[2 * i] < 0) {
            const double *b0 = w->fbox + 6 * w->order[w->first[i]];
            memcpy(tb, b0, sizeof(double) * 6);
            for (int j = 1; j < w->count[i]; j++) {
                const double *bj = w->fbox + 6 * w->order[w->first[i] + j];
                for (int a = 0; a < 3; a++) {
                    tb[a] = min2(tb[a], bj[a]);
                    tb[3 + a] = max2(tb[3 + a], bj[3 + a]);
                }
            }
        } else {
            const double *l = w->tbox + 6 * w->child[2 * i], *r = w->tbox + 6 * w->child[2 * i + 1];
            for (int a = 0; a < 3; a++) {
                tb[a] = min2(l[a], r[a]);
                tb[3 + a] = max2(l[3 + a], r[3 + a]);
            }
        }
    }
}

/* The candidate walk's state (vm_selfcheck_candidates): every pair whose boxes come within
 * r is handed to cb; x2, when not NULL, is a second position whose boxes are joined to
 * those at x (a swept step). */
typedef struct walk {
    vm_selfcheck *w;
    const double *x;
    vm_candidate_fn cb;
    vm_face_skip_fn skip;
    void *cb_data;
    double r;
    const double *x2;
} walk;

/* Node v against face g, when g does not hold it. */
static void node_face(walk *k, int v, int g)
{
    const int *gc = k->w->mesh->faces + 3 * g;
    if (face_has(gc, v))
        return;
    const double *xv = k->x + 3 * v;
    const double *yv = k->x2 ? k->x2 + 3 * v : xv;
    const double vb[6] = {min2(xv[0], yv[0]), min2(xv[1], yv[1]), min2(xv[2], yv[2]),
                          max2(xv[0], yv[0]), max2(xv[1], yv[1]), max2(xv[2], yv[2])};
    if (boxes_near(vb, k->w->fbox + 6 * g, k->r))
        k->cb(k->cb_data, VM_GAP_POINT_TRIANGLE, v, g);
}

/* Edges e1 and e2, when they share no node. */
static void edge_edge(walk *k, int e1, int e2)
{
    const int *E = k->w->mesh->edges;
    const int p = E[2 * e1], q = E[2 * e1 + 1], u = E[2 * e2], v = E[2 * e2 + 1];
    if (u == p || u == q || v == p || v == q)
        return;
    if (boxes_near(k->w->ebox + 6 * e1, k->w->ebox + 6 * e2, k->r))
        k->cb(k->cb_data, VM_GAP_EDGE_EDGE, e1 < e2 ? e1 : e2, e1 < e2 ? e2 : e1);
}

/* Faces f != g whose boxes are near: every element pair they own, once. Each edge is owned
 * by its first face and each node by its first face (vm_selfcheck_create), so every
 * (edge, face), (node, face) and (edge, edge) pair is met in exactly one face pair. */
static void face_pair(walk *k, int f, int g)
{
    const vm_selfcheck *w = k->w;
    const unsigned char of = w->owns[f], og = w->owns[g];
    if (!k->x2 && !balls_near(w->fsph + 4 * f, w->fsph + 4 * g, k->r))
        return;
    if (k->skip && k->skip(k->cb_data, f, g))
        return;
    for (int s = 0; s < 3; s++) {
        if (of & (8u << s))
            node_face(k, w->mesh->faces[3 * f + s], g);
        if (og & (8u << s))
            node_face(k, w->mesh->faces[3 * g + s], f);
    }
    for (int s = 0; s < 3; s++)
        if (of & (1u << s))
            for (int t = 0; t < 3; t++)
                if (og & (1u << t))
                    edge_edge(k, w->face_edges[3 * f + s], w->face_edges[3 * g + t]);
}

/* Every face pair under tree nodes a and b (a != b) whose boxes are near. */
static void walk_pair(walk *k, int a, int b)
{
    const vm_selfcheck *w = k->w;
    if (!boxes_near(w->tbox + 6 * a, w->tbox + 6 * b, k->r))
        return;
    const int la = w->child[2 * a] < 0, lb = w->child[2 * b] < 0;
    if (la && lb) {
        for (int i = 0; i < w->count[a]; i++) {
            const int f = w->order[w->first[a] + i];
            for (int j = 0; j < w->count[b]; j++) {
                const int g = w->order[w->first[b] + j];
                if (boxes_near(w->fbox + 6 * f, w->fbox + 6 * g, k->r))
                    face_pair(k, f, g);
            }
        }
        return;
    }
    /* Descend the node with more faces (a leaf cannot be split). */
    if (lb || (!la && w->count[a] >= w->count[b])) {
        walk_pair(k, w->child[2 * a], b);
        walk_pair(k, w->child[2 * a + 1], b);
    } else {
        walk_pair(k, a, w->child[2 * b]);
        walk_pair(k, a, w->child[2 * b + 1]);
    }
}

/* Every face pair within the subtree of node a. */
static void walk_self(walk *k, int a)
{
    const vm_selfcheck *w = k->w;
    if (w->child[2 * a] < 0) {
        for (int i = 0; i < w->count[a]; i++)
            for (int j = i + 1; j < w->count[a]; j++) {
                const int f = w->order[w->first[a] + i], g = w->order[w->first[a] + j];
                if (boxes_near(w->fbox + 6 * f, w->fbox + 6 * g, k->r))
                    face_pair(k, f, g);
            }
        return;
    }
    walk_self(k, w->child[2 * a]);
    walk_self(k, w->child[2 * a + 1]);
    walk_pair(k, w->child[2 * a], w->child[2 * a + 1]);
}

/* ---------- the check (vm_selfcheck_eval) ---------- */


/* One check's state. The pruning radius r is the gap so far, and 0 once a crossing is
 * found: min_gap is 0 then, and only pairs whose boxes meet can cross. */
typedef struct check_walk {
    const vm_selfcheck *w;
    const double *x;
    unsigned char *involved;
    gap_state gs;
    double r, tol, r2; /* r2 = (r + tol)^2: r widened by the rounding of coordinates */
    int crossings, first_e, first_f;
    long tests;
} check_walk;

/* The squared distance between boxes a and b (lo xyz, hi xyz). */
static inline double box_dist2(const double *a, const double *b)
{
    const double g0 = max2(0.0, max2(a[0] - b[3], b[0] - a[3])),
                 g1 = max2(0.0, max2(a[1] - b[4], b[1] - a[4])),
                 g2 = max2(0.0, max2(a[2] - b[5], b[2] - a[5]));
    return g0 * g0 + g1 * g1 + g2 * g2;
}

/* Boxes a and b apart by more than r along some axis (a quick test before box_dist2: its
 * comparisons are independent of each other). */
static inline int boxes_apart(const double *a, const double *b, double r)
{
    return (a[0] - b[3] > r) | (b[0] - a[3] > r) | (a[1] - b[4] > r) | (b[1] - a[4] > r) |
           (a[2] - b[5] > r) | (b[2] - a[5] > r);
}

/* The squared distance from point p to box b. */
static inline double point_box_dist2(const double *p, const double *b)
{
    const double g0 = max2(0.0, max2(b[0] - p[0], p[0] - b[3])),
                 g1 = max2(0.0, max2(b[1] - p[1], p[1] - b[4])),
                 g2 = max2(0.0, max2(b[2] - p[2], p[2] - b[5]));
    return g0 * g0 + g1 * g1 + g2 * g2;
}

/* Offers a squared distance; of equal ones the smallest (kind, a, b) is kept, so the pair
 * reported does not depend on the order of the walk. */
static inline void check_offer(check_walk *k, double d2, vm_gap_kind kind, int a, int b)
{
    gap_state *g = &k->gs;
    if (kind == VM_GAP_POINT_TRIANGLE)
        b = k->w->order[b]; /* the face, not its position */
    if (d2 < g->best2 ||
        (d2 == g->best2 &&
         (kind < g->kind || (kind == g->kind && (a < g->a || (a == g->a && b < g->b)))))) {
        g->best2 = d2;
        g->best = sqrt(d2);
        g->kind = kind;
        g->a = a;
        g->b = b;
        k->r = k->crossings ? 0.0 : g->best;
        k->r2 = (k->r + k->tol) * (k->r + k->tol);
    }
}

/* The element tests of the check, on pairs that share no node (every list and every face
 * pair the check meets has only such pairs: its faces share no node or come from the
 * touching lists, which leave the others out); faces by position. Edge e against face g:
 * the crossing. */
static void check_edge_face(check_walk *k, int e, int g)
{
    const vm_selfcheck *w = k->w;
    const vm_mesh *m = w->mesh;
    const double *x = k->x;
    const int p = m->edges[2 * e], q = m->edges[2 * e + 1];
    const int *gc = w->pcorner + 3 * g;
    if (!boxes_near(w->ebox + 6 * e, w->pbox + 6 * g, 0.0) ||
        !balls_near(w->esph + 4 * e, w->psph + 4 * g, 0.0))
        return;
    k->tests++;
    if (!vm_segment_crosses_triangle(x + 3 * p, x + 3 * q, x + 3 * gc[0], x + 3 * gc[1],
                                     x + 3 * gc[2]))
        return;
    const int face = w->order[g];
    if (k->crossings++ == 0 || e < k->first_e || (e == k->first_e && face < k->first_f)) {
        k->first_e = e;
        k->first_f = face;
    }
    k->r = 0.0;
    k->r2 = k->tol * k->tol;
    if (k->involved) {
        k->involved[face] = 1;
        for (int s = 0; s < 2; s++)
            if (w->edge_faces[2 * e + s] >= 0)
                k->involved[w->edge_faces[2 * e + s]] = 1;
    }
}

/* Node v against face g. */
static void check_node_face(check_walk *k, int v, int g)
{
    const vm_selfcheck *w = k->w;
    const int *gc = w->pcorner + 3 * g;
    const double *xv = k->x + 3 * v;
    const double vs[4] = {xv[0], xv[1], xv[2], 0.0};
    if (point_box_dist2(xv, w->pbox + 6 * g) > k->r2 || !balls_near(vs, w->psph + 4 * g, k->r))
        return;
    k->tests++;
    check_offer(k,
                point_triangle_dist2(xv, k->x + 3 * gc[0], k->x + 3 * gc[1], k->x + 3 * gc[2]),
                VM_GAP_POINT_TRIANGLE, v, g);
}

/* Edges e1 < e2. */
static void check_edge_edge(check_walk *k, int e1, int e2)
{
    const vm_selfcheck *w = k->w;
    const int *E = w->mesh->edges;
    const int p = E[2 * e1], u = E[2 * e2];
    if (box_dist2(w->ebox + 6 * e1, w->ebox + 6 * e2) > k->r2 ||
        !balls_near(w->esph + 4 * e1, w->esph + 4 * e2, k->r))
        return;
    k->tests++;
    const double *d1 = w->edir + 4 * e1, *d2 = w->edir + 4 * e2;
    check_offer(k, segment_dist2_dir(k->x + 3 * p, d1, d1[3], k->x + 3 * u, d2, d2[3]),
                VM_GAP_EDGE_EDGE, e1, e2);
}

/* Faces f != g whose boxes are near: every element pair they own (face_pair's rule). */
static void check_faces(check_walk *k, int f, int g)
{
    const vm_selfcheck *w = k->w;
    const double *bf = w->pbox + 6 * f, *bg = w->pbox + 6 * g;
    if (boxes_apart(bf, bg, k->r + k->tol) || box_dist2(bf, bg) > k->r2 ||
        !balls_near(w->psph + 4 * f, w->psph + 4 * g, k->r))
        return;
    /* An edge's box lies in its face's: only faces whose boxes meet can hold a crossing. */
    if (boxes_near(bf, bg, 0.0)) {
        for (int i = 0; i < w->pn_own_edge[f]; i++)
            check_edge_face(k, w->pown_edge[3 * f + i], g);
        for (int i = 0; i < w->pn_own_edge[g]; i++)
            check_edge_face(k, w->pown_edge[3 * g + i], f);
    }
    if (k->crossings)
        return;
    for (int i = 0; i < w->pn_own_node[f]; i++)
        check_node_face(k, w->pown_node[3 * f + i], g);
    for (int i = 0; i < w->pn_own_node[g]; i++)
        check_node_face(k, w->pown_node[3 * g + i], f);
    for (int i = 0; i < w->pn_own_edge[f]; i++)
        for (int j = 0; j < w->pn_own_edge[g]; j++) {
            const int e1 = w->pown_edge[3 * f + i], e2 = w->pown_edge[3 * g + j];
            if (e1 < e2)
                check_edge_edge(k, e1, e2);
            else
                check_edge_edge(k, e2, e1);
        }
}

/* The mask of local face pairs between blocks (tree nodes) a and b. */
static inline uint64_t block_mask(const vm_selfcheck *w, int a, int b)
{
    const int A = w->bid[a], B = w->bid[b];
    for (int i = w->mptr[A]; i < w->mptr[A + 1]; i++)
        if (w->mblk[i] == B)
            return w->mmask[i];
    return 0;
}

/* Every face pair under tree nodes a != b whose boxes are near. */
static void check_pair(check_walk *k, int a, int b)
{
    const vm_selfcheck *w = k->w;
    const double *ta = w->tbox + 6 * a, *tb = w->tbox + 6 * b;
    if (boxes_apart(ta, tb, k->r + k->tol) || box_dist2(ta, tb) > k->r2)
        return;
    /* Nodes of up to CHECK_LEAF faces are met face by face (their faces are consecutive in
     * order[]); the face boxes do the pruning there. */
    const int la = w->child[2 * a] < 0 || w->count[a] <= CHECK_LEAF,
              lb = w->child[2 * b] < 0 || w->count[b] <= CHECK_LEAF;
    if (la && lb) {
        const uint64_t mask = block_mask(w, a, b);
        for (int i = 0; i < w->count[a]; i++) {
            const int f = w->first[a] + i;
            if (boxes_apart(w->pbox + 6 * f, tb, k->r + k->tol) ||
                box_dist2(w->pbox + 6 * f, tb) > k->r2)
                continue; /* f is far from all of b */
            for (int j = 0; j < w->count[b]; j++)
                if (!((mask >> (8 * i + j)) & 1))
                    check_faces(k, f, w->first[b] + j);
        }
        return;
    }
    if (lb || (!la && w->count[a] >= w->count[b])) {
        check_pair(k, w->child[2 * a], b);
        check_pair(k, w->child[2 * a + 1], b);
    } else {
        check_pair(k, a, w->child[2 * b]);
        check_pair(k, a, w->child[2 * b + 1]);
    }
}

/* Every face pair within the subtree of node a. */
static void check_self(check_walk *k, int a)
{
    const vm_selfcheck *w = k->w;
    if (w->child[2 * a] < 0 || w->count[a] <= CHECK_LEAF) {
        const uint64_t mask = block_mask(w, a, a);
        for (int i = 0; i < w->count[a]; i++)
            for (int j = i + 1; j < w->count[a]; j++)
                if (!((mask >> (8 * i + j)) & 1))
                    check_faces(k, w->first[a] + i, w->first[a] + j);
        return;
    }
    check_self(k, w->child[2 * a]);
    check_self(k, w->child[2 * a + 1]);
    check_pair(k, w->child[2 * a], w->child[2 * a + 1]);
}

/* refit for the check: the edges as there, the faces by position, the tree from those. */
static void check_refit(vm_selfcheck *w, const double *x)
{
    const vm_mesh *m = w->mesh;
    for (int e = 0; e < m->n_edges; e++) {
        const double *p = x + 3 * m->edges[2 * e], *q = x + 3 * m->edges[2 * e + 1];
        seg_box(p, q, w->ebox + 6 * e);
        double *b = w->esph + 4 * e;
        for (int a = 0; a < 3; a++)
            b[a] = 0.5 * (p[a] + q[a]);
        b[3] = 0.5 * dist3(p, q) * (1 + 1e-12);
    }
    for (int i = 0; i < m->n_faces; i++) {
        const int *fc = w->pcorner + 3 * i;
        double *b = w->psph + 4 * i, *bx = w->pbox + 6 * i;
        for (int a = 0; a < 3; a++)
            b[a] = (x[3 * fc[0] + a] + x[3 * fc[1] + a] + x[3 * fc[2] + a]) / 3;
        b[3] = max2(dist3(b, x + 3 * fc[0]), max2(dist3(b, x + 3 * fc[1]), dist3(b, x + 3 * fc[2]))) *
               (1 + 1e-12);
        for (int a = 0; a < 3; a++) {
            const double p = x[3 * fc[0] + a], q = x[3 * fc[1] + a], r = x[3 * fc[2] + a];
            bx[a] = min2(p, min2(q, r));
            bx[3 + a] = max2(p, max2(q, r));
        }
    }
    for (int i = w->n_tree - 1; i >= 0; i--) {
        double *tb = w->tbox + 6 * i;
        if (w->child[2 * i] < 0) {
            memcpy(tb, w->pbox + 6 * w->first[i], sizeof(double) * 6);
            for (int j = 1; j < w->count[i]; j++) {
                const double *bj = w->pbox + 6 * (w->first[i] + j);
                for (int a = 0; a < 3; a++) {
                    tb[a] = min2(tb[a], bj[a]);
                    tb[3 + a] = max2(tb[3 + a], bj[3 + a]);
                }
            }
        } else {
            const double *l = w->tbox + 6 * w->child[2 * i], *r = w->tbox + 6 * w->child[2 * i + 1];
            for (int a = 0; a < 3; a++) {
                tb[a] = min2(l[a], r[a]);
                tb[3 + a] = max2(l[3 + a], r[3 + a]);
            }
        }
    }
}

vm_status vm_selfcheck_eval(vm_selfcheck *w, const double *x, unsigned char *involved,
                            vm_selfcheck_report *rep, vm_error *err)
{
    if (!w || !x || !rep)
        return vm_error_set(err, VM_ERR_INVALID, "vm_selfcheck_eval: NULL argument");
    const vm_mesh *m = w->mesh;
    const int N = m->n_nodes, F = m->n_faces;
    double xmax = 0.0;
    for (int i = 0; i < 3 * N; i++) {
        if (!isfinite(x[i]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "self-check: coordinate %d of node %d is %g", i % 3, i / 3, x[i]);
        xmax = max2(xmax, fabs(x[i]));
    }
    memset(rep, 0, sizeof *rep);
    rep->gap_a = rep->gap_b = -1;
    if (involved)
        memset(involved, 0, (size_t)F);
    if (F == 0) {
        rep->min_gap = INFINITY;
        return VM_OK;
    }
    check_refit(w, x);
    for (int e = 0; e < m->n_edges; e++) {
        double *d = w->edir + 4 * e;
        sub3(x + 3 * m->edges[2 * e + 1], x + 3 * m->edges[2 * e], d);
        d[3] = dot3(d, d);
    }
    /* Bounds are compared with a margin for the rounding of coordinates of size xmax (a few
     * ulps of them), so that no pair is dropped whose computed distance would set the gap. */
    const double tol = 1e-12 * (1.0 + xmax);
    check_walk k = {w, x, involved, {INFINITY, INFINITY, VM_GAP_NONE, -1, -1}, INFINITY, tol,
                    INFINITY, 0, -1, -1, 0};
    /* Touching faces from their lists (crossings first: the gap is 0 once one is found),
     * then the walk for the other pairs of distinct faces (the elements of one face all
     * share nodes). */
    for (int i = 0; i < w->n_tef; i++)
        check_edge_face(&k, w->tef[2 * i], w->tef[2 * i + 1]);
    for (int i = 0; i < w->n_tnf && !k.crossings; i++)
        check_node_face(&k, w->tnf[2 * i], w->tnf[2 * i + 1]);
    for (int i = 0; i < w->n_tee && !k.crossings; i++)
        check_edge_edge(&k, w->tee[2 * i], w->tee[2 * i + 1]);
    for (int i = 0; i < w->n_near; i++)
        check_faces(&k, w->near[2 * i], w->near[2 * i + 1]);
    check_self(&k, 0);
    rep->crossings = k.crossings;
    rep->n_tests = k.tests;
    if (k.crossings > 0) {
        rep->min_gap = 0.0;
        rep->gap_kind = VM_GAP_CROSSING;
        rep->gap_a = k.first_e;
        rep->gap_b = k.first_f;
    } else {
        rep->min_gap = k.gs.best;
        rep->gap_kind = k.gs.kind;
        rep->gap_a = k.gs.a;
        rep->gap_b = k.gs.b;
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

vm_status vm_selfcheck_candidates(vm_selfcheck *w, const double *x, const double *x2, double r,
                                  vm_candidate_fn cb, vm_face_skip_fn skip, void *data)
{
    if (!w || !x || !cb || !(r >= 0))
        return VM_ERR_INVALID;
    const vm_mesh *m = w->mesh;
    if (m->n_faces == 0)
        return VM_OK;
    refit(w, x);
    if (x2) {
        /* Boxes of the whole straight step from x to x2: each element's box at both ends
         * (an element's points move along straight lines between boxes at both ends). */
        for (int e = 0; e < m->n_edges; e++) {
            double *b = w->ebox + 6 * e;
            for (int s = 0; s < 2; s++) {
                const double *p = x2 + 3 * m->edges[2 * e + s];
                for (int a = 0; a < 3; a++) {
                    b[a] = min2(b[a], p[a]);
                    b[3 + a] = max2(b[3 + a], p[a]);
                }
            }
        }
        for (int f = 0; f < m->n_faces; f++) {
            double *b = w->fbox + 6 * f;
            for (int s = 0; s < 3; s++) {
                const double *p = x2 + 3 * m->faces[3 * f + s];
                for (int a = 0; a < 3; a++) {
                    b[a] = min2(b[a], p[a]);
                    b[3 + a] = max2(b[3 + a], p[a]);
                }
            }
        }
        refit_tree(w);
    }
    walk k = {w, x, cb, skip, data, r, x2};
    walk_self(&k, 0);
    return VM_OK;
}
