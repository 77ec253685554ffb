/* Self-intersections and the smallest gap (veinmorph/selfcheck.h): the geometric tests on
 * known answers; two triangles that pierce each other (2 crossings) and the same pair apart
 * (known gap); the flat lattice (0 crossings, gap sqrt(3)/2 rho0); a sheet folded so that its
 * flap passes through the rest (a count derived below) and one folded onto a parallel layer
 * at a known height; invariance under rigid motions; the tree search against all pairs on
 * random crumpled sheets; and the fork_c run end to end (t = 0..100, the benchmark's path;
 * t = 0..20 under VM_TEST_LIGHT, as in the sanitizer build), whose stored counts and gaps
 * must be what all pairs find on the stored positions, bit for bit. The all-pairs count
 * exists only here. */
#include <hdf5.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "veinmorph/mesh.h"
#include "veinmorph/run.h"
#include "veinmorph/scene.h"
#include "veinmorph/selfcheck.h"
#include "vmtest.h"

/* ---------- the all-pairs reference ---------- */

typedef struct brute {
    int crossings;
    double min_gap;
} brute;

static int shares(const int *f, int v)
{
    return f[0] == v || f[1] == v || f[2] == v;
}

static brute brute_force(const vm_mesh *m, const double *x)
{
    brute b = {0, INFINITY};
    for (int e = 0; e < m->n_edges; e++) {
        const int p = m->edges[2 * e], q = m->edges[2 * e + 1];
        for (int f = 0; f < m->n_faces; f++) {
            const int *fc = m->faces + 3 * f;
            if (shares(fc, p) || shares(fc, q))
                continue;
            b.crossings += vm_segment_crosses_triangle(x + 3 * p, x + 3 * q, x + 3 * fc[0],
                                                       x + 3 * fc[1], x + 3 * fc[2]);
        }
        for (int e2 = e + 1; e2 < m->n_edges; e2++) {
            const int u = m->edges[2 * e2], v = m->edges[2 * e2 + 1];
            if (u == p || u == q || v == p || v == q)
                continue;
            b.min_gap = fmin(b.min_gap,
                             vm_segment_distance(x + 3 * p, x + 3 * q, x + 3 * u, x + 3 * v));
        }
    }
    for (int v = 0; v < m->n_nodes; v++)
        for (int f = 0; f < m->n_faces; f++) {
            const int *fc = m->faces + 3 * f;
            if (!shares(fc, v))
                b.min_gap = fmin(b.min_gap, vm_point_triangle_distance(x + 3 * v, x + 3 * fc[0],
                                                                       x + 3 * fc[1],
                                                                       x + 3 * fc[2]));
        }
    if (b.crossings > 0)
        b.min_gap = 0.0;
    return b;
}

static vm_selfcheck_report check(const vm_mesh *m, const double *x, unsigned char *involved)
{
    vm_selfcheck *w = NULL;
    vm_selfcheck_report rep;
    memset(&rep, 0, sizeof rep);
    rep.crossings = -1;
    vm_error err;
    if (vm_selfcheck_create(m, &w, &err) != VM_OK ||
        vm_selfcheck_eval(w, x, involved, &rep, &err) != VM_OK)
        fprintf(stderr, "selfcheck: %s\n", err.message);
    vm_selfcheck_destroy(w);
    return rep;
}

/* ---------- small meshes ---------- */

/* A mesh of loose triangles (no hinges), enough for vm_selfcheck: faces, sorted edges, the
 * adjacency vm_mesh_edge reads, the faces of each node and some flat coordinates. */
