/* The scene registry: every key of a scene file, its type, default, range, names and help
 * (see scene_registry.h). The [flow] and [mechanics] keys of the flow and shape libraries
 * are listed by name only; registry_fill copies the rest from those libraries' parameter
 * tables, so a parameter is described once, next to the struct that holds it. */
#include "io/scene_registry.h"
#include "io/ini_value.h"
#include "scene_internal.h"

#include <limits.h>
#include <errno.h>
#include <ctype.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


/* The integrator, initial-state and minimiser names are the flow and shape libraries' (their
 * parameter tables), the boolean words the INI layer's, the families design.c's. */
static const char *const on_failure_names[] = {"continue", "stop", NULL};
/* In bit order of vm_store_field. */
const char *const vm_scene_store_names[] = {
    "pressure", "fluid", "relative_fluid", "positions", "gaussian_curvature", NULL,
};

const char *vm_store_field_name(vm_store_field field)
{
    for (int b = 0; vm_scene_store_names[b]; b++)
        if ((unsigned)field == 1u << b)
            return vm_scene_store_names[b];
    return NULL;
}

/* ---------------------------------------------------------------- the registry */


static const char *const type_names[] = {
    [T_REAL] = "real",       [T_INT] = "integer",    [T_BOOL] = "boolean",
    [T_NAME] = "name",       [T_PATH] = "path",      [T_INT_LIST] = "integers",
    [T_EDGES] = "edges",     [T_NAME_LIST] = "names", [T_FIELD] = "field",
};



#define OFF(field) offsetof(vm_scene, field)
#define NONE 0, F_NO_FIELD
#define FLOW(key) {"flow", key, .flags = F_MODULE, .offset = OFF(flow.params)}
#define SHAPE(key) {"mechanics", key, .flags = F_MODULE, .offset = OFF(mechanics.params)}

key_def vm_scene_keys[] = {
    {"mesh", "midline", T_INT, "37", 2, F_LO, NULL, OFF(mesh.midline),
     "nodes on the midline row (M)"},
    {"mesh", "half_rows", T_INT, "16", 0, F_LO, NULL, OFF(mesh.half_rows),
     "rows above and below the midline (H), < midline"},

    {"design", "file", T_PATH, NULL, NONE, NULL, 0,
     "design INI file ([design] keys); keys in this section override it"},
    {"design", "family", T_NAME, "uniform", 0, F_FAMILY, NULL, 0, "design family"},
    {"design", "R0", T_REAL, "0.2", 0, F_LO | F_LO_OPEN, NULL, OFF(design.R0),
     "reference uniform resistance that fixes the vein cost (uniform: R sets it)"},
    {"design", "ratio", T_REAL, "1000", 1, F_LO, NULL, OFF(design.ratio),
     "R_min / R_maj of a two-level design"},
    {"design", "R", T_REAL, NULL, 0, F_LO | F_LO_OPEN, NULL, OFF(design.R),
     "uniform only: resistance of every edge (default: R0)"},
    {"design", "spine", T_BOOL, "true", 0, 0, NULL, OFF(design.spine),
     "fork only: the left boundary (k, 0) is a major spine"},
    {"design", "rows", T_INT_LIST, NULL, 0, F_LO, NULL, 0,
     "fork, loop (required for loop): |k| of major rows, each names rows +k and -k"},
    {"design", "spacing", T_INT, NULL, 1, F_LO, NULL, OFF(design.spacing),
     "leaf, loop (required): column spacing s of the secondary veins"},
    {"design", "major", T_EDGES, NULL, NONE, NULL, 0,
     "explicit: major edges k,i-k,i separated by spaces"},
    {"design", "resistance_file", T_PATH, NULL, NONE, NULL, 0,
     "explicit, instead of major: CSV, one resistance per mesh edge in mesh edge order"},

    FLOW("C"),
    FLOW("Rc"),
    FLOW("Rp"),
    FLOW("Pp"),
    FLOW("integrator"),
    FLOW("dt"),
    FLOW("initial"),
    {"flow", "t_end", T_REAL, "100", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.t_end),
     "last output time"},
    FLOW("output_every"),

    {"mechanics", "enabled", T_BOOL, "true", 0, 0, NULL, OFF(mechanics.enabled),
     "compute shapes (false: flow only)"},
    SHAPE("eps"),
    SHAPE("kappa"),
    SHAPE("rho0"),
    SHAPE("m"),
    SHAPE("minimizer"),
    SHAPE("gtol"),
    SHAPE("max_iter"),
    SHAPE("contact"),
    {"mechanics", "contact_gap", T_REAL, NULL, 0, F_LO | F_LO_OPEN, NULL,
     OFF(mechanics.params.contact_gap),
     "reach of the contact barrier (default: the thickness h = 2 sqrt(2 kappa / eps))"},
    SHAPE("seed"),
    SHAPE("perturbation"),
    {"mechanics", "escape", T_BOOL, "true", 0, 0, NULL, OFF(mechanics.params.escape),
     "leave a saddle along its negative mode (every converged shape is tested for "
     "stability either way; false keeps the old paths, their saddles flagged)"},
    {"mechanics", "fluid_field", T_FIELD, NULL, NONE, NULL, 0,
     "prescribed relative fluid per node (no flow network then)"},
    {"mechanics", "on_failure", T_NAME, "continue", 0, 0, on_failure_names, OFF(mechanics.on_failure),
     "when a shape solve does not converge"},

    {"analysis", "curvature", T_BOOL, "true", 0, 0, NULL, OFF(analysis.curvature),
     "Gaussian curvature per node"},
    {"analysis", "regression", T_BOOL, "true", 0, 0, NULL, OFF(analysis.regression),
     "fit K = slope w + intercept per output time"},
    {"analysis", "regression_t_min", T_REAL, "1", 0, F_LO, NULL, OFF(analysis.regression_t_min),
     "first output time of the regression window"},
    {"analysis", "regression_t_max", T_REAL, "50", 0, F_LO, NULL, OFF(analysis.regression_t_max),
     "last output time of the regression window"},
    {"analysis", "tau_fit", T_BOOL, "true", 0, 0, NULL, OFF(analysis.tau_fit),
     "fit mean w to a - B exp(-t/tau)"},

    {"output", "file", T_PATH, NULL, NONE, NULL, 0, "result file (-o on the command line wins)"},
    {"output", "store", T_NAME_LIST, "all", 0, 0, vm_scene_store_names, 0,
     "per-time fields to keep"},
};

