/* Inverse-design files (INI, through libinih with the scene reader's line-exact source):
 * the forward scene, the target, the search and its bounds, the output. Every value is
 * checked where it is read, so an error names the file, line and key. */
#include <ini.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/ini_source.h"
#include "io/ini_value.h"
#include "io/scene_internal.h"
#include "veinmorph/inverse_run.h"

static const char *const sections[] = {"scene", "target", "search", "bounds", "output", NULL};

/* Keys per section ("" ends a list); [bounds] takes any parameter name. */
static const char *const keys_scene[] = {"file", ""};
static const char *const keys_target[] = {"source", "preset", "amplitude", "periods", "file",
                                          "dataset", "times", "weights", ""};
static const char *const keys_search[] = {"space",   "family",    "segments",  "connect",
                                          "algorithm", "max_evals", "max_time",  "starts",
                                          "seed",    "cache",     "xtol_rel",  "initial_step",
                                          "warm_every", "continuation", "verify_every",
                                          "perturbation", "start", "levels", "restart",
                                          "move_limit", "prestage", "prestage_evals",
                                          "prestage_smooth", "prestage_mix", "max_cpu",
                                          "library", "prestage_from", ""};
static const char *const keys_output[] = {"file", "forward", ""};

typedef struct reader {
    vm_ini_source src;
    vm_inverse_config *cfg;
    const char *where;   /* "FILE:LINE" text for messages, or "--set" */
    char seen[64][48];   /* section.key given in this file, to refuse duplicates */
    int n_seen;
    int from_set;
    int algorithm_given; /* [search] algorithm was set (else the space's default) */
} reader;

static int in_list(const char *const *list, const char *s)
{
    for (int j = 0; list[j] && list[j][0]; j++)
        if (strcmp(list[j], s) == 0)
            return 1;
    return 0;
}

static void join_list(const char *const *list, char *out, size_t n)
{
    size_t len = 0;
    out[0] = '\0';
    for (int j = 0; list[j] && list[j][0] && len + 2 < n; j++)
        len += (size_t)snprintf(out + len, n - len, "%s%s", j ? ", " : "", list[j]);
}

/* An error at the entry in hand: "FILE:LINE: [s] k = v: what". */
static vm_status bad(reader *r, vm_status st, const char *section, const char *key,
                     const char *value, const char *what)
{
    if (r->from_set)
        return vm_error_set(r->src.err, st, "--set %s.%s=%s: %s", section, key, value, what);
    vm_ini_fail(&r->src, st, "%s:%d: [%s] %s = %s: %s", r->src.file, r->src.line, section, key,
                value, what);
    return st;
}

/* Values follow the scene files' rules (io/ini_value.h): hexadecimal, nan, inf and numbers
 * beyond double are refused. */
static int parse_real(const char *v, double *out)
{
    return vm_ini_real(v, out, NULL, 0) == VM_OK;
}

static int parse_int(const char *v, int lo, int hi, int *out)
{
    int x;
    if (vm_ini_int(v, strlen(v), &x, NULL, 0) != VM_OK || x < lo || x > hi)
        return 0;
    *out = x;
    return 1;
}

static int parse_bool(const char *v, int *out)
{
    return vm_ini_bool(v, out, NULL, 0) == VM_OK;
}

/* Space- or comma-separated reals; returns the count or -1 on a bad item or too many. */
static int parse_reals(const char *v, double *out, int max)
{
    return vm_ini_reals(v, out, max, NULL, 0);
}

static vm_status set_path(reader *r, char **dst, const char *value)
{
    free(*dst);
    *dst = r->from_set ? strdup(value) : vm_ini_resolve_path(r->src.file, value);
    return *dst ? VM_OK : vm_error_set(r->src.err, VM_ERR_NOMEM, "out of memory");
}

