/* The sheet's elastic energy (docs/model.md §4): springs on edges, hinges on interior edges, with
 * the analytic gradient and the analytic sparse Hessian.
 *
 * Bending term of a hinge, faces A = (a, b, c) and B = (b, a, d): f = kappa (1 - n_A . n_B)
 * with n = N / |N| and N the unnormalised normal (x1 - x0) x (x2 - x0) of a triangle
 * (x0, x1, x2). dN/dx_i = [x_{i+2} - x_{i+1}]_x (indices mod 3, [u]_x the cross-product
 * matrix), and N is bilinear in the positions, so the Hessian is J^T (d2f/dN2) J plus a
 * constant-pattern term from the second derivative of N weighted by df/dN. */
#include "veinmorph/shape.h"

#include <cholmod.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ---------- small 3-vector helpers ---------- */

static inline void sub3(const double *a, const double *b, double *o)
{
    o[0] = a[0] - b[0];
    o[1] = a[1] - b[1];
    o[2] = a[2] - b[2];
}

static inline double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* ---------- rest lengths ---------- */

vm_status vm_rest_lengths(const vm_mesh *mesh, const double *w, double rho0, double m,
                          double *rest, vm_error *err)
{
    if (!mesh || !w || !rest)
        return vm_error_set(err, VM_ERR_INVALID, "vm_rest_lengths: NULL argument");
    if (!isfinite(rho0) || !isfinite(m))
        return vm_error_set(err, VM_ERR_INVALID,
                            "rest lengths: rho0 = %g and m = %g must be finite", rho0, m);
    for (int v = 0; v < mesh->n_nodes; v++)
        if (!isfinite(w[v]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "relative fluid w[%d] (lattice k = %d, i = %d) is %g; the fluid "
                                "field must be finite everywhere",
                                v, mesh->lattice[2 * v], mesh->lattice[2 * v + 1], w[v]);
    for (int e = 0; e < mesh->n_edges; e++) {
        const int a = mesh->edges[2 * e], b = mesh->edges[2 * e + 1];
        rest[e] = rho0 + 0.5 * m * (w[a] + w[b]);
        if (!(rest[e] > 0))
            return vm_error_set(err, VM_ERR_INVALID,
                                "rest length of edge %d (nodes %d, %d) is %g = rho0 %g + m %g * "
                                "(w %g + w %g)/2; it must be > 0: lower m or check w",
                                e, a, b, rest[e], rho0, m, w[a], w[b]);
    }
    return VM_OK;
}

/* ---------- element kernels ---------- */

/* One spring: energy, and optionally its gradient on the first node (the second gets the
 * negative) and the 3x3 block H_jj (H_kk = H_jj, H_jk = -H_jj). Returns 0 on a zero-length
 * edge. */
static int spring(const double *xj, const double *xk, double rho, double eps, double *energy,
                  double g[3], double Hjj[9])
{
    double d[3];
    sub3(xj, xk, d);
    const double L = sqrt(dot3(d, d));
    if (!(L > 0))
        return 0;
    const double s = L - rho;
    *energy = 0.5 * eps * s * s;
    if (g)
        for (int c = 0; c < 3; c++)
            g[c] = eps * s * d[c] / L;
    if (Hjj) {
        /* eps [ (rho/L) u u^T + (1 - rho/L) I ]: indefinite when compressed (L < rho),
         * which is what lets the flat sheet buckle. */
        const double a = rho / L, b = 1.0 - rho / L;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                Hjj[3 * i + j] = eps * (a * d[i] * d[j] / (L * L) + (i == j ? b : 0.0));
    }
    return 1;
}

/* Local node order of a hinge: 0 = a, 1 = b, 2 = c, 3 = d; the two faces as triangles. */
static const int hinge_tri[2][3] = {{0, 1, 2}, {1, 0, 3}};

/* Hinges are evaluated VW at a time, one per lane of a vector of doubles (GCC's and clang's
 * vector extension): every operation is done lane by lane in the same order as for a single
 * hinge, and IEEE arithmetic and sqrt are exact per lane, so each hinge's values are bit for
 * bit what it gives alone, whichever hinges share its batch. The callers add the lanes to
 * the global sums one hinge after the other, in mesh order. (Springs are cheap enough that
 * gathering them into lanes cost more than it saved: they stay one at a time.) */
#define VW 4
typedef double vd __attribute__((vector_size(8 * VW)));

static inline void vsub3(const vd *a, const vd *b, vd *o)
{
    o[0] = a[0] - b[0];
    o[1] = a[1] - b[1];
    o[2] = a[2] - b[2];
}

static inline void vcross3(const vd *a, const vd *b, vd *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static inline void vdot3(const vd *a, const vd *b, vd *o)
{
    *o = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline void vcrossmat(const vd *u, vd M[9])
{
    const vd zero = {0};
    M[0] = zero;
    M[1] = -u[2];
    M[2] = u[1];
    M[3] = u[2];
    M[4] = zero;
    M[5] = -u[0];
    M[6] = -u[1];
    M[7] = u[0];
    M[8] = zero;
}

static inline void vmatmul3(const vd *A, const vd *B, vd *C)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

/* VW hinges, lane L's nodes q[L][0..3] in x: the energies, and optionally the
 * local gradients g[12] and the local Hessians H[144] (row-major, 12 x 12), lane by lane.
 * Returns a bit mask of the lanes where a face has zero area (0 when none). Compiled twice
 * where the compiler can dispatch at run time (GCC on x86-64): for AVX2, 4 lanes in one
 * instruction, and for the baseline. Neither uses FMA (and ISO C mode does not
 * contract), so both give the same bits. VM_NO_TARGET_CLONES builds the baseline alone. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && !defined(VM_NO_TARGET_CLONES)
__attribute__((target_clones("avx2", "default")))
#endif
static unsigned hinge_batch(const double *x, const int *const q[VW], const double kap[VW],
                            vd *energy, vd g[12], vd H[144])
{
    /* The lanes are filled here, in registers, rather than by the caller through memory:
     * four scalar stores read back as one vector cannot be forwarded and stall. */
    _Static_assert(VW == 4, "the initialisers below fill four lanes");
    vd p[4][3];
    for (int l = 0; l < 4; l++)
        for (int c = 0; c < 3; c++)
            p[l][c] = (vd){x[3 * q[0][l] + c], x[3 * q[1][l] + c], x[3 * q[2][l] + c],
                           x[3 * q[3][l] + c]};
    const vd kappa = {kap[0], kap[1], kap[2], kap[3]};
    const vd zero = {0}, one = zero + 1.0;
    vd u[2][3][3]; /* u[F][i] = x_{i+2} - x_{i+1} on face F: dN_F/dx_i = [u]_x */
    vd N[2][3], n[2][3], len[2];
    unsigned bad = 0;
    for (int F = 0; F < 2; F++) {
        const vd *x0 = p[hinge_tri[F][0]], *x1 = p[hinge_tri[F][1]], *x2 = p[hinge_tri[F][2]];
        vsub3(x2, x1, u[F][0]);
        vsub3(x0, x2, u[F][1]);
        vsub3(x1, x0, u[F][2]);
        vcross3(u[F][1], u[F][2], N[F]); /* = (x1 - x0) x (x2 - x0) */
        vd l2;
        vdot3(N[F], N[F], &l2);
        for (int L = 0; L < VW; L++) {
            len[F][L] = sqrt(l2[L]);
            if (!(len[F][L] > 0))
                bad |= 1u << L;
        }
        for (int c = 0; c < 3; c++)
            n[F][c] = N[F][c] / len[F];
    }
    if (bad)
        return bad;
    vd cosang, dd;
    vdot3(n[0], n[1], &cosang);
    /* 1 - n_a . n_b = |n_a - n_b|^2 / 2 for unit normals; the second form has no
     * cancellation at small angles (where the sheet lives) and is never negative. */
    const vd dn[3] = {n[0][0] - n[1][0], n[0][1] - n[1][1], n[0][2] - n[1][2]};
    vdot3(dn, dn, &dd);
    *energy = 0.5 * kappa * dd;
    if (!g && !H)
        return 0;

    /* gN[F] = df/dN_F = -kappa P_F n_G / |N_F|, P_F = I - n_F n_F^T. */
    vd gN[2][3];
    for (int F = 0; F < 2; F++) {
        const int G = 1 - F;
        for (int c = 0; c < 3; c++)
            gN[F][c] = -kappa * (n[G][c] - cosang * n[F][c]) / len[F];
    }
    if (g) {
        for (int t = 0; t < 12; t++)
            g[t] = zero;
        for (int F = 0; F < 2; F++)
            for (int i = 0; i < 3; i++) {
                /* J^T gN = [u]_x^T gN = gN x u */
                vd t[3];
                vcross3(gN[F], u[F][i], t);
                vd *gi = g + 3 * hinge_tri[F][i];
                gi[0] += t[0];
                gi[1] += t[1];
                gi[2] += t[2];
            }
    }
    if (!H)
        return 0;

    /* d2f/dN_F dN_G (3 x 3 each), times kappa. */
    vd HN[2][2][9];
    for (int F = 0; F < 2; F++) {
        const int G = 1 - F;
        const vd *nf = n[F], *v = n[G];
        const vd l2 = len[F] * len[F];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                HN[F][F][3 * i + j] = kappa *
                                      (v[i] * nf[j] + nf[i] * v[j] + (i == j ? cosang : zero) -
                                       3.0 * cosang * nf[i] * nf[j]) /
                                      l2;
    }
    {
        vd PA[9], PB[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                PA[3 * i + j] = ((i == j ? one : zero) - n[0][i] * n[0][j]) / len[0];
                PB[3 * i + j] = ((i == j ? one : zero) - n[1][i] * n[1][j]) / len[1];
            }
        vd PAB[9];
        vmatmul3(PA, PB, PAB);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                HN[0][1][3 * i + j] = -kappa * PAB[3 * i + j];
                HN[1][0][3 * j + i] = -kappa * PAB[3 * i + j];
            }
    }

    /* Only the blocks (l, l2) with l <= l2 (local node order) are written, the rest of H is
     * left as it was: the assembly reads the upper blocks only. Products with a cross-product
     * matrix are cross products (6 multiplications a row instead of 9):
     * (M [v]_x) has rows m_r x v, ([u]_x M) has columns u x m_c. */
    for (int l = 0; l < 4; l++)
        for (int l2 = l; l2 < 4; l2++)
            for (int a = 0; a < 3; a++)
                for (int b = 0; b < 3; b++)
                    H[12 * (3 * l + a) + 3 * l2 + b] = zero;
    /* W[F][G][j] = HN[F][G] [u_Gj]_x, row-major. */
    vd W[2][2][3][9];
    for (int F = 0; F < 2; F++)
        for (int G = 0; G < 2; G++)
            for (int j = 0; j < 3; j++)
                for (int r = 0; r < 3; r++)
                    vcross3(HN[F][G] + 3 * r, u[G][j], W[F][G][j] + 3 * r);
    /* Gauss-Newton-like part: J_{F,i}^T HN[F][G] J_{G,j} = -[u_Fi]_x W[F][G][j]. */
    for (int F = 0; F < 2; F++)
        for (int i = 0; i < 3; i++) {
            const int l = hinge_tri[F][i];
            for (int G = 0; G < 2; G++)
                for (int j = 0; j < 3; j++) {
                    const int l2 = hinge_tri[G][j];
                    if (l2 < l)
                        continue; /* the transpose of the pair (G, j), (F, i) */
                    const vd *Wm = W[F][G][j];
                    vd *Hb = H + 12 * 3 * l + 3 * l2;
                    for (int c = 0; c < 3; c++) {
                        const vd col[3] = {Wm[c], Wm[3 + c], Wm[6 + c]};
                        vd t[3];
                        vcross3(u[F][i], col, t);
                        Hb[c] -= t[0];
                        Hb[12 + c] -= t[1];
                        Hb[24 + c] -= t[2];
                    }
                }
        }
    /* Curvature of N itself: d2(gN . N) has blocks (i, i+2) = [gN]_x, (i, i+1) = -[gN]_x;
     * each block below the diagonal is the transpose of one above it, so only those above
     * are added. */
    for (int F = 0; F < 2; F++) {
        vd Gx[9];
        vcrossmat(gN[F], Gx);
        for (int i = 0; i < 3; i++) {
            const int r = hinge_tri[F][i];
            const int c2 = hinge_tri[F][(i + 2) % 3], c1 = hinge_tri[F][(i + 1) % 3];
            for (int a = 0; a < 3; a++)
                for (int b = 0; b < 3; b++) {
                    if (r < c2)
                        H[12 * (3 * r + a) + 3 * c2 + b] += Gx[3 * a + b];
                    if (r < c1)
                        H[12 * (3 * r + a) + 3 * c1 + b] -= Gx[3 * a + b];
                }
        }
    }
    return 0;
}

/* The next batch of hinges with a non-zero modulus, from *next on (mesh order): their
 * indices in idx[0 .. count-1] (count <= VW; the last is repeated in the empty lanes), their
 * node lists in q and their moduli in kap. Returns count, 0 when none is left. */
static int hinge_gather(const vm_mesh *mesh, double kappa_all, const double *kappa_hinge,
                        int *next, int idx[VW], const int *q[VW], double kap[VW])
{
    int count = 0;
    while (count < VW && *next < mesh->n_hinges) {
        const int h = (*next)++;
        const double k = kappa_hinge ? kappa_hinge[h] : kappa_all;
        if (k == 0)
            continue;
        idx[count] = h;
        kap[count] = k;
        count++;
    }
    if (count == 0)
        return 0;
    for (int L = 0; L < VW; L++) {
        if (L >= count) {
            idx[L] = idx[count - 1];
            kap[L] = kap[count - 1];
        }
        q[L] = mesh->hinges + 4 * idx[L];
    }
    return count;
}

static vm_status hinge_face_error(const vm_mesh *mesh, const int idx[VW], unsigned bad,
                                  vm_error *err)
{
    int L = 0;
    while (!(bad & (1u << L)))
        L++;
    const int h = idx[L], *q = mesh->hinges + 4 * h;
    return vm_error_set(err, VM_ERR_NUMERIC,
                        "hinge %d (nodes %d, %d, %d, %d) has a face of zero area", h, q[0], q[1],
                        q[2], q[3]);
}

/* ---------- energy and gradient ---------- */

vm_energy_model vm_energy_model_uniform(const vm_mesh *mesh, const double *rest, double eps,
                                        double kappa)
{
    const vm_energy_model m = {.mesh = mesh, .rest = rest, .eps = eps, .kappa = kappa};
    return m;
}

static int bad_modulus(double k) { return !(k >= 0) || !isfinite(k); }

/* The first of n moduli that is negative or not finite, or -1. */
static int first_bad_modulus(const double *k, int n)
{
    for (int i = 0; i < n; i++)
        if (bad_modulus(k[i]))
            return i;
    return -1;
}

/* The model's arguments: pointers, moduli (the scalars where no array replaces them, every
 * entry of an array) and the terms' methods. */
static vm_status check_model(const vm_energy_model *m, const char *who, vm_error *err)
{
    if (!m || !m->mesh || !m->rest)
        return vm_error_set(err, VM_ERR_INVALID, "%s: NULL argument", who);
    if ((!m->eps_edge && bad_modulus(m->eps)) || (!m->kappa_hinge && bad_modulus(m->kappa)))
        return vm_error_set(err, VM_ERR_INVALID,
                            "moduli eps = %g, kappa = %g: both must be finite and >= 0", m->eps,
                            m->kappa);
    const vm_mesh *mesh = m->mesh;
    const int e = m->eps_edge ? first_bad_modulus(m->eps_edge, mesh->n_edges) : -1;
    if (e >= 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "stretching modulus eps_edge[%d] (nodes %d, %d) = %g: it must be "
                            "finite and >= 0",
                            e, mesh->edges[2 * e], mesh->edges[2 * e + 1], m->eps_edge[e]);
    const int h = m->kappa_hinge ? first_bad_modulus(m->kappa_hinge, mesh->n_hinges) : -1;
    if (h >= 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "bending modulus kappa_hinge[%d] (hinge nodes %d, %d) = %g: it must "
                            "be finite and >= 0",
                            h, mesh->hinges[4 * h], mesh->hinges[4 * h + 1], m->kappa_hinge[h]);
    if (m->n_terms < 0 || (m->n_terms > 0 && !m->terms))
        return vm_error_set(err, VM_ERR_INVALID, "%s: %d energy terms and no array of them", who,
                            m->n_terms);
    for (int t = 0; t < m->n_terms; t++) {
        const vm_energy_term_type *type = m->terms[t].type;
        if (!type || !type->energy || !type->hessian)
            return vm_error_set(err, VM_ERR_INVALID,
                                "%s: energy term %d (%s) lacks its energy or Hessian method", who,
                                t, type && type->name ? type->name : "no type");
    }
    return VM_OK;
}

vm_status vm_energy_model_eval(const vm_energy_model *model, const double *x,
                               vm_energy_parts *out, double *grad, vm_error *err)
{
    vm_status st = check_model(model, "vm_energy_model_eval", err);
    if (st != VM_OK)
        return st;
    if (!x)
        return vm_error_set(err, VM_ERR_INVALID, "vm_energy_model_eval: NULL argument");
    const vm_mesh *mesh = model->mesh;
    const double *rest = model->rest, *eps_edge = model->eps_edge;
    const double *kappa_hinge = model->kappa_hinge;
    if (grad)
        memset(grad, 0, sizeof(double) * 3 * (size_t)mesh->n_nodes);
    double es = 0, eb = 0;
    for (int e = 0; e < mesh->n_edges; e++) {
        const int j = mesh->edges[2 * e], k = mesh->edges[2 * e + 1];
        const double eps = eps_edge ? eps_edge[e] : model->eps;
        double en, g[3];
        if (!spring(x + 3 * j, x + 3 * k, rest[e], eps, &en, grad ? g : NULL, NULL))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "edge %d (nodes %d, %d) has zero length: the energy has no "
                                "gradient there",
                                e, j, k);
        es += en;
        if (grad)
            for (int c = 0; c < 3; c++) {
                grad[3 * j + c] += g[c];
                grad[3 * k + c] -= g[c];
            }
    }
    if (kappa_hinge || model->kappa > 0) {
        int next = 0, idx[VW], count;
        const int *q4[VW];
        double kap[VW];
        vd en, g[12];
        while ((count = hinge_gather(mesh, model->kappa, kappa_hinge, &next, idx, q4, kap)) >
               0) {
            const unsigned bad = hinge_batch(x, q4, kap, &en, grad ? g : NULL, NULL);
            if (bad)
                return hinge_face_error(mesh, idx, bad, err);
            for (int L = 0; L < count; L++) {
                eb += en[L];
                if (grad) {
                    const int *q = mesh->hinges + 4 * idx[L];
                    for (int l = 0; l < 4; l++)
                        for (int c = 0; c < 3; c++)
                            grad[3 * q[l] + c] += g[3 * l + c][L];
                }
            }
        }
    }
    if (!isfinite(es) || !isfinite(eb))
        return vm_error_set(err, VM_ERR_NUMERIC,
                            "energy is not finite (stretch %g, bend %g): positions or rest "
                            "lengths hold a NaN or infinity",
                            es, eb);
    vm_energy_parts parts = {.total = es + eb, .stretch = es, .bend = eb, .contact = 0.0};
    for (int t = 0; t < model->n_terms; t++) {
        const vm_energy_term *term = model->terms + t;
        if ((st = term->type->energy(term->state, x, &parts, grad, err)) != VM_OK)
            return st;
    }
    if (out)
        *out = parts;
    return VM_OK;
}

