/* Sweep files: a list of scenes, or a base scene and the Cartesian product of varied keys,
 * expanded into cases (name, scene path, overrides) that the pipeline runs one by one. */
#include "ini_source.h"
#include "io/ini_value.h"
#include "scene_internal.h"
#include "veinmorph/scene.h"

#include <errno.h>
#include <ini.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* A sweep cannot run more cases than this: a typo in [vary] should not schedule a year. */
#define MAX_CASES 100000

typedef struct entry {
    int vary;    /* 0: [sweep], 1: [vary] */
    char *key;   /* "scenes", "base", or "section.key" */
    char *value;
    int line;
} entry;

typedef struct sweep_reader {
    vm_ini_source src;
    entry *entries;
    int n, cap;
    int prev; /* entry of the last key, for continuation lines; -1 before any */
} sweep_reader;

static int sweep_handler(void *user, const char *section, const char *name, const char *value)
{
    sweep_reader *r = user;
    vm_ini_source *src = &r->src;
    if (src->err_line)
        return 1;
    /* inih hands an indented line after a key back as a continuation of that key. */
    if (src->indented && r->prev >= 0 && r->entries[r->prev].line < src->line &&
        strcmp(r->entries[r->prev].key, name) == 0) {
        entry *e = r->entries + r->prev;
        if (!e->vary && strcmp(e->key, "base") == 0)
            return vm_ini_fail(src, VM_ERR_PARSE,
                               "%s:%d: indented line '%s' reads as a continuation of [sweep] base "
                               "(line %d), which takes one file; remove the leading white space",
                               src->file, src->line, value, e->line);
        const size_t a = strlen(e->value), b = strlen(value);
        char *t = realloc(e->value, a + b + 2);
        if (!t)
            return vm_ini_fail(src, VM_ERR_NOMEM, "out of memory reading %s", src->file);
        t[a] = ' ';
        memcpy(t + a + 1, value, b + 1);
        e->value = t;
        return 1;
    }
    const int vary = strcmp(section, "vary") == 0;
    if (!vary && strcmp(section, "sweep") != 0)
        return vm_ini_fail(src, VM_ERR_PARSE,
                           "%s:%d: [%s] %s = %s: unknown section [%s] in a sweep file (allowed: "
                           "sweep, vary)",
                           src->file, src->line, section, name, value, section);
    if (!vary && strcmp(name, "scenes") != 0 && strcmp(name, "base") != 0)
        return vm_ini_fail(src, VM_ERR_PARSE,
                           "%s:%d: [sweep] %s = %s: unknown key (allowed: scenes, base)", src->file,
                           src->line, name, value);
    for (int j = 0; j < r->n; j++)
        if (r->entries[j].vary == vary && strcmp(r->entries[j].key, name) == 0)
            return vm_ini_fail(src, VM_ERR_PARSE,
                               "%s:%d: [%s] %s = %s: key given twice in this file (first on line "
                               "%d); keep one",
                               src->file, src->line, section, name, value, r->entries[j].line);
    if (!value[0])
        return vm_ini_fail(src, VM_ERR_INVALID, "%s:%d: [%s] %s =: empty value", src->file, src->line,
                           section, name);
    if (r->n == r->cap) {
        const int cap = r->cap ? 2 * r->cap : 16;
        entry *e = realloc(r->entries, sizeof *e * (size_t)cap);
        if (!e)
            return vm_ini_fail(src, VM_ERR_NOMEM, "out of memory reading %s", src->file);
        r->entries = e;
        r->cap = cap;
    }
    entry *e = r->entries + r->n;
    e->vary = vary;
    e->line = src->line;
    e->key = strdup(name);
    e->value = strdup(value);
    if (!e->key || !e->value) {
        free(e->key);
        free(e->value);
        return vm_ini_fail(src, VM_ERR_NOMEM, "out of memory reading %s", src->file);
    }
    r->prev = r->n++;
    return 1;
}

void vm_sweep_destroy(vm_sweep *sweep)
{
    if (!sweep)
        return;
    for (int c = 0; c < sweep->n_cases; c++) {
        vm_sweep_case *k = sweep->cases + c;
        free(k->name);
        free(k->scene_path);
        for (int j = 0; j < k->n_overrides; j++)
            free(k->overrides[j]);
        free(k->overrides);
        free(k->values);
    }
    free(sweep->cases);
    free(sweep->path);
    free(sweep);
}

/* Words of a space-separated list (the INI layer's tokens): how many, and word t (0-based,
 * t < the count) with its length. */
static int count_words(const char *s)
{
    return vm_ini_count_tokens(s, 0);
}