const int vm_scene_n_keys = (int)(sizeof vm_scene_keys / sizeof vm_scene_keys[0]);
_Static_assert(sizeof vm_scene_keys / sizeof vm_scene_keys[0] <= VM_SCENE_MAX_KEYS,
               "raise VM_SCENE_MAX_KEYS (scene_registry.h)");

const char *const vm_scene_section_names[] = {
    "mesh", "design", "flow", "mechanics", "analysis", "output", NULL,
};

int vm_scene_is_section(const char *section);

/* The table row of each F_MODULE key (NULL for the scene's own keys). */
const vm_param_def *vm_scene_key_module[VM_SCENE_MAX_KEYS];

/* Fills the module parameters' rows from their tables, once. */
static void registry_fill(void)
{
    for (int k = 0; k < vm_scene_n_keys; k++) {
        key_def *d = vm_scene_keys + k;
        if (!(d->flags & F_MODULE))
            continue;
        /* [flow] is the flow library's, [mechanics] the shape library's; every FLOW/SHAPE
         * key is in its table (test_scene checks each against the registry's listing). */
        const vm_param_def *m = strcmp(d->section, "flow") == 0
                                    ? vm_param_find(vm_flow_param_defs, vm_flow_n_param_defs, d->key)
                                    : vm_param_find(vm_shape_param_defs, vm_shape_n_param_defs, d->key);
        vm_scene_key_module[k] = m;
        d->type = m->kind == VM_PARAM_REAL ? T_REAL : m->kind == VM_PARAM_ENUM ? T_NAME : T_INT;
        d->def = m->def_text;
        d->lo = m->lo;
        d->flags = F_MODULE | (m->flags & VM_PARAM_LO ? F_LO : 0u) | (m->flags & VM_PARAM_LO_OPEN ? F_LO_OPEN : 0u) |
                   (m->kind == VM_PARAM_ENUM ? F_ENUM : 0u) | (m->kind == VM_PARAM_SEED ? F_SEED : 0u);
        d->names = m->names;
        d->offset += m->offset;
        d->help = m->help;
    }
}

static pthread_once_t registry_once = PTHREAD_ONCE_INIT;

void vm_scene_registry_init(void)
{
    pthread_once(&registry_once, registry_fill);
}

const char *const *vm_scene_integrator_names(void)
{
    vm_scene_registry_init();
    return vm_scene_keys[vm_scene_key_find("flow", "integrator")].names;
}

int vm_scene_key_find(const char *section, const char *key)
{
    for (int k = 0; k < vm_scene_n_keys; k++)
        if (strcmp(vm_scene_keys[k].section, section) == 0 && strcmp(vm_scene_keys[k].key, key) == 0)
            return k;
    return -1;
}

