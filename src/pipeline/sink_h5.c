/* The HDF5 sink (sink.h): a run's layout (docs/file-format.md) under one location per case.
 * The writers were run.c's; the pipeline now only computes. */
#include "pipeline/sink.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/h5.h"
#include "model/clock.h"
#include "pipeline/run_internal.h"
#include "vm_config.h"

/* Writes every scene parameter as a root attribute "section.key": numbers as float64,
 * everything else as text; `defaulted` lists the keys that took their default. */
static vm_status write_params(const vm_scene *sc, hid_t loc, vm_error *err)
{
    const int n = vm_scene_n_params(sc);
    size_t cap = 64, len = 0;
    char *defaulted = malloc(cap);
    if (!defaulted)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    defaulted[0] = '\0';
    vm_status st = VM_OK;
    for (int j = 0; j < n && st == VM_OK; j++) {
        vm_scene_param p;
        if (vm_scene_param_get(sc, j, &p) != VM_OK) {
            st = vm_error_set(err, VM_ERR_INTERNAL, "scene parameter %d of %d missing", j, n);
            break;
        }
        char name[128];
        snprintf(name, sizeof name, "%s.%s", p.section, p.key);
        char *end;
        const double x = strtod(p.value, &end);
        if (p.value[0] != '\0' && *end == '\0' && isfinite(x))
            st = vm_h5_attr_double(loc, name, x, err);
        else
            st = vm_h5_attr_string(loc, name, p.value, err);
        if (!p.given) {
            const size_t need = len + strlen(name) + 2;
            if (need > cap) {
                cap = 2 * need;
                char *grown = realloc(defaulted, cap);
                if (!grown) {
                    st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                    break;
                }
                defaulted = grown;
            }
            len += (size_t)sprintf(defaulted + len, "%s%s", len ? " " : "", name);
        }
    }
    if (st == VM_OK)
        st = vm_h5_attr_string(loc, "defaulted", defaulted, err);
    free(defaulted);
    return st;
}

vm_status vm_run_write_mesh(const vm_mesh *m, hid_t loc, vm_error *err)
{
    hid_t g;
    vm_status st = vm_h5_group(loc, "mesh", &g, err);
    if (st != VM_OK)
        return st;
    const hsize_t n2[2] = {(hsize_t)m->n_nodes, 2}, e2[2] = {(hsize_t)m->n_edges, 2},
                  f3[2] = {(hsize_t)m->n_faces, 3}, n1[1] = {(hsize_t)m->n_nodes};
    if ((st = vm_h5_write(g, "xy", H5T_NATIVE_DOUBLE, 2, n2, m->xy, err)) == VM_OK &&
        (st = vm_h5_write(g, "lattice", H5T_NATIVE_INT32, 2, n2, m->lattice, err)) == VM_OK &&
        (st = vm_h5_write(g, "edges", H5T_NATIVE_INT32, 2, e2, m->edges, err)) == VM_OK &&
        (st = vm_h5_write(g, "faces", H5T_NATIVE_INT32, 2, f3, m->faces, err)) == VM_OK &&
        (st = vm_h5_write(g, "boundary", H5T_NATIVE_UINT8, 1, n1, m->boundary, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "source", m->source, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "midline", m->midline, err)) == VM_OK)
        st = vm_h5_attr_int(g, "half_rows", m->half_rows, err);
    H5Gclose(g);
    return st;
}

static vm_status write_design(const vm_design *d, hid_t loc, vm_error *err)
{
    hid_t g;
    vm_status st = vm_h5_group(loc, "design", &g, err);
    if (st != VM_OK)
        return st;
    const hsize_t e1[1] = {(hsize_t)d->n_edges};
    if ((st = vm_h5_write(g, "resistance", H5T_NATIVE_DOUBLE, 1, e1, d->resistance, err)) ==
            VM_OK &&
        (st = vm_h5_write(g, "major", H5T_NATIVE_UINT8, 1, e1, d->major, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "R0", d->R0, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "ratio", d->ratio, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "R_min", d->R_min, err)) == VM_OK &&
        (st = vm_h5_attr_double(g, "R_maj", d->R_maj, err)) == VM_OK &&
        (st = vm_h5_attr_int(g, "n_major", d->n_major, err)) == VM_OK)
        st = vm_h5_attr_double(g, "cost", d->cost, err);
    H5Gclose(g);
    return st;
}

