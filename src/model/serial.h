/* One thread for CHOLMOD and the BLAS under it, for the length of one call (internal).
 *
 * Both OpenMP limits changed here are ICVs of the calling thread's data environment, so
 * other threads (a sweep's other cases) are untouched, and both are restored after:
 * - max-active-levels 0 keeps CHOLMOD's own `parallel for num_threads(4)` loops serial (the
 *   clause overrides OMP_NUM_THREADS; see newton.c's factorize for what they cost);
 * - nthreads-var 1 keeps an OpenMP BLAS serial: OpenBLAS's openmp build reads
 *   omp_get_max_threads() on every call and splits its work for that many threads; under
 *   max-active-levels 0 only one of them would run and it would wait for the others
 *   forever, and with several threads running its sums would be split differently. */
#ifndef VM_MODEL_SERIAL_H
#define VM_MODEL_SERIAL_H

#include <omp.h>

typedef struct vm_serial {
    int levels, threads;
} vm_serial;

static inline vm_serial vm_serial_enter(void)
{
    const vm_serial s = {omp_get_max_active_levels(), omp_get_max_threads()};
    omp_set_max_active_levels(0);
    omp_set_num_threads(1);
    return s;
}

static inline void vm_serial_leave(vm_serial s)
{
    omp_set_num_threads(s.threads);
    omp_set_max_active_levels(s.levels);
}

#endif
