/* Newton's method on the CHOLMOD-factored Hessian, for starts that are indefinite (a flat
 * sheet that wants to buckle) and with the six rigid zero modes.
 *
 * Each step factors H + mu I (cholmod_factorize_p's beta), raising mu until CHOLMOD reports a
 * positive definite LL' factor, so the step -(H + mu I)^{-1} g is a descent direction. A
 * small floor on mu keeps the rigid modes factorable (the gradient has no component along
 * them, so they enter the step only through rounding). An Armijo backtracking line search
 * makes every accepted step lower the energy. mu is adapted like a trust-region multiplier:
 * it shrinks after a full step that the quadratic model predicted well and grows after a
 * poor one, so near a minimum the method is Newton's with a negligible shift and converges
 * quadratically.
 *
 * Factorisations dominate the cost, so before refactoring each step first tries the factor
 * it already holds (from an earlier step, or from the previous solve of a time series): a
 * triangular solve costs a few per cent of a factorisation. By default (reuse_factor = 2)
 * the held factor preconditions conjugate gradients on the current H + mu I, an inexact
 * Newton step, used only while the shift is small (near a minimum) and accepted only if it
 * needs at most one halving; otherwise the current Hessian is factored. reuse_factor = 1
 * takes the plain chord step instead, kept if it cuts the gradient by REUSE_CONTRACTION.
 * The symbolic analysis is done once per mesh and factorisation kind in the process.
 *
 * Between the solves of a time series the held factor is the stability test's (shape.c):
 * H + mu I at the converged shape, mu ~1e-10 of the modulus, which the test has just made
 * (vm_newton_hold_factor copies its values), in place of the one of Newton's own last
 * factorisation (from a step before convergence, at the shift the rotations' curvature
 * needed there, 1e-8..1e-5). Two things make a held factor from another shape usable in PCG:
 * the preconditioner is projected off the rigid motions of the shape the factor was made at
 * as well as those of x (P P_f M^{-1} P_f P, still symmetric positive semidefinite), since
 * M^{-1} multiplies those by 1 / mu; and CG's shift is kept above the rotations' curvature at
 * x, as a factorisation's is, so that P (H + mu I) P is positive definite. Over the fork_c
 * run (t = 0..100) Newton's factorisations fell from 202 to 177 and those of t >= 10 from 99
 * to 73 (docs/solver-speed.md, fourth round).
 *
 * Rigid motions. The energy is invariant under the six rigid motions, so every step is
 * projected onto the complement of the infinitesimal rigid motions at x (an orthonormal
 * basis of six vectors, recomputed per step). The gradient is orthogonal to them already
 * (zero net force and torque), so g . p and descent are unchanged. What the projection
 * removes is rounding amplified by the inverse: H + mu I has eigenvalues ~mu along the
 * rigid motions of the shape it was factored at, so a held factor used at a moved shape
 * turns the small component of g along its old rigid motions into a rigid jump of size
 * |g| |dx| / mu. In PCG the preconditioner is projected the same way (P M^{-1} P), so CG
 * works on the complement and never sees the rotations' off-equilibrium curvature.
 *
 * Contact (params.contact = barrier, veinmorph/contact.h). The energy, gradient and Hessian
 * include the barrier; its pairs join nodes the mesh pattern lacks, so when one enters the
 * gap the pattern grows (grow_pattern: a new Hessian, a new symbolic analysis, no held
 * factor) and only ever grows. Every first step length is cut by the continuous collision
 * check, so no trial point of the line search lies beyond a contact. */
#include "clock.h"
#include "serial.h"
#include "shape_internal.h"

#include <float.h>
#include <math.h>
#include <string.h>
#include <stdlib.h>

/* Armijo sufficient-decrease constant. */
#define ARMIJO_C1 1e-4
/* Largest displacement of any coordinate in one step, in units of rho0: a full Newton step
 * from a near-singular start can be huge; capping it keeps trial shapes sane. */
#define STEP_MAX_RHO0 2.0
/* Shift floor relative to the larger modulus: far below any physical stiffness of the
 * sheet, well above the rounding of the rigid zero modes. */
#define MU_FLOOR_REL 1e-10
/* First shift tried after a failed factorisation, relative to the larger modulus. */
#define MU_FIRST_REL 1e-6
/* Growth of mu after a poor step. */
#define MU_GROW 4.0
/* Shrink of mu after a full step the quadratic model predicted well: fast, because a shift
 * left above the softest bending modes' stiffness makes Newton crawl along them. */
#define MU_SHRINK 32.0
/* Growth of mu after a failed factorisation: coarse, since each try costs a factorisation. */
#define MU_FAIL_GROW 10.0
/* A step with an old factorisation is kept only if it cuts |g|_inf at least this much. */
#define REUSE_CONTRACTION 0.5
#define MAX_FACTOR_TRIES 60
/* Shift above the largest negative curvature along the rotations, by this factor (the
 * rotations are near, not exactly, eigenvectors). */
#define ROT_SHIFT_MARGIN 2.0
/* Largest shift, relative to the larger modulus: beyond it a step is a negligible gradient
 * step, and the solve is reported as stuck instead. */
#define MU_MAX_REL 1e12
/* CG iterations before giving up on the held factor as a preconditioner: past this a
 * factorisation is cheaper. On the paper's mesh one factorisation costs ~16 CG iterations
 * (7 ms against 0.45 ms with serial OpenBLAS); over the fork_c run t = 0..100, 6 gave the
 * least time of 4, 6, 10, 15, 25 (4.46 s, against 4.84 s with 10 and 5.5 s with 25). */