static vm_mesh *triangles_mesh(int nv, int nf, const int *faces)
{
    vm_mesh *m = calloc(1, sizeof *m);
    m->n_nodes = nv;
    m->n_faces = nf;
    /* Flat coordinates only steer the tree's splits (any split is correct). */
    m->xy = malloc(sizeof(double) * 2 * (size_t)nv);
    for (int v = 0; v < nv; v++) {
        m->xy[2 * v] = v;
        m->xy[2 * v + 1] = 0.0;
    }
    m->faces = malloc(sizeof(int) * 3 * (size_t)nf);
    memcpy(m->faces, faces, sizeof(int) * 3 * (size_t)nf);
    m->edges = malloc(sizeof(int) * 6 * (size_t)nf);
    int ne = 0;
    for (int a = 0; a < nv; a++)
        for (int b = a + 1; b < nv; b++) {
            int found = 0;
            for (int f = 0; f < nf && !found; f++)
                found = shares(faces + 3 * f, a) && shares(faces + 3 * f, b);
            if (found) {
                m->edges[2 * ne] = a;
                m->edges[2 * ne + 1] = b;
                ne++;
            }
        }
    m->n_edges = ne;
    m->adj_ptr = calloc((size_t)nv + 1, sizeof(int));
    m->adj = malloc(sizeof(int) * 2 * (size_t)ne);
    m->adj_edge = malloc(sizeof(int) * 2 * (size_t)ne);
    for (int e = 0; e < ne; e++) {
        m->adj_ptr[m->edges[2 * e] + 1]++;
        m->adj_ptr[m->edges[2 * e + 1] + 1]++;
    }
    for (int v = 0; v < nv; v++)
        m->adj_ptr[v + 1] += m->adj_ptr[v];
    int *fill = malloc(sizeof(int) * (size_t)nv);
    memcpy(fill, m->adj_ptr, sizeof(int) * (size_t)nv);
    for (int e = 0; e < ne; e++)
        for (int s = 0; s < 2; s++) {
            const int v = m->edges[2 * e + s], o = m->edges[2 * e + 1 - s];
            m->adj[fill[v]] = o;
            m->adj_edge[fill[v]++] = e;
        }
    free(fill);
    /* Faces per node, in face order. */
    m->node_face_ptr = calloc((size_t)nv + 1, sizeof(int));
    m->node_faces = malloc(sizeof(int) * 3 * (size_t)nf);
    for (int t = 0; t < 3 * nf; t++)
        m->node_face_ptr[faces[t] + 1]++;
    for (int v = 0; v < nv; v++)
        m->node_face_ptr[v + 1] += m->node_face_ptr[v];
    fill = malloc(sizeof(int) * (size_t)nv);
    memcpy(fill, m->node_face_ptr, sizeof(int) * (size_t)nv);
    for (int t = 0; t < 3 * nf; t++)
        m->node_faces[fill[faces[t]]++] = t / 3;
    free(fill);
    return m;
}

static void triangles_mesh_free(vm_mesh *m)
{
    free(m->xy);
    free(m->faces);
    free(m->edges);
    free(m->adj_ptr);
    free(m->adj);
    free(m->adj_edge);
    free(m->node_face_ptr);
    free(m->node_faces);
    free(m);
}