/* The open datasets of a run, so one cleanup closes them all. */
typedef struct run_files {
    hid_t g_flow, g_shape, g_reg;
    vm_h5_series time, pressure, fluid, relative;
    vm_h5_series positions, energy, e_stretch, e_bend, gnorm, iters, converged, curvature;
    vm_h5_series self_x, min_gap, e_contact, contact_pairs, contact_dist, lowest_ev, stable;
    vm_h5_series r_time, r_slope, r_intercept, r_r;
} run_files;

static void run_files_close(run_files *f)
{
    vm_h5_series *all[] = {&f->time,   &f->pressure,  &f->fluid,     &f->relative, &f->positions,
                           &f->energy, &f->e_stretch, &f->e_bend,    &f->gnorm,    &f->iters,
                           &f->converged, &f->curvature, &f->r_time, &f->r_slope, &f->r_intercept,
                           &f->r_r, &f->self_x, &f->min_gap, &f->e_contact,
                           &f->contact_pairs, &f->contact_dist, &f->lowest_ev, &f->stable};
    for (size_t j = 0; j < sizeof all / sizeof all[0]; j++)
        vm_h5_series_close(all[j]);
    if (f->g_flow >= 0)
        H5Gclose(f->g_flow);
    if (f->g_shape >= 0)
        H5Gclose(f->g_shape);
    if (f->g_reg >= 0)
        H5Gclose(f->g_reg);
}

static void run_files_init(run_files *f)
{
    const vm_h5_series none = VM_H5_SERIES_INIT;
    f->g_flow = f->g_shape = f->g_reg = H5I_INVALID_HID;
    f->time = f->pressure = f->fluid = f->relative = none;
    f->positions = f->energy = f->e_stretch = f->e_bend = f->gnorm = none;
    f->iters = f->converged = f->curvature = none;
    f->self_x = f->min_gap = f->e_contact = f->contact_pairs = f->contact_dist = none;
    f->lowest_ev = f->stable = none;
    f->r_time = f->r_slope = f->r_intercept = f->r_r = none;
}

/* Whether the case's shapes carry the contact barrier (its series and attributes). */
static int has_contact(const vm_case_head *head)
{
    return head->has_shape && head->scene->mechanics.params.contact == VM_CONTACT_BARRIER;
}