static const char *word(const char *s, int t, size_t *len)
{
    const char *e = s, *b = NULL;
    for (int n = 0; n <= t; n++)
        b = vm_ini_token(e, 0, &e);
    *len = (size_t)(e - b);
    return b;
}

/* The file name without directory and ".ini". */
static char *stem_of(const char *path)
{
    const char *b = strrchr(path, '/');
    b = b ? b + 1 : path;
    size_t n = strlen(b);
    if (n > 4 && strcmp(b + n - 4, ".ini") == 0)
        n -= 4;
    char *s = malloc(n + 1);
    if (s) {
        memcpy(s, b, n);
        s[n] = '\0';
    }
    return s;
}

static vm_status check_file(const char *sweep_file, const entry *e, const char *path, vm_error *err)
{
    /* fopen succeeds on a folder, so ask for a regular file ("scenes = /" was a case named
     * "" whose scene was the root folder). */
    struct stat sb;
    FILE *f = fopen(path, "rb");
    if (f && (fstat(fileno(f), &sb) != 0 || !S_ISREG(sb.st_mode))) {
        fclose(f);
        return vm_error_set(err, VM_ERR_IO, "%s:%d: [sweep] %s = %s: %s is not a file", sweep_file,
                            e->line, e->key, e->value, path);
    }
    if (f) {
        fclose(f);
        return VM_OK;
    }
    char reason[128];
    vm_ini_strerror(errno, reason, sizeof reason);
    return vm_error_set(err, VM_ERR_IO, "%s:%d: [sweep] %s = %s: cannot open %s: %s", sweep_file, e->line,
                        e->key, e->value, path, reason);
}

/* The cases of `[sweep] scenes = a.ini b.ini ...`: one per file, named by its stem. */
static vm_status expand_scenes(vm_sweep *sw, const entry *scenes, vm_error *err)
{
    const char *file = sw->path;
    const int n = count_words(scenes->value);
    if (n > MAX_CASES)
        return vm_error_set(err, VM_ERR_INVALID, "%s:%d: %d scenes (allowed: at most %d)", file,
                            scenes->line, n, MAX_CASES);
    sw->cases = calloc((size_t)n, sizeof *sw->cases);
    if (!sw->cases)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for %d cases", n);
    for (int t = 0; t < n; t++) {
        size_t len;
        const char *w = word(scenes->value, t, &len);
        char name[4096];
        snprintf(name, sizeof name, "%.*s", (int)len, w);
        vm_sweep_case *c = sw->cases + sw->n_cases++;
        c->scene_path = vm_ini_resolve_path(file, name);
        c->name = c->scene_path ? stem_of(c->scene_path) : NULL;
        if (!c->name)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        vm_status st = check_file(file, scenes, c->scene_path, err);
        if (st != VM_OK)
            return st;
    }
    return VM_OK;
}

/* Checks one [vary] entry as a scene would check each of its values, before the values are
 * multiplied out; *n is the number of values. */
static vm_status check_vary(const char *file, const entry *e, int *n, vm_error *err)
{
    const char *dot = strchr(e->key, '.');
    char section[64], key[64];
    if (!dot)
        return vm_error_set(err, VM_ERR_PARSE, "%s:%d: [vary] %s = %s: expected SECTION.KEY, e.g. flow.Rp",
                            file, e->line, e->key, e->value);
    snprintf(section, sizeof section, "%.*s", (int)(dot - e->key), e->key);
    snprintf(key, sizeof key, "%s", dot + 1);
    *n = count_words(e->value);
    for (int t = 0; t < *n; t++) {
        size_t len;
        const char *w = word(e->value, t, &len);
        char val[1024], why[512];
        snprintf(val, sizeof val, "%.*s", (int)len, w);
        for (int q = 0; q < t; q++) {
            size_t l2;
            const char *w2 = word(e->value, q, &l2);
            if (l2 == len && strncmp(w, w2, len) == 0)
                return vm_error_set(err, VM_ERR_INVALID, "%s:%d: [vary] %s = %s: %s is listed twice",
                                    file, e->line, e->key, e->value, val);
        }
        const vm_status cs = vm_scene_check_entry(section, key, val, why, sizeof why);
        if (cs != VM_OK)
            return vm_error_set(err, cs, "%s:%d: [vary] %s = %s: value '%s': %s", file, e->line,
                                e->key, e->value, val, why);
    }
    return VM_OK;
}

/* Sets value `t` of the varied entry e as override v of case k, and appends "_key=value" to
 * the case's name (a path: its stem, relative to the sweep file like the scenes it names). */