/* Deterministic uniform numbers in [0, 1). */
static unsigned long long rng_state = 88172645463325252ULL;
static double urand(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

/* x -> R x + t, R a rotation from three angles. */
static void rigid(double *x, int n, double a, double b, double c, const double t[3])
{
    const double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cc = cos(c), sc = sin(c);
    const double R[9] = {ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc,
                         sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc,
                         -sb,     cb * sc,                cb * cc};
    for (int v = 0; v < n; v++) {
        double y[3];
        for (int i = 0; i < 3; i++)
            y[i] = R[3 * i] * x[3 * v] + R[3 * i + 1] * x[3 * v + 1] + R[3 * i + 2] * x[3 * v + 2] +
                   t[i];
        memcpy(x + 3 * v, y, sizeof y);
    }
}

static double *flat(const vm_mesh *m, double rho)
{
    double *x = malloc(sizeof(double) * 3 * (size_t)m->n_nodes);
    for (int v = 0; v < m->n_nodes; v++) {
        x[3 * v] = rho * m->xy[2 * v];
        x[3 * v + 1] = rho * m->xy[2 * v + 1];
        x[3 * v + 2] = 0.0;
    }
    return x;
}

/* ---------- the geometric tests ---------- */

static void test_primitives(void)
{
    const double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
    const double p[3] = {0.2, 0.2, -1}, q[3] = {0.2, 0.2, 1};
    CHECK(vm_segment_crosses_triangle(p, q, a, b, c) == 1, "through the interior");
    CHECK(vm_segment_crosses_triangle(q, p, a, b, c) == 1, "either way round");
    CHECK(vm_segment_crosses_triangle(p, q, a, c, b) == 1, "either orientation");
    const double far0[3] = {2, 2, -1}, far1[3] = {2, 2, 1};
    CHECK(vm_segment_crosses_triangle(far0, far1, a, b, c) == 0, "beside the triangle");
    const double on[3] = {0.2, 0.2, 0};
    CHECK(vm_segment_crosses_triangle(on, q, a, b, c) == 0, "ending on the triangle: touches");
    const double co0[3] = {-1, 0.2, 0}, co1[3] = {2, 0.2, 0};
    CHECK(vm_segment_crosses_triangle(co0, co1, a, b, c) == 0, "in the plane: touches");
    const double above0[3] = {0.2, 0.2, 0.5};
    CHECK(vm_segment_crosses_triangle(above0, q, a, b, c) == 0, "one side only");
    /* Exactly through the shared side of two triangles: once per closed triangle. */
    const double d[3] = {1, 1, 0}, m0[3] = {0.5, 0.5, -1}, m1[3] = {0.5, 0.5, 1};
    CHECK(vm_segment_crosses_triangle(m0, m1, a, b, c) + vm_segment_crosses_triangle(m0, m1, b, d, c) ==
              2,
          "through the shared side exactly: both");

    /* Point-triangle distances in each Voronoi region. */
    const double up[3] = {0.25, 0.25, 0.7};
    CHECK_NEAR(vm_point_triangle_distance(up, a, b, c), 0.7, 1e-15);
    const double corner[3] = {-3, -4, 0};
    CHECK_NEAR(vm_point_triangle_distance(corner, a, b, c), 5.0, 1e-15);
    const double side[3] = {0.5, -2, 1};
    CHECK_NEAR(vm_point_triangle_distance(side, a, b, c), sqrt(5.0), 1e-15);
    const double hyp[3] = {1, 1, 0};
    CHECK_NEAR(vm_point_triangle_distance(hyp, a, b, c), sqrt(0.5), 1e-15);
    const double beyond_b[3] = {3, -1, 0};
    CHECK_NEAR(vm_point_triangle_distance(beyond_b, a, b, c), sqrt(5.0), 1e-15);
    const double line0[3] = {0, 0, 0}, line1[3] = {1, 1, 1}, line2[3] = {2, 2, 2},
                 pt[3] = {1, 0, 1};
    CHECK_NEAR(vm_point_triangle_distance(pt, line0, line1, line2), sqrt(2.0 / 3.0), 1e-15);

    /* Segment distances: skew, parallel, crossing, points. */
    const double s0[3] = {-1, 0, 0}, s1[3] = {1, 0, 0}, t0[3] = {0, -1, 2}, t1[3] = {0, 1, 2};
    CHECK_NEAR(vm_segment_distance(s0, s1, t0, t1), 2.0, 1e-15);
    const double u0[3] = {3, 1, 0}, u1[3] = {5, 1, 0};
    CHECK_NEAR(vm_segment_distance(s0, s1, u0, u1), sqrt(5.0), 1e-15);
    const double w0[3] = {0.5, 0.5, 0}, w1[3] = {0.5, 3, 0};
    CHECK_NEAR(vm_segment_distance(s0, s1, w0, w1), 0.5, 1e-15);
    const double x0[3] = {0, -1, 0}, x1[3] = {0, 1, 0};
    CHECK_NEAR(vm_segment_distance(s0, s1, x0, x1), 0.0, 1e-15);
    CHECK_NEAR(vm_segment_distance(t0, t0, s0, s1), sqrt(5.0), 1e-15);
    CHECK_NEAR(vm_segment_distance(t0, t0, u0, u0), sqrt(9.0 + 4 + 4), 1e-15);
}

/* Segments through rounded points of the side shared by two random triangles (one on each
 * side of it) meet the pair: counted once or twice (a bent pair can be met by both), never
 * missed, as they could be if each triangle rounded its side's orientation its own way. */
static void test_watertight(void)
{
    int missed = 0, twice = 0;
    const int n = 20000;
    for (int k = 0; k < n; k++) {
        double u[3], v[3], s[3], t[3];
        for (int i = 0; i < 3; i++) {
            u[i] = urand();
            v[i] = urand() + 1.0;
        }
        /* s and t on opposite sides of the line u-v in the plane z = 0, then lifted. */
        const double mx = 0.5 * (u[0] + v[0]), my = 0.5 * (u[1] + v[1]);
        const double nx = -(v[1] - u[1]), ny = v[0] - u[0];
        s[0] = mx + nx * (0.2 + urand());
        s[1] = my + ny * (0.2 + urand());
        s[2] = 0.5 * (u[2] + v[2]) + 0.3 * (urand() - 0.5);
        t[0] = mx - nx * (0.2 + urand());
        t[1] = my - ny * (0.2 + urand());
        t[2] = 0.5 * (u[2] + v[2]) + 0.3 * (urand() - 0.5);
        const double lam = 0.05 + 0.9 * urand();
        double P0[3], P1[3];
        for (int i = 0; i < 3; i++) {
            const double hit = lam * u[i] + (1 - lam) * v[i];
            const double dir = i == 2 ? 1.0 : 0.3 * (urand() - 0.5);
            P0[i] = hit - dir;
            P1[i] = hit + dir;
        }
        const int c = vm_segment_crosses_triangle(P0, P1, u, v, s) +
                      vm_segment_crosses_triangle(P0, P1, v, u, t);
        missed += c == 0;
        twice += c == 2;
    }
    CHECK(missed == 0, "%d of %d segments through a shared side counted by neither triangle",
          missed, n);
    /* Twice: the pair is bent, and the slanted segment meets both of them. */
    printf("watertight: %d of %d segments meet both triangles\n", twice, n);
}

/* ---------- constructed meshes ---------- */

static void test_two_triangles(void)
{
    const int faces[6] = {0, 1, 2, 3, 4, 5};
    vm_mesh *m = triangles_mesh(6, 2, faces);
    /* A in z = 0; B in the plane y = 0.5: B's edge 3-4 pierces A, A's edge 2-0 pierces B. */
    double x[18] = {0, 0, 0, 2, 0, 0, 0, 2, 0, 0.5, 0.5, -1, 0.5, 0.5, 1, -1, 0.5, 0};
    unsigned char inv[2] = {0, 0};
    vm_selfcheck_report r = check(m, x, inv);
    CHECK(r.crossings == 2, "two piercing triangles: %d crossings, expected 2", r.crossings);
    CHECK(r.min_gap == 0.0 && r.gap_kind == VM_GAP_CROSSING, "gap %g kind %d", r.min_gap,
          (int)r.gap_kind);
    CHECK(inv[0] == 1 && inv[1] == 1, "both faces involved: %d %d", inv[0], inv[1]);
    const brute b = brute_force(m, x);
    CHECK(b.crossings == 2, "all pairs: %d", b.crossings);
    /* B moved up by 5: its lowest corner is 4 above A's interior. */
    for (int v = 3; v < 6; v++)
        x[3 * v + 2] += 5.0;
    r = check(m, x, inv);
    CHECK(r.crossings == 0 && inv[0] == 0 && inv[1] == 0, "apart: %d crossings", r.crossings);
    CHECK_NEAR(r.min_gap, 4.0, 1e-14);
    CHECK(r.gap_kind == VM_GAP_POINT_TRIANGLE && r.gap_a == 3 && r.gap_b == 0,
          "set by node 3 over face 0: kind %d, %d %d", (int)r.gap_kind, r.gap_a, r.gap_b);
    /* Two crossed sticks: B turned so that only edges approach: edge 0-1 of A (on the x axis)
     * and B's edge 3-4 along y, 0.75 above it. */
    double y[18] = {-1, 0, 0, 1, 0, 0, 0, -5, -3, 0, -1, 0.75, 0, 1, 0.75, 0, 5, 3.5};
    r = check(m, y, NULL);
    const brute b2 = brute_force(m, y);
    CHECK(r.crossings == 0 && b2.crossings == 0, "sticks: %d crossings", r.crossings);
    CHECK_NEAR(r.min_gap, b2.min_gap, 0.0);
    CHECK(r.min_gap <= 0.75 + 1e-15, "sticks: gap %g above the edge-edge distance 0.75",
          r.min_gap);
    triangles_mesh_free(m);
}

static void test_flat(void)
{
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(37, 16, &m, &err) == VM_OK, "mesh");
    double *x = flat(m, 1.0);
    vm_selfcheck_report r = check(m, x, NULL);
    CHECK(r.crossings == 0, "flat sheet: %d crossings", r.crossings);
    CHECK_NEAR(r.min_gap, sqrt(3.0) / 2, 1e-14);
    /* The search tests a small part of the pairs (all pairs: E F + E^2/2 + N F). */
    const double all = (double)m->n_edges * m->n_faces + 0.5 * (double)m->n_edges * m->n_edges +
                       (double)m->n_nodes * m->n_faces;
    CHECK(r.n_tests < 0.01 * all, "flat default mesh: %ld exact tests of %.0f pairs", r.n_tests,
          all);
    printf("flat 37 x 16: %ld exact tests, all pairs %.0f (%.2f%%)\n", r.n_tests, all,
           100 * r.n_tests / all);
    /* Scaled by 2.5 and turned in space: the gap scales, no crossing appears from rounding
     * in the (now inexact) coplanar orientations. */
    free(x);
    x = flat(m, 2.5);
    const double t[3] = {3.1, -7.2, 0.4};
    rigid(x, m->n_nodes, 0.7, -1.1, 2.3, t);
    r = check(m, x, NULL);
    CHECK(r.crossings == 0, "turned flat sheet: %d crossings", r.crossings);
    CHECK_NEAR(r.min_gap, 2.5 * sqrt(3.0) / 2, 1e-12);
    free(x);
    vm_mesh_destroy(m);
}