static vm_status open_series(const vm_case_head *head, hid_t loc, run_files *f, vm_error *err)
{
    const vm_scene *sc = head->scene;
    const unsigned store = sc->output.store;
    const hsize_t N = (hsize_t)head->mesh->n_nodes, N3[2] = {N, 3};
    vm_status st;
#define SERIES(loc_, name, type, n_tail, tail, dst)                                         \
    do {                                                                                    \
        if ((st = vm_h5_series_create(loc_, name, type, n_tail, tail, dst, err)) != VM_OK) \
            return st;                                                                      \
    } while (0)
    if ((st = vm_h5_group(loc, "flow", &f->g_flow, err)) != VM_OK)
        return st;
    SERIES(f->g_flow, "time", H5T_NATIVE_DOUBLE, 0, NULL, &f->time);
    if (head->has_flow && (store & VM_STORE_PRESSURE))
        SERIES(f->g_flow, "pressure", H5T_NATIVE_DOUBLE, 1, &N, &f->pressure);
    if (head->has_flow && (store & VM_STORE_FLUID))
        SERIES(f->g_flow, "fluid", H5T_NATIVE_DOUBLE, 1, &N, &f->fluid);
    if (store & VM_STORE_RELATIVE_FLUID)
        SERIES(f->g_flow, "relative_fluid", H5T_NATIVE_DOUBLE, 1, &N, &f->relative);
    if (head->has_shape) {
        if ((st = vm_h5_group(loc, "shape", &f->g_shape, err)) != VM_OK)
            return st;
        if (store & VM_STORE_POSITIONS)
            SERIES(f->g_shape, "positions", H5T_NATIVE_DOUBLE, 2, N3, &f->positions);
        SERIES(f->g_shape, "energy", H5T_NATIVE_DOUBLE, 0, NULL, &f->energy);
        SERIES(f->g_shape, "energy_stretch", H5T_NATIVE_DOUBLE, 0, NULL, &f->e_stretch);
        SERIES(f->g_shape, "energy_bend", H5T_NATIVE_DOUBLE, 0, NULL, &f->e_bend);
        /* The contact term's part (in energy, beside stretch and bend) only when it is on:
         * a contact-free file stays as it was. */
        if (has_contact(head)) {
            SERIES(f->g_shape, "energy_contact", H5T_NATIVE_DOUBLE, 0, NULL, &f->e_contact);
            SERIES(f->g_shape, "contact_pairs", H5T_NATIVE_INT32, 0, NULL, &f->contact_pairs);
            SERIES(f->g_shape, "contact_distance", H5T_NATIVE_DOUBLE, 0, NULL,
                   &f->contact_dist);
            if ((st = vm_h5_attr_string(f->g_shape, "contact", "barrier", err)) != VM_OK ||
                (st = vm_h5_attr_double(f->g_shape, "contact_gap",
                                        sc->mechanics.params.contact_gap, err)) != VM_OK)
                return st;
        }
        SERIES(f->g_shape, "gradient_norm", H5T_NATIVE_DOUBLE, 0, NULL, &f->gnorm);
        SERIES(f->g_shape, "iterations", H5T_NATIVE_INT32, 0, NULL, &f->iters);
        SERIES(f->g_shape, "converged", H5T_NATIVE_UINT8, 0, NULL, &f->converged);
        /* Always: a shape that passes through itself must never read as a prediction. */
        SERIES(f->g_shape, "self_intersections", H5T_NATIVE_INT32, 0, NULL, &f->self_x);
        SERIES(f->g_shape, "min_gap", H5T_NATIVE_DOUBLE, 0, NULL, &f->min_gap);
        /* Always: an unstable equilibrium must never read as a prediction either. */
        SERIES(f->g_shape, "stable", H5T_NATIVE_INT32, 0, NULL, &f->stable);
        SERIES(f->g_shape, "lowest_eigenvalue", H5T_NATIVE_DOUBLE, 0, NULL, &f->lowest_ev);
        if (sc->analysis.curvature && (store & VM_STORE_GAUSSIAN_CURVATURE))
            SERIES(f->g_shape, "gaussian_curvature", H5T_NATIVE_DOUBLE, 1, &N, &f->curvature);
        if ((st = vm_h5_attr_double(f->g_shape, "h", head->h, err)) != VM_OK)
            return st;
        if (sc->analysis.curvature && sc->analysis.regression) {
            if ((st = vm_h5_group(loc, "regression", &f->g_reg, err)) != VM_OK)
                return st;
            SERIES(f->g_reg, "time", H5T_NATIVE_DOUBLE, 0, NULL, &f->r_time);
            SERIES(f->g_reg, "slope", H5T_NATIVE_DOUBLE, 0, NULL, &f->r_slope);
            SERIES(f->g_reg, "intercept", H5T_NATIVE_DOUBLE, 0, NULL, &f->r_intercept);
            SERIES(f->g_reg, "r", H5T_NATIVE_DOUBLE, 0, NULL, &f->r_r);
        }
    }
#undef SERIES
    return VM_OK;
}

