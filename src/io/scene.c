/* Scene files: assembling the vm_scene from the values read (scene_read.c) and the registry
 * (scene_keys.c). The winner of every key is converted, then the cross-key rules are
 * applied section by section, each error naming the entry that broke it; last, the list of
 * parameters "as given and as defaulted" that result files store. */
#include "io/scene_registry.h"
#include "io/ini_value.h"
#include "ini_source.h"
#include "scene_internal.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int winner(const scene_full *sf, int k)
{
    for (int l = N_LEVELS - 1; l >= 0; l--)
        if (sf->slots[k][l].text)
            return l;
    return -1;
}

#define KEY(s, k) vm_scene_key_find(s, k)

/* The winning text of key k, or its default (NULL when unset). */
static const char *value_of(const scene_full *sf, int k)
{
    const int l = winner(sf, k);
    return l >= 0 ? sf->slots[k][l].text : vm_scene_keys[k].def;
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
    if (vm_scene_keys[k].type == T_FIELD) {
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
    return vm_scene_fail_at(sf, k, winner(sf, k), VM_ERR_IO, err, "cannot open %s: %s", path, reason);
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
    vm_scene_where(sf, k, winner(sf, k), ctx, sizeof ctx);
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
            for (b = vm_ini_token(row, 1, &e); b && st == VM_OK; b = vm_ini_token(e, 1, &e)) {
                char num[128], why[256];
                double x;
                snprintf(num, sizeof num, "%.*s", (int)(e - b), b);
                if (vm_ini_real(num, &x, why, sizeof why) != VM_OK || !(x > 0)) {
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
        st = vm_scene_fail_at(sf, k, winner(sf, k), VM_ERR_INVALID, err,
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

/* Every scalar key's winning text (or default) converted into its field of the scene, by
 * the registry's offsets; the text was checked when it was read. */
static vm_status finish_scalars(scene_full *sf, vm_error *err)
{
    vm_scene *sc = &sf->pub;
    char why[384];
    for (int k = 0; k < vm_scene_n_keys; k++) {
        const key_def *d = vm_scene_keys + k;
        const char *text = value_of(sf, k);
        sf->origin[k] = winner(sf, k);
        if (!text || (d->flags & F_NO_FIELD))
            continue;
        char *field = (char *)sc + d->offset;
        switch (d->type) {
        case T_REAL:
            if (vm_ini_real(text, (double *)(void *)field, why, sizeof why) != VM_OK)
                return vm_scene_fail_value(sf, k, sf->origin[k], why, err);
            break;
        case T_INT: {
            int v;
            if (vm_ini_int(text, strlen(text), &v, why, sizeof why) != VM_OK)
                return vm_scene_fail_value(sf, k, sf->origin[k], why, err);
            if (d->flags & F_SEED)
                *(unsigned long long *)(void *)field = (unsigned long long)v;
            else
                *(int *)(void *)field = v;
            break;
        }
        case T_BOOL: {
            int v = 0;
            vm_ini_bool(text, &v, NULL, 0); /* checked when read */
            *(int *)(void *)field = v;
            break;
        }
        case T_NAME:
            if (d->flags & F_FAMILY) {
                if (vm_family_from_name(text, &sc->design.family) != VM_OK)
                    return vm_scene_fail_value(sf, k, sf->origin[k], "unknown name", err);
            } else if (d->flags & F_ENUM) {
                const int v = vm_param_enum_value(vm_scene_key_module[k], text);
                if (v < 0)
                    return vm_scene_fail_value(sf, k, sf->origin[k], "unknown name", err);
                *(int *)(void *)field = v;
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

    return VM_OK;
}

static vm_status finish_mesh(scene_full *sf, vm_error *err)
{
    const vm_scene *sc = &sf->pub;
    const int k_h = KEY("mesh", "half_rows"), k_m = KEY("mesh", "midline");
    if (sc->mesh.half_rows >= sc->mesh.midline) {
        const int k = sf->origin[k_h] >= sf->origin[k_m] ? k_h : k_m;
        return vm_scene_fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                       "half_rows = %d must be < midline = %d (allowed: half_rows 0 .. %d)",
                       sc->mesh.half_rows, sc->mesh.midline, sc->mesh.midline - 1);
    }

    return VM_OK;
}

/* The design keys that apply to the family, the keys a family needs, and R's default. */
static vm_status finish_design_family(scene_full *sf, vm_error *err)
{
    vm_scene *sc = &sf->pub;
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
                    vm_scene_sb_add(&b, "%s%s", b.n ? ", " : "", vm_family_name((vm_family)f));
            return vm_scene_fail_at(sf, k, winner(sf, k), VM_ERR_INVALID, err,
                           "%s applies only to family %s, and family is %s; remove it", applies[a].key,
                           fams, fname);
        }
    }
    const int k_fam = KEY("design", "family");
    if ((fam == VM_FAMILY_LEAF || fam == VM_FAMILY_LOOP) && !given(sf, "design", "spacing"))
        return vm_scene_fail_at(sf, k_fam, sf->origin[k_fam], VM_ERR_INVALID, err,
                       "family %s needs spacing (integer >= 1)", fname);
    if (fam == VM_FAMILY_LOOP && !given(sf, "design", "rows"))
        return vm_scene_fail_at(sf, k_fam, sf->origin[k_fam], VM_ERR_INVALID, err,
                       "family loop needs rows (|k| of the rows that close the loops)");
    if (fam == VM_FAMILY_EXPLICIT && given(sf, "design", "major") == given(sf, "design", "resistance_file"))
        return vm_scene_fail_at(sf, k_fam, sf->origin[k_fam], VM_ERR_INVALID, err,
                       "family explicit needs exactly one of major (edge list) and resistance_file");
    /* A uniform design without R takes R0, and a uniform network's R is its own reference. */
    if (fam == VM_FAMILY_UNIFORM) {
        if (!given(sf, "design", "R"))
            p->R = p->R0;
        p->R0 = p->R;
    }

    return VM_OK;
}

/* The design's lists and files: rows on the mesh, major edges between neighbours, the
 * resistance file with one value per edge. */
static vm_status finish_design_lists(scene_full *sf, vm_error *err)
{
    vm_scene *sc = &sf->pub;
    vm_design_params *p = &sc->design;
    vm_status st;
    char why[384];
    const int k_rows = KEY("design", "rows");
    if (winner(sf, k_rows) >= 0) {
        const char *b, *e;
        p->n_rows = 0;
        for (b = vm_ini_token(value_of(sf, k_rows), 1, &e); b; b = vm_ini_token(e, 1, &e)) {
            int x = 0;
            vm_ini_int(b, (size_t)(e - b), &x, why, sizeof why);
            if (x > sc->mesh.half_rows)
                return vm_scene_fail_at(sf, k_rows, winner(sf, k_rows), VM_ERR_INVALID, err,
                               "row %d is not on the mesh (allowed: 0 .. half_rows = %d)", x,
                               sc->mesh.half_rows);
            p->rows[p->n_rows++] = x;
        }
    }

    const int k_major = KEY("design", "major");
    if (winner(sf, k_major) >= 0) {
        const char *text = value_of(sf, k_major), *b, *e;
        const int n = vm_ini_count_tokens(text, 0);
        sf->major = malloc(sizeof(vm_lattice_edge) * (size_t)(n > 0 ? n : 1));
        if (!sf->major)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory for %d edges", n);
        int j = 0;
        for (b = vm_ini_token(text, 0, &e); b; b = vm_ini_token(e, 0, &e), j++) {
            vm_lattice_edge *le = sf->major + j;
            vm_scene_parse_edge(b, e, le);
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
                return vm_scene_fail_at(sf, k_major, winner(sf, k_major), VM_ERR_INVALID, err,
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

    return VM_OK;
}

/* Output times: t_end a whole number of output_every, output_every of dt. */
static vm_status finish_flow_times(scene_full *sf, vm_error *err)
{
    vm_scene *sc = &sf->pub;
    vm_scene_flow *fl = &sc->flow;
    const int k_dt = KEY("flow", "dt"), k_oe = KEY("flow", "output_every"), k_te = KEY("flow", "t_end");
    double q;
    if (fl->params.output_every > fl->t_end)
        return vm_scene_fail_at(sf, sf->origin[k_oe] >= 0 ? k_oe : k_te, sf->origin[sf->origin[k_oe] >= 0 ? k_oe : k_te],
                       VM_ERR_INVALID, err, "output_every = %g must be <= t_end = %g",
                       fl->params.output_every, fl->t_end);
    if (!divides(fl->params.output_every, fl->t_end, &q))
        return vm_scene_fail_at(sf, sf->origin[k_te] >= 0 ? k_te : k_oe, sf->origin[sf->origin[k_te] >= 0 ? k_te : k_oe],
                       VM_ERR_INVALID, err,
                       "t_end = %g is not a whole number of output_every = %g (ratio %.9g; "
                       "allowed: an integer within 1e-9 relative)",
                       fl->t_end, fl->params.output_every, q);
    if (q + 1 > INT_MAX)
        return vm_scene_fail_at(sf, k_oe, sf->origin[k_oe], VM_ERR_INVALID, err,
                       "t_end / output_every = %g outputs is more than %d; raise output_every", q,
                       INT_MAX - 1);
    fl->n_outputs = (int)nearbyint(q) + 1;
    if (fl->params.dt > fl->params.output_every)
        return vm_scene_fail_at(sf, sf->origin[k_dt] >= 0 ? k_dt : k_oe, sf->origin[sf->origin[k_dt] >= 0 ? k_dt : k_oe],
                       VM_ERR_INVALID, err, "dt = %g must be <= output_every = %g", fl->params.dt,
                       fl->params.output_every);
    if (!divides(fl->params.dt, fl->params.output_every, &q))
        return vm_scene_fail_at(sf, sf->origin[k_dt] >= 0 ? k_dt : k_oe, sf->origin[sf->origin[k_dt] >= 0 ? k_dt : k_oe],
                       VM_ERR_INVALID, err,
                       "output_every = %g is not a whole number of steps dt = %g (ratio %.9g; "
                       "allowed: an integer within 1e-9 relative)",
                       fl->params.output_every, fl->params.dt, q);

    return VM_OK;
}

/* The prescribed fluid field: its file and dataset. */
static vm_status finish_mechanics(scene_full *sf, vm_error *err)
{
    vm_scene *sc = &sf->pub;
    vm_status st;
    vm_scene_mechanics *me = &sc->mechanics;
    const int k_ff = KEY("mechanics", "fluid_field");
    if ((st = resolved_path(sf, k_ff, &me->fluid_field_file, err)) != VM_OK)
        return st;
    if (me->fluid_field_file) {
        const char *text = value_of(sf, k_ff);
        const char *c = strstr(text, ".h5:"), *c5 = strstr(text, ".hdf5:");
        const char *colon = c ? c + 3 : c5 ? c5 + 5 : NULL;
        if (colon && !(me->fluid_field_dataset = strdup(colon + 1)))
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        if ((st = check_readable(sf, k_ff, me->fluid_field_file, err)) != VM_OK)
            return st;
        if (!me->enabled)
            return vm_scene_fail_at(sf, k_ff, sf->origin[k_ff], VM_ERR_INVALID, err,
                           "a prescribed fluid field only feeds the mechanics, and "
                           "mechanics.enabled = false; enable the mechanics or remove fluid_field");
    }

    /* Contact: the gap defaults to the sheet's thickness; the barrier needs Newton. */
    vm_shape_params *mp = &me->params;
    if (!given(sf, "mechanics", "contact_gap"))
        mp->contact_gap = vm_shape_thickness(mp->eps, mp->kappa);
    if (mp->contact == VM_CONTACT_BARRIER && mp->minimizer != VM_MIN_NEWTON) {
        const int k_c = KEY("mechanics", "contact"), k_m = KEY("mechanics", "minimizer");
        const int k = sf->origin[k_c] >= sf->origin[k_m] ? k_c : k_m;
        return vm_scene_fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                                "contact = barrier needs minimizer = newton (L-BFGS takes steps "
                                "the collision check cannot bound); minimizer is %s",
                                vm_minimizer_name(mp->minimizer));
    }
    if (mp->contact == VM_CONTACT_BARRIER && !(mp->contact_gap > 0)) {
        const int k = KEY("mechanics", "kappa");
        return vm_scene_fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                                "contact = barrier: the default contact_gap is the thickness "
                                "h = 2 sqrt(2 kappa / eps), which kappa = %g makes 0; set "
                                "contact_gap",
                                mp->kappa);
    }
    return VM_OK;
}

/* The regression window, the result file and the stored fields. */
static vm_status finish_analysis_output(scene_full *sf, vm_error *err)
{
    vm_scene *sc = &sf->pub;
    vm_status st;
    vm_scene_analysis *an = &sc->analysis;
    const int k_t0 = KEY("analysis", "regression_t_min"), k_t1 = KEY("analysis", "regression_t_max");
    if (an->regression_t_min > an->regression_t_max) {
        const int k = sf->origin[k_t0] >= sf->origin[k_t1] ? k_t0 : k_t1;
        return vm_scene_fail_at(sf, k, sf->origin[k], VM_ERR_INVALID, err,
                       "regression_t_min = %g must be <= regression_t_max = %g", an->regression_t_min,
                       an->regression_t_max);
    }
    /* Output. */
    if ((st = resolved_path(sf, KEY("output", "file"), &sc->output.file, err)) != VM_OK)
        return st;
    {
        const char *text = value_of(sf, KEY("output", "store")), *b, *e;
        sc->output.store = 0;
        for (b = vm_ini_token(text, 1, &e); b; b = vm_ini_token(e, 1, &e)) {
            if ((size_t)(e - b) == 3 && strncmp(b, "all", 3) == 0)
                sc->output.store = VM_STORE_ALL;
            for (int i = 0; vm_scene_store_names[i]; i++)
                if (strlen(vm_scene_store_names[i]) == (size_t)(e - b) && strncmp(b, vm_scene_store_names[i], (size_t)(e - b)) == 0)
                    sc->output.store |= 1u << i;
        }
    }

    return VM_OK;
}

/* The parameter list result files store: winning text, resolved paths, R's effective
 * default. */
static vm_status finish_param_list(scene_full *sf, vm_error *err)
{
    const vm_scene *sc = &sf->pub;
    const vm_scene_mechanics *me = &sc->mechanics;
    const int k_res = KEY("design", "resistance_file"), k_ff = KEY("mechanics", "fluid_field");
    const vm_family fam = sc->design.family;
    for (int k = 0; k < vm_scene_n_keys; k++) {
        const char *text = value_of(sf, k);
        char *own = NULL;
        if (vm_scene_keys[k].type == T_PATH || vm_scene_keys[k].type == T_FIELD) {
            const char *path = k == KEY("design", "file") ? sc->design_file
                               : k == k_res ? sc->resistance_file
                               : k == k_ff ? me->fluid_field_file
                                           : sc->output.file;
            if (path && vm_scene_keys[k].type == T_FIELD && me->fluid_field_dataset) {
                own = malloc(strlen(path) + strlen(me->fluid_field_dataset) + 2);
                if (own)
                    sprintf(own, "%s:%s", path, me->fluid_field_dataset);
            } else {
                own = strdup(path ? path : "");
            }
        } else if (!text && k == KEY("design", "R") && fam == VM_FAMILY_UNIFORM) {
            own = strdup(value_of(sf, KEY("design", "R0")));
        } else {
            own = strdup(text ? text : "");
        }
        if (!own)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        sf->final_text[k] = own;
    }
    return VM_OK;
}

/* The scene from the values read: conversions first, then the rules section by section. */
static vm_status finish(scene_full *sf, vm_error *err)
{
    vm_status st;
    if ((st = finish_scalars(sf, err)) != VM_OK || (st = finish_mesh(sf, err)) != VM_OK ||
        (st = finish_design_family(sf, err)) != VM_OK || (st = finish_design_lists(sf, err)) != VM_OK ||
        (st = finish_flow_times(sf, err)) != VM_OK || (st = finish_mechanics(sf, err)) != VM_OK ||
        (st = finish_analysis_output(sf, err)) != VM_OK)
        return st;
    return finish_param_list(sf, err);
}

void vm_scene_destroy(vm_scene *scene)
{
    if (!scene)
        return;
    scene_full *sf = (scene_full *)(void *)scene;
    for (int k = 0; k < vm_scene_n_keys; k++) {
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
    return vm_scene_load_values(path, overrides, n_overrides, NULL, 0, out, err);
}

int vm_scene_key_index(const char *section, const char *key)
{
    vm_scene_registry_init();
    return vm_scene_key_find(section, key);
}

/* Stores a checked value at the --set level of its key (the last one wins). */
static vm_status set_value(scene_full *sf, const vm_scene_value *v, vm_error *err)
{
    if (v->key < 0 || v->key >= vm_scene_n_keys || !v->text)
        return vm_error_set(err, VM_ERR_INTERNAL, "scene value for key %d: bad row", v->key);
    slot *s = &sf->slots[v->key][LV_SET];
    free(s->text);
    s->file = NULL;
    s->line = 0;
    if (!(s->text = strdup(v->text)))
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    return VM_OK;
}

vm_status vm_scene_load_values(const char *path, const char *const *overrides, int n_overrides,
                               const vm_scene_value *values, int n_values, vm_scene **out,
                               vm_error *err)
{
    if (!out || (n_overrides > 0 && !overrides) || n_overrides < 0 || n_values < 0 ||
        (n_values > 0 && !values))
        return vm_error_set(err, VM_ERR_INVALID, "vm_scene_load: NULL argument");
    *out = NULL;
    scene_full *sf = calloc(1, sizeof *sf);
    if (!sf)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a scene");
    vm_status st = VM_OK;
    vm_scene_registry_init();
    vm_design_params_default(&sf->pub.design);
    /* The module fields no key sets keep the libraries' defaults. */
    sf->pub.flow.params = vm_flow_params_default();
    sf->pub.mechanics.params = vm_shape_params_default();
    /* Keys without a default keep these values; the registry has the rest. */
    sf->pub.design.n_rows = 0;
    if (path) {
        if (!(sf->pub.path = strdup(path))) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
            goto fail;
        }
        if ((st = vm_scene_read_ini(sf, LV_SCENE, sf->pub.path, NULL, err)) != VM_OK)
            goto fail;
    }
    for (int j = 0; j < n_overrides; j++)
        if ((st = vm_scene_apply_override(sf, overrides[j], err)) != VM_OK)
            goto fail;
    for (int j = 0; j < n_values; j++)
        if ((st = set_value(sf, values + j, err)) != VM_OK)
            goto fail;
    const int k_file = KEY("design", "file");
    const int l = winner(sf, k_file);
    if (l >= 0) {
        char ctx[512];
        vm_scene_where(sf, k_file, l, ctx, sizeof ctx);
        if (!(sf->design_path = vm_ini_resolve_path(sf->slots[k_file][l].file, sf->slots[k_file][l].text))) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
            goto fail;
        }
        if ((st = vm_scene_read_ini(sf, LV_DESIGN, sf->design_path, ctx, err)) != VM_OK)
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
    return vm_scene_n_keys;
}

vm_status vm_scene_param_get(const vm_scene *scene, int index, vm_scene_param *out)
{
    if (!scene || !out || index < 0 || index >= vm_scene_n_keys)
        return VM_ERR_INVALID;
    const scene_full *sf = (const scene_full *)(const void *)scene;
    out->section = vm_scene_keys[index].section;
    out->key = vm_scene_keys[index].key;
    out->value = sf->final_text[index] ? sf->final_text[index] : "";
    out->given = sf->origin[index] >= 0;
    out->origin = sf->origin[index] >= 0 ? vm_scene_level_names[sf->origin[index]] : "default";
    return VM_OK;
}