/* [bounds] NAME = LO HI: a search parameter's range (ratio: the two-level ratio's). */
static vm_status entry_bounds(reader *r, const char *section, const char *key, const char *value)
{
    vm_inverse_config *c = r->cfg;
    const int line = r->from_set ? 0 : r->src.line;
    double v[3];
    if (parse_reals(value, v, 3) != 2)
        return bad(r, VM_ERR_INVALID, section, key, value,
                   "expected two numbers LO HI (use LO = HI to fix the parameter)");
    if (v[0] > v[1])
        return bad(r, VM_ERR_INVALID, section, key, value,
                   "empty range: LO must not exceed HI");
    if (!strcmp(key, "ratio")) {
        if (v[0] < 1)
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "the ratio R_min / R_maj must be >= 1");
        c->space.ratio_lo = v[0];
        c->space.ratio_hi = v[1];
        return VM_OK;
    }
    int j = 0;
    while (j < c->n_bounds && strcmp(c->bounds[j].name, key) != 0)
        j++;
    if (j == VM_SPACE_MAX_DIM || strlen(key) >= sizeof c->bounds[0].name)
        return bad(r, VM_ERR_INVALID, section, key, value, "too many bounds");
    if (j == c->n_bounds)
        c->n_bounds++;
    snprintf(c->bounds[j].name, sizeof c->bounds[j].name, "%s", key);
    c->bounds[j].lo = v[0];
    c->bounds[j].hi = v[1];
    c->bounds[j].line = line;
    return VM_OK;
}

static vm_status entry_output(reader *r, const char *section, const char *key, const char *value)
{
    vm_inverse_config *c = r->cfg;
    if (!strcmp(key, "file"))
        return set_path(r, &c->output_file, value);
    if (!parse_bool(value, &c->forward))
        return bad(r, VM_ERR_INVALID, section, key, value,
                   "expected a boolean (true/false, yes/no, on/off, 1/0)");
    return VM_OK;
}

static vm_status entry_target(reader *r, const char *section, const char *key, const char *value)
{
    vm_inverse_config *c = r->cfg;
    char msg[512];
    if (!strcmp(key, "source")) {
        if (!strcmp(value, "preset"))
            c->source = VM_TARGET_PRESET;
        else if (!strcmp(value, "file"))
            c->source = VM_TARGET_FILE;
        else if (!strcmp(value, "csv"))
            c->source = VM_TARGET_CSV;
        else
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown source (allowed: preset, file, csv)");
    } else if (!strcmp(key, "preset")) {
        if (vm_target_preset_from_name(value, &c->preset) != VM_OK)
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown preset (allowed: bowl, saddle, alternating)");
    } else if (!strcmp(key, "amplitude")) {
        if (!parse_real(value, &c->amplitude) || c->amplitude == 0)
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "expected a finite nonzero number (curvature, 1/length^2)");
    } else if (!strcmp(key, "periods")) {
        if (!parse_real(value, &c->periods) || !(c->periods > 0))
            return bad(r, VM_ERR_INVALID, section, key, value, "expected a number > 0");
    } else if (!strcmp(key, "file")) {
        return set_path(r, &c->target_file, value);
    } else if (!strcmp(key, "dataset")) {
        free(c->dataset);
        c->dataset = strdup(value);
        if (!c->dataset)
            return vm_error_set(r->src.err, VM_ERR_NOMEM, "out of memory");
    } else if (!strcmp(key, "times")) {
        const int n = parse_reals(value, c->times, VM_TARGET_MAX_TIMES);
        if (n < 1) {
            snprintf(msg, sizeof msg, "expected 1 .. %d increasing times > 0",
                     VM_TARGET_MAX_TIMES);
            return bad(r, VM_ERR_INVALID, section, key, value, msg);
        }
        c->n_times = n;
    } else { /* weights */
        const int n = parse_reals(value, c->weights, VM_TARGET_MAX_TIMES);
        if (n < 1)
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "expected one weight >= 0 per target time");
        c->n_weights = n;
    }
    return VM_OK;
}

