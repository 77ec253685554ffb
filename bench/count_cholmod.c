/* An LD_PRELOAD counter of CHOLMOD's numeric factorisations and solves, for counting the
 * work of any veinmorph binary (an old one included) without changing it:
 *
 *   COUNT_OUT=counts.txt LD_PRELOAD=build/bench/libcount_cholmod.so veinmorph sweep ...
 *
 * appends "cholmod_factorize_p N cholmod_solve2 M" to COUNT_OUT (stderr without it) when
 * the process ends. Every call of the two functions from the binary goes through its PLT,
 * so Newton's, the stability tests', the adjoint's and the flow's calls are all counted;
 * the counters are atomic, so a sweep's threads count correctly. The cost is one atomic
 * increment per call. docs/solver-speed.md (fourth round) used it for the paper sweep. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef int (*factorize_fn)(void *, double *, int *, size_t, void *, void *);
typedef int (*solve_fn)(int, void *, void *, void *, void **, void **, void **, void **,
                        void *);

static atomic_long n_factorize, n_solve;

/* The next definition of name (CHOLMOD's), as a function pointer: dlsym returns an object
 * pointer, which ISO C does not convert. */
static void next_symbol(const char *name, void *fn, size_t size)
{
    void *p = dlsym(RTLD_NEXT, name);
    memcpy(fn, &p, size);
}

int cholmod_factorize_p(void *A, double *beta, int *fset, size_t fsize, void *L, void *cc);
int cholmod_solve2(int sys, void *L, void *B, void *Bset, void **X, void **Xset, void **Y,
                   void **E, void *cc);

int cholmod_factorize_p(void *A, double *beta, int *fset, size_t fsize, void *L, void *cc)
{
    factorize_fn real;
    next_symbol("cholmod_factorize_p", &real, sizeof real);
    atomic_fetch_add(&n_factorize, 1);
    return real ? real(A, beta, fset, fsize, L, cc) : 0;
}

int cholmod_solve2(int sys, void *L, void *B, void *Bset, void **X, void **Xset, void **Y,
                   void **E, void *cc)
{
    solve_fn real;
    next_symbol("cholmod_solve2", &real, sizeof real);
    atomic_fetch_add(&n_solve, 1);
    return real ? real(sys, L, B, Bset, X, Xset, Y, E, cc) : 0;
}

__attribute__((destructor)) static void report(void)
{
    const char *path = getenv("COUNT_OUT");
    FILE *f = path ? fopen(path, "a") : NULL;
    fprintf(f ? f : stderr, "cholmod_factorize_p %ld cholmod_solve2 %ld\n",
            (long)atomic_load(&n_factorize), (long)atomic_load(&n_solve));
    if (f)
        fclose(f);
}