/* ---------- Hessian ---------- */

struct vm_hessian {
    const vm_mesh *mesh;
    int n;               /* 3 n_nodes */
    int *colp, *rowi;    /* compressed columns, upper triangle */
    double *val;
    int *diag_off;       /* per node: offset of its diagonal block inside its columns */
    int *edge_off;       /* per edge: offset of block (j, k), j < k, in node k's columns */
    int *hinge_off;      /* per hinge, 16 entries: offset of pair (l, l') or -1 when the
                            pair is stored from the other side or is the diagonal */
    int *up_ptr, *up;    /* per node q, its upper neighbours p < q in the pattern, sorted */
    cholmod_sparse A;    /* a view on colp/rowi/val */
};

void vm_hessian_destroy(vm_hessian *h)
{
    if (!h)
        return;
    free(h->colp);
    free(h->rowi);
    free(h->val);
    free(h->diag_off);
    free(h->edge_off);
    free(h->hinge_off);
    free(h->up_ptr);
    free(h->up);
    free(h);
}

static int cmp_pair(const void *pa, const void *pb)
{
    const int *a = pa, *b = pb;
    if (a[1] != b[1])
        return a[1] < b[1] ? -1 : 1;
    return (a[0] > b[0]) - (a[0] < b[0]);
}

/* Offset of node p's rows among node q's upper-neighbour rows (p < q), by bisection in the
 * sorted list. */
