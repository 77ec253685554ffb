/* Defaults, checks and names read from a module's parameter table (see params.h). */
#include "model/params.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

const vm_param_def *vm_param_find(const vm_param_def *defs, int n, const char *key)
{
    for (int j = 0; j < n; j++)
        if (strcmp(defs[j].key, key) == 0)
            return defs + j;
    return NULL;
}

void vm_params_set_defaults(const vm_param_def *defs, int n, void *params)
{
    for (int j = 0; j < n; j++) {
        char *field = (char *)params + defs[j].offset;
        switch (defs[j].kind) {
        case VM_PARAM_REAL:
            *(double *)(void *)field = defs[j].def;
            break;
        case VM_PARAM_INT:
        case VM_PARAM_ENUM:
            *(int *)(void *)field = (int)defs[j].def;
            break;
        case VM_PARAM_SEED:
            *(unsigned long long *)(void *)field = (unsigned long long)defs[j].def;
            break;
        }
    }
}

const char *vm_param_enum_name(const vm_param_def *d, int v)
{
    const int first = d->flags & VM_PARAM_AUTO ? 1 : 0;
    if (v < 0)
        return NULL;
    for (int i = 0; i <= v + first; i++)
        if (!d->names[i])
            return NULL;
    return d->names[v + first];
}

int vm_param_enum_value(const vm_param_def *d, const char *name)
{
    const int first = d->flags & VM_PARAM_AUTO ? 1 : 0;
    if (!name)
        return -1;
    if (first && strcmp(name, d->names[0]) == 0)
        return (int)d->def;
    for (int i = first; d->names[i]; i++)
        if (strcmp(name, d->names[i]) == 0)
            return i - first;
    return -1;
}

vm_status vm_params_check(const vm_param_def *defs, int n, const char *section,
                          const void *params, vm_error *err)
{
    if (!params)
        return vm_error_set(err, VM_ERR_INVALID, "%s parameters: NULL", section);
    for (int j = 0; j < n; j++) {
        const vm_param_def *d = defs + j;
        const char *field = (const char *)params + d->offset;
        double x;
        switch (d->kind) {
        case VM_PARAM_REAL:
            x = *(const double *)(const void *)field;
            break;
        case VM_PARAM_INT:
            x = *(const int *)(const void *)field;
            break;
        case VM_PARAM_SEED:
            continue; /* every unsigned value is a seed */
        case VM_PARAM_ENUM: {
            const int v = *(const int *)(const void *)field;
            if (vm_param_enum_name(d, v))
                continue;
            char list[256];
            size_t len = 0;
            list[0] = '\0';
            for (int i = d->flags & VM_PARAM_AUTO ? 1 : 0; d->names[i] && len + 2 < sizeof list; i++)
                len += (size_t)snprintf(list + len, sizeof list - len, "%s%s", len ? ", " : "",
                                        d->names[i]);
            return vm_error_set(err, VM_ERR_INVALID, "%s.%s = %d: unknown value (allowed: %s)",
                                section, d->key, v, list);
        }
        default:
            continue;
        }
        const int in_range = !(d->flags & VM_PARAM_LO) ||
                             (d->flags & VM_PARAM_LO_OPEN ? x > d->lo : x >= d->lo);
        if (!isfinite(x) || !in_range) {
            if (d->flags & VM_PARAM_LO)
                return vm_error_set(err, VM_ERR_INVALID, "%s.%s = %g: the %s must be finite and %s %g",
                                    section, d->key, x, d->help, d->flags & VM_PARAM_LO_OPEN ? ">" : ">=",
                                    d->lo);
            return vm_error_set(err, VM_ERR_INVALID, "%s.%s = %g: the %s must be finite", section,
                                d->key, x, d->help);
        }
    }
    return VM_OK;
}
