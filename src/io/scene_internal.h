/* What the sweep reader needs from the scene registry (internal to src/io). */
#ifndef VM_IO_SCENE_INTERNAL_H
#define VM_IO_SCENE_INTERNAL_H

#include <stddef.h>

#include "veinmorph/scene.h"
#include "veinmorph/status.h"

/* Checks `value` for scene key section.key on its own, as a scene file would. Returns VM_OK;
 * VM_ERR_PARSE for an unknown section or key, VM_ERR_INVALID for a bad value; `why` says
 * what is wrong and what is allowed (no location). */
vm_status vm_scene_check_entry(const char *section, const char *key, const char *value,
                               char *why, size_t n);

/* A value a sweep case sets: the registry row of its key and its text, checked when the
 * sweep was read, so the loader stores it as given at the --set level. */
typedef struct vm_scene_value {
    int key;
    const char *text;
} vm_scene_value;

/* Registry row of section.key, or -1. */
int vm_scene_key_index(const char *section, const char *key);

/* vm_scene_load, then `values` at the --set level after `overrides` (so the values win). */
vm_status vm_scene_load_values(const char *path, const char *const *overrides, int n_overrides,
                               const vm_scene_value *values, int n_values, vm_scene **out,
                               vm_error *err);

/* 1 when `section` is a scene section ([mesh], [design], [flow], ...). */
int vm_scene_is_section(const char *section);

/* 1 when section.key holds a path (resolved against the file that names it). */
int vm_scene_key_is_path(const char *section, const char *key);

#endif
