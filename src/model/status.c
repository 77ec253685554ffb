/* Status strings and the error record. */
#include "veinmorph/status.h"
#include "model/init.h"

#include <gsl/gsl_errno.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>

const char *vm_strerror(vm_status status)
{
    switch (status) {
#define VM_STATUS_CASE(name, value, text) \
    case name:                            \
        return text;
        VM_STATUS_LIST(VM_STATUS_CASE)
#undef VM_STATUS_CASE
    }
    return "unknown status";
}

void vm_error_clear(vm_error *err)
{
    if (!err)
        return;
    err->status = VM_OK;
    err->message[0] = '\0';
}

vm_status vm_error_set(vm_error *err, vm_status status, const char *fmt, ...)
{
    if (!err)
        return status;
    err->status = status;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->message, sizeof err->message, fmt, ap);
    va_end(ap);
    return status;
}

void vm_error_prefix(vm_error *err, const char *fmt, ...)
{
    if (!err)
        return;
    char head[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(head, sizeof head, fmt, ap);
    va_end(ap);
    /* Truncation of an over-long message is acceptable; keep the head. */
    char joined[sizeof head + sizeof err->message];
    snprintf(joined, sizeof joined, "%s%s", head, err->message);
    snprintf(err->message, sizeof err->message, "%.*s", (int)(sizeof err->message - 1), joined);
}

/* 0 until vm_init has run; read by every library function that calls GSL. */
static atomic_int vm_init_done;

void vm_init(void)
{
    if (atomic_load(&vm_init_done))
        return;
    gsl_set_error_handler_off();
    atomic_store(&vm_init_done, 1);
}

vm_status vm_require_init(const char *who, vm_error *err)
{
    if (atomic_load(&vm_init_done))
        return VM_OK;
    return vm_error_set(err, VM_ERR_INVALID,
                        "%s: call vm_init() once at the start of the program (GSL's default "
                        "error handler would abort the process)",
                        who);
}