/* The fold that passes through. Rows k <= 0 stay flat at z = 0. Rows k >= 1 (the flap) are
 * reflected onto y < 0, shifted by 1/4 along x and tilted: node (x, y) -> (x + 1/4, -y,
 * s (yL - y)), a plane that meets z = 0 along the line y = -yL, yL = (j + 1/2) sqrt(3)/2,
 * midway between rows j and j + 1 of both layers (the hexagon's rows k and -k are alike).
 * Only the two strips there meet. Each holds 2 (M - j - 1) slanted edges, crossing the line
 * at x = j/2 + 1/4 + i/2 (lower layer) and 1/4 further (flap), i = 0 .. 2 (M - j - 1) - 1;
 * the strips cover x in [j/2 + 1/4, j/2 + M - j - 5/4] and that interval shifted by 1/4. All
 * crossing points but the first of the lower layer and the last of the flap lie inside the
 * other strip, away from its edges: 4 (M - j - 1) - 2 crossings. The fold strip (rows 0 and
 * 1) only touches the lower layer along row 0. */
static void test_fold_through(void)
{
    const int M = 13, H = 6, j = 2;
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(M, H, &m, &err) == VM_OK, "mesh");
    const double yL = (j + 0.5) * sqrt(3.0) / 2, s = 0.5;
    double *x = flat(m, 1.0);
    for (int v = 0; v < m->n_nodes; v++)
        if (m->lattice[2 * v] >= 1) {
            const double y = m->xy[2 * v + 1];
            x[3 * v] += 0.25;
            x[3 * v + 1] = -y;
            x[3 * v + 2] = s * (yL - y);
        }
    unsigned char *inv = calloc((size_t)m->n_faces, 1);
    vm_selfcheck_report r = check(m, x, inv);
    const int expected = 4 * (M - j - 1) - 2;
    CHECK(r.crossings == expected, "fold through: %d crossings, expected %d", r.crossings,
          expected);
    const brute b = brute_force(m, x);
    CHECK(b.crossings == expected, "all pairs: %d", b.crossings);
    CHECK(r.min_gap == 0.0, "gap %g", r.min_gap);
    /* Involved faces: those of the two strips at the line only. */
    int n_inv = 0, off_strip = 0;
    for (int f = 0; f < m->n_faces; f++) {
        if (!inv[f])
            continue;
        n_inv++;
        for (int c = 0; c < 3; c++) {
            const int k = abs(m->lattice[2 * m->faces[3 * f + c]]);
            off_strip += k != j && k != j + 1;
        }
    }
    CHECK(n_inv > 0 && off_strip == 0, "%d faces involved, %d corners off the strips", n_inv,
          off_strip);
    /* Rigid motions keep the count. */
    const double t[3] = {-2.0, 5.5, 1.25};
    rigid(x, m->n_nodes, 1.3, 0.4, -0.8, t);
    r = check(m, x, NULL);
    CHECK(r.crossings == expected, "turned fold: %d crossings, expected %d", r.crossings,
          expected);
    free(inv);
    free(x);
    vm_mesh_destroy(m);
}