#define PCG_MAX_ITER 6
/* PCG steps only while the shift is small, i.e. near a minimum where H is positive
 * definite: with a large shift (negative curvature, buckling) the stale factor misleads. */

#define PCG_MU_MAX_REL 1e-2
#define MAX_BACKTRACKS 40

/* cholmod_factorize_p with CHOLMOD's own OpenMP loops, and the BLAS under it, kept serial
 * (serial.h). SuiteSparse 5's supernodal factorisation opens `parallel for num_threads(
 * CHOLMOD_OMP_NUM_THREADS = 4)` regions per supernode (copying and clearing small blocks):
 * on this mesh that is ~300 thread wake-ups per factorisation, which cost more than the work
 * (measured: 42 ms per factorisation pinned to one core against 8.7 ms serial). The loops
 * only move values, so the factor is the same either way. An OpenMP BLAS in place of the
 * reference BLAS (OpenBLAS's openmp build) would otherwise split its work for
 * omp_get_max_threads() threads and, under max-active-levels 0, wait for the missing ones
 * forever (seen with OpenBLAS 0.3.21 and two threads: over 10 minutes at 100 % of one core);
 * with one thread its results are the same under any OMP_NUM_THREADS or
 * OPENBLAS_NUM_THREADS, in a lone run and in a sweep's threads. */
static int factorize(cholmod_sparse *A, double beta[2], cholmod_factor *L, cholmod_common *cc)
{
    const vm_serial one = vm_serial_enter();
    const int ok = cholmod_factorize_p(A, beta, NULL, 0, L, cc);
    vm_serial_leave(one);
    return ok;
}

/* cholmod_solve2 into s->X from s->B with the held factor, serial like factorize. */
static int solve_held(vm_shape *s)
{
    s->rep.n_solves++;
    const vm_serial one = vm_serial_enter();
    const int ok =
        cholmod_solve2(CHOLMOD_A, s->L, s->B, NULL, &s->X, NULL, &s->Y, &s->Ew, &s->cc);
    vm_serial_leave(one);
    return ok;
}

static double modulus_scale(const vm_shape *s) { return fmax(s->p.eps, s->p.kappa); }

static vm_status cholmod_failure(vm_shape *s, const char *what, vm_error *err)
{
    return vm_error_set(err, s->cc.status == CHOLMOD_OUT_OF_MEMORY ? VM_ERR_NOMEM : VM_ERR_SOLVER,
                        "CHOLMOD %s failed (Common->status = %d)", what, s->cc.status);
}

/* Symbolic analyses shared by every workspace of the process. The analysis depends only on
 * the Hessian's pattern (the mesh) and the factorisation kind, and is the same on every call
 * (METIS reseeds), so a sweep's cases, an inverse design's starts and each time a run
 * rebuilds its workspace can copy one instead of redoing it: measured 150 ms for the paper's
 * mesh and 4.3 s for 27,519 nodes under load, 25 or more numeric factorisations' worth,
 * against 0.02-0.3 ms for the copy. The first ANALYSIS_CACHE patterns are kept, read-only,
 * for the life of the process (a few MB: no values); later ones are analysed per workspace
 * as before. Every access is inside the critical section that already serialises
 * cholmod_analyze. */
#define ANALYSIS_CACHE 8
typedef struct cached_analysis {
    int n, nnz, supernodal;
    int *colp, *rowi; /* the pattern analysed */
    cholmod_factor *L; /* symbolic factor, never modified */
} cached_analysis;
static cached_analysis analysis_cache[ANALYSIS_CACHE];
static int analysis_cached, analyses_done;

int vm_newton_analyses(void)
{
    int n;
#pragma omp critical(vm_cholmod_analyze)
    n = analyses_done;
    return n;
}

/* cholmod_analyze(A), or a copy of an earlier identical one. Call inside
 * critical(vm_cholmod_analyze). */
static cholmod_factor *shared_analysis(cholmod_sparse *A, cholmod_common *cc)
{
    const int n = (int)A->ncol, *colp = A->p, *rowi = A->i, nnz = colp[n];
    for (int k = 0; k < analysis_cached; k++) {
        const cached_analysis *c = &analysis_cache[k];
        if (c->n == n && c->nnz == nnz && c->supernodal == cc->supernodal &&
            memcmp(c->colp, colp, sizeof(int) * (size_t)(n + 1)) == 0 &&
            memcmp(c->rowi, rowi, sizeof(int) * (size_t)nnz) == 0)
            return cholmod_copy_factor(c->L, cc);
    }
    cholmod_factor *L = cholmod_analyze(A, cc);
    analyses_done++;
    if (!L || cc->status < 0 || analysis_cached == ANALYSIS_CACHE)
        return L;
    /* Keep a copy; when memory is short, just do not keep it. */
    cached_analysis c = {n, nnz, cc->supernodal, malloc(sizeof(int) * (size_t)(n + 1)),
                         malloc(sizeof(int) * (size_t)(nnz > 0 ? nnz : 1)), NULL};
    const int status = cc->status;
    if (c.colp && c.rowi)
        c.L = cholmod_copy_factor(L, cc);
    cc->status = status;
    if (!c.L) {
        free(c.colp);
        free(c.rowi);
        return L;
    }
    memcpy(c.colp, colp, sizeof(int) * (size_t)(n + 1));
    memcpy(c.rowi, rowi, sizeof(int) * (size_t)nnz);
    analysis_cache[analysis_cached++] = c;
    return L;
}

