/* Scene and design files: the key registry, reading INI files through libinih with our own
 * line counting, checking every value, and filling the plain vm_scene struct.
 *
 * Values are collected per key at three levels (design file, scene file, --set), each level
 * checked on its own as it is read so errors come in line order; the winner of every key is
 * then converted and the cross-key rules applied, each error naming the entry that broke it. */
#include "veinmorph/scene.h"
#include "ini_source.h"
#include "scene_internal.h"

#include <ctype.h>
#include <errno.h>
#include <ini.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

/* ---------------------------------------------------------------- name lists */

/* The flow integrators, in one place. "auto" leaves the choice to the flow library (its
 * fastest accurate default); change INTEGRATOR_DEFAULT to make another name the default. */
#define INTEGRATOR_DEFAULT "auto"
static const char *const integrator_names[] = {
    "auto", "euler", "backward_euler", "crank_nicolson", "bdf2", "exact", "chebyshev", NULL,
};
static const char *const initial_names[] = {"empty", "zero_pressure", NULL};
static const char *const minimizer_names[] = {"newton", "lbfgs", NULL};
static const char *const contact_names[] = {"none", "barrier", NULL};
static const char *const on_failure_names[] = {"continue", "stop", NULL};
static const char *const bool_true[] = {"true", "yes", "on", "1", NULL};
static const char *const bool_false[] = {"false", "no", "off", "0", NULL};
/* In bit order of vm_store_field. */
static const char *const store_names[] = {
    "pressure", "fluid", "relative_fluid", "positions", "gaussian_curvature", NULL,
};

const char *const *vm_scene_integrator_names(void)
{
    return integrator_names;
}

const char *vm_store_field_name(vm_store_field field)
{
    for (int b = 0; store_names[b]; b++)
        if ((unsigned)field == 1u << b)
            return store_names[b];
    return NULL;
}

/* ---------------------------------------------------------------- the registry */

typedef enum key_type {
    T_REAL, T_INT, T_BOOL, T_NAME, T_PATH, T_INT_LIST, T_EDGES, T_NAME_LIST, T_FIELD,
} key_type;

static const char *const type_names[] = {
    [T_REAL] = "real",       [T_INT] = "integer",    [T_BOOL] = "boolean",
    [T_NAME] = "name",       [T_PATH] = "path",      [T_INT_LIST] = "integers",
    [T_EDGES] = "edges",     [T_NAME_LIST] = "names", [T_FIELD] = "field",
};

enum {
    F_LO = 1 << 0,     /* value >= lo (or > lo with F_LO_OPEN) */
    F_LO_OPEN = 1 << 1,
    F_FAMILY = 1 << 2, /* names are the design families (design.c owns that list) */
    F_NO_FIELD = 1 << 3,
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

#define OFF(field) offsetof(vm_scene, field)
#define NONE 0, F_NO_FIELD

static const key_def keys[] = {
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

    {"flow", "C", T_REAL, "2", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.C), "capacitance per node"},
    {"flow", "Rc", T_REAL, "1", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.Rc),
     "resistance from a node to its capacitor"},
    {"flow", "Rp", T_REAL, "0.001", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.Rp),
     "resistance from the pressure source to the source node"},
    {"flow", "Pp", T_REAL, "1", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.Pp), "source pressure"},
    {"flow", "integrator", T_NAME, INTEGRATOR_DEFAULT, 0, 0, integrator_names, OFF(flow.integrator),
     "time integrator (auto: the flow library's default)"},
    {"flow", "dt", T_REAL, "0.01", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.dt),
     "time step; must divide output_every"},
    {"flow", "initial", T_NAME, "empty", 0, 0, initial_names, OFF(flow.initial),
     "empty: V(0) = 0; zero_pressure: the paper's P(0) = 0"},
    {"flow", "t_end", T_REAL, "100", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.t_end),
     "last output time"},
    {"flow", "output_every", T_REAL, "1", 0, F_LO | F_LO_OPEN, NULL, OFF(flow.output_every),
     "time between outputs; must divide t_end"},

    {"mechanics", "enabled", T_BOOL, "true", 0, 0, NULL, OFF(mechanics.enabled),
     "compute shapes (false: flow only)"},
    {"mechanics", "eps", T_REAL, "1", 0, F_LO | F_LO_OPEN, NULL, OFF(mechanics.eps),
     "stretching stiffness"},
    {"mechanics", "kappa", T_REAL, "0.093636", 0, F_LO, NULL, OFF(mechanics.kappa),
     "bending stiffness"},
    {"mechanics", "rho0", T_REAL, "1", 0, F_LO | F_LO_OPEN, NULL, OFF(mechanics.rho0),
     "rest length without fluid"},
    {"mechanics", "m", T_REAL, "1", 0, 0, NULL, OFF(mechanics.m),
     "rest-length growth per unit relative fluid"},
    {"mechanics", "minimizer", T_NAME, "newton", 0, 0, minimizer_names, OFF(mechanics.minimizer),
     "energy minimiser"},
    {"mechanics", "gtol", T_REAL, "1e-8", 0, F_LO | F_LO_OPEN, NULL, OFF(mechanics.gtol),
     "gradient-norm tolerance"},
    {"mechanics", "max_iter", T_INT, "200", 1, F_LO, NULL, OFF(mechanics.max_iter),
     "iterations per output time"},
    {"mechanics", "contact", T_NAME, "none", 0, 0, contact_names, OFF(mechanics.contact),
     "self-contact: none (the paper's energy) or barrier (Newton only)"},
    {"mechanics", "contact_gap", T_REAL, NULL, 0, F_LO | F_LO_OPEN, NULL,
     OFF(mechanics.contact_gap),
     "reach of the contact barrier (default: the thickness h = 2 sqrt(2 kappa / eps))"},
    {"mechanics", "seed", T_INT, "1", 0, F_LO, NULL, OFF(mechanics.seed),
     "seed of the initial out-of-plane perturbation"},
    {"mechanics", "perturbation", T_REAL, "1e-3", 0, F_LO, NULL, OFF(mechanics.perturbation),
     "amplitude of the initial out-of-plane perturbation"},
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
    {"output", "store", T_NAME_LIST, "all", 0, 0, store_names, 0,
     "per-time fields to keep"},
};

#define N_KEYS ((int)(sizeof keys / sizeof keys[0]))

static const char *const section_names[] = {
    "mesh", "design", "flow", "mechanics", "analysis", "output", NULL,
};