/* The fold onto a parallel layer: the flap (rows k >= 1) goes to (x + 1/4, -(y - sqrt(3)/2),
 * g): row 1 right above row 0, the rest a layer at height g over the lower one. Every pair
 * between the layers is at least g apart, and some are exactly g (a flap node over a lower
 * triangle); in-layer pairs are sqrt(3)/2 apart and pairs with the upright fold strip (rows
 * 0 to 1) at least sqrt(1/16 + g^2), so for g = 1/4 the gap is g. */
static void test_fold_gap(void)
{
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(13, 6, &m, &err) == VM_OK, "mesh");
    const double g = 0.25, h = sqrt(3.0) / 2;
    double *x = flat(m, 1.0);
    for (int v = 0; v < m->n_nodes; v++)
        if (m->lattice[2 * v] >= 1) {
            x[3 * v] += 0.25;
            x[3 * v + 1] = -(m->xy[2 * v + 1] - h);
            x[3 * v + 2] = g;
        }
    vm_selfcheck_report r = check(m, x, NULL);
    CHECK(r.crossings == 0, "fold with a gap: %d crossings", r.crossings);
    CHECK_NEAR(r.min_gap, g, 1e-14);
    const brute b = brute_force(m, x);
    CHECK(b.crossings == 0, "all pairs: %d", b.crossings);
    CHECK_NEAR(b.min_gap, g, 1e-14);
    const double t[3] = {10, 20, -30};
    rigid(x, m->n_nodes, -0.3, 2.0, 0.9, t);
    r = check(m, x, NULL);
    CHECK(r.crossings == 0, "turned: %d crossings", r.crossings);
    CHECK_NEAR(r.min_gap, g, 1e-12);
    free(x);
    vm_mesh_destroy(m);
}