static int pair_offset(const int *up_ptr, const int *up, int p, int q)
{
    int lo = up_ptr[q], hi = up_ptr[q + 1] - 1;
    while (lo <= hi) {
        const int mid = (lo + hi) / 2;
        if (up[mid] == p)
            return 3 * (mid - up_ptr[q]);
        if (up[mid] < p)
            lo = mid + 1;
        else
            hi = mid - 1;
    }
    return -1;
}

vm_status vm_hessian_create(const vm_mesh *mesh, vm_hessian **out, vm_error *err)
{
    return vm_hessian_create_extra(mesh, NULL, 0, out, err);
}

vm_status vm_hessian_create_extra(const vm_mesh *mesh, const int *extra, int n_extra,
                                  vm_hessian **out, vm_error *err)
{
    if (!out)
        return vm_error_set(err, VM_ERR_INVALID, "vm_hessian_create: out is NULL");
    *out = NULL;
    if (!mesh || mesh->n_nodes < 1)
        return vm_error_set(err, VM_ERR_INVALID, "vm_hessian_create: empty mesh");
    if (n_extra < 0 || (n_extra > 0 && !extra))
        return vm_error_set(err, VM_ERR_INVALID, "vm_hessian_create: %d extra pairs", n_extra);
    for (int t = 0; t < n_extra; t++)
        if (extra[2 * t] < 0 || extra[2 * t + 1] < 0 || extra[2 * t] >= mesh->n_nodes ||
            extra[2 * t + 1] >= mesh->n_nodes || extra[2 * t] == extra[2 * t + 1])
            return vm_error_set(err, VM_ERR_INVALID,
                                "vm_hessian_create: extra pair %d (%d, %d) is not two distinct "
                                "nodes of the mesh",
                                t, extra[2 * t], extra[2 * t + 1]);
    const int N = mesh->n_nodes, E = mesh->n_edges, Hn = mesh->n_hinges;
    int *pairs = NULL, *up_ptr = NULL, *up = NULL;
    vm_hessian *h = calloc(1, sizeof *h);
    if (!h)
        goto nomem;
    h->mesh = mesh;
    h->n = 3 * N;

    /* Node pairs p < q that interact: every edge, the two tips c, d of every hinge, and the
     * extra pairs (contact). */
    const size_t np_max = (size_t)E + (size_t)Hn + (size_t)n_extra;
    pairs = malloc(sizeof(int) * 2 * (np_max > 0 ? np_max : 1));
    up_ptr = calloc((size_t)N + 1, sizeof(int));
    if (!pairs || !up_ptr)
        goto nomem;
    size_t np = 0;
    for (int e = 0; e < E; e++, np++) {
        pairs[2 * np] = mesh->edges[2 * e];
        pairs[2 * np + 1] = mesh->edges[2 * e + 1];
    }
    for (int k = 0; k < Hn; k++, np++) {
        const int c = mesh->hinges[4 * k + 2], d = mesh->hinges[4 * k + 3];
        pairs[2 * np] = c < d ? c : d;
        pairs[2 * np + 1] = c < d ? d : c;
    }
    for (int t = 0; t < n_extra; t++, np++) {
        const int c = extra[2 * t], d = extra[2 * t + 1];
        pairs[2 * np] = c < d ? c : d;
        pairs[2 * np + 1] = c < d ? d : c;
    }
    qsort(pairs, np, 2 * sizeof(int), cmp_pair);
    size_t nu = 0;
    for (size_t t = 0; t < np; t++)
        if (nu == 0 || pairs[2 * t] != pairs[2 * (nu - 1)] ||
            pairs[2 * t + 1] != pairs[2 * (nu - 1) + 1]) {
            pairs[2 * nu] = pairs[2 * t];
            pairs[2 * nu + 1] = pairs[2 * t + 1];
            nu++;
        }
    up = malloc(sizeof(int) * (nu > 0 ? nu : 1));
    if (!up)
        goto nomem;
    for (size_t t = 0; t < nu; t++) {
        up[t] = pairs[2 * t];
        up_ptr[pairs[2 * t + 1] + 1]++;
    }
    for (int v = 0; v < N; v++)
        up_ptr[v + 1] += up_ptr[v];

    /* Column 3q + b holds rows 3p..3p+2 for each upper neighbour p, then 3q..3q+b. */
    const size_t nnz = 9 * nu + 6 * (size_t)N;
    if (nnz > (size_t)0x7fffffff)
        goto toolarge;
    h->colp = malloc(sizeof(int) * ((size_t)h->n + 1));
    h->rowi = malloc(sizeof(int) * nnz);
    h->val = calloc(nnz, sizeof(double));
    h->diag_off = malloc(sizeof(int) * (size_t)N);
    h->edge_off = malloc(sizeof(int) * (size_t)(E > 0 ? E : 1));
    h->hinge_off = malloc(sizeof(int) * 16 * (size_t)(Hn > 0 ? Hn : 1));
    if (!h->colp || !h->rowi || !h->val || !h->diag_off || !h->edge_off || !h->hinge_off)
        goto nomem;
    int pos = 0;
    for (int q = 0; q < N; q++) {
        const int nup = up_ptr[q + 1] - up_ptr[q];
        h->diag_off[q] = 3 * nup;
        for (int b = 0; b < 3; b++) {
            h->colp[3 * q + b] = pos;
            for (int t = up_ptr[q]; t < up_ptr[q + 1]; t++)
                for (int a = 0; a < 3; a++)
                    h->rowi[pos++] = 3 * up[t] + a;
            for (int a = 0; a <= b; a++)
                h->rowi[pos++] = 3 * q + a;
        }
    }
    h->colp[h->n] = pos;
    for (int e = 0; e < E; e++)
        h->edge_off[e] = pair_offset(up_ptr, up, mesh->edges[2 * e], mesh->edges[2 * e + 1]);
    for (int k = 0; k < Hn; k++) {
        const int *q = mesh->hinges + 4 * k;
        for (int l = 0; l < 4; l++)
            for (int l2 = 0; l2 < 4; l2++)
                h->hinge_off[16 * k + 4 * l + l2] =
                    q[l] < q[l2] ? pair_offset(up_ptr, up, q[l], q[l2]) : -1;
    }

    memset(&h->A, 0, sizeof h->A);
    h->A.nrow = h->A.ncol = (size_t)h->n;
    h->A.nzmax = nnz;
    h->A.p = h->colp;
    h->A.i = h->rowi;
    h->A.x = h->val;
    h->A.stype = 1;
    h->A.itype = CHOLMOD_INT;
    h->A.xtype = CHOLMOD_REAL;
    h->A.dtype = CHOLMOD_DOUBLE;
    h->A.sorted = 1;
    h->A.packed = 1;

    free(pairs);
    h->up_ptr = up_ptr;
    h->up = up;
    *out = h;
    return VM_OK;

toolarge:
    free(pairs);
    free(up_ptr);
    free(up);
    vm_hessian_destroy(h);
    return vm_error_set(err, VM_ERR_INVALID, "mesh of %d nodes is too large for a 32-bit Hessian",
                        N);
nomem:
    free(pairs);
    free(up_ptr);
    free(up);
    vm_hessian_destroy(h);
    return vm_error_set(err, VM_ERR_NOMEM, "out of memory building the Hessian pattern");
}