/* Appends one value to a series when it is open. */
static vm_status put(vm_h5_series *s, const void *row, vm_error *err)
{
    return s->dset >= 0 ? vm_h5_series_append(s, row, err) : VM_OK;
}

/* Appends one output time to every open series. Called inside the HDF5 critical section. */
static vm_status write_time(run_files *f, const vm_time_record *r, vm_error *err)
{
    vm_status st;
    if ((st = put(&f->time, &r->t, err)) != VM_OK)
        return st;
    if (r->pressure && ((st = put(&f->pressure, r->pressure, err)) != VM_OK ||
                        (st = put(&f->fluid, r->fluid, err)) != VM_OK))
        return st;
    if ((st = put(&f->relative, r->w, err)) != VM_OK)
        return st;
    if (r->shape_done) {
        const unsigned char conv = (unsigned char)r->rep.converged;
        const int iters = r->rep.iterations;
        if ((st = put(&f->positions, r->positions, err)) != VM_OK ||
            (st = put(&f->energy, &r->rep.energy, err)) != VM_OK ||
            (st = put(&f->e_stretch, &r->rep.energy_stretch, err)) != VM_OK ||
            (st = put(&f->e_bend, &r->rep.energy_bend, err)) != VM_OK ||
            (st = put(&f->e_contact, &r->rep.energy_contact, err)) != VM_OK ||
            (st = put(&f->contact_pairs, &r->rep.contact_pairs, err)) != VM_OK ||
            (st = put(&f->contact_dist, &r->rep.contact_distance, err)) != VM_OK ||
            (st = put(&f->gnorm, &r->rep.grad_inf, err)) != VM_OK ||
            (st = put(&f->iters, &iters, err)) != VM_OK ||
            (st = put(&f->converged, &conv, err)) != VM_OK ||
            (st = put(&f->self_x, &r->self.crossings, err)) != VM_OK ||
            (st = put(&f->min_gap, &r->self.min_gap, err)) != VM_OK ||
            (st = put(&f->stable, &r->rep.stable, err)) != VM_OK ||
            (st = put(&f->lowest_ev, &r->rep.lowest_eigenvalue, err)) != VM_OK)
            return st;
    }
    if (r->K && (st = put(&f->curvature, r->K, err)) != VM_OK)
        return st;
    if (r->regressed && ((st = put(&f->r_time, &r->t, err)) != VM_OK ||
                         (st = put(&f->r_slope, &r->reg.slope, err)) != VM_OK ||
                         (st = put(&f->r_intercept, &r->reg.intercept, err)) != VM_OK ||
                         (st = put(&f->r_r, &r->reg.r, err)) != VM_OK))
        return st;
    return VM_OK;
}

/* Everything written before the first output time. Inside the HDF5 critical section. */
static vm_status write_head(const vm_case_head *head, hid_t loc, run_files *f, vm_error *err)
{
    const vm_scene *sc = head->scene;
    vm_status st;
    if ((st = vm_h5_attr_int(loc, "complete", 0, err)) != VM_OK ||
        (st = vm_h5_attr_string(loc, "version", VM_VERSION_STRING, err)) != VM_OK ||
        (st = write_params(sc, loc, err)) != VM_OK ||
        (st = vm_run_write_mesh(head->mesh, loc, err)) != VM_OK)
        return st;
    if (head->design && (st = write_design(head->design, loc, err)) != VM_OK)
        return st;
    if ((st = open_series(head, loc, f, err)) != VM_OK)
        return st;
    if ((st = vm_run_describe(loc, err)) != VM_OK)
        return st;
    if (!head->has_flow)
        return vm_h5_attr_string(f->g_flow, "source", "prescribed", err);
    if ((st = vm_h5_attr_string(f->g_flow, "integrator", head->integrator, err)) != VM_OK ||
        (st = vm_h5_attr_double(f->g_flow, "dt", head->dt, err)) != VM_OK)
        return st;
    return vm_h5_attr_string(f->g_flow, "initial", vm_initial_name(sc->flow.params.initial), err);
}