/* Random crumpled sheets: the lattice shrunk in the plane and thrown about by smooth waves
 * and noise. The tree search must find what all pairs find, exactly (the same tests on the same
 * numbers), with and without crossings, and keep it under rigid motions. */
static void test_random_against_all_pairs(void)
{
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(15, 7, &m, &err) == VM_OK, "mesh");
    vm_selfcheck *w = NULL;
    CHECK(vm_selfcheck_create(m, &w, &err) == VM_OK, "workspace");
    const int N = m->n_nodes;
    double *x = malloc(sizeof(double) * 3 * (size_t)N);
    int with = 0, without = 0, agree = 0, agree_turned = 0;
    const int n_sheets = 24;
    for (int k = 0; k < n_sheets; k++) {
        const double shrink = 0.4 + 0.6 * urand(), amp = 3.0 * urand(), noise = 0.5 * urand();
        const double kx = 0.3 + urand(), ky = 0.3 + urand(), ph = 6.28 * urand();
        for (int v = 0; v < N; v++) {
            const double X = m->xy[2 * v], Y = m->xy[2 * v + 1];
            x[3 * v] = shrink * X + amp * 0.5 * sin(ky * Y + ph) + noise * (urand() - 0.5);
            x[3 * v + 1] = shrink * Y + amp * 0.5 * cos(kx * X) + noise * (urand() - 0.5);
            x[3 * v + 2] = amp * sin(kx * X + ph) * cos(ky * Y) + noise * (urand() - 0.5);
        }
        vm_selfcheck_report r;
        CHECK(vm_selfcheck_eval(w, x, NULL, &r, &err) == VM_OK, "%s", err.message);
        const brute b = brute_force(m, x);
        agree += r.crossings == b.crossings && r.min_gap == b.min_gap;
        if (r.crossings != b.crossings || r.min_gap != b.min_gap)
            fprintf(stderr, "sheet %d: search %d crossings gap %.17g, all pairs %d gap %.17g\n", k,
                    r.crossings, r.min_gap, b.crossings, b.min_gap);
        with += b.crossings > 0;
        without += b.crossings == 0;
        const double t[3] = {urand() * 10, -urand() * 10, urand()};
        rigid(x, N, 6.28 * urand(), 3.14 * urand(), 6.28 * urand(), t);
        vm_selfcheck_report r2;
        CHECK(vm_selfcheck_eval(w, x, NULL, &r2, &err) == VM_OK, "%s", err.message);
        const int same = r2.crossings == r.crossings &&
                         fabs(r2.min_gap - r.min_gap) <= 1e-9 * fmax(1.0, r.min_gap);
        agree_turned += same;
        if (!same)
            fprintf(stderr, "sheet %d turned: %d crossings gap %.17g, before %d gap %.17g\n", k,
                    r2.crossings, r2.min_gap, r.crossings, r.min_gap);
    }
    CHECK(agree == n_sheets, "%d of %d random sheets agree with all pairs", agree, n_sheets);
    CHECK(agree_turned == n_sheets, "%d of %d keep their figures when turned", agree_turned,
          n_sheets);
    CHECK(with >= 3 && without >= 3, "the sample has sheets with (%d) and without (%d) crossings",
          with, without);
    printf("random sheets: %d with crossings, %d without\n", with, without);
    free(x);
    vm_selfcheck_destroy(w);
    vm_mesh_destroy(m);
}