vm_status vm_newton_init(vm_shape *s, vm_error *err)
{
    vm_status st = vm_hessian_create(s->mesh, &s->H, err);
    if (st != VM_OK)
        return st;
    if (!cholmod_start(&s->cc))
        return vm_error_set(err, VM_ERR_SOLVER, "cholmod_start failed");
    s->cc_started = 1;
    /* The library never prints: CHOLMOD reports through Common->status only. */
    s->cc.print = 0;
    s->cc.error_handler = NULL;
    /* LL' in every mode: simplicial LDL' does not flag an indefinite matrix (a negative D
     * passes), and the shift loop depends on CHOLMOD_NOT_POSDEF. */
    s->cc.final_ll = 1;
    s->cc.supernodal = s->p.factor == VM_FACTOR_SIMPLICIAL    ? CHOLMOD_SIMPLICIAL
                       : s->p.factor == VM_FACTOR_SUPERNODAL ? CHOLMOD_SUPERNODAL
                                                              : CHOLMOD_AUTO;
    /* One ordering, the same on every run. NESDIS (CHOLMOD's nested dissection on METIS
     * partitions) fills L with 290k entries and 4.1e7 flops on the paper's mesh against
     * AMD's 315k and 5.1e7: the fork_c run t = 0..100 takes 3.8 s against 4.1 s (METIS
     * alone 4.0 s); its analysis is done once per Hessian pattern (shared_analysis). */
    s->cc.nmethods = 1;
    s->cc.method[0].ordering = CHOLMOD_NESDIS;
    s->cc.postorder = 1;
    /* Coarser supernodes than CHOLMOD's default amalgamation (nrelax 4, 16, 48): each
     * supernode, and each update between two, opens an OpenMP parallel region in
     * cholmod_super_numeric, which even run by one thread costs a team set-up and a futex
     * call (strace: ~1,000 futex calls per factorisation on the paper's mesh, 15 % of the
     * fork_c run in libgomp and the kernel). Merging supernodes of up to 12 columns
     * freely, up to 48 with at most 80 % zeros and up to 128 with 10 % (zrelax kept) cuts
     * them from 195 to 95 at 949 nodes (from 1,359 to 702 at 6,895) for 18 % (11 %) more
     * entries in L; measured thread CPU time per factorisation (least of 30 and of 8, the
     * flat Hessian shifted by 1e-2, loaded machine): 7.7 -> 4.8 ms at 949 nodes, 102 -> 79
     * ms at 6,895; one solve 0.25 -> 0.22 ms and 6.6 -> 5.8 ms. */
    s->cc.nrelax[0] = 12;
    s->cc.nrelax[1] = 48;
    s->cc.nrelax[2] = 128;

    cholmod_sparse *A = vm_hessian_matrix(s->H);
    /* METIS keeps its random-number state in globals, so concurrent orderings in two
     * threads would depend on timing (seen: a -j 2 sweep whose uniform_a differed from
     * the same scene run alone by 1e-15 at t = 0, 1e-2 by t = 500). One at a time; METIS
     * reseeds on every call, so each ordering is then the same as in a lone run. */
#pragma omp critical(vm_cholmod_analyze)
    s->L = shared_analysis(A, &s->cc);
    if (!s->L || s->cc.status < 0)
        return cholmod_failure(s, "analyze", err);
    s->have_factor = 0;
    s->rigid = malloc(sizeof(double) * 6 * (size_t)s->n);
    s->rigid_f = malloc(sizeof(double) * 6 * (size_t)s->n);
    s->n_rigid_f = 0;
    if (!s->rigid || !s->rigid_f)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for the rigid-motion basis");
    s->rigid_ok = 0;
    s->B = cholmod_allocate_dense((size_t)s->n, 1, (size_t)s->n, CHOLMOD_REAL, &s->cc);
    if (!s->B || s->cc.status < 0)
        return cholmod_failure(s, "allocate_dense", err);
    return VM_OK;
}

void vm_newton_free(vm_shape *s)
{
    if (s->cc_started) {
        cholmod_free_factor(&s->L, &s->cc);
        cholmod_free_dense(&s->B, &s->cc);
        cholmod_free_dense(&s->X, &s->cc);
        cholmod_free_dense(&s->Y, &s->cc);
        cholmod_free_dense(&s->Ew, &s->cc);
        cholmod_finish(&s->cc);
        s->cc_started = 0;
    }
    vm_hessian_destroy(s->H);
    s->H = NULL;
    free(s->rigid);
    s->rigid = NULL;
    free(s->rigid_f);
    s->rigid_f = NULL;
    free(s->hf);
    s->hf = NULL;
    s->have_hf = 0;
}

void vm_newton_begin(vm_shape *s)
{
    s->rigid_ok = 0; /* the positions may have been set or extrapolated */
    s->mu_floor = MU_FLOOR_REL * modulus_scale(s);
    /* Successive solves of a time series start alike (new rest lengths, the old shape), so
     * start a little below the shift the last solve's first factorisation needed. */
    s->mu = fmax(s->mu_floor, s->mu_first / MU_GROW);
    s->first_factor = 1;
}

/* Orthonormal basis of the six infinitesimal rigid motions at s->x (translations, and
 * rotations about the centroid), by modified Gram-Schmidt; a motion that is dependent on
 * the others (a straight chain has no rotation about its axis) is dropped. */