/* Adds the 3x3 block B (row-major) at node rows p, node columns q (p < q) or the upper part
 * of a diagonal block (p == q, off = diag offset). */
static inline void add_block(vm_hessian *h, int q, int off, const double *B, int ld, int diag)
{
    for (int b = 0; b < 3; b++) {
        double *col = h->val + h->colp[3 * q + b] + off;
        const int amax = diag ? b : 2;
        for (int a = 0; a <= amax; a++)
            col[a] += B[ld * a + b];
    }
}

/* add_block for lane L of a hinge's local Hessian: entry (a, b) of the block is
 * B[ra * a + rb * b] (ra = 12, rb = 1 for the block itself, ra = 1, rb = 12 for its
 * transpose). */
static inline void add_lane_block(vm_hessian *h, int q, int off, const vd *B, int ra, int rb,
                                  int diag, int L)
{
    for (int b = 0; b < 3; b++) {
        double *col = h->val + h->colp[3 * q + b] + off;
        const int amax = diag ? b : 2;
        for (int a = 0; a <= amax; a++)
            col[a] += B[ra * a + rb * b][L];
    }
}

/* 1 when none of v[0 .. n-1] is an infinity or a NaN (exponent bits all ones). The test is
 * OR-ed over the array without a branch, so the compiler vectorises it: a per-entry isfinite
 * with an early exit was a sixth of the assembly's own time. */
