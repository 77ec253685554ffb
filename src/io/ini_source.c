/* Line-exact INI reading over libinih: see ini_source.h. */
#include "ini_source.h"

#include <ctype.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *vm_ini_strerror(int errnum, char *buf, size_t n)
{
    /* The POSIX strerror_r (we build with _POSIX_C_SOURCE), not the GNU one. */
    if (strerror_r(errnum, buf, n) != 0)
        snprintf(buf, n, "error %d", errnum);
    return buf;
}

vm_status vm_ini_read_file(const char *path, const char *context, char **out, size_t *len,
                           vm_error *err)
{
    char reason[128];
    *out = NULL;
    *len = 0;
    FILE *f = fopen(path, "rb");
    if (!f) {
        vm_ini_strerror(errno, reason, sizeof reason);
        if (context)
            return vm_error_set(err, VM_ERR_IO, "%s: cannot open %s: %s", context, path, reason);
        return vm_error_set(err, VM_ERR_IO, "%s: cannot open: %s", path, reason);
    }
    size_t cap = 4096, n = 0;
    char *buf = malloc(cap);
    while (buf) {
        n += fread(buf + n, 1, cap - n, f);
        if (n < cap)
            break;
        char *nb = realloc(buf, cap * 2);
        if (!nb) {
            free(buf);
            buf = NULL;
        }
        buf = nb;
        cap *= 2;
    }
    vm_status st = VM_OK;
    if (!buf) {
        st = vm_error_set(err, VM_ERR_NOMEM, "%s: out of memory reading it", path);
    } else if (ferror(f)) {
        st = vm_error_set(err, VM_ERR_IO, "%s: cannot read: %s", path,
                          vm_ini_strerror(errno, reason, sizeof reason));
        free(buf);
        buf = NULL;
    }
    fclose(f);
    *out = buf;
    *len = n;
    return st;
}

vm_status vm_ini_open(vm_ini_source *src, const char *file, const char *context, vm_error *err)
{
    memset(src, 0, sizeof *src);
    src->file = file;
    src->err = err;
    return vm_ini_read_file(file, context, &src->buf, &src->len, err);
}

char *vm_ini_line_reader(char *str, int num, void *stream)
{
    vm_ini_source *r = stream;
    if (r->err_line || r->pos >= r->len)
        return NULL;
    const char *s = r->buf + r->pos;
    const char *nl = memchr(s, '\n', r->len - r->pos);
    size_t n = nl ? (size_t)(nl - s) : r->len - r->pos;
    r->pos += n + (nl != NULL);
    r->line++;
    r->indented = n > 0 && (s[0] == ' ' || s[0] == '\t');
    if (memchr(s, '\0', n)) {
        vm_ini_fail(r, VM_ERR_PARSE, "%s:%d: the line holds a NUL byte (not a text file?)", r->file,
                    r->line);
        str[0] = '\0';
        return str;
    }
    if (n > 0 && s[n - 1] == '\r')
        n--;
    /* inih takes a line as whole only when it ends in '\n' within num - 1 characters. */
    if (n + 2 > (size_t)num) {
        vm_ini_fail(r, VM_ERR_PARSE,
                    "%s:%d: line of %zu characters is longer than %d; continue a long list on "
                    "indented lines",
                    r->file, r->line, n, num - 2);
        str[0] = '\0';
        return str;
    }
    memcpy(str, s, n);
    str[n] = '\n';
    str[n + 1] = '\0';
    return str;
}

int vm_ini_fail(vm_ini_source *src, vm_status st, const char *fmt, ...)
{
    if (src->err_line)
        return 0;
    src->err_line = src->line > 0 ? src->line : 1;
    src->st = st;
    if (src->err) {
        src->err->status = st;
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(src->err->message, sizeof src->err->message, fmt, ap);
        va_end(ap);
    }
    return 0;
}

/* Line `line` (1-based) of the buffer, trimmed, for quoting a malformed line. */
static void quote_line(const char *buf, size_t len, int line, char *out, size_t n)
{
    size_t p = 0;
    for (int l = 1; l < line && p < len; p++)
        if (buf[p] == '\n')
            l++;
    size_t q = p;
    while (q < len && buf[q] != '\n' && buf[q] != '\r')
        q++;
    while (p < q && isspace((unsigned char)buf[p]))
        p++;
    snprintf(out, n, "%.*s", (int)(q - p > 120 ? 120 : q - p), buf + p);
}

vm_status vm_ini_close(vm_ini_source *src, int rc)
{
    vm_status st = VM_OK;
    /* Reading stops at our first error, so a line inih rejected is either earlier (report
     * it) or the same line, whose handler already said more. */
    if (rc > 0 && (!src->err_line || rc < src->err_line)) {
        char text[128];
        quote_line(src->buf, src->len, rc, text, sizeof text);
        st = vm_error_set(src->err, VM_ERR_PARSE,
                          "%s:%d: malformed line '%s': expected '[section]' or 'key = value'",
                          src->file, rc, text);
    } else if (src->err_line) {
        st = src->st;
    } else if (rc < 0) {
        st = vm_error_set(src->err, VM_ERR_NOMEM, "%s: the INI reader failed (%d)", src->file, rc);
    }
    free(src->buf);
    src->buf = NULL;
    return st;
}

/* `path` relative to the directory of `base_file` (NULL or no '/': as is). */
char *vm_ini_resolve_path(const char *base_file, const char *path)
{
    const char *slash = base_file ? strrchr(base_file, '/') : NULL;
    if (path[0] == '/' || !slash)
        return strdup(path);
    const size_t nd = (size_t)(slash - base_file) + 1, np = strlen(path);
    char *r = malloc(nd + np + 1);
    if (r) {
        memcpy(r, base_file, nd);
        memcpy(r + nd, path, np + 1);
    }
    return r;
}