int vm_scene_is_section(const char *section)
{
    for (int s = 0; vm_scene_section_names[s]; s++)
        if (strcmp(vm_scene_section_names[s], section) == 0)
            return 1;
    return 0;
}

/* Name i of a name-typed key, NULL past the end. */
const char *vm_scene_key_name(const key_def *k, int i)
{
    if (k->type == T_BOOL)
        return i < 4 ? vm_ini_bool_true[i] : i < 8 ? vm_ini_bool_false[i - 4] : NULL;
    if (k->flags & F_FAMILY)
        return vm_family_name((vm_family)i);
    return k->names ? k->names[i] : NULL;
}

/* ---------------------------------------------------------------- small text helpers */



void vm_scene_sb_add(strbuf *b, const char *fmt, ...)
{
    /* Fixed-capacity buffer that truncates: messages are bounded by vm_error anyway. */
    if (b->n + 1 >= b->cap)
        return;
    va_list ap;
    va_start(ap, fmt);
    const int w = vsnprintf(b->s + b->n, b->cap - b->n, fmt, ap);
    va_end(ap);
    if (w > 0)
        b->n = b->n + (size_t)w < b->cap ? b->n + (size_t)w : b->cap - 1;
}

/* "> 0", ">= 2", "one of a, b, c", ... for messages and the key listing. */
void vm_scene_key_allowed(const key_def *k, char *out, size_t cap)
{
    strbuf b = {out, 0, cap};
    out[0] = '\0';
    switch (k->type) {
    case T_REAL:
    case T_INT:
    case T_INT_LIST:
        if (k->flags & F_LO)
            vm_scene_sb_add(&b, "%s %s %g", k->type == T_INT_LIST ? "each" : k->type == T_INT ? "integer" : "real",
                   k->flags & F_LO_OPEN ? ">" : ">=", k->lo);
        else
            vm_scene_sb_add(&b, "any finite real");
        break;
    case T_BOOL:
        for (int i = 0; vm_ini_bool_true[i]; i++) /* true, false, yes, no, ...: pairs */
            vm_scene_sb_add(&b, "%s%s, %s", i ? ", " : "", vm_ini_bool_true[i], vm_ini_bool_false[i]);
        break;
    case T_NAME:
    case T_NAME_LIST:
        for (int i = 0; vm_scene_key_name(k, i); i++)
            vm_scene_sb_add(&b, "%s%s", i ? ", " : "", vm_scene_key_name(k, i));
        if (k->type == T_NAME_LIST)
            vm_scene_sb_add(&b, "; or all, none");
        break;
    case T_PATH:
        vm_scene_sb_add(&b, "a file path");
        break;
    case T_EDGES:
        vm_scene_sb_add(&b, "k,i-k,i k,i-k,i ... (neighbouring lattice nodes)");
        break;
    case T_FIELD:
        vm_scene_sb_add(&b, "FILE.csv or FILE.h5:/dataset");
        break;
    }
}

/* ---------------------------------------------------------------- value parsing */

static vm_status check_lo(const key_def *k, double x, char *why, size_t n)
{
    if (!(k->flags & F_LO) || ((k->flags & F_LO_OPEN) ? x > k->lo : x >= k->lo))
        return VM_OK;
    snprintf(why, n, "must be %s %g", k->flags & F_LO_OPEN ? ">" : ">=", k->lo);
    return VM_ERR_INVALID;
}

/* One edge "k,i-k,i". */
vm_status vm_scene_parse_edge(const char *b, const char *e, vm_lattice_edge *out)
{
    char tmp[96];
    const size_t len = (size_t)(e - b);
    if (len >= sizeof tmp)
        return VM_ERR_INVALID;
    memcpy(tmp, b, len);
    tmp[len] = '\0';
    long v[4];
    const char *p = tmp;
    const char sep[4] = {',', '-', ',', '\0'};
    for (int j = 0; j < 4; j++) {
        char *end;
        errno = 0;
        if (!(isdigit((unsigned char)*p) || ((*p == '-' || *p == '+') && isdigit((unsigned char)p[1]))))
            return VM_ERR_INVALID;
        v[j] = strtol(p, &end, 10);
        if (errno == ERANGE || v[j] < INT_MIN || v[j] > INT_MAX || *end != sep[j])
            return VM_ERR_INVALID;
        p = end + (j < 3);
    }
    out->k0 = (int)v[0];
    out->i0 = (int)v[1];
    out->k1 = (int)v[2];
    out->i1 = (int)v[3];
    return VM_OK;
}