static void rigid_basis(vm_shape *s)
{
    const int n = s->n, N = n / 3;
    double c[3] = {0, 0, 0};
    for (int v = 0; v < N; v++)
        for (int a = 0; a < 3; a++)
            c[a] += s->x[3 * v + a];
    for (int a = 0; a < 3; a++)
        c[a] /= N;
    int m = 0;
    for (int k = 0; k < 6; k++) {
        double *q = s->rigid + (size_t)m * n;
        for (int v = 0; v < N; v++) {
            const double r[3] = {s->x[3 * v] - c[0], s->x[3 * v + 1] - c[1],
                                 s->x[3 * v + 2] - c[2]};
            for (int a = 0; a < 3; a++)
                q[3 * v + a] = k < 3 ? (double)(a == k)
                                     /* e_{k-3} x r */
                                     : (a == (k - 2) % 3   ? -r[(k - 1) % 3]
                                        : a == (k - 1) % 3 ? r[(k - 2) % 3]
                                                           : 0.0);
        }
        double n0 = 0;
        for (int i = 0; i < n; i++)
            n0 += q[i] * q[i];
        for (int j = 0; j < m; j++) {
            const double *qj = s->rigid + (size_t)j * n;
            double d = 0;
            for (int i = 0; i < n; i++)
                d += qj[i] * q[i];
            for (int i = 0; i < n; i++)
                q[i] -= d * qj[i];
        }
        double nq = 0;
        for (int i = 0; i < n; i++)
            nq += q[i] * q[i];
        if (!(nq > 1e-20 * n0))
            continue;
        const double inv = 1.0 / sqrt(nq);
        for (int i = 0; i < n; i++)
            q[i] *= inv;
        m++;
    }
    s->n_rigid = m;
    s->rigid_ok = 1;
}

/* v -= its components along the m orthonormal vectors of Q. */
static void project_out(const double *Q, int m, int n, double *v)
{
    for (int j = 0; j < m; j++) {
        const double *q = Q + (size_t)j * n;
        double d = 0;
        for (int i = 0; i < n; i++)
            d += q[i] * v[i];
        for (int i = 0; i < n; i++)
            v[i] -= d * q[i];
    }
}

/* v -= its components along the rigid motions at x. */
static void project_rigid(vm_shape *s, double *v)
{
    if (!s->rigid_ok)
        rigid_basis(s);
    project_out(s->rigid, s->n_rigid, s->n, v);
}

/* The held factor was made at the current x: its rigid basis is the current one. */
static void factor_made_here(vm_shape *s)
{
    if (!s->rigid_ok)
        rigid_basis(s);
    memcpy(s->rigid_f, s->rigid, sizeof(double) * (size_t)s->n_rigid * (size_t)s->n);
    s->n_rigid_f = s->n_rigid;
}

/* Energy and gradient at the trial point; 0 when the energy is not defined there (a
 * collapsed edge or face), which the line search treats as "too far". */
static int eval_trial(vm_shape *s, vm_energy_parts *et)
{
    return vm_shape_energy(s, s->xt, et, s->gt, &s->active_t, NULL) == VM_OK;
}

/* The first step length along p: at most STEP_MAX_RHO0 rho0 in any coordinate and, with
 * contact, no farther than the collision check allows (0 when it fails). */
static double first_step(vm_shape *s, const double *p)
{
    double alpha = fmin(1.0, STEP_MAX_RHO0 * s->p.rho0 / vm_inf_norm(p, s->n));
    if (!s->contact)
        return alpha;
    for (int i = 0; i < s->n; i++)
        s->pd[i] = alpha * p[i];
    double tau = 0.0;
    if (vm_contact_step(s->contact, s->x, s->pd, &tau, NULL) != VM_OK)
        return 0.0;
    if (tau < 1.0)
        s->rep.n_step_cut++;
    return alpha * tau;
}

/* Merges the sorted node-pair lists a (na pairs) and b (nb) into u, without repeats;
 * returns the number of pairs in u. */
static int merge_pairs(const int *a, int na, const int *b, int nb, int *u)
{
    int i = 0, j = 0, m = 0;
    while (i < na || j < nb) {
        const int *p = i < na ? a + 2 * i : NULL, *q = j < nb ? b + 2 * j : NULL;
        const int c = !p ? 1 : !q ? -1 : p[0] != q[0] ? (p[0] < q[0] ? -1 : 1)
                                                      : (p[1] > q[1]) - (p[1] < q[1]);
        const int *t = c <= 0 ? p : q;
        u[2 * m] = t[0];
        u[2 * m + 1] = t[1];
        m++;
        i += c <= 0;
        j += c >= 0;
    }
    return m;
}

/* The Hessian pattern grows to hold the node pairs the energy's optional terms name near x
 * (their pattern_pairs, the contact term's within two gaps), united with the pairs it
 * holds: a new vm_hessian, a new symbolic analysis (not shared: it belongs to this shape)
 * and no held factor. */
