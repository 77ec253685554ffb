/* The monotonic clock behind every wall time the library and its benchmarks report. */
#include "model/clock.h"

#include <time.h>

double vm_clock_seconds(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

double vm_clock_thread_cpu(void)
{
    struct timespec t;
    if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t) != 0)
        return 0.0;
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

double vm_cpu_seconds(void)
{
    struct timespec t;
    if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t) != 0)
        return 0.0; /* no CPU clock: a CPU budget then never ends a search */
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