/* Checks `s` as a value of key k, alone (cross-key rules come later). */
vm_status vm_scene_key_check(const key_def *k, const char *s, char *why, size_t n)
{
    why[0] = '\0';
    if (!*s)
        return snprintf(why, n, "empty value"), VM_ERR_INVALID;
    switch (k->type) {
    case T_REAL: {
        double x;
        if (vm_ini_real(s, &x, why, n) != VM_OK)
            return VM_ERR_INVALID;
        return check_lo(k, x, why, n);
    }
    case T_INT: {
        int x;
        if (vm_ini_int(s, strlen(s), &x, why, n) != VM_OK)
            return VM_ERR_INVALID;
        return check_lo(k, x, why, n);
    }
    case T_BOOL:
    case T_NAME:
        for (int i = 0; vm_scene_key_name(k, i); i++)
            if (strcmp(s, vm_scene_key_name(k, i)) == 0)
                return VM_OK;
        return snprintf(why, n, "unknown %s", k->type == T_BOOL ? "boolean" : "name"), VM_ERR_INVALID;
    case T_PATH:
        return VM_OK;
    case T_INT_LIST: {
        const char *b, *e;
        int seen[VM_DESIGN_MAX_ROWS], count = 0;
        for (b = vm_ini_token(s, 1, &e); b; b = vm_ini_token(e, 1, &e)) {
            int x;
            if (count == VM_DESIGN_MAX_ROWS)
                return snprintf(why, n, "more than %d entries", VM_DESIGN_MAX_ROWS), VM_ERR_INVALID;
            if (vm_ini_int(b, (size_t)(e - b), &x, why, n) != VM_OK)
                return VM_ERR_INVALID;
            if (check_lo(k, x, why, n) != VM_OK)
                return snprintf(why, n, "entry %d is below %g", x, k->lo), VM_ERR_INVALID;
            for (int j = 0; j < count; j++)
                if (seen[j] == x)
                    return snprintf(why, n, "%d is listed twice", x), VM_ERR_INVALID;
            seen[count++] = x;
        }
        return VM_OK;
    }
    case T_EDGES: {
        const char *b, *e;
        int j = 0;
        for (b = vm_ini_token(s, 0, &e); b; b = vm_ini_token(e, 0, &e)) {
            vm_lattice_edge le;
            j++;
            if (vm_scene_parse_edge(b, e, &le) != VM_OK)
                return snprintf(why, n, "edge %d '%.*s' is not k,i-k,i (e.g. 0,0-0,1)", j,
                                (int)(e - b), b),
                       VM_ERR_INVALID;
        }
        return VM_OK;
    }
    case T_NAME_LIST: {
        const char *b, *e;
        unsigned mask = 0;
        const int nt = vm_ini_count_tokens(s, 1);
        for (b = vm_ini_token(s, 1, &e); b; b = vm_ini_token(e, 1, &e)) {
            const size_t len = (size_t)(e - b);
            if ((len == 3 && strncmp(b, "all", 3) == 0) || (len == 4 && strncmp(b, "none", 4) == 0)) {
                if (nt > 1)
                    return snprintf(why, n, "'%.*s' must stand alone", (int)len, b), VM_ERR_INVALID;
                continue;
            }
            int found = -1;
            for (int i = 0; vm_scene_key_name(k, i); i++)
                if (strlen(vm_scene_key_name(k, i)) == len && strncmp(b, vm_scene_key_name(k, i), len) == 0)
                    found = i;
            if (found < 0)
                return snprintf(why, n, "unknown name '%.*s'", (int)len, b), VM_ERR_INVALID;
            if (mask & (1u << found))
                return snprintf(why, n, "'%.*s' is listed twice", (int)len, b), VM_ERR_INVALID;
            mask |= 1u << found;
        }
        return VM_OK;
    }
    case T_FIELD: {
        const size_t len = strlen(s);
        if (len > 4 && strcmp(s + len - 4, ".csv") == 0)
            return VM_OK;
        const char *c = strstr(s, ".h5:");
        const char *c5 = strstr(s, ".hdf5:");
        const char *colon = c ? c + 3 : c5 ? c5 + 5 : NULL;
        if (!colon) {
            if ((len > 3 && strcmp(s + len - 3, ".h5") == 0) || (len > 5 && strcmp(s + len - 5, ".hdf5") == 0))
                return snprintf(why, n, "name the dataset: FILE.h5:/dataset"), VM_ERR_INVALID;
            return snprintf(why, n, "expected FILE.csv or FILE.h5:/dataset"), VM_ERR_INVALID;
        }
        if (colon[1] != '/' || colon[2] == '\0')
            return snprintf(why, n, "the dataset after ':' must be an absolute HDF5 path such as "
                                    "/flow/relative_fluid"),
                   VM_ERR_INVALID;
        return VM_OK;
    }
    }
    return VM_ERR_INTERNAL;
}