static void test_errors(void)
{
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(5, 2, &m, &err) == VM_OK, "mesh");
    vm_selfcheck *w = NULL;
    CHECK(vm_selfcheck_create(NULL, &w, &err) == VM_ERR_INVALID && w == NULL, "NULL mesh");
    CHECK(vm_selfcheck_create(m, &w, &err) == VM_OK, "workspace");
    double *x = flat(m, 1.0);
    vm_selfcheck_report r;
    CHECK(vm_selfcheck_eval(w, NULL, NULL, &r, &err) == VM_ERR_INVALID, "NULL positions");
    x[3 * 4 + 1] = NAN;
    CHECK(vm_selfcheck_eval(w, x, NULL, &r, &err) == VM_ERR_NUMERIC &&
              strstr(err.message, "node 4") != NULL,
          "NaN position: %s", err.message);
    x[3 * 4 + 1] = 0.0;
    CHECK(vm_self_intersections(m, x, &r, &err) == VM_OK && r.crossings == 0,
          "one-off call: %d", r.crossings);
    free(x);
    vm_selfcheck_destroy(w);
    vm_mesh_destroy(m);
    /* A mesh without triangles (one row) has no non-adjacent pair. */
    CHECK(vm_mesh_create(4, 0, &m, &err) == VM_OK, "row mesh");
    x = flat(m, 1.0);
    CHECK(vm_self_intersections(m, x, &r, &err) == VM_OK && r.crossings == 0 &&
              isinf(r.min_gap) && r.gap_kind == VM_GAP_NONE,
          "no triangles: %d, %g", r.crossings, r.min_gap);
    free(x);
    vm_mesh_destroy(m);
}

/* ---------- fork_c end to end ---------- */

typedef struct seen {
    int n, nonzero;
} seen;

static void on_progress(void *user, const vm_run_progress *p)
{
    seen *s = user;
    s->n++;
    s->nonzero += p->self_intersections > 0;
}

