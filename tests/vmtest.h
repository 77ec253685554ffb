/* A minimal assertion kit for the test programs: each CHECK that fails prints where and why
 * and marks the program failed; vm_test_summary prints 'N passed, N failed'. */
#ifndef VM_TEST_H
#define VM_TEST_H

#include <math.h>
#include <stdio.h>

static int vm_test_passed, vm_test_failed;

#define CHECK(cond, ...)                                                           \
    do {                                                                           \
        if (cond) {                                                                \
            vm_test_passed++;                                                      \
        } else {                                                                   \
            vm_test_failed++;                                                      \
            fprintf(stderr, "%s:%d: check failed: %s: ", __FILE__, __LINE__, #cond); \
            fprintf(stderr, __VA_ARGS__);                                          \
            fputc('\n', stderr);                                                   \
        }                                                                          \
    } while (0)

/* |a - b| <= tol, with both values in the message. */
#define CHECK_NEAR(a, b, tol)                                                          \
    do {                                                                               \
        const double vm_a_ = (a), vm_b_ = (b), vm_t_ = (tol);                          \
        CHECK(fabs(vm_a_ - vm_b_) <= vm_t_, "%s = %.17g, %s = %.17g, |diff| = %.3g > %.3g", \
              #a, vm_a_, #b, vm_b_, fabs(vm_a_ - vm_b_), vm_t_);                       \
    } while (0)

/* A scratch folder for files a test writes (the test fills it, e.g. with mkdtemp), a path
 * inside it (rotating buffers: up to 4 live at once), and a text file written there. */
static char vm_test_dir[256];

static inline const char *vm_test_path(const char *name)
{
    static char buf[4][512];
    static int next;
    char *p = buf[next++ % 4];
    snprintf(p, 512, "%s/%s", vm_test_dir, name);
    return p;
}

static inline void vm_test_write(const char *name, const char *text)
{
    FILE *f = fopen(vm_test_path(name), "w");
    if (f) {
        fputs(text, f);
        fclose(f);
    }
}

static int vm_test_summary(const char *name)
{
    printf("%s: %d passed, %d failed\n", name, vm_test_passed, vm_test_failed);
    return vm_test_failed ? 1 : 0;
}

#endif