static vm_status entry_search(reader *r, const char *section, const char *key, const char *value)
{
    vm_inverse_config *c = r->cfg;
    char msg[512];
    vm_search_params *sp = &c->search;
    int ok = 1;
    if (!strcmp(key, "space")) {
        ok = vm_space_kind_from_name(value, &c->space.kind) == VM_OK;
        if (!ok)
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown space (allowed: family, segments, edges)");
    } else if (!strcmp(key, "family")) {
        vm_family f;
        ok = vm_family_from_name(value, &f) == VM_OK &&
             (f == VM_FAMILY_FORK || f == VM_FAMILY_LEAF || f == VM_FAMILY_LOOP);
        if (!ok)
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown family for a search (allowed: fork, leaf, loop)");
        c->space.family = f;
    } else if (!strcmp(key, "segments")) {
        if (!parse_int(value, 1, VM_SPACE_MAX_SEGMENTS, &c->space.n_segments)) {
            snprintf(msg, sizeof msg, "expected an integer 1 .. %d", VM_SPACE_MAX_SEGMENTS);
            return bad(r, VM_ERR_INVALID, section, key, value, msg);
        }
    } else if (!strcmp(key, "connect")) {
        if (vm_connect_from_name(value, &c->space.connect) != VM_OK)
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown value (allowed: path, none)");
    } else if (!strcmp(key, "algorithm")) {
        r->algorithm_given = 1;
        if (strlen(value) >= sizeof sp->algorithm)
            return bad(r, VM_ERR_INVALID, section, key, value, "name too long");
        snprintf(sp->algorithm, sizeof sp->algorithm, "%s", value);
        vm_error e;
        if (vm_search_params_check(sp, &e) != VM_OK && strstr(e.message, "algorithm"))
            return bad(r, VM_ERR_INVALID, section, key, value, strstr(e.message, "is not"));
    } else if (!strcmp(key, "max_evals")) {
        ok = parse_int(value, 1, 100000000, &sp->max_evals);
    } else if (!strcmp(key, "starts")) {
        ok = parse_int(value, 1, 100000, &sp->n_starts);
    } else if (!strcmp(key, "seed")) {
        int s = 0;
        ok = parse_int(value, 0, 2147483647, &s);
        sp->seed = (unsigned long)s;
    } else if (!strcmp(key, "cache")) {
        ok = parse_int(value, 0, 10000000, &sp->cache_size);
    } else if (!strcmp(key, "warm_every")) {
        ok = parse_int(value, 1, 1000000, &c->warm_every);
    } else if (!strcmp(key, "verify_every")) {
        ok = parse_int(value, 1, 1000000, &c->verify_every);
    } else if (!strcmp(key, "prestage")) {
        if (!strcmp(value, "none"))
            c->prestage = VM_PRESTAGE_NONE;
        else if (!strcmp(value, "metric"))
            c->prestage = VM_PRESTAGE_METRIC;
        else if (!strcmp(value, "scaled"))
            c->prestage = VM_PRESTAGE_SCALED;
        else
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown prestage (allowed: none, metric, scaled)");
    } else if (!strcmp(key, "prestage_evals")) {
        ok = parse_int(value, 1, 100000000, &c->prestage_evals);
    } else if (!strcmp(key, "prestage_smooth")) {
        if (!parse_int(value, 0, 10000, &c->prestage_smooth))
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "expected an integer 0 .. 10000 (diffusion steps)");
    } else if (!strcmp(key, "prestage_mix")) {
        if (!parse_bool(value, &c->prestage_mix))
            return bad(r, VM_ERR_INVALID, section, key, value, "expected true or false");
    } else if (!strcmp(key, "levels")) {
        if (strcmp(value, "continuous") && strcmp(value, "two"))
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown levels (allowed: continuous, two)");
        c->two_levels = !strcmp(value, "two");
    } else if (!strcmp(key, "start")) {
        if (strcmp(value, "uniform") && strcmp(value, "scene") && strcmp(value, "library"))
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown start (allowed: uniform, scene, library)");
        c->start_from_scene = !strcmp(value, "scene");
        c->start_from_library = !strcmp(value, "library");
    } else if (!strcmp(key, "library")) {
        return set_path(r, &c->library_dir, value);
    } else if (!strcmp(key, "prestage_from")) {
        if (strcmp(value, "start") && strcmp(value, "uniform"))
            return bad(r, VM_ERR_INVALID, section, key, value,
                       "unknown prestage_from (allowed: start, uniform)");
        c->prestage_from_uniform = !strcmp(value, "uniform");
    } else if (!strcmp(key, "continuation")) {
        if (!parse_bool(value, &c->continuation))
            return bad(r, VM_ERR_INVALID, section, key, value, "expected true or false");
    } else if (!strcmp(key, "restart")) {
        if (!parse_bool(value, &sp->restart))
            return bad(r, VM_ERR_INVALID, section, key, value, "expected true or false");
    } else {
        double x;
        ok = parse_real(value, &x) && x >= 0;
        if (ok && !strcmp(key, "max_time"))
            sp->max_time = x;
        else if (ok && !strcmp(key, "max_cpu"))
            sp->max_cpu = x;
        else if (ok && !strcmp(key, "xtol_rel"))
            sp->xtol_rel = x;
        else if (ok && !strcmp(key, "perturbation")) {
            ok = x <= 1;
            sp->perturbation = x;
        } else if (ok && !strcmp(key, "move_limit")) {
            ok = x <= 1;
            sp->move_limit = x;
        } else if (ok) {
            ok = x <= 1;
            sp->initial_step = x;
        }
    }
    if (!ok)
        return bad(r, VM_ERR_INVALID, section, key, value,
                   !strcmp(key, "initial_step") || !strcmp(key, "perturbation") ||
                           !strcmp(key, "move_limit")
                       ? "expected a number in [0, 1]"
                   : (!strcmp(key, "max_time") || !strcmp(key, "max_cpu") ||
                      !strcmp(key, "xtol_rel"))
                       ? "expected a number >= 0"
                       : "expected an integer in range (starts, max_evals, warm_every, "
                         "verify_every >= 1; prestage_evals >= 1; "
                         "seed, cache >= 0)");
    return VM_OK;
}