static int all_finite(const double *v, int n)
{
    const uint64_t expo = 0x7ff0000000000000u;
    uint64_t bad = 0;
    for (int t = 0; t < n; t++) {
        uint64_t u;
        memcpy(&u, v + t, sizeof u);
        bad |= (uint64_t)((u & expo) == expo);
    }
    return !bad;
}

vm_status vm_energy_model_hessian(const vm_energy_model *model, const double *x,
                                  vm_hessian *h, int *missing, vm_error *err)
{
    vm_status st = check_model(model, "vm_energy_model_hessian", err);
    if (st != VM_OK)
        return st;
    if (!h || !x)
        return vm_error_set(err, VM_ERR_INVALID, "vm_energy_model_hessian: NULL argument");
    if (h->mesh != model->mesh)
        return vm_error_set(err, VM_ERR_INVALID,
                            "vm_energy_model_hessian: the Hessian was built for another mesh");
    if (missing)
        *missing = 0;
    const vm_mesh *mesh = h->mesh;
    const double *rest = model->rest, *eps_edge = model->eps_edge;
    const double *kappa_hinge = model->kappa_hinge;
    memset(h->val, 0, sizeof(double) * (size_t)h->colp[h->n]);
    for (int e = 0; e < mesh->n_edges; e++) {
        const int j = mesh->edges[2 * e], k = mesh->edges[2 * e + 1];
        const double eps = eps_edge ? eps_edge[e] : model->eps;
        double en, B[9];
        if (!spring(x + 3 * j, x + 3 * k, rest[e], eps, &en, NULL, B))
            return vm_error_set(err, VM_ERR_NUMERIC, "edge %d (nodes %d, %d) has zero length",
                                e, j, k);
        add_block(h, j, h->diag_off[j], B, 3, 1);
        add_block(h, k, h->diag_off[k], B, 3, 1);
        double M[9];
        for (int t = 0; t < 9; t++)
            M[t] = -B[t];
        add_block(h, k, h->edge_off[e], M, 3, 0);
    }
    if (kappa_hinge || model->kappa > 0) {
        int next = 0, idx[VW], count;
        const int *q4[VW];
        double kap[VW];
        vd en, Hl[144];
        while ((count = hinge_gather(mesh, model->kappa, kappa_hinge, &next, idx, q4, kap)) >
               0) {
            const unsigned bad = hinge_batch(x, q4, kap, &en, NULL, Hl);
            if (bad)
                return hinge_face_error(mesh, idx, bad, err);
            for (int L = 0; L < count; L++) {
                const int k = idx[L], *q = mesh->hinges + 4 * k;
                /* hinge_batch fills the blocks (l, l2), l <= l2, of local node order; the
                 * matrix stores node pairs p < q, so a pair in the other order goes in
                 * transposed. */
                for (int l = 0; l < 4; l++) {
                    add_lane_block(h, q[l], h->diag_off[q[l]], Hl + 12 * 3 * l + 3 * l, 12, 1,
                                   1, L);
                    for (int l2 = l + 1; l2 < 4; l2++) {
                        const vd *B = Hl + 12 * 3 * l + 3 * l2;
                        if (q[l] < q[l2])
                            add_lane_block(h, q[l2], h->hinge_off[16 * k + 4 * l + l2], B, 12,
                                           1, 0, L);
                        else
                            add_lane_block(h, q[l], h->hinge_off[16 * k + 4 * l2 + l], B, 1, 12,
                                           0, L);
                    }
                }
            }
        }
    }
    if (!all_finite(h->val, h->colp[h->n]))
        for (int t = 0; t < h->colp[h->n]; t++)
            if (!isfinite(h->val[t]))
                return vm_error_set(err, VM_ERR_NUMERIC, "Hessian entry %d is not finite", t);
    for (int t = 0; t < model->n_terms; t++) {
        const vm_energy_term *term = model->terms + t;
        int miss = 0;
        if ((st = term->type->hessian(term->state, x, h, &miss, err)) != VM_OK)
            return st;
        if (miss && !missing)
            return vm_error_set(err, VM_ERR_INVALID,
                                "the Hessian of energy term %d (%s) joins %d node pairs outside "
                                "the Hessian's pattern",
                                t, term->type->name ? term->type->name : "unnamed", miss);
        if (missing)
            *missing += miss;
    }
    return VM_OK;
}