static vm_status grow_pattern(vm_shape *s, vm_error *err)
{
    vm_status st = VM_OK;
    int *u = NULL, m = s->n_extra;
    const int *have = s->extra;
    for (int t = 0; t < s->model.n_terms; t++) {
        const vm_energy_term *term = s->model.terms + t;
        if (!term->type->pattern_pairs)
            continue;
        const int *np = NULL;
        int n = 0;
        if ((st = term->type->pattern_pairs(term->state, s->x, &np, &n, err)) != VM_OK) {
            free(u);
            return st;
        }
        int *v = malloc(sizeof(int) * 2 * (size_t)(m + n + 1));
        if (!v) {
            free(u);
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory growing the Hessian pattern");
        }
        m = merge_pairs(have, m, np, n, v);
        free(u);
        have = u = v;
    }
    if (!u)
        return vm_error_set(err, VM_ERR_INTERNAL,
                            "the Hessian pattern must grow, but no energy term names its pairs");
    vm_hessian *H = NULL;
    if ((st = vm_hessian_create_extra(s->mesh, u, m, &H, err)) != VM_OK) {
        free(u);
        return st;
    }
    cholmod_factor *L = NULL;
#pragma omp critical(vm_cholmod_analyze)
    {
        L = cholmod_analyze(vm_hessian_matrix(H), &s->cc);
        analyses_done++;
    }
    if (!L || s->cc.status < 0) {
        free(u);
        vm_hessian_destroy(H);
        cholmod_free_factor(&L, &s->cc);
        return cholmod_failure(s, "analyze (contact pattern)", err);
    }
    cholmod_free_factor(&s->L, &s->cc);
    s->L = L;
    vm_hessian_destroy(s->H);
    s->H = H;
    free(s->extra);
    s->extra = u;
    s->n_extra = m;
    s->have_factor = 0;
    s->have_hf = 0;
    s->rep.n_analyses++;
    return VM_OK;
}

/* The Hessian of s->model at x into s->H: the sheet's and its terms' (growing the pattern
 * when a term, the contact barrier, joins node pairs outside it). */
static vm_status hessian_at_x(vm_shape *s, vm_error *err)
{
    s->rep.n_hessians++;
    int missing = 0;
    vm_status st = vm_energy_model_hessian(&s->model, s->x, s->H, &missing, err);
    if (st != VM_OK || !missing)
        return st;
    if ((st = grow_pattern(s, err)) != VM_OK ||
        (st = vm_energy_model_hessian(&s->model, s->x, s->H, &missing, err)) != VM_OK)
        return st;
    if (missing)
        return vm_error_set(err, VM_ERR_INTERNAL,
                            "the grown Hessian pattern still lacks %d node pairs of the energy's "
                            "terms",
                            missing);
    return VM_OK;
}

/* Solves (factored matrix) p = -g into s->X; returns g . p, or NAN on a CHOLMOD failure. */
static double solve_step(vm_shape *s, vm_error *err, vm_status *st)
{
    double *b = s->B->x;
    for (int i = 0; i < s->n; i++)
        b[i] = -s->g[i];
    if (!solve_held(s) ||
        s->cc.status < 0) {
        *st = cholmod_failure(s, "solve", err);
        return NAN;
    }
    project_rigid(s, s->X->x);
    const double *p = s->X->x;
    double gp = 0;
    for (int i = 0; i < s->n; i++)
        gp += s->g[i] * p[i];
    *st = VM_OK;
    return gp;
}

/* Tries x + alpha p, halving alpha up to max_halvings times. On acceptance (Armijo, or no
 * change to rounding with a smaller gradient) leaves the trial in xt/gt and returns 1. */
static int line_search(vm_shape *s, const double *p, double gp, int max_halvings,
                       double *alpha_io, vm_energy_parts *et, double *gt_inf)
{
    const double E0 = s->e.total;
    double alpha = *alpha_io;
    for (int ls = 0; ls <= max_halvings; ls++, alpha *= 0.5) {
        for (int i = 0; i < s->n; i++)
            s->xt[i] = s->x[i] + alpha * p[i];
        if (!eval_trial(s, et))
            continue;
        *gt_inf = vm_inf_norm(s->gt, s->n);
        const int armijo = et->total <= E0 + ARMIJO_C1 * alpha * gp;
        /* Near the minimum the predicted decrease drops below the rounding of E (a sum of
         * positive terms): then accept a step that leaves E unchanged to rounding and
         * lowers the gradient. */
        const int level =
            fabs(et->total - E0) <= 64 * DBL_EPSILON * fabs(E0) && *gt_inf < 0.5 * s->ginf;
        if (armijo || level) {
            *alpha_io = alpha;
            return 1;
        }
    }
    return 0;
}

static void commit(vm_shape *s, const vm_energy_parts *et, double gt_inf)
{
    s->rigid_ok = 0;
    double *t = s->x;
    s->x = s->xt;
    s->xt = t;
    t = s->g;
    s->g = s->gt;
    s->gt = t;
    s->e = *et;
    s->ginf = gt_inf;
    s->rep.contact_pairs = s->active_t;
    s->rep.iterations++;
}

/* Sets the shift for the next step like a trust-region multiplier, from how well the
 * unshifted quadratic model predicted the decrease of the accepted step alpha p: shrink
 * after a full, well-predicted step (unless this shift was just found by a failed
 * factorisation: in a region of negative curvature a smaller one would fail again, at the
 * cost of a factorisation), grow after a poor or heavily backtracked one. Needs H at x. */
static void adapt_shift(vm_shape *s, const double *p, double gp, double alpha, double alpha0,
                        double mu, double E_new, int failed)
{
    vm_hessian_mult(s->H, p, s->hp);
    double pHp = 0;
    for (int i = 0; i < s->n; i++)
        pHp += p[i] * s->hp[i];
    const double pred = -(alpha * gp + 0.5 * alpha * alpha * pHp);
    s->rep.max_shift = fmax(s->rep.max_shift, mu);
    /* Below the rounding of E the ratio is noise: leave mu alone (else rounding alone can
     * drive mu up without bound). */
    if (!(fabs(pred) > 64 * DBL_EPSILON * fabs(s->e.total))) {
        s->mu = mu;
        return;
    }
    const double ratio = (s->e.total - E_new) / pred;
    if (alpha == alpha0 && ratio > 0.75)
        s->mu = failed ? mu : fmax(mu / MU_SHRINK, s->mu_floor);
    else if (alpha < 0.25 * alpha0 || ratio < 0.25)
        s->mu = fmin(MU_GROW * mu, MU_MAX_REL * modulus_scale(s));
    else
        s->mu = mu;
}