/* One entry; returns VM_OK or the error (already recorded). */
static vm_status entry(reader *r, const char *section, const char *key, const char *value)
{
    char msg[512];
    if (!in_list(sections, section)) {
        char list[200];
        join_list(sections, list, sizeof list);
        snprintf(msg, sizeof msg,
                 "unknown section [%s] (allowed: %s; scene keys belong in the scene file)",
                 section, list);
        return bad(r, VM_ERR_PARSE, section, key, value, msg);
    }
    const char *const *keys = !strcmp(section, "scene")    ? keys_scene
                              : !strcmp(section, "target") ? keys_target
                              : !strcmp(section, "search") ? keys_search
                              : !strcmp(section, "output") ? keys_output
                                                           : NULL;
    if (keys && !in_list(keys, key)) {
        char list[400];
        join_list(keys, list, sizeof list);
        snprintf(msg, sizeof msg, "unknown key (allowed: %s)", list);
        return bad(r, VM_ERR_PARSE, section, key, value, msg);
    }
    if (!r->from_set) {
        char sk[48];
        snprintf(sk, sizeof sk, "%s.%s", section, key);
        for (int j = 0; j < r->n_seen; j++)
            if (!strcmp(r->seen[j], sk))
                return bad(r, VM_ERR_PARSE, section, key, value,
                           "key given twice in this file; keep one");
        if (r->n_seen < 64)
            snprintf(r->seen[r->n_seen++], sizeof r->seen[0], "%s", sk);
    }
    if (!strcmp(section, "bounds"))
        return entry_bounds(r, section, key, value);
    if (!strcmp(section, "scene"))
        return set_path(r, &r->cfg->scene_file, value);
    if (!strcmp(section, "output"))
        return entry_output(r, section, key, value);
    if (!strcmp(section, "target"))
        return entry_target(r, section, key, value);
    return entry_search(r, section, key, value);
}

static int handler(void *user, const char *section, const char *name, const char *value)
{
    reader *r = user;
    if (r->src.err_line)
        return 0;
    if (!section[0])
        return vm_ini_fail(&r->src, VM_ERR_PARSE,
                           "%s:%d: %s = %s: key outside any section; put it under a [section] "
                           "header",
                           r->src.file, r->src.line, name, value);
    return entry(r, section, name, value) == VM_OK;
}

void vm_inverse_config_destroy(vm_inverse_config *c)
{
    if (!c)
        return;
    free(c->path);
    free(c->scene_file);
    for (int j = 0; j < c->n_scene_overrides; j++)
        free(c->scene_overrides[j]);
    free(c->scene_overrides);
    free(c->target_file);
    free(c->dataset);
    free(c->output_file);
    free(c->library_dir);
    free(c);
}

