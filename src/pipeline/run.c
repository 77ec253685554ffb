/* One run, from a loaded scene to a result file (see run.h). The stages are built first,
 * so every error that input can cause is reported before a file exists; then output
 * times are computed and appended one by one. */
#include "pipeline/run_internal.h"

#include <gsl/gsl_eigen.h>
#include <gsl/gsl_errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "io/field.h"
#include "io/h5.h"
#include "veinmorph/analysis.h"
#include "veinmorph/design.h"
#include "veinmorph/flow.h"
#include "veinmorph/mesh.h"
#include "veinmorph/selfcheck.h"
#include "veinmorph/shape.h"
#include "vm_config.h"
#include "model/clock.h"

struct vm_run_state {
    const vm_scene *scene;
    vm_mesh *mesh;
    vm_design *design;        /* NULL with a prescribed field */
    vm_flow *flow;            /* NULL with a prescribed field */
    vm_flow_params flow_params;
    double *field;            /* prescribed w, n_field_rows x N; NULL otherwise */
    int n_field_rows;
    vm_shape *shape;          /* NULL when mechanics is off */
    vm_selfcheck *selfcheck;  /* with shape: does each shape pass through itself? */
    vm_shape_params shape_params;
    int n_outputs;
    double dt_out;
    int stop_on_failure;
};

void vm_run_state_destroy(vm_run_state *s)
{
    if (!s)
        return;
    vm_selfcheck_destroy(s->selfcheck);
    vm_shape_destroy(s->shape);
    vm_flow_destroy(s->flow);
    free(s->field);
    vm_design_destroy(s->design);
    vm_mesh_destroy(s->mesh);
    free(s);
}

vm_status vm_run_prepare(const vm_scene *sc, vm_run_state **out, vm_error *err)
{
    *out = NULL;
    vm_run_state *s = calloc(1, sizeof *s);
    if (!s)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    s->scene = sc;
    vm_status st = vm_mesh_create(sc->mesh.midline, sc->mesh.half_rows, &s->mesh, err);
    if (st != VM_OK)
        goto fail;
    const int N = s->mesh->n_nodes;
    s->dt_out = sc->flow.params.output_every;
    s->stop_on_failure = strcmp(sc->mechanics.on_failure, "stop") == 0;

    if (sc->mechanics.fluid_field_file) {
        /* Prescribed growth: no design and no flow network. */
#pragma omp critical(vm_hdf5)
        st = vm_field_read(sc->mechanics.fluid_field_file, sc->mechanics.fluid_field_dataset, N,
                           &s->field, &s->n_field_rows, err);
        if (st != VM_OK)
            goto fail;
        s->n_outputs = s->n_field_rows;
    } else {
        st = vm_design_build(s->mesh, &sc->design, &s->design, err);
        if (st != VM_OK)
            goto fail;
        s->flow_params = sc->flow.params;
        st = vm_flow_create(s->mesh, s->design->resistance, &s->flow_params, &s->flow, err);
        if (st != VM_OK)
            goto fail;
        s->n_outputs = sc->flow.n_outputs;
    }
    if (sc->mechanics.enabled && sc->analysis.curvature && sc->analysis.regression &&
        N - s->mesh->n_boundary < 3) {
        /* Refuse before any file exists: the fit would fail at the first output time. */
        st = vm_error_set(err, VM_ERR_INVALID,
                          "analysis.regression needs at least 3 interior nodes and a %d x %d mesh "
                          "has %d; set analysis.regression = false or enlarge the mesh",
                          sc->mesh.midline, sc->mesh.half_rows, N - s->mesh->n_boundary);
        goto fail;
    }
    if (sc->mechanics.enabled) {
        s->shape_params = sc->mechanics.params;
        st = vm_shape_create(s->mesh, &s->shape_params, &s->shape, err);
        if (st == VM_OK)
            st = vm_selfcheck_create(s->mesh, &s->selfcheck, err);
        if (st != VM_OK)
            goto fail;
    }
    *out = s;
    return VM_OK;
fail:
    vm_run_state_destroy(s);
    return st;
}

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
    vm_h5_series self_x, min_gap, e_contact, contact_pairs, contact_dist;
    vm_h5_series r_time, r_slope, r_intercept, r_r;
} run_files;