/* z = P P_f M^{-1} P_f r with the held factor M = L L' and P, P_f the projections off the
 * rigid motions at x and at the shape M was made at. M's eigenvalues along its own rigid
 * motions are its shift (down to 1e-10 of the modulus): without P_f, the part of r along
 * them that P (at a moved x) leaves, of order |r| |dx| / size, comes back multiplied by
 * 1 / mu and swamps the step. Symmetric positive semidefinite, so CG's theory holds. */
static vm_status precondition(vm_shape *s, const double *r, double *z, vm_error *err)
{
    memcpy(s->B->x, r, sizeof(double) * (size_t)s->n);
    project_out(s->rigid_f, s->n_rigid_f, s->n, s->B->x);
    if (!solve_held(s) ||
        s->cc.status < 0)
        return cholmod_failure(s, "solve", err);
    memcpy(z, s->X->x, sizeof(double) * (size_t)s->n);
    project_out(s->rigid_f, s->n_rigid_f, s->n, z);
    project_rigid(s, z);
    return VM_OK;
}

/* Inexact Newton direction: conjugate gradients on (H + mu I) p = -g, preconditioned by the
 * factor held from an earlier Hessian, to the forcing tolerance
 * |r| <= min(0.1, sqrt|g|) |g| (superlinear convergence). Returns 1 with the direction in
 * s->step, 0 when CG meets negative curvature or needs more than PCG_MAX_ITER iterations
 * (then the caller factors the current Hessian). */
static int pcg_direction(vm_shape *s, double mu, int *iters, vm_status *st, vm_error *err)
{
    const int n = s->n;
    double *p = s->step, *r = s->pr, *z = s->pz, *d = s->pd, *q = s->hp;
    double gg = 0;
    for (int i = 0; i < n; i++) {
        p[i] = 0;
        r[i] = -s->g[i];
    }
    project_rigid(s, r);
    for (int i = 0; i < n; i++)
        gg += r[i] * r[i];
    const double gnorm = sqrt(gg), tol = fmin(0.1, sqrt(gnorm)) * gnorm;
    *st = precondition(s, r, z, err);
    if (*st != VM_OK)
        return 0;
    double rz = 0;
    for (int i = 0; i < n; i++) {
        d[i] = z[i];
        rz += r[i] * z[i];
    }
    for (int k = 0; k < PCG_MAX_ITER; k++) {
        vm_hessian_mult(s->H, d, q);
        for (int i = 0; i < n; i++)
            q[i] += mu * d[i];
        project_rigid(s, q);
        double dq = 0;
        for (int i = 0; i < n; i++)
            dq += d[i] * q[i];
        if (!(dq > 0))
            return 0;
        const double a = rz / dq;
        double rr = 0;
        for (int i = 0; i < n; i++) {
            p[i] += a * d[i];
            r[i] -= a * q[i];
            rr += r[i] * r[i];
        }
        *iters = k + 1;
        if (sqrt(rr) <= tol)
            return 1;
        *st = precondition(s, r, z, err);
        if (*st != VM_OK)
            return 0;
        double rz1 = 0;
        for (int i = 0; i < n; i++)
            rz1 += r[i] * z[i];
        const double beta = rz1 / rz;
        rz = rz1;
        for (int i = 0; i < n; i++)
            d[i] = z[i] + beta * d[i];
    }
    return 0;
}

/* Shifts up to this (relative to the larger modulus) are kept for the stability shortcut:
 * above the stability test's -1e-9 no bound could pass. */
#define HF_MU_MAX_REL 1e-9

/* After a positive definite factorisation of A + mu I: keep A's values for the stability
 * shortcut when mu is small enough to prove anything, else forget the older ones (a copy
 * of nnz values, well under 1 % of a factorisation; without memory, no shortcut). */
static void keep_factored(vm_shape *s, const cholmod_sparse *A, double mu)
{
    const int nnz = ((const int *)A->p)[A->ncol];
    s->have_hf = 0;
    if (!(mu <= HF_MU_MAX_REL * modulus_scale(s)))
        return;
    if (!s->hf || s->hf_nnz != nnz) {
        free(s->hf);
        s->hf_nnz = 0;
        if (!(s->hf = malloc(sizeof(double) * (size_t)nnz)))
            return;
        s->hf_nnz = nnz;
    }
    memcpy(s->hf, A->x, sizeof(double) * (size_t)nnz);
    s->mu_hf = mu;
    s->have_hf = 1;
}

vm_status vm_newton_hessian(vm_shape *s, vm_error *err) { return hessian_at_x(s, err); }

