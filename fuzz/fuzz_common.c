/* Scratch files and checks shared by the fuzz targets (see fuzz_common.h). Harness code,
 * not library code: it may abort, which is how a fuzzer learns of a finding. */
#include "fuzz_common.h"

#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <hdf5.h>

static char scratch[256];
static char written[8][64];

static void cleanup(void)
{
    char p[1024];
    for (int s = 0; s < 8; s++)
        if (written[s][0]) {
            snprintf(p, sizeof p, "%s/%s", scratch, written[s]);
            unlink(p);
        }
    if (scratch[0])
        rmdir(scratch);
}

const char *vm_fuzz_dir(void)
{
    if (!scratch[0]) {
        /* Thousands of small files a second: a RAM file system when there is one (writing to a
         * disk-backed /tmp made the fuzzer ten times slower). */
        const char *tmp = getenv("TMPDIR");
        if (!tmp || !*tmp)
            tmp = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
        snprintf(scratch, sizeof scratch, "%s/vm-fuzz-XXXXXX", tmp);
        if (!mkdtemp(scratch))
            vm_fuzz_fail("cannot make a scratch folder under %s", tmp);
        atexit(cleanup);
        /* HDF5 prints its error stack by default; the library reports through vm_error. */
        H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    }
    return scratch;
}

const char *vm_fuzz_path(const char *name, char *buf, size_t n)
{
    snprintf(buf, n, "%s/%s", vm_fuzz_dir(), name);
    return buf;
}

const char *vm_fuzz_write(int slot, const char *name, const vm_fuzz_part *part)
{
    static char paths[8][512];
    char *p = paths[slot & 7];
    vm_fuzz_path(name, p, sizeof paths[0]);
    snprintf(written[slot & 7], sizeof written[0], "%s", name);
    if (!part) {
        unlink(p);
        return p;
    }
    const int fd = open(p, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (fd < 0)
        vm_fuzz_fail("cannot write %s", p);
    size_t off = 0;
    while (off < part->size) {
        const ssize_t w = write(fd, part->data + off, part->size - off);
        if (w <= 0)
            vm_fuzz_fail("cannot write %s", p);
        off += (size_t)w;
    }
    close(fd);
    return p;
}

int vm_fuzz_split(const uint8_t *data, size_t size, vm_fuzz_part parts[VM_FUZZ_MAX_PARTS])
{
    const size_t ns = strlen(VM_FUZZ_SEPARATOR);
    int n = 0;
    size_t start = 0;
    for (int j = 0; j < VM_FUZZ_MAX_PARTS; j++)
        parts[j] = (vm_fuzz_part){data + size, 0};
    for (size_t p = 0; p + ns <= size && n < VM_FUZZ_MAX_PARTS - 1; p++)
        if (memcmp(data + p, VM_FUZZ_SEPARATOR, ns) == 0) {
            parts[n++] = (vm_fuzz_part){data + start, p - start};
            start = p + ns;
            p = start - 1;
        }
    parts[n++] = (vm_fuzz_part){data + start, size - start};
    return n;
}

void vm_fuzz_fail(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("FUZZ FINDING: ", stderr);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    abort();
}

void vm_fuzz_check_error(const char *what, vm_status st, const vm_error *err)
{
    if (st >= 0)
        vm_fuzz_fail("%s: failure with non-error status %d", what, st);
    if (err->status != st)
        vm_fuzz_fail("%s: returned %d but err.status is %d", what, st, err->status);
    const size_t n = strnlen(err->message, sizeof err->message);
    if (n == 0 || n == sizeof err->message)
        vm_fuzz_fail("%s: status %d with an empty or unterminated message", what, st);
    if (strchr(err->message, '\n'))
        vm_fuzz_fail("%s: message is not one line: %s", what, err->message);
}
