/* Reading scene and design files (through libinih with our own line counting) and --set
 * overrides into per-level text slots, each value checked alone as it is read so errors
 * come in line order (see scene_registry.h). */
#include "io/scene_registry.h"
#include "scene_internal.h"

#include <ctype.h>
#include <ini.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

const char *const vm_scene_level_names[] = {"design file", "scene", "--set"};




/* Location prefix of key k's entry at `level`: "FILE:LINE: [s] k = v" or "--set s.k=v". */
void vm_scene_where(const scene_full *sf, int k, int level, char *out, size_t n)
{
    const key_def *d = vm_scene_keys + k;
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

vm_status vm_scene_fail_at(const scene_full *sf, int k, int level, vm_status st, vm_error *err,
                           const char *fmt, ...)
{
    char loc[512], why[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    vm_scene_where(sf, k, level, loc, sizeof loc);
    return vm_error_set(err, st, "%s: %s", loc, why);
}

/* A value-check failure, with the allowed values. */
vm_status vm_scene_fail_value(const scene_full *sf, int k, int level, const char *why, vm_error *err)
{
    char allowed[384];
    vm_scene_key_allowed(vm_scene_keys + k, allowed, sizeof allowed);
    return vm_scene_fail_at(sf, k, level, VM_ERR_INVALID, err, "%s (allowed: %s)", why, allowed);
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
    if (vm_scene_key_check(vm_scene_keys + k, r->sf->slots[k][r->level].text, why, sizeof why) != VM_OK) {
        r->src.err_line = r->sf->slots[k][r->level].line;
        return r->src.st = vm_scene_fail_value(r->sf, k, r->level, why, r->src.err);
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
        strcmp(name, vm_scene_keys[r->prev_key].key) == 0 && strcmp(section, vm_scene_keys[r->prev_key].section) == 0) {
        const int k = r->prev_key;
        slot *s = &sf->slots[k][r->level];
        if (vm_scene_keys[k].type != T_INT_LIST && vm_scene_keys[k].type != T_EDGES && vm_scene_keys[k].type != T_NAME_LIST) {
            return vm_ini_fail(&r->src, VM_ERR_PARSE,
                               "%s:%d: indented line '%s' reads as a continuation of [%s] %s (line %d), "
                               "which takes one value; remove the leading white space",
                               r->src.file, r->src.line, value, section, name, s->line);
        }
        const size_t a = strlen(s->text), b = strlen(value);
        char *t = realloc(s->text, a + b + 2);
        if (!t) {
            return vm_ini_fail(&r->src, VM_ERR_NOMEM, "out of memory reading %s", r->src.file);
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
        return vm_ini_fail(&r->src, VM_ERR_PARSE, "%s:%d: %s = %s: key outside any section; put it "
                           "under a [section] header",
                           r->src.file, r->src.line, name, value);
    }
    if (!vm_scene_is_section(section) || (r->level == LV_DESIGN && strcmp(section, "design") != 0)) {
        char list[256];
        strbuf b = {list, 0, sizeof list};
        list[0] = '\0';
        if (r->level == LV_DESIGN)
            vm_scene_sb_add(&b, "design (a design file holds only [design])");
        else
            for (int s = 0; vm_scene_section_names[s]; s++)
                vm_scene_sb_add(&b, "%s%s", s ? ", " : "", vm_scene_section_names[s]);
        return vm_ini_fail(&r->src, VM_ERR_PARSE, "%s:%d: [%s] %s = %s: unknown section [%s] (allowed: %s)",
                           r->src.file, r->src.line, section, name, value, section, list);
    }
    const int k = vm_scene_key_find(section, name);
    if (k < 0 || (r->level == LV_DESIGN && strcmp(name, "file") == 0)) {
        char list[512], hint[96] = "";
        strbuf b = {list, 0, sizeof list};
        list[0] = '\0';
        for (int j = 0; j < vm_scene_n_keys; j++)
            if (strcmp(vm_scene_keys[j].section, section) == 0 &&
                !(r->level == LV_DESIGN && strcmp(vm_scene_keys[j].key, "file") == 0)) {
                vm_scene_sb_add(&b, "%s%s", b.n ? ", " : "", vm_scene_keys[j].key);
                if (strcasecmp(vm_scene_keys[j].key, name) == 0)
                    snprintf(hint, sizeof hint, "; did you mean '%s'? keys are case-sensitive",
                             vm_scene_keys[j].key);
            }
        return vm_ini_fail(&r->src, VM_ERR_PARSE, "%s:%d: [%s] %s = %s: unknown key%s%s (allowed: %s)",
                           r->src.file, r->src.line, section, name, value,
                           k >= 0 ? " in a design file, which cannot name another design file" : "",
                           hint, list);
    }
    slot *s = &sf->slots[k][r->level];
    if (s->text) {
        return vm_ini_fail(&r->src, VM_ERR_PARSE,
                           "%s:%d: [%s] %s = %s: key given twice in this file (first on line %d); "
                           "keep one",
                           r->src.file, r->src.line, section, name, value, s->line);
    }
    s->text = strdup(value);
    s->file = r->src.file;
    s->line = r->src.line;
    if (!s->text) {
        return vm_ini_fail(&r->src, VM_ERR_NOMEM, "out of memory reading %s", r->src.file);
    }
    r->prev_key = k;
    r->prev_line = r->src.line;
    if (vm_scene_keys[k].type == T_INT_LIST || vm_scene_keys[k].type == T_EDGES || vm_scene_keys[k].type == T_NAME_LIST)
        r->pending_list = k;
    else if (check_slot(r, k) != VM_OK)
        return 0;
    return 1;
}

vm_status vm_scene_read_ini(scene_full *sf, int level, const char *file, const char *context,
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

vm_status vm_scene_apply_override(scene_full *sf, const char *arg, vm_error *err)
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
    const int k = vm_scene_key_find(section, key);
    if (k < 0) {
        char list[512];
        strbuf b = {list, 0, sizeof list};
        list[0] = '\0';
        for (int j = 0; j < vm_scene_n_keys; j++)
            if (strcmp(vm_scene_keys[j].section, section) == 0)
                vm_scene_sb_add(&b, "%s%s", b.n ? ", " : "", vm_scene_keys[j].key);
        if (!vm_scene_is_section(section)) {
            b.n = 0;
            list[0] = '\0';
            for (int s = 0; vm_scene_section_names[s]; s++)
                vm_scene_sb_add(&b, "%s%s", s ? ", " : "", vm_scene_section_names[s]);
            return vm_error_set(err, VM_ERR_PARSE, "--set %s: unknown section [%s] (allowed: %s)", arg,
                                section, list);
        }
        return vm_error_set(err, VM_ERR_PARSE, "--set %s: unknown key %s.%s (allowed: %s)", arg, section,
                            key, list);
    }
    slot *s = &sf->slots[k][LV_SET];
    free(s->text); /* a repeated --set: the last one wins */
    s->text = strndup(v, nv);
    s->file = NULL;
    s->line = 0;
    if (!s->text)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    char why[384];
    if (vm_scene_key_check(vm_scene_keys + k, s->text, why, sizeof why) != VM_OK)
        return vm_scene_fail_value(sf, k, LV_SET, why, err);
    return VM_OK;
}