static int find_key(const char *section, const char *key)
{
    for (int k = 0; k < N_KEYS; k++)
        if (strcmp(keys[k].section, section) == 0 && strcmp(keys[k].key, key) == 0)
            return k;
    return -1;
}

static int known_section(const char *section)
{
    for (int s = 0; section_names[s]; s++)
        if (strcmp(section_names[s], section) == 0)
            return 1;
    return 0;
}

/* Name i of a name-typed key, NULL past the end. */
static const char *key_name_at(const key_def *k, int i)
{
    if (k->type == T_BOOL)
        return i < 4 ? bool_true[i] : i < 8 ? bool_false[i - 4] : NULL;
    if (k->flags & F_FAMILY)
        return vm_family_name((vm_family)i);
    return k->names ? k->names[i] : NULL;
}

/* ---------------------------------------------------------------- small text helpers */

typedef struct strbuf {
    char *s;
    size_t n, cap;
} strbuf;

static void sb_add(strbuf *b, const char *fmt, ...) VM_PRINTF(2, 3);

static void sb_add(strbuf *b, const char *fmt, ...)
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
static void allowed_text(const key_def *k, char *out, size_t cap)
{
    strbuf b = {out, 0, cap};
    out[0] = '\0';
    switch (k->type) {
    case T_REAL:
    case T_INT:
    case T_INT_LIST:
        if (k->flags & F_LO)
            sb_add(&b, "%s %s %g", k->type == T_INT_LIST ? "each" : k->type == T_INT ? "integer" : "real",
                   k->flags & F_LO_OPEN ? ">" : ">=", k->lo);
        else
            sb_add(&b, "any finite real");
        break;
    case T_BOOL:
        sb_add(&b, "true, false, yes, no, on, off, 1, 0");
        break;
    case T_NAME:
    case T_NAME_LIST:
        for (int i = 0; key_name_at(k, i); i++)
            sb_add(&b, "%s%s", i ? ", " : "", key_name_at(k, i));
        if (k->type == T_NAME_LIST)
            sb_add(&b, "; or all, none");
        break;
    case T_PATH:
        sb_add(&b, "a file path");
        break;
    case T_EDGES:
        sb_add(&b, "k,i-k,i k,i-k,i ... (neighbouring lattice nodes)");
        break;
    case T_FIELD:
        sb_add(&b, "FILE.csv or FILE.h5:/dataset");
        break;
    }
}

static char *dup_n(const char *s, size_t n)
{
    char *d = malloc(n + 1);
    if (d) {
        memcpy(d, s, n);
        d[n] = '\0';
    }
    return d;
}

static char *dup_s(const char *s)
{
    return dup_n(s, strlen(s));
}

/* Splits `text` at spaces/tabs (and commas when `commas`): token t of n is [*b, *e). */
static const char *next_token(const char *p, int commas, const char **end)
{
    while (*p && (isspace((unsigned char)*p) || (commas && *p == ',')))
        p++;
    if (!*p)
        return NULL;
    const char *q = p;
    while (*q && !isspace((unsigned char)*q) && !(commas && *q == ','))
        q++;
    *end = q;
    return p;
}

/* ---------------------------------------------------------------- value parsing */

/* Each parser fills `why` with what is wrong (no location) and returns VM_ERR_INVALID. */

static vm_status parse_real(const char *s, double *v, char *why, size_t n)
{
    if (!*s)
        return snprintf(why, n, "empty value"), VM_ERR_INVALID;
    for (const char *p = s; *p; p++)
        if (*p == 'x' || *p == 'X')
            return snprintf(why, n, "hexadecimal numbers are not accepted"), VM_ERR_INVALID;
    char *end;
    errno = 0;
    const double x = strtod(s, &end);
    if (end == s)
        return snprintf(why, n, "not a number"), VM_ERR_INVALID;
    if (*end)
        return snprintf(why, n, "unexpected '%s' after the number", end), VM_ERR_INVALID;
    if (errno == ERANGE)
        return snprintf(why, n, "beyond the range of double (magnitudes %g .. %g)", 2.2250738585072014e-308,
                        1.7976931348623157e308),
               VM_ERR_INVALID;
    if (!isfinite(x))
        return snprintf(why, n, "not a finite number"), VM_ERR_INVALID;
    *v = x == 0.0 ? 0.0 : x; /* -0 reads as 0 */
    return VM_OK;
}

static vm_status parse_int_n(const char *s, size_t len, int *v, char *why, size_t n)
{
    char tmp[64];
    if (len == 0)
        return snprintf(why, n, "empty value"), VM_ERR_INVALID;
    if (len >= sizeof tmp)
        return snprintf(why, n, "out of the range of int (%d .. %d)", INT_MIN, INT_MAX), VM_ERR_INVALID;
    memcpy(tmp, s, len);
    tmp[len] = '\0';
    char *end;
    errno = 0;
    const long x = strtol(tmp, &end, 10);
    if (end == tmp || *end)
        return snprintf(why, n, "'%s' is not an integer", tmp), VM_ERR_INVALID;
    if (errno == ERANGE || x < INT_MIN || x > INT_MAX)
        return snprintf(why, n, "out of the range of int (%d .. %d)", INT_MIN, INT_MAX), VM_ERR_INVALID;
    *v = (int)x;
    return VM_OK;
}

static vm_status check_lo(const key_def *k, double x, char *why, size_t n)
{
    if (!(k->flags & F_LO) || ((k->flags & F_LO_OPEN) ? x > k->lo : x >= k->lo))
        return VM_OK;
    snprintf(why, n, "must be %s %g", k->flags & F_LO_OPEN ? ">" : ">=", k->lo);
    return VM_ERR_INVALID;
}

/* One edge "k,i-k,i". */
static vm_status parse_edge(const char *b, const char *e, vm_lattice_edge *out)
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

static int count_tokens(const char *s, int commas)
{
    int n = 0;
    const char *e;
    for (const char *b = next_token(s, commas, &e); b; b = next_token(e, commas, &e))
        n++;
    return n;
}

