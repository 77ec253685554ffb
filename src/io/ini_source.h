/* Reading INI files through libinih with line numbers we can trust (internal to src/io).
 *
 * Debian's libinih is built without INI_HANDLER_LINENO, and inih 55 splits a line longer
 * than its buffer into two "lines". vm_ini_line_reader hands inih exactly one physical line
 * per call from a file held in memory, so src->line is the line of the entry a handler
 * sees; an over-long line is an error instead. Handlers record the first error with
 * vm_ini_fail; vm_ini_close then reports whichever came first in the file: a handler's error
 * or a line inih could not parse. */
#ifndef VM_IO_INI_SOURCE_H
#define VM_IO_INI_SOURCE_H

#include <stddef.h>

#include "veinmorph/status.h"

typedef struct vm_ini_source {
    const char *file; /* as shown in messages; owned by the caller, outlives the source */
    char *buf;        /* the whole file, owned */
    size_t len, pos;
    int line;         /* 1-based line last handed to inih */
    int indented;     /* that line started with white space (a continuation, to inih) */
    int err_line;     /* line of the first recorded error, 0 if none */
    vm_status st;     /* its status */
    vm_error *err;
} vm_ini_source;

/* Reads `path` whole. A file that cannot be opened gives VM_ERR_IO with
 * "PATH: cannot open: <reason>", or, when `context` names who asked for the file,
 * "CONTEXT: cannot open PATH: <reason>". */
vm_status vm_ini_read_file(const char *path, const char *context, char **out, size_t *len,
                           vm_error *err);

/* Prepares `src` to read `file` (which must outlive src). */
vm_status vm_ini_open(vm_ini_source *src, const char *file, const char *context, vm_error *err);

/* The ini_reader to pass to ini_parse_stream with `src` as its stream. */
char *vm_ini_line_reader(char *str, int num, void *stream);

/* Records an error at the current line (only the first one counts, and reading stops
 * there). Returns 0, what an inih handler returns on error. */
int vm_ini_fail(vm_ini_source *src, vm_status st, const char *fmt, ...) VM_PRINTF(3, 4);

/* Takes ini_parse_stream's result, frees the buffer and returns the first error in line
 * order (VM_OK when none). */
vm_status vm_ini_close(vm_ini_source *src, int rc);

/* `path` resolved against the directory of `base_file` (as is when absolute, or when
 * base_file is NULL or has no directory part). Returns a new string, NULL when out of memory. */
char *vm_ini_resolve_path(const char *base_file, const char *path);

/* Thread-safe strerror. */
const char *vm_ini_strerror(int errnum, char *buf, size_t n);

#endif