vm_status vm_inverse_config_load(const char *path, const char *const *overrides,
                                 int n_overrides, vm_inverse_config **out, vm_error *err)
{
    *out = NULL;
    vm_inverse_config *c = calloc(1, sizeof *c);
    if (!c)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    c->path = strdup(path);
    c->source = VM_TARGET_PRESET;
    c->preset = VM_PRESET_BOWL;
    c->amplitude = 0.01;
    c->periods = 1.5;
    c->dataset = strdup("/shape/gaussian_curvature");
    c->n_times = 1;
    c->times[0] = 25;
    vm_space_params_default(&c->space);
    vm_search_params_default(&c->search);
    c->warm_every = 1;
    c->verify_every = 10;
    c->prestage_evals = 200;
    c->forward = 1;
    c->scene_overrides = calloc((size_t)(n_overrides > 0 ? n_overrides : 1), sizeof(char *));
    vm_status st = VM_OK;
    if (!c->path || !c->dataset || !c->scene_overrides) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto fail;
    }
    reader r;
    memset(&r, 0, sizeof r);
    r.cfg = c;
    if ((st = vm_ini_open(&r.src, path, NULL, err)) != VM_OK)
        goto fail;
    r.src.err = err;
    const int rc = ini_parse_stream(vm_ini_line_reader, &r.src, handler, &r);
    if ((st = vm_ini_close(&r.src, rc)) != VM_OK)
        goto fail;
    r.from_set = 1;
    r.src.err = err;
    for (int j = 0; j < n_overrides; j++) {
        const char *arg = overrides[j];
        const char *eq = strchr(arg, '='), *dot = strchr(arg, '.');
        if (!eq || !dot || dot > eq) {
            st = vm_error_set(err, VM_ERR_PARSE,
                              "--set %s: expected SECTION.KEY=VALUE, e.g. search.max_evals=50",
                              arg);
            goto fail;
        }
        char section[64], key[64];
        snprintf(section, sizeof section, "%.*s", (int)(dot - arg), arg);
        snprintf(key, sizeof key, "%.*s", (int)(eq - dot - 1), dot + 1);
        if (vm_scene_is_section(section)) {
            if (!(c->scene_overrides[c->n_scene_overrides++] = strdup(arg))) {
                st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                goto fail;
            }
            continue;
        }
        /* White space around the value goes, as in a file and as scene --set does. */
        char value[4096];
        const char *v = eq + 1;
        while (*v == ' ' || *v == '\t')
            v++;
        size_t nv = strlen(v);
        while (nv > 0 && (v[nv - 1] == ' ' || v[nv - 1] == '\t'))
            nv--;
        snprintf(value, sizeof value, "%.*s", (int)nv, v);
        if ((st = entry(&r, section, key, value)) != VM_OK)
            goto fail;
    }
    /* The edges space is searched with gradients by default: LD_MMA reached the lowest
     * full-path error of the four gradient algorithms in docs/inverse.md's measurements. */
    if (c->space.kind == VM_SPACE_EDGES && !r.algorithm_given)
        snprintf(c->search.algorithm, sizeof c->search.algorithm, "LD_MMA");
    /* Cross-key rules. */
    if (c->prestage != VM_PRESTAGE_NONE && c->space.kind != VM_SPACE_EDGES) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: [search] prestage = %s needs space = edges (the metric model "
                          "is searched with gradients)",
                          path, c->prestage == VM_PRESTAGE_METRIC ? "metric" : "scaled");
        goto fail;
    }
    if (c->start_from_library && c->space.kind != VM_SPACE_EDGES) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: [search] start = library needs space = edges (its layouts are "
                          "corners of the edges space's box; the mask spaces draw their "
                          "start points in their bounds)",
                          path);
        goto fail;
    }
    if (c->start_from_library && !c->library_dir) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: [search] start = library needs [search] library = DIR (a folder "
                          "of design files, such as the toolkit's designs/)",
                          path);
        goto fail;
    }
    if (c->n_weights && c->n_weights != c->n_times) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: [target] weights: %d weights for %d times (give one per time)",
                          path, c->n_weights, c->n_times);
        goto fail;
    }
    if (c->source != VM_TARGET_PRESET && !c->target_file) {
        st = vm_error_set(err, VM_ERR_INVALID,
                          "%s: [target] source = %s needs [target] file = PATH", path,
                          c->source == VM_TARGET_FILE ? "file" : "csv");
        goto fail;
    }
    *out = c;
    return VM_OK;
fail:
    vm_inverse_config_destroy(c);
    return st;
}