static vm_status vary_value(vm_sweep_case *k, size_t name_cap, const char *file, const entry *e,
                            int v, int t, vm_error *err)
{
    size_t len;
    const char *w = word(e->value, t, &len);
    const size_t kl = strlen(e->key);
    const char *dot = strchr(e->key, '.');
    char section[64];
    snprintf(section, sizeof section, "%.*s", (int)(dot - e->key), e->key);
    char *resolved = NULL, *stem = NULL;
    if (vm_scene_key_is_path(section, dot + 1)) {
        char *text = strndup(w, len);
        resolved = text ? vm_ini_resolve_path(file, text) : NULL;
        stem = resolved ? stem_of(resolved) : NULL;
        free(text);
        if (!stem) {
            free(resolved);
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        }
        w = resolved;
        len = strlen(resolved);
    }
    k->overrides[v] = malloc(kl + len + 2);
    if (!k->overrides[v]) {
        free(resolved);
        free(stem);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    snprintf(k->overrides[v], kl + len + 2, "%s=%.*s", e->key, (int)len, w);
    /* The loader takes the checked value as it is, at its registry row. */
    k->values[v].key = vm_scene_key_index(section, dot + 1);
    k->values[v].text = k->overrides[v] + kl + 1;
    k->n_overrides++;
    char *end = k->name + strlen(k->name);
    if (stem)
        snprintf(end, name_cap - (size_t)(end - k->name), "_%s=%s", dot + 1, stem);
    else
        snprintf(end, name_cap - (size_t)(end - k->name), "_%s=%.*s", dot + 1, (int)len, w);
    free(resolved);
    free(stem);
    for (char *p = end; *p; p++)
        if (*p == '/')
            *p = '_';
    return VM_OK;
}

/* Case c of the product: digit v of c in mixed radix (last key fastest) picks the value of
 * varied entry v. */
static vm_status vary_case(vm_sweep_case *k, const char *file, const char *base_path,
                           const char *base_stem, const entry *const *vary, const int *counts, int nv,
                           long c, vm_error *err)
{
    k->scene_path = strdup(base_path);
    k->overrides = calloc((size_t)(nv > 0 ? nv : 1), sizeof *k->overrides);
    k->values = calloc((size_t)(nv > 0 ? nv : 1), sizeof *k->values);
    size_t name_cap = strlen(base_stem) + 1;
    for (int v = 0; v < nv; v++)
        name_cap += strlen(vary[v]->key) + strlen(vary[v]->value) + 2;
    k->name = malloc(name_cap);
    if (!k->scene_path || !k->overrides || !k->values || !k->name)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    strcpy(k->name, base_stem);
    long rest = c;
    int digit[64];
    for (int v = nv - 1; v >= 0; v--) {
        digit[v] = (int)(rest % counts[v]);
        rest /= counts[v];
    }
    vm_status st = VM_OK;
    for (int v = 0; v < nv && st == VM_OK; v++)
        st = vary_value(k, name_cap, file, vary[v], v, digit[v], err);
    return st;
}

/* The cases of `[sweep] base = scene.ini` and its [vary] keys: their Cartesian product. */
static vm_status expand_vary(vm_sweep *sw, const sweep_reader *r, const entry *base, int n_vary,
                             vm_error *err)
{
    const char *file = sw->path;
    long total = 1;
    const entry **vary = malloc(sizeof *vary * (size_t)(n_vary > 0 ? n_vary : 1));
    int *counts = malloc(sizeof *counts * (size_t)(n_vary > 0 ? n_vary : 1));
    vm_status st = vary && counts ? VM_OK : vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    int nv = 0;
    for (int j = 0; j < r->n && st == VM_OK; j++) {
        const entry *e = r->entries + j;
        if (!e->vary)
            continue;
        st = check_vary(file, e, &counts[nv], err);
        if (st != VM_OK)
            break;
        total *= counts[nv];
        vary[nv++] = e;
        if (total > MAX_CASES)
            st = vm_error_set(err, VM_ERR_INVALID,
                              "%s:%d: [vary] %s: the product reaches more than %d cases", file,
                              e->line, e->key, MAX_CASES);
    }
    char *base_path = st == VM_OK ? vm_ini_resolve_path(file, base->value) : NULL;
    char *base_stem = base_path ? stem_of(base_path) : NULL;
    if (st == VM_OK && !base_stem)
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    if (st == VM_OK)
        st = check_file(file, base, base_path, err);
    if (st == VM_OK && !(sw->cases = calloc((size_t)total, sizeof *sw->cases)))
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory for %ld cases", total);
    for (long c = 0; c < total && st == VM_OK; c++)
        st = vary_case(sw->cases + sw->n_cases++, file, base_path, base_stem, vary, counts, nv, c,
                       err);
    free(base_path);
    free(base_stem);
    free(vary);
    free(counts);
    return st;
}

static vm_status expand(vm_sweep *sw, sweep_reader *r, vm_error *err)
{
    const char *file = sw->path;
    const entry *scenes = NULL, *base = NULL;
    int n_vary = 0;
    for (int j = 0; j < r->n; j++) {
        const entry *e = r->entries + j;
        if (e->vary) {
            n_vary++;
            continue;
        }
        if (strcmp(e->key, "scenes") == 0)
            scenes = e;
        else
            base = e;
    }
    if (scenes && base)
        return vm_error_set(err, VM_ERR_INVALID,
                            "%s:%d: [sweep] %s = %s: give either scenes (line %d) or base (line %d), "
                            "not both",
                            file, scenes->line > base->line ? scenes->line : base->line,
                            scenes->line > base->line ? "scenes" : "base",
                            scenes->line > base->line ? scenes->value : base->value, scenes->line,
                            base->line);
    if (!scenes && !base)
        return vm_error_set(err, VM_ERR_INVALID,
                            "%s: a sweep needs [sweep] scenes = a.ini b.ini ... or [sweep] base = "
                            "scene.ini with a [vary] section",
                            file);
    if (n_vary > 64)
        return vm_error_set(err, VM_ERR_INVALID, "%s: %d varied keys (allowed: at most 64)", file,
                            n_vary);
    if (scenes && n_vary) {
        const entry *v = NULL;
        for (int j = 0; j < r->n && !v; j++)
            if (r->entries[j].vary)
                v = r->entries + j;
        return vm_error_set(err, VM_ERR_INVALID,
                            "%s:%d: [vary] %s = %s: [vary] applies to a base scene; use [sweep] base "
                            "= scene.ini instead of scenes",
                            file, v->line, v->key, v->value);
    }
    vm_status st = scenes ? expand_scenes(sw, scenes, err) : expand_vary(sw, r, base, n_vary, err);
    if (st != VM_OK)
        return st;
    /* Group names must be unique (two scenes with one stem, or a value repeated). */
    for (int a = 0; a < sw->n_cases; a++)
        for (int b = a + 1; b < sw->n_cases; b++)
            if (strcmp(sw->cases[a].name, sw->cases[b].name) == 0)
                return vm_error_set(err, VM_ERR_INVALID,
                                    "%s: two cases are named %s (%s and %s); result groups need "
                                    "distinct names",
                                    file, sw->cases[a].name, sw->cases[a].scene_path, sw->cases[b].scene_path);
    return VM_OK;
}

vm_status vm_sweep_load(const char *path, vm_sweep **out, vm_error *err)
{
    if (!path || !out)
        return vm_error_set(err, VM_ERR_INVALID, "vm_sweep_load: NULL argument");
    *out = NULL;
    vm_sweep *sw = calloc(1, sizeof *sw);
    if (!sw || !(sw->path = strdup(path))) {
        free(sw);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a sweep");
    }
    sweep_reader r = {.prev = -1};
    vm_status st = vm_ini_open(&r.src, sw->path, NULL, err);
    if (st == VM_OK) {
        const int rc = ini_parse_stream(vm_ini_line_reader, &r.src, sweep_handler, &r);
        st = vm_ini_close(&r.src, rc);
    }
    if (st == VM_OK)
        st = expand(sw, &r, err);
    for (int j = 0; j < r.n; j++) {
        free(r.entries[j].key);
        free(r.entries[j].value);
    }
    free(r.entries);
    if (st != VM_OK) {
        vm_sweep_destroy(sw);
        return st;
    }
    *out = sw;
    return VM_OK;
}

vm_status vm_sweep_case_load(const vm_sweep *sweep, int index, const char *const *overrides,
                             int n_overrides, vm_scene **out, vm_error *err)
{
    if (!sweep || !out || index < 0 || index >= sweep->n_cases || n_overrides < 0 ||
        (n_overrides > 0 && !overrides))
        return vm_error_set(err, VM_ERR_INVALID, "vm_sweep_case_load: bad argument");
    *out = NULL;
    const vm_sweep_case *c = sweep->cases + index;
    const vm_status st =
        vm_scene_load_values(c->scene_path, overrides, n_overrides, c->values, c->n_overrides, out, err);
    if (st != VM_OK)
        vm_error_prefix(err, "sweep case %s: ", c->name);
    return st;
}