int vm_scene_key_is_path(const char *section, const char *key)
{
    vm_scene_registry_init();
    const int k = vm_scene_key_find(section, key);
    return k >= 0 && vm_scene_keys[k].type == T_PATH;
}

vm_status vm_scene_check_entry(const char *section, const char *key, const char *value,
                               char *why, size_t n)
{
    vm_scene_registry_init();
    const int k = vm_scene_key_find(section, key);
    if (k < 0) {
        strbuf b = {why, 0, n};
        why[0] = '\0';
        if (!vm_scene_is_section(section)) {
            vm_scene_sb_add(&b, "unknown section [%s] (allowed: ", section);
            for (int s = 0; vm_scene_section_names[s]; s++)
                vm_scene_sb_add(&b, "%s%s", s ? ", " : "", vm_scene_section_names[s]);
        } else {
            vm_scene_sb_add(&b, "unknown key %s.%s (allowed: ", section, key);
            int first = 1;
            for (int j = 0; j < vm_scene_n_keys; j++)
                if (strcmp(vm_scene_keys[j].section, section) == 0) {
                    vm_scene_sb_add(&b, "%s%s", first ? "" : ", ", vm_scene_keys[j].key);
                    first = 0;
                }
        }
        vm_scene_sb_add(&b, ")");
        return VM_ERR_PARSE;
    }
    char w[384], allowed[384];
    if (vm_scene_key_check(vm_scene_keys + k, value, w, sizeof w) == VM_OK)
        return VM_OK;
    vm_scene_key_allowed(vm_scene_keys + k, allowed, sizeof allowed);
    snprintf(why, n, "%s (allowed: %s)", w, allowed);
    return VM_ERR_INVALID;
}

/* The compact form of a key's type and allowed values, for the listing. */
static void spec_text(const key_def *d, char *out, size_t cap)
{
    strbuf b = {out, 0, cap};
    out[0] = '\0';
    switch (d->type) {
    case T_REAL:
    case T_INT:
    case T_INT_LIST:
        vm_scene_sb_add(&b, "%s", type_names[d->type]);
        if (d->flags & F_LO)
            vm_scene_sb_add(&b, " %s %g", d->flags & F_LO_OPEN ? ">" : ">=", d->lo);
        break;
    case T_BOOL:
        vm_scene_sb_add(&b, "true|false");
        break;
    case T_NAME:
    case T_NAME_LIST:
        if (d->type == T_NAME_LIST)
            vm_scene_sb_add(&b, "list of ");
        for (int i = 0; vm_scene_key_name(d, i); i++)
            vm_scene_sb_add(&b, "%s%s", i ? "|" : "", vm_scene_key_name(d, i));
        if (d->type == T_NAME_LIST)
            vm_scene_sb_add(&b, ", or all|none");
        break;
    case T_PATH:
        vm_scene_sb_add(&b, "path");
        break;
    case T_EDGES:
        vm_scene_sb_add(&b, "edges k,i-k,i ...");
        break;
    case T_FIELD:
        vm_scene_sb_add(&b, "FILE.csv|FILE.h5:/dataset");
        break;
    }
}

void vm_scene_print_keys(FILE *stream)
{
    vm_scene_registry_init();
    const char *section = "";
    for (int k = 0; k < vm_scene_n_keys; k++) {
        const key_def *d = vm_scene_keys + k;
        char spec[384], head[96];
        if (strcmp(d->section, section) != 0) {
            section = d->section;
            fprintf(stream, "%s[%s]\n", k ? "\n" : "", section);
        }
        spec_text(d, spec, sizeof spec);
        snprintf(head, sizeof head, "%s = %s", d->key, d->def ? d->def : "");
        if (strlen(spec) > 22) /* a long list of names: help on its own line */
            fprintf(stream, "  %-26s %s\n  %-26s %-22s %s\n", head, spec, "", "", d->help);
        else
            fprintf(stream, "  %-26s %-22s %s\n", head, spec, d->help);
    }
    fprintf(stream, "\nPaths are relative to the file that names them (--set: to the current "
                    "directory).\nThe scene's [design] keys override those of its design file; "
                    "--set overrides both.\n");
}

