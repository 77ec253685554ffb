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

static vm_status check_record(const vm_time_record *r, long N, int prescribed, vm_error *err)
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

vm_status vm_run_execute_sink(vm_run_state *s, vm_sink *sink, int c, const vm_run_hooks *hooks,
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
    sum.unstable_t_first = sum.unstable_t_last = NAN;
    sum.min_gap = INFINITY;
    const double t_start = vm_clock_seconds();

    int begun = 0; /* sink->begin_case was called: end_case must follow */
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
    const vm_case_head head = {
        .scene = sc,
        .mesh = mesh,
        .design = s->design,
        .has_flow = s->flow != NULL,
        .has_shape = s->shape != NULL,
        .integrator = s->flow ? vm_integrator_name(s->flow_params.integrator) : NULL,
        .dt = s->flow_params.dt,
        .h = s->shape ? vm_shape_thickness(s->shape_params.eps, s->shape_params.kappa) : 0.0};
    begun = 1;
    if ((st = sink->ops->begin_case(sink, c, &head, err)) != VM_OK)
        goto done;

    /* Regression lines are fitted in the window when the scene asks for them. */
    const int regression = s->shape && sc->analysis.curvature && sc->analysis.regression;
    int stopped = 0;
    for (int j = 0; j < T; j++) {
        vm_time_record rec;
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
            prog.stable = rec.rep.stable;
            prog.lowest_eigenvalue = rec.rep.lowest_eigenvalue;
            sum.stability_factorizations += rec.rep.stability_factorizations;
            sum.stability_shortcuts += rec.rep.stability_shortcut;
            sum.escapes += rec.rep.escapes;
            if (rec.rep.stable == 0) {
                if (sum.n_unstable++ == 0)
                    sum.unstable_t_first = rec.t;
                sum.unstable_t_last = rec.t;
            }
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
                if (regression && in_window(sc, rec.t)) {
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
        if ((st = sink->ops->put_time(sink, c, &rec, err)) != VM_OK)
            goto done;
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
    if ((st = sink->ops->put_summary(sink, c, &sum, fitted, err)) != VM_OK)
        goto done;
    if (stopped) {
        st = vm_error_set(err, VM_ERR_INTERRUPTED,
                          "interrupted after t = %g (%d of %d output times kept; the file is "
                          "marked incomplete)",
                          times[sum.n_outputs - 1], sum.n_outputs, T);
        goto done;
    }
done:
    if (begun) {
        /* complete = 1 only when everything above went through; after a failure the
         * sink's own error must not hide the first one. */
        vm_error end_err;
        const vm_status es =
            sink->ops->end_case(sink, c, st == VM_OK, st == VM_OK ? err : &end_err);
        if (st == VM_OK)
            st = es;
    }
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
        summary->unstable_t_first = summary->unstable_t_last = NAN;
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

vm_status vm_run_execute(vm_run_state *s, hid_t loc, hid_t flush_file, const vm_run_hooks *hooks,
                         vm_run_summary *summary, vm_error *err)
{
    vm_sink *sink;
    vm_status st = vm_h5_sink_create(flush_file, 1, &loc, 0, "", &sink, err);
    if (st != VM_OK)
        return st;
    st = vm_run_execute_sink(s, sink, 0, hooks, summary, err);
    vm_h5_sink_destroy(sink);
    return st;
}
