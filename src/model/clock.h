/* Wall-clock seconds for the timings every stage reports (internal). */
#ifndef VM_MODEL_CLOCK_H
#define VM_MODEL_CLOCK_H

/* Seconds on the monotonic clock since an arbitrary origin: for differences only. */
double vm_clock_seconds(void);

/* CPU seconds of the calling thread (CLOCK_THREAD_CPUTIME_ID): for differences only, and
 * not changed by other jobs sharing the cores. */
double vm_clock_thread_cpu(void);

/* CPU seconds of the whole process (all threads) since an arbitrary origin: for differences
 * only, and for CPU budgets that a shared machine's load does not change. */
double vm_cpu_seconds(void);

#endif
