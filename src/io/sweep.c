/* Sweep files: a list of scenes, or a base scene and the Cartesian product of varied keys,
 * expanded into cases (name, scene path, overrides) that the pipeline runs one by one. */
#include "ini_source.h"
#include "scene_internal.h"
#include "veinmorph/scene.h"

#include <ctype.h>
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

/* Words of a space-separated list: how many, and word t (0-based) with its length. */
static int count_words(const char *s)
{
    int n = 0;
    for (const char *p = s; *p;) {
        while (*p && isspace((unsigned char)*p))
            p++;
        if (!*p)
            break;
        n++;
        while (*p && !isspace((unsigned char)*p))
            p++;
    }
    return n;
}

static const char *word(const char *s, int t, size_t *len)
{
    const char *p = s;
    for (int n = 0;; n++) {
        while (*p && isspace((unsigned char)*p))
            p++;
        const char *b = p;
        while (*p && !isspace((unsigned char)*p))
            p++;
        if (n == t) {
            *len = (size_t)(p - b);
            return b;
        }
    }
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

    if (scenes) {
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
    } else {
        /* Check every varied key and value as a scene would, before multiplying them out. */
        long total = 1;
        const entry **vary = malloc(sizeof *vary * (size_t)(n_vary > 0 ? n_vary : 1));
        int *counts = malloc(sizeof *counts * (size_t)(n_vary > 0 ? n_vary : 1));
        vm_status st = vary && counts ? VM_OK : vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        int nv = 0;
        for (int j = 0; j < r->n && st == VM_OK; j++) {
            const entry *e = r->entries + j;
            if (!e->vary)
                continue;
            const char *dot = strchr(e->key, '.');
            char section[64], key[64];
            if (!dot) {
                st = vm_error_set(err, VM_ERR_PARSE,
                                  "%s:%d: [vary] %s = %s: expected SECTION.KEY, e.g. flow.Rp", file,
                                  e->line, e->key, e->value);
                break;
            }
            snprintf(section, sizeof section, "%.*s", (int)(dot - e->key), e->key);
            snprintf(key, sizeof key, "%s", dot + 1);
            const int n = count_words(e->value);
            for (int t = 0; t < n && st == VM_OK; t++) {
                size_t len;
                const char *w = word(e->value, t, &len);
                char val[1024], why[512];
                snprintf(val, sizeof val, "%.*s", (int)len, w);
                for (int q = 0; q < t; q++) {
                    size_t l2;
                    const char *w2 = word(e->value, q, &l2);
                    if (l2 == len && strncmp(w, w2, len) == 0) {
                        st = vm_error_set(err, VM_ERR_INVALID, "%s:%d: [vary] %s = %s: %s is listed twice",
                                          file, e->line, e->key, e->value, val);
                        break;
                    }
                }
                const vm_status cs = st == VM_OK ? vm_scene_check_entry(section, key, val, why, sizeof why)
                                                 : st;
                if (st == VM_OK && cs != VM_OK)
                    st = vm_error_set(err, cs, "%s:%d: [vary] %s = %s: value '%s': %s", file, e->line,
                                      e->key, e->value, val, why);
            }
            vary[nv] = e;
            counts[nv++] = n;
            total *= n;
            if (st == VM_OK && total > MAX_CASES)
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
        for (long c = 0; c < total && st == VM_OK; c++) {
            vm_sweep_case *k = sw->cases + sw->n_cases++;
            k->scene_path = strdup(base_path);
            k->overrides = calloc((size_t)(nv > 0 ? nv : 1), sizeof *k->overrides);
            k->values = calloc((size_t)(nv > 0 ? nv : 1), sizeof *k->values);
            size_t name_cap = strlen(base_stem) + 1;
            for (int v = 0; v < nv; v++)
                name_cap += strlen(vary[v]->key) + strlen(vary[v]->value) + 2;
            k->name = malloc(name_cap);
            if (!k->scene_path || !k->overrides || !k->values || !k->name) {
                st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                break;
            }
            strcpy(k->name, base_stem);
            /* Mixed radix, last key fastest. */
            long rest = c;
            int digit[64];
            for (int v = nv - 1; v >= 0; v--) {
                digit[v] = (int)(rest % counts[v]);
                rest /= counts[v];
            }
            for (int v = 0; v < nv && st == VM_OK; v++) {
                size_t len;
                const char *w = word(vary[v]->value, digit[v], &len);
                const size_t kl = strlen(vary[v]->key);
                const char *dot = strchr(vary[v]->key, '.');
                char section[64];
                snprintf(section, sizeof section, "%.*s", (int)(dot - vary[v]->key),
                         vary[v]->key);
                /* A varied path is relative to the sweep file, like the scenes it names;
                 * the case name takes only its stem. */
                char *resolved = NULL, *stem = NULL;
                if (vm_scene_key_is_path(section, dot + 1)) {
                    char *text = strndup(w, len);
                    resolved = text ? vm_ini_resolve_path(file, text) : NULL;
                    stem = resolved ? stem_of(resolved) : NULL;
                    free(text);
                    if (!stem) {
                        free(resolved);
                        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                        break;
                    }
                    w = resolved;
                    len = strlen(resolved);
                }
                k->overrides[v] = malloc(kl + len + 2);
                if (!k->overrides[v]) {
                    free(resolved);
                    free(stem);
                    st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                    break;
                }
                snprintf(k->overrides[v], kl + len + 2, "%s=%.*s", vary[v]->key, (int)len, w);
                /* The loader takes the checked value as it is, at its registry row. */
                k->values[v].key = vm_scene_key_index(section, dot + 1);
                k->values[v].text = k->overrides[v] + kl + 1;
                k->n_overrides++;
                char *end = k->name + strlen(k->name);
                if (stem)
                    snprintf(end, name_cap - (size_t)(end - k->name), "_%s=%s", dot + 1, stem);
                else
                    snprintf(end, name_cap - (size_t)(end - k->name), "_%s=%.*s", dot + 1,
                             (int)len, w);
                free(resolved);
                free(stem);
                for (char *p = end; *p; p++)
                    if (*p == '/')
                        *p = '_';
            }
        }
        free(base_path);
        free(base_stem);
        free(vary);
        free(counts);
        if (st != VM_OK)
            return st;
    }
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
