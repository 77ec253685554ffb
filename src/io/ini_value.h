/* One set of rules for the values of every INI file the project reads: scenes, design
 * files, sweeps and inverse-design files (internal to src/io and src/inverse).
 *
 *   real     decimal number; nan, inf, hexadecimal and numbers beyond the range of double
 *            (such as 1e400 or 1e-400) are refused; -0 reads as 0.
 *   integer  decimal, within the range of int.
 *   boolean  true/false, yes/no, on/off, 1/0.
 *   name     one of a fixed list (exact, case-sensitive).
 *   lists    items separated by spaces or tabs (and commas where the caller says so).
 *
 * Each parser returns VM_OK, or VM_ERR_INVALID with what is wrong in `why` (no location:
 * the caller knows the file, line and key); `why` may be NULL. */
#ifndef VM_IO_INI_VALUE_H
#define VM_IO_INI_VALUE_H

#include <stddef.h>

#include "veinmorph/status.h"

vm_status vm_ini_real(const char *s, double *v, char *why, size_t n);

/* The first `len` characters of s as an integer. */
vm_status vm_ini_int(const char *s, size_t len, int *v, char *why, size_t n);

/* The boolean words, true ones then false ones, in the order messages list them. */
extern const char *const vm_ini_bool_true[];  /* "true", "yes", "on", "1", NULL */
extern const char *const vm_ini_bool_false[]; /* "false", "no", "off", "0", NULL */
vm_status vm_ini_bool(const char *s, int *v, char *why, size_t n);

/* Index of s in the NULL-terminated `names`, or -1. */
int vm_ini_name_index(const char *s, const char *const *names);

/* Token after p in a list: separated by spaces and tabs, and by commas when `commas`;
 * returns its start and sets *end past it, or NULL when none is left. */
const char *vm_ini_token(const char *p, int commas, const char **end);
int vm_ini_count_tokens(const char *s, int commas);

/* Reals separated by spaces, tabs or commas into out[0 .. max-1]: the count, or -1 for a bad
 * item or more than max (why says which). */
int vm_ini_reals(const char *s, double *out, int max, char *why, size_t n);

#endif