/* Summary attributes written after the last output time. Inside the HDF5 critical section. */
static vm_status write_tail(hid_t loc, const run_files *f, int has_shape, int contact, double h,
                            const vm_run_summary *sum, int fitted, vm_error *err)
{
    vm_status st;
    if (fitted && ((st = vm_h5_attr_double(f->g_flow, "tau", sum->tau, err)) != VM_OK ||
                   (st = vm_h5_attr_double(f->g_flow, "tau_a", sum->tau_a, err)) != VM_OK ||
                   (st = vm_h5_attr_double(f->g_flow, "tau_B", sum->tau_B, err)) != VM_OK ||
                   (st = vm_h5_attr_double(f->g_flow, "tau_residual", sum->tau_residual, err)) !=
                       VM_OK))
        return st;
    if ((st = vm_h5_attr_double(loc, "wall_flow", sum->wall_flow, err)) != VM_OK ||
        (st = vm_h5_attr_double(loc, "wall_shape", sum->wall_shape, err)) != VM_OK ||
        (st = vm_h5_attr_double(loc, "wall_analysis", sum->wall_analysis, err)) != VM_OK ||
        (st = vm_h5_attr_double(loc, "wall_total", sum->wall_total, err)) != VM_OK)
        return st;
    if (has_shape && ((st = vm_h5_attr_int(loc, "self_intersecting_times",
                                           sum->n_self_intersecting, err)) != VM_OK ||
                      (st = vm_h5_attr_double(loc, "self_intersection_t_first",
                                              sum->self_intersection_t_first, err)) != VM_OK ||
                      (st = vm_h5_attr_double(loc, "self_intersection_t_last",
                                              sum->self_intersection_t_last, err)) != VM_OK ||
                      (st = vm_h5_attr_double(loc, "min_gap", sum->min_gap, err)) != VM_OK ||
                      (st = vm_h5_attr_int(loc, "unstable_times", sum->n_unstable, err)) !=
                          VM_OK ||
                      (st = vm_h5_attr_double(loc, "unstable_t_first", sum->unstable_t_first,
                                              err)) != VM_OK ||
                      (st = vm_h5_attr_double(loc, "unstable_t_last", sum->unstable_t_last,
                                              err)) != VM_OK ||
                      (st = vm_h5_attr_int(loc, "stability_factorizations",
                                           sum->stability_factorizations, err)) != VM_OK ||
                      (st = vm_h5_attr_int(loc, "stability_shortcuts", sum->stability_shortcuts,
                                           err)) != VM_OK ||
                      (st = vm_h5_attr_int(loc, "escapes", sum->escapes, err)) != VM_OK))
        return st;
    if (contact &&
        ((st = vm_h5_attr_int(loc, "contact_times", sum->n_contact_times, err)) != VM_OK ||
         (st = vm_h5_attr_double(loc, "max_energy_contact", sum->max_energy_contact, err)) !=
             VM_OK))
        return st;
    if (has_shape)
        return vm_h5_attr_double(loc, "h", h, err);
    return VM_OK;
}

void vm_sweep_summary_pack(const vm_run_summary *s, double v[VM_SWEEP_SUMMARY_N])
{
    /* wall_total last: a resumed case's figures equal an uninterrupted one's but for it. */
    const double x[VM_SWEEP_SUMMARY_N] = {
        s->n_outputs,   s->n_shapes,       s->n_converged, s->tau,       s->peak_r,
        s->peak_r_time, s->peak_slope,     s->peak_intercept, s->max_abs_K, s->max_extent,
        s->n_self_intersecting, s->self_intersection_t_first, s->self_intersection_t_last,
        s->min_gap,     s->n_unstable,     s->unstable_t_first, s->unstable_t_last,
        s->stability_factorizations, s->stability_shortcuts, s->escapes, s->wall_total};
    memcpy(v, x, sizeof x);
}