/* Checks `s` as a value of key k, alone (cross-key rules come later). */
static vm_status check_value(const key_def *k, const char *s, char *why, size_t n)
{
    why[0] = '\0';
    if (!*s)
        return snprintf(why, n, "empty value"), VM_ERR_INVALID;
    switch (k->type) {
    case T_REAL: {
        double x;
        if (parse_real(s, &x, why, n) != VM_OK)
            return VM_ERR_INVALID;
        return check_lo(k, x, why, n);
    }
    case T_INT: {
        int x;
        if (parse_int_n(s, strlen(s), &x, why, n) != VM_OK)
            return VM_ERR_INVALID;
        return check_lo(k, x, why, n);
    }
    case T_BOOL:
    case T_NAME:
        for (int i = 0; key_name_at(k, i); i++)
            if (strcmp(s, key_name_at(k, i)) == 0)
                return VM_OK;
        return snprintf(why, n, "unknown %s", k->type == T_BOOL ? "boolean" : "name"), VM_ERR_INVALID;
    case T_PATH:
        return VM_OK;
    case T_INT_LIST: {
        const char *b, *e;
        int seen[VM_DESIGN_MAX_ROWS], count = 0;
        for (b = next_token(s, 1, &e); b; b = next_token(e, 1, &e)) {
            int x;
            if (count == VM_DESIGN_MAX_ROWS)
                return snprintf(why, n, "more than %d entries", VM_DESIGN_MAX_ROWS), VM_ERR_INVALID;
            if (parse_int_n(b, (size_t)(e - b), &x, why, n) != VM_OK)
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
        for (b = next_token(s, 0, &e); b; b = next_token(e, 0, &e)) {
            vm_lattice_edge le;
            j++;
            if (parse_edge(b, e, &le) != VM_OK)
                return snprintf(why, n, "edge %d '%.*s' is not k,i-k,i (e.g. 0,0-0,1)", j,
                                (int)(e - b), b),
                       VM_ERR_INVALID;
        }
        return VM_OK;
    }
    case T_NAME_LIST: {
        const char *b, *e;
        unsigned mask = 0;
        const int nt = count_tokens(s, 1);
        for (b = next_token(s, 1, &e); b; b = next_token(e, 1, &e)) {
            const size_t len = (size_t)(e - b);
            if ((len == 3 && strncmp(b, "all", 3) == 0) || (len == 4 && strncmp(b, "none", 4) == 0)) {
                if (nt > 1)
                    return snprintf(why, n, "'%.*s' must stand alone", (int)len, b), VM_ERR_INVALID;
                continue;
            }
            int found = -1;
            for (int i = 0; key_name_at(k, i); i++)
                if (strlen(key_name_at(k, i)) == len && strncmp(b, key_name_at(k, i), len) == 0)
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
    const int k = find_key(section, key);
    return k >= 0 && keys[k].type == T_PATH;
}

vm_status vm_scene_check_entry(const char *section, const char *key, const char *value,
                               char *why, size_t n)
{
    const int k = find_key(section, key);
    if (k < 0) {
        strbuf b = {why, 0, n};
        why[0] = '\0';
        if (!known_section(section)) {
            sb_add(&b, "unknown section [%s] (allowed: ", section);
            for (int s = 0; section_names[s]; s++)
                sb_add(&b, "%s%s", s ? ", " : "", section_names[s]);
        } else {
            sb_add(&b, "unknown key %s.%s (allowed: ", section, key);
            int first = 1;
            for (int j = 0; j < N_KEYS; j++)
                if (strcmp(keys[j].section, section) == 0) {
                    sb_add(&b, "%s%s", first ? "" : ", ", keys[j].key);
                    first = 0;
                }
        }
        sb_add(&b, ")");
        return VM_ERR_PARSE;
    }
    char w[384], allowed[384];
    if (check_value(keys + k, value, w, sizeof w) == VM_OK)
        return VM_OK;
    allowed_text(keys + k, allowed, sizeof allowed);
    snprintf(why, n, "%s (allowed: %s)", w, allowed);
    return VM_ERR_INVALID;
}

/* ---------------------------------------------------------------- the loader */

enum { LV_DESIGN, LV_SCENE, LV_SET, N_LEVELS };
static const char *const level_names[] = {"design file", "scene", "--set"};

typedef struct slot {
    char *text;       /* NULL: not given at this level */
    const char *file; /* file that gave it (owned by the scene); NULL for --set */
    int line;
} slot;

typedef struct scene_full {
    vm_scene pub; /* first, so a vm_scene * is a scene_full * */
    slot slots[N_KEYS][N_LEVELS];
    char *final_text[N_KEYS]; /* what vm_scene_param_get reports */
    int origin[N_KEYS];       /* winning level, or -1 for the default */
    char *design_path;        /* file names the slots point to */
    vm_lattice_edge *major;
    double *resistance;
} scene_full;

/* Location prefix of key k's entry at `level`: "FILE:LINE: [s] k = v" or "--set s.k=v". */
static void where(const scene_full *sf, int k, int level, char *out, size_t n)
{
    const key_def *d = keys + k;
    if (level < 0) {
        const char *def = sf->final_text[k] ? sf->final_text[k] : d->def ? d->def : "";
        snprintf(out, n, "%s%s[%s] %s = %s (default)", sf->pub.path ? sf->pub.path : "",
                 sf->pub.path ? ": " : "", d->section, d->key, def);
        return;
    }
    const slot *s = &sf->slots[k][level];
    if (level == LV_SET)
        snprintf(out, n, "--set %s.%s=%s", d->section, d->key, s->text);
    else
        snprintf(out, n, "%s:%d: [%s] %s = %s", s->file, s->line, d->section, d->key, s->text);
}

static vm_status fail_at(const scene_full *sf, int k, int level, vm_status st, vm_error *err,
                         const char *fmt, ...) VM_PRINTF(6, 7);
static vm_status fail_at(const scene_full *sf, int k, int level, vm_status st, vm_error *err,
                         const char *fmt, ...)
{
    char loc[512], why[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    where(sf, k, level, loc, sizeof loc);
    return vm_error_set(err, st, "%s: %s", loc, why);
}

/* A value-check failure, with the allowed values. */
static vm_status fail_value(const scene_full *sf, int k, int level, const char *why, vm_error *err)
{
    char allowed[384];
    allowed_text(keys + k, allowed, sizeof allowed);
    return fail_at(sf, k, level, VM_ERR_INVALID, err, "%s (allowed: %s)", why, allowed);
}

/* State of one scene or design file being read. */
typedef struct reader_ctx {
    vm_ini_source src;
    scene_full *sf;
    int level;
    int prev_key, prev_line; /* last key handled, for continuation lines */
    int pending_list; /* list key whose value may still continue, or -1 */
} reader_ctx;

static vm_status check_slot(reader_ctx *r, int k)
{
    char why[384];
    if (check_value(keys + k, r->sf->slots[k][r->level].text, why, sizeof why) != VM_OK) {
        r->src.err_line = r->sf->slots[k][r->level].line;
        return r->src.st = fail_value(r->sf, k, r->level, why, r->src.err);
    }
    return VM_OK;
}

static int ini_handler_fn(void *user, const char *section, const char *name, const char *value)
{
    reader_ctx *r = user;
    scene_full *sf = r->sf;
    if (r->src.err_line)
        return 1;
    /* inih passes an indented line after a key as a continuation of that key. */
    if (r->src.indented && r->prev_key >= 0 && r->prev_line < r->src.line &&
        strcmp(name, keys[r->prev_key].key) == 0 && strcmp(section, keys[r->prev_key].section) == 0) {
        const int k = r->prev_key;
        slot *s = &sf->slots[k][r->level];
        if (keys[k].type != T_INT_LIST && keys[k].type != T_EDGES && keys[k].type != T_NAME_LIST) {
            r->src.err_line = r->src.line;
            r->src.st = vm_error_set(r->src.err, VM_ERR_PARSE,
                                 "%s:%d: indented line '%s' reads as a continuation of [%s] %s (line %d), "
                                 "which takes one value; remove the leading white space",
                                 r->src.file, r->src.line, value, section, name, s->line);
            return 0;
        }
        const size_t a = strlen(s->text), b = strlen(value);
        char *t = realloc(s->text, a + b + 2);
        if (!t) {
            r->src.err_line = r->src.line;
            r->src.st = vm_error_set(r->src.err, VM_ERR_NOMEM, "out of memory reading %s", r->src.file);
            return 0;
        }
        t[a] = ' ';
        memcpy(t + a + 1, value, b + 1);
        s->text = t;
        r->prev_line = r->src.line;
        return 1;
    }
    if (r->pending_list >= 0) {
        const int k = r->pending_list;
        r->pending_list = -1;
        if (check_slot(r, k) != VM_OK)
            return 1; /* reported at the list's own line, which is earlier */
    }
    if (!section[0]) {
        r->src.err_line = r->src.line;
        r->src.st = vm_error_set(r->src.err, VM_ERR_PARSE, "%s:%d: %s = %s: key outside any section; put it "
                                                   "under a [section] header",
                             r->src.file, r->src.line, name, value);
        return 0;
    }
    if (!known_section(section) || (r->level == LV_DESIGN && strcmp(section, "design") != 0)) {
        char list[256];
        strbuf b = {list, 0, sizeof list};
        list[0] = '\0';
        if (r->level == LV_DESIGN)
            sb_add(&b, "design (a design file holds only [design])");
        else
            for (int s = 0; section_names[s]; s++)
                sb_add(&b, "%s%s", s ? ", " : "", section_names[s]);
        r->src.err_line = r->src.line;
        r->src.st = vm_error_set(r->src.err, VM_ERR_PARSE, "%s:%d: [%s] %s = %s: unknown section [%s] (allowed: %s)",
                             r->src.file, r->src.line, section, name, value, section, list);
        return 0;
    }
    const int k = find_key(section, name);
    if (k < 0 || (r->level == LV_DESIGN && strcmp(name, "file") == 0)) {
        char list[512], hint[96] = "";
        strbuf b = {list, 0, sizeof list};
        list[0] = '\0';
        for (int j = 0; j < N_KEYS; j++)
            if (strcmp(keys[j].section, section) == 0 &&
                !(r->level == LV_DESIGN && strcmp(keys[j].key, "file") == 0)) {
                sb_add(&b, "%s%s", b.n ? ", " : "", keys[j].key);
                if (strcasecmp(keys[j].key, name) == 0)
                    snprintf(hint, sizeof hint, "; did you mean '%s'? keys are case-sensitive",
                             keys[j].key);
            }
        r->src.err_line = r->src.line;
        r->src.st = vm_error_set(r->src.err, VM_ERR_PARSE, "%s:%d: [%s] %s = %s: unknown key%s%s (allowed: %s)",
                             r->src.file, r->src.line, section, name, value,
                             k >= 0 ? " in a design file, which cannot name another design file" : "",
                             hint, list);
        return 0;
    }
    slot *s = &sf->slots[k][r->level];
    if (s->text) {
        r->src.err_line = r->src.line;
        r->src.st = vm_error_set(r->src.err, VM_ERR_PARSE,
                             "%s:%d: [%s] %s = %s: key given twice in this file (first on line %d); "
                             "keep one",
                             r->src.file, r->src.line, section, name, value, s->line);
        return 0;
    }
    s->text = dup_s(value);
    s->file = r->src.file;
    s->line = r->src.line;
    if (!s->text) {
        r->src.err_line = r->src.line;
        r->src.st = vm_error_set(r->src.err, VM_ERR_NOMEM, "out of memory reading %s", r->src.file);
        return 0;
    }
    r->prev_key = k;
    r->prev_line = r->src.line;
    if (keys[k].type == T_INT_LIST || keys[k].type == T_EDGES || keys[k].type == T_NAME_LIST)
        r->pending_list = k;
    else if (check_slot(r, k) != VM_OK)
        return 0;
    return 1;
}

static vm_status read_ini(scene_full *sf, int level, const char *file, const char *context,
                          vm_error *err)
{
    reader_ctx r = {.sf = sf, .level = level, .prev_key = -1, .pending_list = -1};
    vm_status st = vm_ini_open(&r.src, file, context, err);
    if (st != VM_OK)
        return st;
    const int rc = ini_parse_stream(vm_ini_line_reader, &r.src, ini_handler_fn, &r);
    if (!r.src.err_line && r.pending_list >= 0)
        check_slot(&r, r.pending_list);
    return vm_ini_close(&r.src, rc);
}

static vm_status apply_override(scene_full *sf, const char *arg, vm_error *err)
{
    const char *eq = strchr(arg, '=');
    const char *dot = strchr(arg, '.');
    if (!eq || !dot || dot > eq)
        return vm_error_set(err, VM_ERR_PARSE, "--set %s: expected SECTION.KEY=VALUE, e.g. flow.dt=0.005",
                            arg);
    char section[64], key[64];
    size_t ns = (size_t)(dot - arg), nk = (size_t)(eq - dot - 1);
    const char *ks = dot + 1;
    while (ns > 0 && isspace((unsigned char)*arg))
        arg++, ns--;
    while (ns > 0 && isspace((unsigned char)arg[ns - 1]))
        ns--;
    while (nk > 0 && isspace((unsigned char)ks[nk - 1]))
        nk--;
    snprintf(section, sizeof section, "%.*s", (int)ns, arg);
    snprintf(key, sizeof key, "%.*s", (int)nk, ks);
    const char *v = eq + 1;
    while (isspace((unsigned char)*v))
        v++;
    size_t nv = strlen(v);
    while (nv > 0 && isspace((unsigned char)v[nv - 1]))
        nv--;
    const int k = find_key(section, key);
    if (k < 0) {
        char list[512];
        strbuf b = {list, 0, sizeof list};
        list[0] = '\0';
        for (int j = 0; j < N_KEYS; j++)
            if (strcmp(keys[j].section, section) == 0)
                sb_add(&b, "%s%s", b.n ? ", " : "", keys[j].key);
        if (!known_section(section)) {
            b.n = 0;
            list[0] = '\0';
            for (int s = 0; section_names[s]; s++)
                sb_add(&b, "%s%s", s ? ", " : "", section_names[s]);
            return vm_error_set(err, VM_ERR_PARSE, "--set %s: unknown section [%s] (allowed: %s)", arg,
                                section, list);
        }
        return vm_error_set(err, VM_ERR_PARSE, "--set %s: unknown key %s.%s (allowed: %s)", arg, section,
                            key, list);
    }
    slot *s = &sf->slots[k][LV_SET];
    free(s->text); /* a repeated --set: the last one wins */
    s->text = dup_n(v, nv);
    s->file = NULL;
    s->line = 0;
    if (!s->text)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    char why[384];
    if (check_value(keys + k, s->text, why, sizeof why) != VM_OK)
        return fail_value(sf, k, LV_SET, why, err);
    return VM_OK;
}

/* ---------------------------------------------------------------- finishing */

static int winner(const scene_full *sf, int k)
{
    for (int l = N_LEVELS - 1; l >= 0; l--)
        if (sf->slots[k][l].text)
            return l;
    return -1;
}

#define KEY(s, k) find_key(s, k)

/* The winning text of key k, or its default (NULL when unset). */
static const char *value_of(const scene_full *sf, int k)
{
    const int l = winner(sf, k);
    return l >= 0 ? sf->slots[k][l].text : keys[k].def;
}

static int given(const scene_full *sf, const char *section, const char *key)
{
    return winner(sf, KEY(section, key)) >= 0;
}

/* Makes path key k's winning value an owned, resolved path; NULL when unset. */
static vm_status resolved_path(scene_full *sf, int k, char **out, vm_error *err)
{
    const int l = winner(sf, k);
    *out = NULL;
    if (l < 0)
        return VM_OK;
    const slot *s = &sf->slots[k][l];
    const char *text = s->text;
    char buf[4096];
    if (keys[k].type == T_FIELD) {
        /* Only the file part is a path. */
        const char *c = strstr(text, ".h5:"), *c5 = strstr(text, ".hdf5:");
        const size_t n = c ? (size_t)(c + 3 - text) : c5 ? (size_t)(c5 + 5 - text) : strlen(text);
        snprintf(buf, sizeof buf, "%.*s", (int)n, text);
        text = buf;
    }
    *out = vm_ini_resolve_path(s->file, text);
    return *out ? VM_OK : vm_error_set(err, VM_ERR_NOMEM, "out of memory");
}

/* Fails with the naming entry's location when `path` cannot be opened for reading. */
static vm_status check_readable(const scene_full *sf, int k, const char *path, vm_error *err)
{
    FILE *f = fopen(path, "rb");
    if (f) {
        fclose(f);
        return VM_OK;
    }
    char reason[128];
    vm_ini_strerror(errno, reason, sizeof reason);
    return fail_at(sf, k, winner(sf, k), VM_ERR_IO, err, "cannot open %s: %s", path, reason);
}

/* Edges of the hexagonal patch (docs/model.md §1): each row's horizontal edges, and two edges
 * from every node of the shorter of two neighbouring rows to the longer. */
static long mesh_edge_count(int M, int H)
{
    long E = 0;
    for (int k = -H; k <= H; k++) {
        E += M - abs(k) - 1;
        if (k < H) {
            const int shorter = M - (abs(k) > abs(k + 1) ? abs(k) : abs(k + 1));
            E += 2L * shorter;
        }
    }
    return E;
}

static int on_mesh(const vm_scene_mesh *m, int k, int i)
{
    return abs(k) <= m->half_rows && i >= 0 && i <= m->midline - 1 - abs(k);
}

/* Neighbours on the lattice: x = i + |k|/2, so 2x = 2i + |k|. */
static int neighbours(int k0, int i0, int k1, int i1)
{
    const int dx2 = (2 * i0 + abs(k0)) - (2 * i1 + abs(k1));
    if (k0 == k1)
        return abs(i0 - i1) == 1;
    return abs(k0 - k1) == 1 && abs(dx2) == 1;
}

/* The resistance CSV: numbers separated by commas, spaces or newlines; '#' starts a comment
 * line. Exactly one positive finite value per mesh edge. */
static vm_status load_resistances(scene_full *sf, int k, const char *path, long n_edges, vm_error *err)
{
    char *buf;
    size_t len;
    char ctx[512];
    where(sf, k, winner(sf, k), ctx, sizeof ctx);
    vm_status st = vm_ini_read_file(path, ctx, &buf, &len, err);
    if (st != VM_OK)
        return st;
    sf->resistance = malloc(sizeof(double) * (size_t)(n_edges > 0 ? n_edges : 1));
    if (!sf->resistance) {
        free(buf);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for %ld resistances", n_edges);
    }
    long count = 0;
    int line = 1;
    size_t p = 0;
    while (p < len && st == VM_OK) {
        size_t q = p;
        while (q < len && buf[q] != '\n')
            q++;
        char row[4096];
        snprintf(row, sizeof row, "%.*s", (int)(q - p), buf + p);
        const char *b, *e;
        if (row[strspn(row, " \t\r")] != '#')
            for (b = next_token(row, 1, &e); b && st == VM_OK; b = next_token(e, 1, &e)) {
                char num[128], why[256];
                double x;
                snprintf(num, sizeof num, "%.*s", (int)(e - b), b);
                if (parse_real(num, &x, why, sizeof why) != VM_OK || !(x > 0)) {
                    st = vm_error_set(err, VM_ERR_INVALID, "%s:%d: resistance %ld '%s': %s (allowed: real > 0)",
                                      path, line, count + 1, num, x > 0 ? why : "must be > 0");
                    break;
                }
                if (count < n_edges)
                    sf->resistance[count] = x;
                count++;
            }
        p = q + 1;
        line++;
    }
    free(buf);
    if (st == VM_OK && count != n_edges)
        st = fail_at(sf, k, winner(sf, k), VM_ERR_INVALID, err,
                     "%s holds %ld resistances; the mesh (midline %d, half_rows %d) has %ld edges",
                     path, count, sf->pub.mesh.midline, sf->pub.mesh.half_rows, n_edges);
    return st;
}

/* a / b is an integer within a relative 1e-9 (times expressed in decimal, such as 0.01, are
 * not exact in binary, so an exact test would refuse t_end = 100, dt = 0.01). */
static int divides(double b, double a, double *q)
{
    *q = a / b;
    return fabs(*q - nearbyint(*q)) <= 1e-9 * fmax(1.0, fabs(*q));
}

static vm_status finish(scene_full *sf, vm_error *err)
{
    vm_scene *sc = &sf->pub;
    vm_status st = VM_OK;
    char why[384];

    /* Scalars by offset, from the winning text or the default. */
    for (int k = 0; k < N_KEYS; k++) {
        const key_def *d = keys + k;
        const char *text = value_of(sf, k);
        sf->origin[k] = winner(sf, k);
        if (!text || (d->flags & F_NO_FIELD))
            continue;
        char *field = (char *)sc + d->offset;
        switch (d->type) {
        case T_REAL:
            if (parse_real(text, (double *)(void *)field, why, sizeof why) != VM_OK)
                return fail_value(sf, k, sf->origin[k], why, err);
            break;
        case T_INT:
            if (parse_int_n(text, strlen(text), (int *)(void *)field, why, sizeof why) != VM_OK)
                return fail_value(sf, k, sf->origin[k], why, err);
            break;
        case T_BOOL: {
            int v = 0;
            for (int i = 0; bool_true[i]; i++)
                v |= strcmp(text, bool_true[i]) == 0;
            *(int *)(void *)field = v;
            break;
        }
        case T_NAME:
            if (d->flags & F_FAMILY) {
                if (vm_family_from_name(text, &sc->design.family) != VM_OK)
                    return fail_value(sf, k, sf->origin[k], "unknown name", err);
            } else {
                for (int i = 0; d->names[i]; i++)
                    if (strcmp(text, d->names[i]) == 0)
                        *(const char **)(void *)field = d->names[i];
            }
            break;
        default:
            break;
        }
    }

    /* Mesh. */
    const int k_h = KEY("mesh", "half_rows"), k_m = KEY("mesh", "midline");
    if (sc->mesh.half_rows >= sc->mesh.midline) {
        const int k = sf->origin[k_h] >= sf->origin[k_m] ? k_h : k_m;
        return fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                       "half_rows = %d must be < midline = %d (allowed: half_rows 0 .. %d)",
                       sc->mesh.half_rows, sc->mesh.midline, sc->mesh.midline - 1);
    }

    /* Design: keys that apply to each family, then the lists. */
    vm_design_params *p = &sc->design;
    const vm_family fam = p->family;
    const char *fname = vm_family_name(fam);
    static const struct {
        const char *key;
        unsigned families; /* bit per vm_family */
    } applies[] = {
        {"R", 1u << VM_FAMILY_UNIFORM},
        {"spine", 1u << VM_FAMILY_FORK},
        {"rows", 1u << VM_FAMILY_FORK | 1u << VM_FAMILY_LOOP},
        {"spacing", 1u << VM_FAMILY_LEAF | 1u << VM_FAMILY_LOOP},
        {"major", 1u << VM_FAMILY_EXPLICIT},
        {"resistance_file", 1u << VM_FAMILY_EXPLICIT},
    };
    for (size_t a = 0; a < sizeof applies / sizeof applies[0]; a++) {
        const int k = KEY("design", applies[a].key);
        if (winner(sf, k) >= 0 && !(applies[a].families & (1u << fam))) {
            char fams[128];
            strbuf b = {fams, 0, sizeof fams};
            fams[0] = '\0';
            for (int f = 0; vm_family_name((vm_family)f); f++)
                if (applies[a].families & (1u << f))
                    sb_add(&b, "%s%s", b.n ? ", " : "", vm_family_name((vm_family)f));
            return fail_at(sf, k, winner(sf, k), VM_ERR_INVALID, err,
                           "%s applies only to family %s, and family is %s; remove it", applies[a].key,
                           fams, fname);
        }
    }
    const int k_fam = KEY("design", "family");
    if ((fam == VM_FAMILY_LEAF || fam == VM_FAMILY_LOOP) && !given(sf, "design", "spacing"))
        return fail_at(sf, k_fam, sf->origin[k_fam], VM_ERR_INVALID, err,
                       "family %s needs spacing (integer >= 1)", fname);
    if (fam == VM_FAMILY_LOOP && !given(sf, "design", "rows"))
        return fail_at(sf, k_fam, sf->origin[k_fam], VM_ERR_INVALID, err,
                       "family loop needs rows (|k| of the rows that close the loops)");
    if (fam == VM_FAMILY_EXPLICIT && given(sf, "design", "major") == given(sf, "design", "resistance_file"))
        return fail_at(sf, k_fam, sf->origin[k_fam], VM_ERR_INVALID, err,
                       "family explicit needs exactly one of major (edge list) and resistance_file");
    /* A uniform design without R takes R0, and a uniform network's R is its own reference. */
    if (fam == VM_FAMILY_UNIFORM) {
        if (!given(sf, "design", "R"))
            p->R = p->R0;
        p->R0 = p->R;
    }

    const int k_rows = KEY("design", "rows");
    if (winner(sf, k_rows) >= 0) {
        const char *b, *e;
        p->n_rows = 0;
        for (b = next_token(value_of(sf, k_rows), 1, &e); b; b = next_token(e, 1, &e)) {
            int x = 0;
            parse_int_n(b, (size_t)(e - b), &x, why, sizeof why);
            if (x > sc->mesh.half_rows)
                return fail_at(sf, k_rows, winner(sf, k_rows), VM_ERR_INVALID, err,
                               "row %d is not on the mesh (allowed: 0 .. half_rows = %d)", x,
                               sc->mesh.half_rows);
            p->rows[p->n_rows++] = x;
        }
    }

    const int k_major = KEY("design", "major");
    if (winner(sf, k_major) >= 0) {
        const char *text = value_of(sf, k_major), *b, *e;
        const int n = count_tokens(text, 0);
        sf->major = malloc(sizeof(vm_lattice_edge) * (size_t)(n > 0 ? n : 1));
        if (!sf->major)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory for %d edges", n);
        int j = 0;
        for (b = next_token(text, 0, &e); b; b = next_token(e, 0, &e), j++) {
            vm_lattice_edge *le = sf->major + j;
            parse_edge(b, e, le);
            const char *bad = !on_mesh(&sc->mesh, le->k0, le->i0) ? "first end is not on the mesh"
                              : !on_mesh(&sc->mesh, le->k1, le->i1) ? "second end is not on the mesh"
                              : !neighbours(le->k0, le->i0, le->k1, le->i1) ? "its ends are not neighbours"
                                                                           : NULL;
            for (int q = 0; !bad && q < j; q++) {
                const vm_lattice_edge *o = sf->major + q;
                if ((o->k0 == le->k0 && o->i0 == le->i0 && o->k1 == le->k1 && o->i1 == le->i1) ||
                    (o->k0 == le->k1 && o->i0 == le->i1 && o->k1 == le->k0 && o->i1 == le->i0))
                    bad = "it is listed twice";
            }
            if (bad)
                return fail_at(sf, k_major, winner(sf, k_major), VM_ERR_INVALID, err,
                               "edge %d '%.*s': %s (mesh: |k| <= %d, 0 <= i <= %d - |k|; neighbours: "
                               "i +- 1 on a row, or x = i + |k|/2 within 1/2 on the next row)",
                               j + 1, (int)(e - b), b, bad, sc->mesh.half_rows, sc->mesh.midline - 1);
        }
        p->n_major_edges = n;
        p->major_edges = sf->major;
    }

    if ((st = resolved_path(sf, KEY("design", "file"), &sc->design_file, err)) != VM_OK)
        return st;
    const int k_res = KEY("design", "resistance_file");
    if ((st = resolved_path(sf, k_res, &sc->resistance_file, err)) != VM_OK)
        return st;
    if (sc->resistance_file) {
        st = load_resistances(sf, k_res, sc->resistance_file,
                              mesh_edge_count(sc->mesh.midline, sc->mesh.half_rows), err);
        if (st != VM_OK)
            return st;
        p->edge_resistance = sf->resistance;
    }

    /* Flow times. */
    vm_scene_flow *fl = &sc->flow;
    const int k_dt = KEY("flow", "dt"), k_oe = KEY("flow", "output_every"), k_te = KEY("flow", "t_end");
    double q;
    if (fl->output_every > fl->t_end)
        return fail_at(sf, sf->origin[k_oe] >= 0 ? k_oe : k_te, sf->origin[sf->origin[k_oe] >= 0 ? k_oe : k_te],
                       VM_ERR_INVALID, err, "output_every = %g must be <= t_end = %g",
                       fl->output_every, fl->t_end);
    if (!divides(fl->output_every, fl->t_end, &q))
        return fail_at(sf, sf->origin[k_te] >= 0 ? k_te : k_oe, sf->origin[sf->origin[k_te] >= 0 ? k_te : k_oe],
                       VM_ERR_INVALID, err,
                       "t_end = %g is not a whole number of output_every = %g (ratio %.9g; "
                       "allowed: an integer within 1e-9 relative)",
                       fl->t_end, fl->output_every, q);
    if (q + 1 > INT_MAX)
        return fail_at(sf, k_oe, sf->origin[k_oe], VM_ERR_INVALID, err,
                       "t_end / output_every = %g outputs is more than %d; raise output_every", q,
                       INT_MAX - 1);
    fl->n_outputs = (int)nearbyint(q) + 1;
    if (fl->dt > fl->output_every)
        return fail_at(sf, sf->origin[k_dt] >= 0 ? k_dt : k_oe, sf->origin[sf->origin[k_dt] >= 0 ? k_dt : k_oe],
                       VM_ERR_INVALID, err, "dt = %g must be <= output_every = %g", fl->dt,
                       fl->output_every);
    if (!divides(fl->dt, fl->output_every, &q))
        return fail_at(sf, sf->origin[k_dt] >= 0 ? k_dt : k_oe, sf->origin[sf->origin[k_dt] >= 0 ? k_dt : k_oe],
                       VM_ERR_INVALID, err,
                       "output_every = %g is not a whole number of steps dt = %g (ratio %.9g; "
                       "allowed: an integer within 1e-9 relative)",
                       fl->output_every, fl->dt, q);

    /* Mechanics: the prescribed field. */
    vm_scene_mechanics *me = &sc->mechanics;
    const int k_ff = KEY("mechanics", "fluid_field");
    if ((st = resolved_path(sf, k_ff, &me->fluid_field_file, err)) != VM_OK)
        return st;
    if (me->fluid_field_file) {
        const char *text = value_of(sf, k_ff);
        const char *c = strstr(text, ".h5:"), *c5 = strstr(text, ".hdf5:");
        const char *colon = c ? c + 3 : c5 ? c5 + 5 : NULL;
        if (colon && !(me->fluid_field_dataset = dup_s(colon + 1)))
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        if ((st = check_readable(sf, k_ff, me->fluid_field_file, err)) != VM_OK)
            return st;
        if (!me->enabled)
            return fail_at(sf, k_ff, sf->origin[k_ff], VM_ERR_INVALID, err,
                           "a prescribed fluid field only feeds the mechanics, and "
                           "mechanics.enabled = false; enable the mechanics or remove fluid_field");
    }

    /* Contact: the gap defaults to the sheet's thickness; the barrier needs Newton. */
    if (!given(sf, "mechanics", "contact_gap"))
        me->contact_gap = 2.0 * sqrt(2.0 * me->kappa / me->eps);
    if (strcmp(me->contact, "barrier") == 0 && strcmp(me->minimizer, "newton") != 0) {
        const int k_c = KEY("mechanics", "contact"), k_m = KEY("mechanics", "minimizer");
        const int k = sf->origin[k_c] >= sf->origin[k_m] ? k_c : k_m;
        return fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                       "contact = barrier needs minimizer = newton (L-BFGS takes steps the "
                       "collision check cannot bound); minimizer is %s",
                       me->minimizer);
    }
    if (strcmp(me->contact, "barrier") == 0 && !(me->contact_gap > 0)) {
        const int k = KEY("mechanics", "kappa");
        return fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                       "contact = barrier: the default contact_gap is the thickness "
                       "h = 2 sqrt(2 kappa / eps), which kappa = %g makes 0; set contact_gap",
                       me->kappa);
    }

    /* Analysis window. */
    vm_scene_analysis *an = &sc->analysis;
    const int k_t0 = KEY("analysis", "regression_t_min"), k_t1 = KEY("analysis", "regression_t_max");
    if (an->regression_t_min > an->regression_t_max) {
        const int k = sf->origin[k_t0] >= sf->origin[k_t1] ? k_t0 : k_t1;
        return fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                       "regression_t_min = %g must be <= regression_t_max = %g", an->regression_t_min,
                       an->regression_t_max);
    }
    /* Output. */
    if ((st = resolved_path(sf, KEY("output", "file"), &sc->output.file, err)) != VM_OK)
        return st;
    {
        const char *text = value_of(sf, KEY("output", "store")), *b, *e;
        sc->output.store = 0;
        for (b = next_token(text, 1, &e); b; b = next_token(e, 1, &e)) {
            if ((size_t)(e - b) == 3 && strncmp(b, "all", 3) == 0)
                sc->output.store = VM_STORE_ALL;
            for (int i = 0; store_names[i]; i++)
                if (strlen(store_names[i]) == (size_t)(e - b) && strncmp(b, store_names[i], (size_t)(e - b)) == 0)
                    sc->output.store |= 1u << i;
        }
    }

    /* The parameter list: winning text, resolved paths, R's effective default. */
    for (int k = 0; k < N_KEYS; k++) {
        const char *text = value_of(sf, k);
        char *own = NULL;
        if (keys[k].type == T_PATH || keys[k].type == T_FIELD) {
            const char *path = k == KEY("design", "file") ? sc->design_file
                               : k == k_res ? sc->resistance_file
                               : k == k_ff ? me->fluid_field_file
                                           : sc->output.file;
            if (path && keys[k].type == T_FIELD && me->fluid_field_dataset) {
                own = malloc(strlen(path) + strlen(me->fluid_field_dataset) + 2);
                if (own)
                    sprintf(own, "%s:%s", path, me->fluid_field_dataset);
            } else {
                own = dup_s(path ? path : "");
            }
        } else if (!text && k == KEY("design", "R") && fam == VM_FAMILY_UNIFORM) {
            own = dup_s(value_of(sf, KEY("design", "R0")));
        } else {
            own = dup_s(text ? text : "");
        }
        if (!own)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        sf->final_text[k] = own;
    }
    return VM_OK;
}

void vm_scene_destroy(vm_scene *scene)
{
    if (!scene)
        return;
    scene_full *sf = (scene_full *)(void *)scene;
    for (int k = 0; k < N_KEYS; k++) {
        for (int l = 0; l < N_LEVELS; l++)
            free(sf->slots[k][l].text);
        free(sf->final_text[k]);
    }
    free(sf->design_path);
    free(sf->major);
    free(sf->resistance);
    free(scene->path);
    free(scene->design_file);
    free(scene->resistance_file);
    free(scene->mechanics.fluid_field_file);
    free(scene->mechanics.fluid_field_dataset);
    free(scene->output.file);
    free(sf);
}

vm_status vm_scene_load(const char *path, const char *const *overrides, int n_overrides,
                        vm_scene **out, vm_error *err)
{
    if (!out || (n_overrides > 0 && !overrides) || n_overrides < 0)
        return vm_error_set(err, VM_ERR_INVALID, "vm_scene_load: NULL argument");
    *out = NULL;
    scene_full *sf = calloc(1, sizeof *sf);
    if (!sf)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a scene");
    vm_status st = VM_OK;
    vm_design_params_default(&sf->pub.design);
    /* Keys without a default keep these values; the registry has the rest. */
    sf->pub.design.n_rows = 0;
    if (path) {
        if (!(sf->pub.path = dup_s(path))) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
            goto fail;
        }
        if ((st = read_ini(sf, LV_SCENE, sf->pub.path, NULL, err)) != VM_OK)
            goto fail;
    }
    for (int j = 0; j < n_overrides; j++)
        if ((st = apply_override(sf, overrides[j], err)) != VM_OK)
            goto fail;
    const int k_file = KEY("design", "file");
    const int l = winner(sf, k_file);
    if (l >= 0) {
        char ctx[512];
        where(sf, k_file, l, ctx, sizeof ctx);
        if (!(sf->design_path = vm_ini_resolve_path(sf->slots[k_file][l].file, sf->slots[k_file][l].text))) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
            goto fail;
        }
        if ((st = read_ini(sf, LV_DESIGN, sf->design_path, ctx, err)) != VM_OK)
            goto fail;
    }
    if ((st = finish(sf, err)) != VM_OK)
        goto fail;
    *out = &sf->pub;
    return VM_OK;
