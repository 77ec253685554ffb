/* Status strings and the error record. */
#include "veinmorph/status.h"

#include <stdarg.h>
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
