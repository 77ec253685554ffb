/* Shared pieces of the fuzz targets: a private scratch folder, splitting one fuzz input into
 * several files, and the checks every failing call must pass (one line, an error status).
 *
 * Each target defines LLVMFuzzerTestOneInput. Built with clang's -fsanitize=fuzzer it is a
 * libFuzzer binary; built without, driver.c supplies a main() that feeds it every corpus file
 * named on the command line (so the corpus is a regression test under gcc too).
 *
 * A fuzz input holds up to VM_FUZZ_MAX_PARTS parts separated by the line "--8<--"; what each
 * part becomes (scene, design file, CSV, ...) is up to the target. */
#ifndef VM_FUZZ_COMMON_H
#define VM_FUZZ_COMMON_H

#include <stddef.h>
#include <stdint.h>

#include "veinmorph/status.h"

#define VM_FUZZ_MAX_PARTS 6
#define VM_FUZZ_SEPARATOR "\n--8<--\n"

typedef struct vm_fuzz_part {
    const uint8_t *data;
    size_t size;
} vm_fuzz_part;

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Splits `data` at each separator; returns the number of parts (at least 1), the rest empty. */
int vm_fuzz_split(const uint8_t *data, size_t size, vm_fuzz_part parts[VM_FUZZ_MAX_PARTS]);

/* The scratch folder of this process (made on first use, removed at exit), and
 * "FOLDER/name" in a static buffer of the caller's choosing. */
const char *vm_fuzz_dir(void);
const char *vm_fuzz_path(const char *name, char *buf, size_t n);

/* Writes `part` as FOLDER/name; a NULL part removes the file. Returns the path (static per
 * name slot `slot` 0 .. 7). */
const char *vm_fuzz_write(int slot, const char *name, const vm_fuzz_part *part);

/* A failed call must say why in one non-empty line with an error status; anything else
 * aborts (a finding). `what` names the call in the abort message. */
void vm_fuzz_check_error(const char *what, vm_status st, const vm_error *err);

/* Aborts with a message: a broken invariant. */
void vm_fuzz_fail(const char *fmt, ...) VM_PRINTF(1, 2);

#endif
