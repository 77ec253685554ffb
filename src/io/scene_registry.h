/* The scene registry and reader, shared by the three files of a scene (internal to src/io):
 *   scene_keys.c  the registry: one row per key (type, default, range, names, help), the
 *                 [flow] and [mechanics] rows filled from the flow and shape libraries'
 *                 parameter tables (model/params.h); checking one value alone; the key
 *                 listing of `veinmorph run --help`;
 *   scene_read.c  reading a scene or design file, and --set, into text slots per level;
 *   scene.c       assembling the vm_scene: the winning value of every key converted, the
 *                 cross-key rules section by section, the parameter list of result files.
 * Values follow the INI rules of io/ini_value.h. */
#ifndef VM_IO_SCENE_REGISTRY_H
#define VM_IO_SCENE_REGISTRY_H

#include <stddef.h>

#include "io/ini_source.h"
#include "model/params.h"
#include "veinmorph/scene.h"

/* ---- the registry (scene_keys.c) */

typedef enum key_type {
    T_REAL, T_INT, T_BOOL, T_NAME, T_PATH, T_INT_LIST, T_EDGES, T_NAME_LIST, T_FIELD,
} key_type;

enum {
    F_LO = 1 << 0,     /* value >= lo (or > lo with F_LO_OPEN) */
    F_LO_OPEN = 1 << 1,
    F_FAMILY = 1 << 2, /* names are the design families (design.c owns that list) */
    F_NO_FIELD = 1 << 3,
    F_ENUM = 1 << 4,   /* a module's enum, stored as int (mod: its row) */
    F_SEED = 1 << 5,   /* an integer stored as unsigned long long */
    /* A module's parameter: everything but section, key and the offset of the module's
     * params struct in vm_scene comes from the row of the module's table (model/params.h),
     * filled in by registry_init. */
    F_MODULE = 1 << 6,
};

typedef struct key_def {
    const char *section, *key;
    key_type type;
    const char *def;  /* default as text; NULL: unset unless the help says otherwise */
    double lo;
    unsigned flags;
    const char *const *names;
    size_t offset;    /* of the value in vm_scene, for the scalar types */
    const char *help;
} key_def;

typedef struct strbuf {
    char *s;
    size_t n, cap;
} strbuf;

/* The rows of the registry, in the order result files and `run --help` list them; a scene
 * holds room for VM_SCENE_MAX_KEYS (a compile-time check in scene_keys.c). */
#define VM_SCENE_MAX_KEYS 64
extern key_def vm_scene_keys[];
extern const int vm_scene_n_keys;
/* The table row of each F_MODULE key, NULL for the scene's own keys. */
extern const vm_param_def *vm_scene_key_module[VM_SCENE_MAX_KEYS];
extern const char *const vm_scene_section_names[]; /* NULL-terminated */
extern const char *const vm_scene_store_names[];   /* in bit order of vm_store_field */

/* Fills the F_MODULE rows from their tables, once; every entry point calls it first. */
void vm_scene_registry_init(void);

/* Row of section.key, or -1. */
int vm_scene_key_find(const char *section, const char *key);

/* Name i of a name-typed key (booleans, families, a names list), NULL past the end. */
const char *vm_scene_key_name(const key_def *k, int i);

/* "> 0", ">= 2", "one of a, b, c", ... for messages and the key listing. */
void vm_scene_key_allowed(const key_def *k, char *out, size_t cap);

/* Checks `s` as a value of key k, alone (cross-key rules come later); `why` says what is
 * wrong (no location). */
vm_status vm_scene_key_check(const key_def *k, const char *s, char *why, size_t n);

/* One lattice edge "k,i-k,i" in [b, e). */
vm_status vm_scene_parse_edge(const char *b, const char *e, vm_lattice_edge *out);

/* Appends to a fixed-capacity buffer that truncates (messages are bounded by vm_error). */
void vm_scene_sb_add(strbuf *b, const char *fmt, ...) VM_PRINTF(2, 3);

/* ---- reading (scene_read.c) */

/* Values are collected per key at three levels, lowest precedence first. */
enum { LV_DESIGN, LV_SCENE, LV_SET, N_LEVELS };

typedef struct slot {
    char *text;       /* NULL: not given at this level */
    const char *file; /* file that gave it (owned by the scene); NULL for --set */
    int line;
} slot;

typedef struct scene_full {
    vm_scene pub; /* first, so a vm_scene * is a scene_full * */
    slot slots[VM_SCENE_MAX_KEYS][N_LEVELS];
    char *final_text[VM_SCENE_MAX_KEYS]; /* what vm_scene_param_get reports */
    int origin[VM_SCENE_MAX_KEYS];      /* winning level, or -1 for the default */
    char *design_path;        /* file names the slots point to */
    vm_lattice_edge *major;
    double *resistance;
} scene_full;

extern const char *const vm_scene_level_names[N_LEVELS]; /* "design file", "scene", "--set" */

/* Location prefix of key k's entry at `level` (-1: the default): "FILE:LINE: [s] k = v",
 * "--set s.k=v" or "FILE: [s] k = v (default)". */
void vm_scene_where(const scene_full *sf, int k, int level, char *out, size_t n);

/* An error at key k's entry at `level`: "LOCATION: message". */
vm_status vm_scene_fail_at(const scene_full *sf, int k, int level, vm_status st, vm_error *err,
                           const char *fmt, ...) VM_PRINTF(6, 7);

/* A value-check failure at key k's entry, with the allowed values. */
vm_status vm_scene_fail_value(const scene_full *sf, int k, int level, const char *why,
                              vm_error *err);

/* Reads `file` into the slots of `level` (LV_DESIGN: only [design] keys), checking each value
 * alone as it comes, so errors come in line order. `context` names who asked for the file. */
vm_status vm_scene_read_ini(scene_full *sf, int level, const char *file, const char *context,
                            vm_error *err);

/* Applies one "SECTION.KEY=VALUE" at LV_SET (a repeated key: the last one wins). */
vm_status vm_scene_apply_override(scene_full *sf, const char *arg, vm_error *err);

#endif