int vm_hessian_add_pair_block(vm_hessian *h, int p, int q, const double *B, int ld)
{
    if (p == q) {
        add_block(h, p, h->diag_off[p], B, ld, 1);
        return 1;
    }
    if (p < q) {
        const int off = pair_offset(h->up_ptr, h->up, p, q);
        if (off < 0)
            return 0;
        add_block(h, q, off, B, ld, 0);
        return 1;
    }
    const int off = pair_offset(h->up_ptr, h->up, q, p);
    if (off < 0)
        return 0;
    double Bt[9];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            Bt[3 * b + a] = B[ld * a + b];
    add_block(h, p, off, Bt, 3, 0);
    return 1;
}

int vm_hessian_has_pair(const vm_hessian *h, int p, int q)
{
    if (p == q)
        return 1;
    return p < q ? pair_offset(h->up_ptr, h->up, p, q) >= 0
                 : pair_offset(h->up_ptr, h->up, q, p) >= 0;
}

void *vm_hessian_matrix(vm_hessian *h) { return h ? &h->A : NULL; }

double vm_hessian_entry(const vm_hessian *h, int i, int j)
{
    if (!h || i < 0 || j < 0 || i >= h->n || j >= h->n)
        return 0.0;
    if (i > j) {
        const int t = i;
        i = j;
        j = t;
    }
    for (int p = h->colp[j]; p < h->colp[j + 1]; p++)
        if (h->rowi[p] == i)
            return h->val[p];
    return 0.0;
}

void vm_hessian_mult(const vm_hessian *h, const double *v, double *out)
{
    /* Column j holds rows i <= j, sorted, the diagonal last, so no column before j writes
     * out[j]: it is set here from the column's entries (the lower triangle's row j) and
     * later columns add to it. Summing column j's share in a register, without a branch
     * per entry, instead of through out[j] (10 % of the fork_c run is spent here, in CG):
     * 82 -> 37 us per product at 949 nodes, 661 -> 306 us at 6,895 (thread CPU, least of
     * 20 x 50). */
    const int *colp = h->colp, *rowi = h->rowi;
    const double *val = h->val;
    for (int j = 0; j < h->n; j++) {
        const double vj = v[j];
        int p1 = colp[j + 1];
        double acc = 0.0;
        if (p1 > colp[j] && rowi[p1 - 1] == j) {
            p1--;
            acc = val[p1] * vj;
        }
        for (int p = colp[j]; p < p1; p++) {
            const int i = rowi[p];
            out[i] += val[p] * vj;
            acc += val[p] * v[i];
        }
        out[j] = acc;
    }
}
