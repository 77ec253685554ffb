/* The INI value rules (see ini_value.h). */
#include "io/ini_value.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const vm_ini_bool_true[] = {"true", "yes", "on", "1", NULL};
const char *const vm_ini_bool_false[] = {"false", "no", "off", "0", NULL};

/* snprintf into an optional message buffer; returns VM_ERR_INVALID. */
static vm_status say(char *why, size_t n, const char *fmt, ...) VM_PRINTF(3, 4);

static vm_status say(char *why, size_t n, const char *fmt, ...)
{
    if (why && n) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(why, n, fmt, ap);
        va_end(ap);
    }
    return VM_ERR_INVALID;
}

vm_status vm_ini_real(const char *s, double *v, char *why, size_t n)
{
    if (!*s)
        return say(why, n, "empty value");
    for (const char *p = s; *p; p++)
        if (*p == 'x' || *p == 'X')
            return say(why, n, "hexadecimal numbers are not accepted");
    char *end;
    errno = 0;
    const double x = strtod(s, &end);
    if (end == s)
        return say(why, n, "not a number");
    if (*end)
        return say(why, n, "unexpected '%s' after the number", end);
    if (errno == ERANGE)
        return say(why, n, "beyond the range of double (magnitudes %g .. %g)", 2.2250738585072014e-308,
                   1.7976931348623157e308);
    if (!isfinite(x))
        return say(why, n, "not a finite number");
    *v = x == 0.0 ? 0.0 : x; /* -0 reads as 0 */
    return VM_OK;
}

vm_status vm_ini_int(const char *s, size_t len, int *v, char *why, size_t n)
{
    char tmp[64];
    if (len == 0)
        return say(why, n, "empty value");
    if (len >= sizeof tmp)
        return say(why, n, "out of the range of int (%d .. %d)", INT_MIN, INT_MAX);
    memcpy(tmp, s, len);
    tmp[len] = '\0';
    char *end;
    errno = 0;
    const long x = strtol(tmp, &end, 10);
    if (end == tmp || *end)
        return say(why, n, "'%s' is not an integer", tmp);
    if (errno == ERANGE || x < INT_MIN || x > INT_MAX)
        return say(why, n, "out of the range of int (%d .. %d)", INT_MIN, INT_MAX);
    *v = (int)x;
    return VM_OK;
}

int vm_ini_name_index(const char *s, const char *const *names)
{
    for (int i = 0; names[i]; i++)
        if (strcmp(s, names[i]) == 0)
            return i;
    return -1;
}

vm_status vm_ini_bool(const char *s, int *v, char *why, size_t n)
{
    if (vm_ini_name_index(s, vm_ini_bool_true) >= 0)
        return *v = 1, VM_OK;
    if (vm_ini_name_index(s, vm_ini_bool_false) >= 0)
        return *v = 0, VM_OK;
    return say(why, n, "unknown boolean");
}

const char *vm_ini_token(const char *p, int commas, const char **end)
{
    while (*p && (isspace((unsigned char)*p) || (commas && *p == ',')))
        p++;
    if (!*p)
        return NULL;
    const char *q = p;
    while (*q && !isspace((unsigned char)*q) && !(commas && *q == ','))
        q++;
    *end = q;
    return p;
}

int vm_ini_count_tokens(const char *s, int commas)
{
    int n = 0;
    const char *e;
    for (const char *b = vm_ini_token(s, commas, &e); b; b = vm_ini_token(e, commas, &e))
        n++;
    return n;
}

int vm_ini_reals(const char *s, double *out, int max, char *why, size_t n)
{
    int count = 0;
    const char *b, *e;
    for (b = vm_ini_token(s, 1, &e); b; b = vm_ini_token(e, 1, &e)) {
        char item[128], w[256];
        if ((size_t)(e - b) >= sizeof item) {
            say(why, n, "item %d is too long", count + 1);
            return -1;
        }
        if (count == max) {
            say(why, n, "more than %d items", max);
            return -1;
        }
        snprintf(item, sizeof item, "%.*s", (int)(e - b), b);
        if (vm_ini_real(item, out + count, w, sizeof w) != VM_OK) {
            say(why, n, "item %d '%s': %s", count + 1, item, w);
            return -1;
        }
        count++;
    }
    return count;
}
