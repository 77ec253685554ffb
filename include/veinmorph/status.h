/* Status codes shared by the whole library, and the error record that carries a message.
 *
 * Sign convention (as NLopt): negative is an error, 0 success, positive a warning or a
 * termination reason that still leaves a usable result. One list makes the enum and the
 * strings, so they cannot drift apart. */
#ifndef VEINMORPH_STATUS_H
#define VEINMORPH_STATUS_H

#include <stddef.h>

#if defined(VM_BUILDING_LIB) && defined(__GNUC__)
#define VM_API __attribute__((visibility("default")))
#else
#define VM_API
#endif

#if defined(__GNUC__)
#define VM_PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define VM_PRINTF(f, a)
#endif

#define VM_STATUS_LIST(X)                                                     \
    X(VM_OK, 0, "success")                                                    \
    X(VM_WARN_NOT_CONVERGED, 1, "solver did not converge")                    \
    X(VM_WARN_STOPPED, 2, "stopped on request")                               \
    X(VM_ERR_NOMEM, -1, "out of memory")                                      \
    X(VM_ERR_INVALID, -2, "invalid argument")                                 \
    X(VM_ERR_IO, -3, "input/output error")                                    \
    X(VM_ERR_PARSE, -4, "malformed input")                                    \
    X(VM_ERR_NUMERIC, -5, "non-finite number in the state")                   \
    X(VM_ERR_SOLVER, -6, "linear algebra failure")                            \
    X(VM_ERR_UNSTABLE, -7, "time step beyond the stability bound")            \
    X(VM_ERR_INTERRUPTED, -8, "interrupted")                                  \
    X(VM_ERR_INTERNAL, -9, "internal error")

typedef enum vm_status {
#define VM_STATUS_ENUM(name, value, text) name = value,
    VM_STATUS_LIST(VM_STATUS_ENUM)
#undef VM_STATUS_ENUM
} vm_status;

/* Human-readable text of a status code; never NULL. */
VM_API const char *vm_strerror(vm_status status);

/* An error record: the status and a message a person can act on (file, line, key, value,
 * the allowed range). Functions that can fail take a `vm_error *` as their last argument;
 * it may be NULL when the caller only wants the status. Not shared between threads. */
typedef struct vm_error {
    vm_status status;
    char message[768];
} vm_error;

/* Clears the record to VM_OK with an empty message. Accepts NULL. */
VM_API void vm_error_clear(vm_error *err);

/* Records `status` with a printf-style message and returns `status`, so that
 * `return vm_error_set(err, VM_ERR_INVALID, "...", ...);` reads as one statement.
 * Accepts err == NULL. */
VM_API vm_status vm_error_set(vm_error *err, vm_status status, const char *fmt, ...)
    VM_PRINTF(3, 4);

/* Prepends context ("while reading x.ini: ") to an existing message. Accepts NULL. */
VM_API void vm_error_prefix(vm_error *err, const char *fmt, ...) VM_PRINTF(2, 3);

/* Sets the one piece of process-wide state the library needs and never sets on its own:
 * GSL's error handler off (gsl_set_error_handler_off; GSL's default handler aborts the
 * process, and the library checks the status of every GSL call instead). Call it once at
 * the start of the program, before other threads run; calling it again does nothing. A
 * program with a GSL handler of its own may install that handler after vm_init, provided it
 * returns (the library then still sees and reports the status).
 *
 * Until vm_init has run, the functions that call GSL (vm_flow_create, vm_shape_create,
 * vm_fit_tau, vm_regression_fit, and everything built on them) fail with VM_ERR_INVALID
 * instead of risking an abort. HDF5 needs no call: the library turns HDF5's automatic
 * error printing off only for the length of its own calls, on the calling thread, and puts
 * the caller's setting back. The `veinmorph` command calls vm_init first thing. */
VM_API void vm_init(void);

#endif