static void test_fork_c(void)
{
    const char *src = getenv("VM_SOURCE_DIR");
    char scene_path[1024];
    snprintf(scene_path, sizeof scene_path, "%s/experiments/fork_c.ini", src ? src : ".");
    const int light = getenv("VM_TEST_LIGHT") && atoi(getenv("VM_TEST_LIGHT"));
    const int T = light ? 21 : 101;
    const char *sets[] = {light ? "flow.t_end=20" : "flow.t_end=100"};
    vm_scene *sc = NULL;
    vm_error err;
    if (vm_scene_load(scene_path, sets, 1, &sc, &err) != VM_OK) {
        CHECK(0, "load %s: %s", scene_path, err.message);
        return;
    }
    const char *out = vm_test_path("fork_c.h5");
    seen s = {0, 0};
    const vm_run_hooks hooks = {.progress = on_progress, .user = &s};
    vm_run_summary sum;
    CHECK(vm_run(sc, out, &hooks, &sum, &err) == VM_OK, "run: %s", err.message);
    vm_scene_destroy(sc);

    vm_mesh *m = NULL;
    CHECK(vm_mesh_create(37, 16, &m, &err) == VM_OK, "mesh");
    hid_t file = H5Fopen(out, H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(file >= 0, "open %s", out);
    if (file < 0)
        return;
    const int N = m->n_nodes;
    double *X = malloc(sizeof(double) * 3 * (size_t)N * T), *gap = malloc(sizeof(double) * T),
           *t = malloc(sizeof(double) * T);
    int *cnt = malloc(sizeof(int) * T);
    hid_t d = H5Dopen2(file, "/shape/positions", H5P_DEFAULT);
    CHECK(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, X) >= 0, "positions");
    H5Dclose(d);
    d = H5Dopen2(file, "/shape/self_intersections", H5P_DEFAULT);
    CHECK(d >= 0 && H5Dread(d, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, cnt) >= 0,
          "self_intersections");
    H5Dclose(d);
    d = H5Dopen2(file, "/shape/min_gap", H5P_DEFAULT);
    CHECK(d >= 0 && H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, gap) >= 0,
          "min_gap");
    H5Dclose(d);
    d = H5Dopen2(file, "/flow/time", H5P_DEFAULT);
    CHECK(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, t) >= 0, "time");
    H5Dclose(d);
    long long n_attr = -1;
    double first = NAN, last = NAN;
    hid_t a = H5Aopen(file, "self_intersecting_times", H5P_DEFAULT);
    H5Aread(a, H5T_NATIVE_LLONG, &n_attr);
    H5Aclose(a);
    a = H5Aopen(file, "self_intersection_t_first", H5P_DEFAULT);
    H5Aread(a, H5T_NATIVE_DOUBLE, &first);
    H5Aclose(a);
    a = H5Aopen(file, "self_intersection_t_last", H5P_DEFAULT);
    H5Aread(a, H5T_NATIVE_DOUBLE, &last);
    H5Aclose(a);
    H5Fclose(file);

    /* All pairs at every time to t = 20 (the crossings are at t = 7..14) and every 4th after
     * (about 0.1 s each); the counts of times use the stored series, checked there. */
    int n_bad = 0, n_checked = 0, n_times = 0, n_seen = 0;
    double b_first = NAN, b_last = NAN;
    printf("fork_c, t = 0..%d, crossings per time (all pairs at t <= 20 and every 4th):", T - 1);
    for (int k = 0; k < T; k++) {
        if (k <= 20 || k % 4 == 0) {
            const brute b = brute_force(m, X + (size_t)3 * N * k);
            printf(" %d", b.crossings);
            n_bad += b.crossings != cnt[k] || b.min_gap != gap[k];
            n_checked++;
            n_seen += b.crossings > 0;
        }
        if (cnt[k] > 0) {
            if (n_times++ == 0)
                b_first = t[k];
            b_last = t[k];
        }
    }
    printf("\n");
    CHECK(n_checked == (light ? 21 : 41) && n_seen == n_times,
          "%d times checked; %d with crossings there, %d in the stored series", n_checked, n_seen,
          n_times);
    CHECK(n_bad == 0, "%d output times where the stored figures differ from all pairs", n_bad);
    CHECK(n_times > 0, "fork_c passes through itself (issue 12): all pairs find it");
    CHECK(n_attr == n_times && first == b_first && last == b_last,
          "root attributes: %lld times, t = %g..%g; stored series: %d, %g..%g", n_attr, first, last,
          n_times, b_first, b_last);
    CHECK(sum.n_self_intersecting == n_times, "summary: %d", sum.n_self_intersecting);
    CHECK(s.n == T && s.nonzero == n_times, "progress: %d calls, %d nonzero", s.n, s.nonzero);
    free(X);
    free(gap);
    free(t);
    free(cnt);
    vm_mesh_destroy(m);
}

int main(void)
{
    vm_init();
    snprintf(vm_test_dir, sizeof vm_test_dir, "/tmp/vm_test_selfcheck_XXXXXX");
    if (!mkdtemp(vm_test_dir))
        return 1;
    test_primitives();
    test_watertight();
    test_two_triangles();
    test_flat();
    test_fold_through();
    test_fold_gap();
    test_random_against_all_pairs();
    test_errors();
    test_fork_c();
    unlink(vm_test_path("fork_c.h5"));
    rmdir(vm_test_dir);
    return vm_test_summary("selfcheck");
}
