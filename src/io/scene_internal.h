/* What the sweep reader needs from the scene registry (internal to src/io). */
#ifndef VM_IO_SCENE_INTERNAL_H
#define VM_IO_SCENE_INTERNAL_H

#include <stddef.h>

#include "veinmorph/status.h"

/* Checks `value` for scene key section.key on its own, as a scene file would. Returns VM_OK;
 * VM_ERR_PARSE for an unknown section or key, VM_ERR_INVALID for a bad value; `why` says
 * what is wrong and what is allowed (no location). */
vm_status vm_scene_check_entry(const char *section, const char *key, const char *value,
                               char *why, size_t n);

/* 1 when `section` is a scene section ([mesh], [design], [flow], ...). */
int vm_scene_is_section(const char *section);

/* 1 when section.key holds a path (resolved against the file that names it). */
int vm_scene_key_is_path(const char *section, const char *key);

#endif