fail:
    vm_scene_destroy(&sf->pub);
    return st;
}

vm_status vm_scene_default(vm_scene **out, vm_error *err)
{
    return vm_scene_load(NULL, NULL, 0, out, err);
}

int vm_scene_n_params(const vm_scene *scene)
{
    (void)scene;
    return N_KEYS;
}

vm_status vm_scene_param_get(const vm_scene *scene, int index, vm_scene_param *out)
{
    if (!scene || !out || index < 0 || index >= N_KEYS)
        return VM_ERR_INVALID;
    const scene_full *sf = (const scene_full *)(const void *)scene;
    out->section = keys[index].section;
    out->key = keys[index].key;
    out->value = sf->final_text[index] ? sf->final_text[index] : "";
    out->given = sf->origin[index] >= 0;
    out->origin = sf->origin[index] >= 0 ? level_names[sf->origin[index]] : "default";
    return VM_OK;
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
        sb_add(&b, "%s", type_names[d->type]);
        if (d->flags & F_LO)
            sb_add(&b, " %s %g", d->flags & F_LO_OPEN ? ">" : ">=", d->lo);
        break;
    case T_BOOL:
        sb_add(&b, "true|false");
        break;
    case T_NAME:
    case T_NAME_LIST:
        if (d->type == T_NAME_LIST)
            sb_add(&b, "list of ");
        for (int i = 0; key_name_at(d, i); i++)
            sb_add(&b, "%s%s", i ? "|" : "", key_name_at(d, i));
        if (d->type == T_NAME_LIST)
            sb_add(&b, ", or all|none");
        break;
    case T_PATH:
        sb_add(&b, "path");
        break;
    case T_EDGES:
        sb_add(&b, "edges k,i-k,i ...");
        break;
    case T_FIELD:
        sb_add(&b, "FILE.csv|FILE.h5:/dataset");
        break;
    }
}

void vm_scene_print_keys(FILE *stream)
{
    const char *section = "";
    for (int k = 0; k < N_KEYS; k++) {
        const key_def *d = keys + k;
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
