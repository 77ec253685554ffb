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

static void s_point_plane(hd *o, const double *x, int p, int a, int b, int c)
{
    hd3 P, A, B, C, ab, ac, n, pa;
    hd3_point(&P, x, p);
    hd3_point(&A, x, a);
    hd3_point(&B, x, b);
    hd3_point(&C, x, c);
    hd3_sub(&ab, &B, &A);
    hd3_sub(&ac, &C, &A);
    hd3_sub(&pa, &P, &A);
    hd3_cross(&n, &ab, &ac);
    hd h, num, den;
    hd3_dot(&h, &n, &pa);
    hd_mul(&num, &h, &h);
    hd3_dot(&den, &n, &n);
    hd_div(o, &num, &den);
}

static void s_line_line(hd *o, const double *x)
{
    hd3 P0, P1, Q0, Q1, d1, d2, n, r;
    hd3_point(&P0, x, 0);
    hd3_point(&P1, x, 1);
    hd3_point(&Q0, x, 2);
    hd3_point(&Q1, x, 3);
    hd3_sub(&d1, &P1, &P0);
    hd3_sub(&d2, &Q1, &Q0);
    hd3_sub(&r, &Q0, &P0);
    hd3_cross(&n, &d1, &d2);
    hd h, num, den;
    hd3_dot(&h, &n, &r);
    hd_mul(&num, &h, &h);
    hd3_dot(&den, &n, &n);
    hd_div(o, &num, &den);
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