vm_status vm_newton_known_stable(vm_shape *s, double bound, int *known, vm_error *err)
{
    *known = 0;
    if (!s->H || !s->have_hf || !(s->mu_hf < bound))
        return VM_OK;
    vm_status st = hessian_at_x(s, err);
    if (st != VM_OK)
        return st;
    const cholmod_sparse *A = vm_hessian_matrix(s->H);
    const int n = s->n, *colp = A->p, *rowi = A->i;
    if (!s->have_hf || colp[n] != s->hf_nnz) /* the contact pattern grew */
        return VM_OK;
    /* Largest absolute row sum of H - H_f (upper triangle stored): a bound on its 2-norm. */
    const double *val = A->x;
    double *row = s->hp; /* Newton scratch, free between solves */
    for (int i = 0; i < n; i++)
        row[i] = 0.0;
    for (int j = 0; j < n; j++)
        for (int k = colp[j]; k < colp[j + 1]; k++) {
            const double d = fabs(val[k] - s->hf[k]);
            row[rowi[k]] += d;
            if (rowi[k] != j)
                row[j] += d;
        }
    *known = s->mu_hf + vm_inf_norm(row, n) <= bound;
    return VM_OK;
}

/* Same symbolic analysis: the one thing cholmod_factorize_p into a held factor needs. */
static int same_structure(const cholmod_factor *a, const cholmod_factor *b)
{
    if (a->n != b->n || a->is_super != b->is_super || !a->Perm || !b->Perm ||
        memcmp(a->Perm, b->Perm, sizeof(int) * a->n) != 0)
        return 0;
    if (a->is_super)
        return a->super && b->super && a->pi && b->pi && a->px && b->px && a->s && b->s &&
               a->nsuper == b->nsuper && a->ssize == b->ssize && a->xsize == b->xsize &&
               memcmp(a->super, b->super, sizeof(int) * (a->nsuper + 1)) == 0 &&
               memcmp(a->pi, b->pi, sizeof(int) * (a->nsuper + 1)) == 0 &&
               memcmp(a->px, b->px, sizeof(int) * (a->nsuper + 1)) == 0 &&
               memcmp(a->s, b->s, sizeof(int) * a->ssize) == 0;
    return a->ColCount && b->ColCount &&
           memcmp(a->ColCount, b->ColCount, sizeof(int) * a->n) == 0;
}

vm_status vm_newton_hold_factor(vm_shape *s, const cholmod_factor *F, vm_error *err)
{
    /* Only PCG (reuse 2) projects off the factor's own rigid motions; the chord step would
     * amplify them by 1 / mu = 1e10. */
    if (s->p.reuse_factor != 2 || !F || !s->L || !F->is_ll || F->xtype != CHOLMOD_REAL ||
        F->minor < F->n || !same_structure(F, s->L))
        return VM_OK;
    cholmod_factor *L = s->L;
    if (F->is_super && L->is_super && L->is_ll && L->xtype == CHOLMOD_REAL && L->x &&
        L->xsize == F->xsize) {
        /* A numeric supernodal factor of the same analysis: only the values differ (a
         * tenth of the time of cholmod_copy_factor, which rebuilds every array). */
        memcpy(L->x, F->x, sizeof(double) * F->xsize);
        L->minor = F->minor;
    } else {
        cholmod_factor *C = cholmod_copy_factor((cholmod_factor *)F, &s->cc);
        if (!C || s->cc.status < 0) {
            cholmod_free_factor(&C, &s->cc);
            return cholmod_failure(s, "copy_factor", err);
        }
        cholmod_free_factor(&s->L, &s->cc);
        s->L = C;
    }
    s->have_factor = 1;
    factor_made_here(s);
    return VM_OK;
}

/* ROT_SHIFT_MARGIN times the largest negative curvature along the rotation basis at x, the
 * rotations' off-equilibrium curvature -g . A^2 x (see the header). Needs H at x. */
static double rotation_shift(vm_shape *s)
{
    const int n = s->n;
    if (!s->rigid_ok)
        rigid_basis(s);
    double curv = 0;
    for (int k = 3; k < s->n_rigid; k++) {
        const double *q = s->rigid + (size_t)k * n;
        vm_hessian_mult(s->H, q, s->hp);
        double qHq = 0;
        for (int i = 0; i < n; i++)
            qHq += q[i] * s->hp[i];
        curv = fmax(curv, -qHq);
    }
    return ROT_SHIFT_MARGIN * curv;
}

