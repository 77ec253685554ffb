/* Parameter tables: each model module describes the parameters of its params struct that a
 * scene file sets, once, next to the struct (flow.c: vm_flow_param_defs, shape.c:
 * vm_shape_param_defs). A row names the scene key, where the value lives in the struct, its
 * default, its range and, for a named choice, the names. The module's own defaults and
 * range checks are read from its table, and the scene registry (src/io/scene_keys.c) takes
 * every other property of these keys from it, so a new parameter is one row here and one
 * field in the struct. Internal to the library. */
#ifndef VM_MODEL_PARAMS_H
#define VM_MODEL_PARAMS_H

#include <stddef.h>

#include "veinmorph/status.h"

typedef enum vm_param_kind {
    VM_PARAM_REAL, /* double */
    VM_PARAM_INT,  /* int */
    VM_PARAM_SEED, /* unsigned long long, set as an integer >= 0 */
    VM_PARAM_ENUM  /* an enum stored as int; `names` by value */
} vm_param_kind;

enum {
    VM_PARAM_LO = 1 << 0,      /* value >= lo (> lo with VM_PARAM_LO_OPEN) */
    VM_PARAM_LO_OPEN = 1 << 1,
    VM_PARAM_AUTO = 1 << 2     /* ENUM: names[0] is "auto", the module's default value, and
                                  names[1 + v] names value v */
};

typedef struct vm_param_def {
    const char *key;          /* the scene key in the module's section ("kappa") */
    vm_param_kind kind;
    size_t offset;            /* of the field in the module's params struct */
    double def;               /* default value (ENUM: the enum value) */
    const char *def_text;     /* the same as a scene file writes it ("0.093636", "auto") */
    double lo;                /* lower bound, with VM_PARAM_LO */
    unsigned flags;
    const char *const *names; /* ENUM: NULL-terminated */
    const char *help;         /* one line for `veinmorph run --help` */
} vm_param_def;

/* A default written once: VM_PARAM_DEF(0.093636) gives the value and its text. */
#define VM_PARAM_DEF(x) (x), #x

extern const vm_param_def vm_flow_param_defs[];
extern const int vm_flow_n_param_defs;
extern const vm_param_def vm_shape_param_defs[];
extern const int vm_shape_n_param_defs;

/* The row for `key`, or NULL. */
const vm_param_def *vm_param_find(const vm_param_def *defs, int n, const char *key);

/* Sets every field of the table in `params` to its default. */
void vm_params_set_defaults(const vm_param_def *defs, int n, void *params);

/* Checks every field of the table in `params` (finite, within its range, a known name);
 * the message reads "SECTION.KEY = VALUE: HELP must be ...". */
vm_status vm_params_check(const vm_param_def *defs, int n, const char *section,
                          const void *params, vm_error *err);

/* Name of enum value v of an ENUM row, or NULL. */
const char *vm_param_enum_name(const vm_param_def *d, int v);

/* Enum value of `name` for an ENUM row ("auto": the row's default), or -1. */
int vm_param_enum_value(const vm_param_def *d, const char *name);

#endif