static void run_files_close(run_files *f)
{
    vm_h5_series *all[] = {&f->time,   &f->pressure,  &f->fluid,     &f->relative, &f->positions,
                           &f->energy, &f->e_stretch, &f->e_bend,    &f->gnorm,    &f->iters,
                           &f->converged, &f->curvature, &f->r_time, &f->r_slope, &f->r_intercept,
                           &f->r_r, &f->self_x, &f->min_gap, &f->e_contact,
                           &f->contact_pairs, &f->contact_dist};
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
    f->r_time = f->r_slope = f->r_intercept = f->r_r = none;
}

static vm_status open_series(const vm_run_state *s, hid_t loc, run_files *f, vm_error *err)
{
    const vm_scene *sc = s->scene;
    const unsigned store = sc->output.store;
    const hsize_t N = (hsize_t)s->mesh->n_nodes, N3[2] = {N, 3};
    vm_status st;
#define SERIES(loc_, name, type, n_tail, tail, dst)                                         \
    do {                                                                                    \
        if ((st = vm_h5_series_create(loc_, name, type, n_tail, tail, dst, err)) != VM_OK) \
            return st;                                                                      \
    } while (0)
    if ((st = vm_h5_group(loc, "flow", &f->g_flow, err)) != VM_OK)
        return st;
    SERIES(f->g_flow, "time", H5T_NATIVE_DOUBLE, 0, NULL, &f->time);
    if (s->flow && (store & VM_STORE_PRESSURE))
        SERIES(f->g_flow, "pressure", H5T_NATIVE_DOUBLE, 1, &N, &f->pressure);
    if (s->flow && (store & VM_STORE_FLUID))
        SERIES(f->g_flow, "fluid", H5T_NATIVE_DOUBLE, 1, &N, &f->fluid);
    if (store & VM_STORE_RELATIVE_FLUID)
        SERIES(f->g_flow, "relative_fluid", H5T_NATIVE_DOUBLE, 1, &N, &f->relative);
    if (s->shape) {
        if ((st = vm_h5_group(loc, "shape", &f->g_shape, err)) != VM_OK)
            return st;
        if (store & VM_STORE_POSITIONS)
            SERIES(f->g_shape, "positions", H5T_NATIVE_DOUBLE, 2, N3, &f->positions);
        SERIES(f->g_shape, "energy", H5T_NATIVE_DOUBLE, 0, NULL, &f->energy);
        SERIES(f->g_shape, "energy_stretch", H5T_NATIVE_DOUBLE, 0, NULL, &f->e_stretch);
        SERIES(f->g_shape, "energy_bend", H5T_NATIVE_DOUBLE, 0, NULL, &f->e_bend);
        /* The contact term's part (in energy, beside stretch and bend) only when it is on:
         * a contact-free file stays as it was. */
        if (s->shape_params.contact == VM_CONTACT_BARRIER) {
            SERIES(f->g_shape, "energy_contact", H5T_NATIVE_DOUBLE, 0, NULL, &f->e_contact);
            SERIES(f->g_shape, "contact_pairs", H5T_NATIVE_INT32, 0, NULL, &f->contact_pairs);
            SERIES(f->g_shape, "contact_distance", H5T_NATIVE_DOUBLE, 0, NULL,
                   &f->contact_dist);
            if ((st = vm_h5_attr_string(f->g_shape, "contact", "barrier", err)) != VM_OK ||
                (st = vm_h5_attr_double(f->g_shape, "contact_gap", s->shape_params.contact_gap,
                                        err)) != VM_OK)
                return st;
        }
        SERIES(f->g_shape, "gradient_norm", H5T_NATIVE_DOUBLE, 0, NULL, &f->gnorm);
        SERIES(f->g_shape, "iterations", H5T_NATIVE_INT32, 0, NULL, &f->iters);
        SERIES(f->g_shape, "converged", H5T_NATIVE_UINT8, 0, NULL, &f->converged);
        /* Always: a shape that passes through itself must never read as a prediction. */
        SERIES(f->g_shape, "self_intersections", H5T_NATIVE_INT32, 0, NULL, &f->self_x);
        SERIES(f->g_shape, "min_gap", H5T_NATIVE_DOUBLE, 0, NULL, &f->min_gap);
        if (sc->analysis.curvature && (store & VM_STORE_GAUSSIAN_CURVATURE))
            SERIES(f->g_shape, "gaussian_curvature", H5T_NATIVE_DOUBLE, 1, &N, &f->curvature);
        if ((st = vm_h5_attr_double(f->g_shape, "h",
                                    vm_shape_thickness(s->shape_params.eps, s->shape_params.kappa),
                                    err)) != VM_OK)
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

static int in_window(const vm_scene *sc, double t)
{
    /* Output times are multiples of output_every; compare with a relative slack so that
     * 0.1 * 10 counts as 1. */
    const double slack = 1e-9 * fmax(1.0, fabs(t));
    return t >= sc->analysis.regression_t_min - slack && t <= sc->analysis.regression_t_max + slack;
}

/* Spread of the positions along their least principal axis: how far the sheet has left
 * its best-fitting plane, whatever rigid motion it made. */
static double out_of_plane_extent(const double *x, int n)
{
    double c[3] = {0, 0, 0}, cov[9] = {0};
    for (int v = 0; v < n; v++)
        for (int a = 0; a < 3; a++)
            c[a] += x[3 * v + a] / n;
    for (int v = 0; v < n; v++)
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                cov[3 * a + b] += (x[3 * v + a] - c[a]) * (x[3 * v + b] - c[b]);
    gsl_matrix_view m = gsl_matrix_view_array(cov, 3, 3);
    double eval[3], evec[9];
    gsl_vector_view ev = gsl_vector_view_array(eval, 3);
    gsl_matrix_view V = gsl_matrix_view_array(evec, 3, 3);
    gsl_eigen_symmv_workspace *ws = gsl_eigen_symmv_alloc(3);
    if (!ws || gsl_eigen_symmv(&m.matrix, &ev.vector, &V.matrix, ws) != GSL_SUCCESS) {
        gsl_eigen_symmv_free(ws);
        return NAN;
    }
    gsl_eigen_symmv_free(ws);
    int least = 0;
    for (int a = 1; a < 3; a++)
        if (eval[a] < eval[least])
            least = a;
    double lo = INFINITY, hi = -INFINITY;
    for (int v = 0; v < n; v++) {
        double d = 0.0;
        for (int a = 0; a < 3; a++)
            d += (x[3 * v + a] - c[a]) * evec[3 * a + least];
        lo = fmin(lo, d);
        hi = fmax(hi, d);
    }
    return hi - lo;
}

/* What one output time produced, gathered before it is written. */
typedef struct time_record {
    double t;
    const double *pressure, *fluid, *w;  /* NULL when not computed */
    int shape_done;
    vm_shape_report rep;
    vm_selfcheck_report self;
    const double *positions;
    const double *K;                     /* NULL when curvature is off */
    int regressed;
    vm_regression reg;
} time_record;

/* NaN or Inf must never reach a result file, where it would read as a result: every array
 * of an output time is checked before anything of it is written, and the run stops naming
 * the time, the stage and the entry. */
static vm_status check_finite(const double *x, long n, double t, const char *stage,
                              const char *what, vm_error *err)
{
    for (long i = 0; x && i < n; i++)
        if (!isfinite(x[i]))
            return vm_error_set(err, VM_ERR_NUMERIC,
                                "t = %g, %s: %s is %g at entry %ld; stopped before writing it "
                                "(the file keeps the earlier output times, complete = 0)",
                                t, stage, what, x[i], i);
    return VM_OK;
}

static vm_status check_record(const time_record *r, long N, int prescribed, vm_error *err)
{
    vm_status st;
    if ((st = check_finite(r->w, N, r->t, prescribed ? "prescribed field" : "flow",
                           "relative fluid", err)) != VM_OK ||
        (st = check_finite(r->pressure, N, r->t, "flow", "pressure", err)) != VM_OK ||
        (st = check_finite(r->fluid, N, r->t, "flow", "fluid", err)) != VM_OK)
        return st;
    if (r->shape_done) {
        const double e[4] = {r->rep.energy, r->rep.energy_stretch, r->rep.energy_bend,
                             r->rep.grad_inf};
        if ((st = check_finite(r->positions, 3 * N, r->t, "shape", "a position", err)) != VM_OK ||
            (st = check_finite(e, 4, r->t, "shape", "energy or gradient", err)) != VM_OK)
            return st;
    }
    return check_finite(r->K, N, r->t, "curvature", "Gaussian curvature", err);
}

/* Appends one output time to every open series. Called inside the HDF5 critical section. */
static vm_status write_time(run_files *f, const time_record *r, vm_error *err)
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
            (st = put(&f->min_gap, &r->self.min_gap, err)) != VM_OK)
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
static vm_status write_head(const vm_run_state *s, hid_t loc, run_files *f, vm_error *err)
{
    const vm_scene *sc = s->scene;
    vm_status st;
    if ((st = vm_h5_attr_int(loc, "complete", 0, err)) != VM_OK ||
        (st = vm_h5_attr_string(loc, "version", VM_VERSION_STRING, err)) != VM_OK ||
        (st = write_params(sc, loc, err)) != VM_OK || (st = vm_run_write_mesh(s->mesh, loc, err)) != VM_OK)
        return st;
    if (s->design && (st = write_design(s->design, loc, err)) != VM_OK)
        return st;
    if ((st = open_series(s, loc, f, err)) != VM_OK)
        return st;
    if ((st = vm_run_describe(loc, err)) != VM_OK)
        return st;
    if (!s->flow)
        return vm_h5_attr_string(f->g_flow, "source", "prescribed", err);
    if ((st = vm_h5_attr_string(f->g_flow, "integrator",
                                vm_integrator_name(s->flow_params.integrator), err)) != VM_OK ||
        (st = vm_h5_attr_double(f->g_flow, "dt", s->flow_params.dt, err)) != VM_OK)
        return st;
    return vm_h5_attr_string(f->g_flow, "initial", vm_initial_name(sc->flow.params.initial), err);
}

/* Summary attributes written after the last output time. Inside the HDF5 critical section. */
static vm_status write_tail(const vm_run_state *s, hid_t loc, const run_files *f,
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
    if (s->shape && ((st = vm_h5_attr_int(loc, "self_intersecting_times",
                                          sum->n_self_intersecting, err)) != VM_OK ||
                     (st = vm_h5_attr_double(loc, "self_intersection_t_first",
                                             sum->self_intersection_t_first, err)) != VM_OK ||
                     (st = vm_h5_attr_double(loc, "self_intersection_t_last",
                                             sum->self_intersection_t_last, err)) != VM_OK ||
                     (st = vm_h5_attr_double(loc, "min_gap", sum->min_gap, err)) != VM_OK))
        return st;
    if (s->shape && s->shape_params.contact == VM_CONTACT_BARRIER &&
        ((st = vm_h5_attr_int(loc, "contact_times", sum->n_contact_times, err)) != VM_OK ||
         (st = vm_h5_attr_double(loc, "max_energy_contact", sum->max_energy_contact, err)) !=
             VM_OK))
        return st;
    if (s->shape)
        return vm_h5_attr_double(
            loc, "h", vm_shape_thickness(s->shape_params.eps, s->shape_params.kappa), err);
    return VM_OK;
}

vm_status vm_run_execute(vm_run_state *s, hid_t loc, hid_t flush_file, const vm_run_hooks *hooks,
                         vm_run_summary *summary, vm_error *err)
{
    const vm_scene *sc = s->scene;
    const vm_mesh *mesh = s->mesh;
    const int N = mesh->n_nodes, T = s->n_outputs;
    vm_run_summary sum;
    memset(&sum, 0, sizeof sum);
    sum.tau = sum.tau_a = sum.tau_B = sum.tau_residual = NAN;
    sum.peak_r = sum.peak_r_time = sum.peak_slope = sum.peak_intercept = NAN;
    sum.self_intersection_t_first = sum.self_intersection_t_last = NAN;
    sum.min_gap = INFINITY;
    const double t_start = vm_clock_seconds();

    run_files f;
    run_files_init(&f);
    double *times = malloc(sizeof(double) * (size_t)T);
    double *mean_w = malloc(sizeof(double) * (size_t)T);
    double *K = malloc(sizeof(double) * (size_t)N);
    double *work = malloc(sizeof(double) * 2 * (size_t)N);
    const vm_surface surf = vm_surface_from_mesh(mesh);
    vm_status st = VM_OK;
    if (!times || !mean_w || !K || !work) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    /* HDF5 from Debian is not thread-safe: every HDF5 call of the library happens inside
     * this one named critical section, so sweeps may run cases in parallel threads. */
#pragma omp critical(vm_hdf5)
    st = write_head(s, loc, &f, err);
    if (st != VM_OK)
        goto done;

    double last_flush = vm_clock_seconds();
    int stopped = 0;
    for (int j = 0; j < T; j++) {
        time_record rec;
        memset(&rec, 0, sizeof rec);
        rec.t = j * s->dt_out;
        double t0 = vm_clock_seconds();
        if (s->flow) {
            if ((st = vm_flow_advance(s->flow, rec.t, err)) != VM_OK)
                goto done;
            rec.w = vm_flow_relative_fluid(s->flow);
            rec.pressure = vm_flow_pressure(s->flow);
            rec.fluid = vm_flow_fluid(s->flow);
        } else {
            rec.w = s->field + (size_t)j * (size_t)N;
        }
        double mw = 0.0;
        for (int v = 0; v < N; v++)
            mw += rec.w[v];
        mw /= N;
        times[j] = rec.t;
        mean_w[j] = mw;
        sum.wall_flow += vm_clock_seconds() - t0;

        vm_run_progress prog = {.index = j, .n_outputs = T, .t = rec.t, .mean_w = mw};
        int give_up = 0;
        vm_error serr;
        vm_error_clear(&serr);
        if (s->shape) {
            t0 = vm_clock_seconds();
            if ((st = vm_shape_set_fluid(s->shape, rec.w, err)) != VM_OK) {
                vm_error_prefix(err, "t = %g, shape: ", rec.t);
                goto done;
            }
            const vm_status rs = vm_shape_relax(s->shape, &rec.rep, &serr);
            if (rs < 0) {
                st = vm_error_set(err, rs, "t = %g: shape solve failed: %s", rec.t, serr.message);
                goto done;
            }
            rec.shape_done = 1;
            rec.positions = vm_shape_positions(s->shape);
            sum.n_shapes++;
            sum.n_converged += rec.rep.converged;
            prog.shape_done = 1;
            prog.converged = rec.rep.converged;
            prog.iterations = rec.rep.iterations;
            sum.max_extent = fmax(sum.max_extent, out_of_plane_extent(rec.positions, N));
            sum.wall_shape += vm_clock_seconds() - t0;
            give_up = !rec.rep.converged && s->stop_on_failure;
            t0 = vm_clock_seconds();
            if (sc->analysis.curvature && !give_up) {
                if ((st = vm_gaussian_curvature(&surf, rec.positions, K, NULL, err)) != VM_OK)
                    goto done;
                rec.K = K;
                for (int v = 0; v < N; v++)
                    sum.max_abs_K = fmax(sum.max_abs_K, fabs(K[v]));
                if (f.r_time.dset >= 0 && in_window(sc, rec.t)) {
                    vm_error rerr;
                    const vm_status rs2 =
                        vm_regression_fit(rec.w, K, mesh->boundary, N, work, &rec.reg, &rerr);
                    if (rs2 == VM_ERR_NUMERIC) {
                        /* w does not vary over the interior: the line is undefined. */
                        rec.reg.slope = rec.reg.intercept = rec.reg.r = NAN;
                    } else if (rs2 != VM_OK) {
                        st = vm_error_set(err, rs2, "t = %g: regression: %s", rec.t, rerr.message);
                        goto done;
                    }
                    rec.regressed = 1;
                    if (isfinite(rec.reg.r) && !(rec.reg.r <= sum.peak_r)) {
                        sum.peak_r = rec.reg.r;
                        sum.peak_r_time = rec.t;
                        sum.peak_slope = rec.reg.slope;
                        sum.peak_intercept = rec.reg.intercept;
                    }
                }
            }
            sum.wall_analysis += vm_clock_seconds() - t0;
        }
        if ((st = check_record(&rec, N, s->flow == NULL, err)) != VM_OK)
            goto done;
        if (rec.shape_done) {
            /* After the finiteness checks, which name a bad position better; reads the
             * positions only, so every other output stays as it was. */
            t0 = vm_clock_seconds();
            if ((st = vm_selfcheck_eval(s->selfcheck, rec.positions, NULL, &rec.self, err)) !=
                VM_OK) {
                vm_error_prefix(err, "t = %g: ", rec.t);
                goto done;
            }
            prog.self_intersections = rec.self.crossings;
            prog.min_gap = rec.self.min_gap;
            sum.wall_analysis += vm_clock_seconds() - t0;
        }
        const int flush = flush_file >= 0 && vm_clock_seconds() - last_flush > 1.0;
#pragma omp critical(vm_hdf5)
        {
            st = write_time(&f, &rec, err);
            if (st == VM_OK && flush)
                H5Fflush(flush_file, H5F_SCOPE_GLOBAL);
        }
        if (st != VM_OK)
            goto done;
        if (flush)
            last_flush = vm_clock_seconds();
        sum.n_outputs = j + 1;
        if (rec.shape_done) {
            sum.min_gap = fmin(sum.min_gap, rec.self.min_gap);
            sum.n_contact_times += rec.rep.contact_pairs > 0;
            sum.max_energy_contact = fmax(sum.max_energy_contact, rec.rep.energy_contact);
            if (rec.self.crossings > 0) {
                if (sum.n_self_intersecting++ == 0)
                    sum.self_intersection_t_first = rec.t;
                sum.self_intersection_t_last = rec.t;
            }
        }
        if (give_up) {
            st = vm_error_set(err, VM_WARN_NOT_CONVERGED,
                              "t = %g: shape solve did not converge (gradient %.3g > gtol %.3g "
                              "after %d iterations): %s; stopping as mechanics.on_failure = stop",
                              rec.t, rec.rep.grad_inf, s->shape_params.gtol, rec.rep.iterations,
                              serr.message);
            goto done;
        }
        prog.elapsed = vm_clock_seconds() - t_start;
        if (hooks && hooks->progress)
            hooks->progress(hooks->user, &prog);
        if (hooks && hooks->stop && *hooks->stop) {
            stopped = 1;
            break;
        }
    }

    /* Time constant of the mean fluid content, over the output times t >= 1 (docs/model.md §2). */
    int fitted = 0;
    if (s->flow && sc->analysis.tau_fit && !stopped) {
        int first = 0;
        while (first < sum.n_outputs && times[first] < 1.0 - 1e-9)
            first++;
        vm_tau_fit fit;
        vm_error ferr;
        fitted = 1;
        if (sum.n_outputs - first >= 4 &&
            vm_fit_tau(times + first, mean_w + first, sum.n_outputs - first, &fit, &ferr) ==
                VM_OK) {
            sum.tau = fit.tau;
            sum.tau_a = fit.a;
            sum.tau_B = fit.B;
            sum.tau_residual = fit.residual;
        }
    }
    sum.wall_total = vm_clock_seconds() - t_start;
#pragma omp critical(vm_hdf5)
    st = write_tail(s, loc, &f, &sum, fitted, err);
    if (st != VM_OK)
        goto done;
    if (stopped) {
        st = vm_error_set(err, VM_ERR_INTERRUPTED,
                          "interrupted after t = %g (%d of %d output times kept; the file is "
                          "marked incomplete)",
                          times[sum.n_outputs - 1], sum.n_outputs, T);
        goto done;
    }
#pragma omp critical(vm_hdf5)
    st = vm_h5_attr_int(loc, "complete", 1, err);
done:
#pragma omp critical(vm_hdf5)
    run_files_close(&f);
    free(times);
    free(mean_w);
    free(K);
    free(work);
    if (summary)
        *summary = sum;
    return st;
}

vm_status vm_run(const vm_scene *scene, const char *out_path, const vm_run_hooks *hooks,
                 vm_run_summary *summary, vm_error *err)
{
    /* The caller may read the summary after any failure (cmd_run does). */
    if (summary) {
        memset(summary, 0, sizeof *summary);
        summary->tau = summary->tau_a = summary->tau_B = summary->tau_residual = NAN;
        summary->peak_r = summary->peak_r_time = NAN;
        summary->self_intersection_t_first = summary->self_intersection_t_last = NAN;
        summary->min_gap = INFINITY;
    }
    vm_h5_quiet_state quiet;
    vm_h5_quiet_begin(&quiet);
    vm_run_state *s = NULL;
    vm_status st = vm_run_prepare(scene, &s, err);
    if (st != VM_OK) {
        vm_h5_quiet_end(&quiet);
        return st;
    }
    hid_t file;
    st = vm_h5_create(out_path, &file, err);
    if (st == VM_OK) {
        st = vm_h5_provenance(file, hooks ? hooks->command_line : NULL, err);
        if (st == VM_OK)
            st = vm_run_execute(s, file, file, hooks, summary, err);
        if (H5Fclose(file) < 0 && st == VM_OK)
            st = vm_error_set(err, VM_ERR_IO, "%s: cannot close the file (disk full?)", out_path);
    }
    vm_run_state_destroy(s);
    vm_h5_quiet_end(&quiet);
    return st;
}