vm_status vm_newton_iterate(vm_shape *s, vm_error *err)
{
    vm_status st;
    const int n = s->n;
    vm_energy_parts et;
    double gt_inf;

    /* A step with the factorisation we already have (from an earlier iterate or the
     * previous time's solve): a triangular solve costs a few per cent of a factorisation.
     * Chord (reuse 1): kept only if it is a full step that cuts the gradient by
     * REUSE_CONTRACTION. PCG (reuse 2): an inexact Newton step on the current Hessian. */
    int hessian_ready = 0;
    double rot_mu = -1; /* ROT_SHIFT_MARGIN times the rotations' curvature, once known */
    if (s->p.reuse_factor == 1 && s->have_factor) {
        const double gp = solve_step(s, err, &st);
        if (st != VM_OK)
            return st;
        if (gp < 0) {
            double alpha = first_step(s, s->X->x);
            if (alpha > 0 && line_search(s, s->X->x, gp, 0, &alpha, &et, &gt_inf) &&
                gt_inf <= REUSE_CONTRACTION * s->ginf) {
                commit(s, &et, gt_inf);
                s->rep.n_reused++;
                return VM_OK;
            }
        }
    } else if (s->p.reuse_factor == 2 && s->have_factor &&
               s->mu <= PCG_MU_MAX_REL * modulus_scale(s)) {
        st = hessian_at_x(s, err);
        if (st != VM_OK)
            return st;
        hessian_ready = 1;
        int iters = 0;
        /* The shift of the system CG solves is kept above the rotations' curvature as the
         * factorisation's is (below): under it P (H + mu I) P is indefinite along the
         * near-rotations, and CG's residual grows instead of falling. */
        rot_mu = rotation_shift(s);
        const double mu_cg = fmax(s->mu, rot_mu);
        /* A grown contact pattern leaves no held factor. */
        const int ok = s->have_factor ? pcg_direction(s, mu_cg, &iters, &st, err) : 0;
        if (st != VM_OK)
            return st;
        s->rep.cg_iterations += iters;
        if (ok) {
            double gp = 0;
            for (int i = 0; i < n; i++)
                gp += s->g[i] * s->step[i];
            if (gp < 0) {
                const double alpha0 = first_step(s, s->step);
                double alpha = alpha0;
                /* At most one halving: a step that needs more is far from Newton's regime,
                 * where the stale factor is a poor guide; factor the current H instead. */
                if (alpha0 > 0 && line_search(s, s->step, gp, 1, &alpha, &et, &gt_inf)) {
                    adapt_shift(s, s->step, gp, alpha, alpha0, mu_cg, et.total, 0);
                    commit(s, &et, gt_inf);
                    s->rep.n_reused++;
                    return VM_OK;
                }
            }
        }
    }

    if (!hessian_ready) {
        st = hessian_at_x(s, err);
        if (st != VM_OK)
            return st;
    }
    cholmod_sparse *A = vm_hessian_matrix(s->H);
    const double scale = modulus_scale(s);
    double min_diag = HUGE_VAL;
    {
        const int *colp = A->p;
        const double *val = A->x;
        /* The diagonal entry closes each column (rows are sorted, upper triangle). */
        for (int j = 0; j < n; j++)
            min_diag = fmin(min_diag, val[colp[j + 1] - 1]);
    }
    double mu = s->mu;
    /* Near a minimum the one reason a small shift fails is the rotations' off-equilibrium
     * curvature -g . A^2 x (see the header): start above it, as measured along the rotation
     * basis, instead of paying a failed factorisation (measured: one per output time). */
    if (mu <= PCG_MU_MAX_REL * scale)
        mu = fmax(mu, rot_mu >= 0 ? rot_mu : rotation_shift(s));
    int failed = 0; /* a factorisation failed in this step: mu is near -lambda_min */
    for (int attempt = 0; attempt < MAX_FACTOR_TRIES && mu <= MU_MAX_REL * scale; attempt++) {
        double beta[2] = {mu, 0.0};
        const double t0 = vm_clock_seconds();
        const int ok = factorize(A, beta, s->L, &s->cc);
        s->rep.factor_seconds += vm_clock_seconds() - t0;
        s->rep.n_factorizations++;
        if (!ok || s->cc.status < 0) {
            s->have_factor = 0;
            return cholmod_failure(s, "factorize", err);
        }
        if (s->cc.status == CHOLMOD_NOT_POSDEF) {
            /* Negative curvature (buckling) or the bare rigid modes: shift further. The
             * first jump goes past a negative diagonal (Nocedal & Wright, Alg. 3.3). */
            s->have_factor = 0;
            failed = 1;
            mu = mu < MU_FIRST_REL * scale
                     ? fmax(MU_FIRST_REL * scale, -min_diag + MU_FIRST_REL * scale)
                     : MU_FAIL_GROW * mu;
            continue;
        }
        s->have_factor = 1;
        factor_made_here(s);
        keep_factored(s, A, mu);
        if (s->first_factor) {
            s->mu_first = mu;
            s->first_factor = 0;
        }
        const double gp = solve_step(s, err, &st);
        if (st != VM_OK)
            return st;
        if (!(gp < 0)) {
            /* Rounding can spoil descent when H + mu I is nearly singular. */
            mu = fmax(MU_GROW * mu, MU_FIRST_REL * scale);
            continue;
        }
        const double *p = s->X->x;
        const double alpha0 = first_step(s, p);
        double alpha = alpha0;
        if (alpha0 > 0 && line_search(s, p, gp, MAX_BACKTRACKS, &alpha, &et, &gt_inf)) {
            adapt_shift(s, p, gp, alpha, alpha0, mu, et.total, failed);
            commit(s, &et, gt_inf);
            return VM_OK;
        }
        /* No decrease along this direction: make the step more like steepest descent. */
        mu = fmax(10.0 * mu, MU_FIRST_REL * scale);
    }
    s->rep.iterations++;
    return vm_error_set(err, VM_WARN_STOPPED,
                        "no step lowers the energy (last shift mu = %.3g after %d "
                        "factorisations); the energy is at its rounding floor or the state is "
                        "degenerate",
                        mu, MAX_FACTOR_TRIES);
}

int vm_newton_factorize(cholmod_sparse *A, double beta[2], cholmod_factor *L,
                        cholmod_common *cc)
{
    return factorize(A, beta, L, cc);
}

static int newton_spent(const vm_shape *s) { return s->rep.iterations; }
static int newton_budget(const vm_shape *s) { return s->p.max_iter; }

const vm_minimizer_type vm_minimizer_newton = {
    .name = "newton",
    .budget_unit = "iterations",
    .spent = newton_spent,
    .budget = newton_budget,
    .bounded_steps = 1,
    .pre_phase = 1,
    .init = vm_newton_init,
    .free = vm_newton_free,
    .begin = vm_newton_begin,
    .iterate = vm_newton_iterate,
    .known_stable = vm_newton_known_stable,
    .hold_factor = vm_newton_hold_factor,
};