void vm_sweep_summary_unpack(const double v[VM_SWEEP_SUMMARY_N], vm_run_summary *s)
{
    memset(s, 0, sizeof *s);
    s->n_outputs = (int)v[0];
    s->n_shapes = (int)v[1];
    s->n_converged = (int)v[2];
    s->tau = v[3];
    s->tau_a = s->tau_B = s->tau_residual = NAN; /* on the case's /flow group */
    s->peak_r = v[4];
    s->peak_r_time = v[5];
    s->peak_slope = v[6];
    s->peak_intercept = v[7];
    s->max_abs_K = v[8];
    s->max_extent = v[9];
    s->n_self_intersecting = (int)v[10];
    s->self_intersection_t_first = v[11];
    s->self_intersection_t_last = v[12];
    s->min_gap = v[13];
    s->n_unstable = (int)v[14];
    s->unstable_t_first = v[15];
    s->unstable_t_last = v[16];
    s->stability_factorizations = (int)v[17];
    s->stability_shortcuts = (int)v[18];
    s->escapes = (int)v[19];
    s->wall_total = v[20];
}

/* A sweep case's `sweep_summary` attribute. Inside the HDF5 critical section. */
static vm_status write_case_summary(hid_t g, const vm_run_summary *sum, vm_error *err)
{
    double v[VM_SWEEP_SUMMARY_N];
    vm_sweep_summary_pack(sum, v);
    const hsize_t dims[1] = {VM_SWEEP_SUMMARY_N};
    hid_t space = H5Screate_simple(1, dims, NULL), attr = H5I_INVALID_HID;
    vm_status st = VM_OK;
    if (space < 0 || (H5Aexists(g, "sweep_summary") > 0 && H5Adelete(g, "sweep_summary") < 0) ||
        (attr = H5Acreate2(g, "sweep_summary", H5T_IEEE_F64LE, space, H5P_DEFAULT,
                           H5P_DEFAULT)) < 0 ||
        H5Awrite(attr, H5T_NATIVE_DOUBLE, v) < 0)
        st = vm_error_set(err, VM_ERR_IO, "HDF5: cannot write attribute sweep_summary");
    if (attr >= 0)
        H5Aclose(attr);
    if (space >= 0)
        H5Sclose(space);
    return st;
}

/* One case's slot: its series, and what end_case needs from earlier calls. */
typedef struct h5_slot {
    run_files f;
    int begun;
    int has_shape, contact;
    double h;
    double last_flush;
    int has_summary;
    vm_run_summary sum;
} h5_slot;

typedef struct h5_sink {
    vm_sink base;
    hid_t file;
    int n;
    const hid_t *locs;
    int sweep;
    const char *path;
    h5_slot *slots;
} h5_sink;

static vm_status h5_check_slot(const h5_sink *s, int c, vm_error *err)
{
    if (c < 0 || c >= s->n)
        return vm_error_set(err, VM_ERR_INTERNAL, "result sink: case %d of %d", c, s->n);
    return VM_OK;
}

static vm_status h5_begin(vm_sink *sink, int c, const vm_case_head *head, vm_error *err)
{
    h5_sink *s = (h5_sink *)sink;
    vm_status st = h5_check_slot(s, c, err);
    if (st != VM_OK)
        return st;
    h5_slot *slot = &s->slots[c];
    run_files_init(&slot->f);
    slot->begun = 1;
    slot->has_shape = head->has_shape;
    slot->contact = has_contact(head);
    slot->h = head->h;
    slot->has_summary = 0;
#pragma omp critical(vm_hdf5)
    st = write_head(head, s->locs[c], &slot->f, err);
    slot->last_flush = vm_clock_seconds();
    return st;
}

static vm_status h5_put_time(vm_sink *sink, int c, const vm_time_record *rec, vm_error *err)
{
    h5_sink *s = (h5_sink *)sink;
    vm_status st = h5_check_slot(s, c, err);
    if (st != VM_OK)
        return st;
    h5_slot *slot = &s->slots[c];
    const int flush = s->file >= 0 && vm_clock_seconds() - slot->last_flush > 1.0;
#pragma omp critical(vm_hdf5)
    {
        st = write_time(&slot->f, rec, err);
        if (st == VM_OK && flush)
            H5Fflush(s->file, H5F_SCOPE_GLOBAL);
    }
    if (st == VM_OK && flush)
        slot->last_flush = vm_clock_seconds();
    return st;
}

static vm_status h5_put_summary(vm_sink *sink, int c, const vm_run_summary *sum, int fitted,
                                vm_error *err)
{
    h5_sink *s = (h5_sink *)sink;
    vm_status st = h5_check_slot(s, c, err);
    if (st != VM_OK)
        return st;
    h5_slot *slot = &s->slots[c];
    slot->sum = *sum;
    slot->has_summary = 1;
#pragma omp critical(vm_hdf5)
    st = write_tail(s->locs[c], &slot->f, slot->has_shape, slot->contact, slot->h, sum, fitted, err);
    return st;
}

static vm_status h5_end(vm_sink *sink, int c, int complete, vm_error *err)
{
    h5_sink *s = (h5_sink *)sink;
    vm_status st = h5_check_slot(s, c, err);
    if (st != VM_OK)
        return st;
    h5_slot *slot = &s->slots[c];
    if (!slot->begun)
        return VM_OK;
#pragma omp critical(vm_hdf5)
    {
        if (complete)
            st = vm_h5_attr_int(s->locs[c], "complete", 1, err);
        run_files_close(&slot->f);
        run_files_init(&slot->f);
    }
    slot->begun = 0;
    /* Mark a sweep's case finished for --resume, and put that on disk now: a sweep killed
     * later keeps this case. */
    if (st == VM_OK && complete && s->sweep) {
        if (!slot->has_summary)
            return vm_error_set(err, VM_ERR_INTERNAL, "result sink: case %d ended without "
                                "its summary", c);
#pragma omp critical(vm_hdf5)
        {
            st = write_case_summary(s->locs[c], &slot->sum, err);
            if (st == VM_OK && H5Fflush(s->file, H5F_SCOPE_GLOBAL) < 0)
                st = vm_error_set(err, VM_ERR_IO, "%s: cannot flush the file (disk full?)",
                                  s->path);
        }
    }
    return st;
}

static const vm_sink_ops h5_ops = {
    .begin_case = h5_begin,
    .put_time = h5_put_time,
    .put_summary = h5_put_summary,
    .end_case = h5_end,
};

vm_status vm_h5_sink_create(hid_t file, int n_cases, const hid_t *locs, int sweep,
                            const char *path, vm_sink **out, vm_error *err)
{
    *out = NULL;
    h5_sink *s = calloc(1, sizeof *s);
    h5_slot *slots = calloc((size_t)(n_cases > 0 ? n_cases : 1), sizeof *slots);
    if (!s || !slots) {
        free(s);
        free(slots);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    s->base.ops = &h5_ops;
    s->file = file;
    s->n = n_cases;
    s->locs = locs;
    s->sweep = sweep;
    s->path = path ? path : "";
    s->slots = slots;
    for (int c = 0; c < n_cases; c++)
        run_files_init(&slots[c].f);
    *out = &s->base;
    return VM_OK;
}

void vm_h5_sink_destroy(vm_sink *sink)
{
    if (!sink)
        return;
    h5_sink *s = (h5_sink *)sink;
    for (int c = 0; c < s->n; c++)
        if (s->slots[c].begun) {
#pragma omp critical(vm_hdf5)
            run_files_close(&s->slots[c].f);
        }
    free(s->slots);
    free(s);
}
