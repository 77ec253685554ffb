/* The result sink: where the run pipeline hands what it computed. A run tells its sink that
 * a case begins (what will be stored: scene, mesh, design, which stages run), hands it each
 * finished output time, then the run's summary, and ends the case (complete or not). The
 * pipeline itself makes no HDF5 call; the HDF5 sink (vm_h5_sink) owns the file, its groups
 * and series, and the HDF5 lock. A sweep's cases are slots 0..n-1 of one sink, and may be
 * handed over from several threads at once, each slot from one thread at a time.
 *
 * This is also the seam for a sweep over MPI: a worker's sink serialises these calls and
 * sends them to rank 0, which replays them into the HDF5 sink (src/cli/mpi.c). */
#ifndef VM_PIPELINE_SINK_H
#define VM_PIPELINE_SINK_H

#include <hdf5.h>

#include "veinmorph/analysis.h"
#include "veinmorph/design.h"
#include "veinmorph/mesh.h"
#include "veinmorph/run.h"
#include "veinmorph/scene.h"
#include "veinmorph/selfcheck.h"
#include "veinmorph/shape.h"

/* What a case will store, told before its first output time. Everything borrowed for the
 * call. Only the fields vm_run_write_mesh writes need be set in `mesh`. */
typedef struct vm_case_head {
    const vm_scene *scene;    /* parameters (root attributes), outputs and analysis asked for */
    const vm_mesh *mesh;
    const vm_design *design;  /* NULL with a prescribed fluid field */
    int has_flow;             /* a flow network (0: prescribed field) */
    int has_shape;            /* mechanics on */
    const char *integrator;   /* with flow: the integrator's name, and its step */
    double dt;
    double h;                 /* with shape: the sheet thickness */
} vm_case_head;

/* One finished output time. Arrays hold n_nodes (positions 3 n_nodes) entries and are NULL
 * when not computed: pressure and fluid without a flow network, K with curvature off or
 * after a shape that stopped the run. Only the fields named here are stored. */
typedef struct vm_time_record {
    double t;
    const double *pressure, *fluid, *w;
    int shape_done;            /* rep (energy, energy_stretch, energy_bend, grad_inf,
                                  iterations, converged), self (crossings, min_gap) and
                                  positions are set */
    vm_shape_report rep;
    vm_selfcheck_report self;
    const double *positions;
    const double *K;
    int regressed;             /* reg (slope, intercept, r) is set */
    vm_regression reg;
} vm_time_record;

typedef struct vm_sink vm_sink;

/* A sink's methods. Each returns VM_OK or an error with a message. end_case is called once
 * for every begin_case, also after a failure (it releases what begin_case took); `complete`
 * says the case finished (the run's `complete` attribute becomes 1). */
typedef struct vm_sink_ops {
    vm_status (*begin_case)(vm_sink *sink, int c, const vm_case_head *head, vm_error *err);
    vm_status (*put_time)(vm_sink *sink, int c, const vm_time_record *rec, vm_error *err);
    /* tau and its fit (when `fitted`), wall times, self-intersection figures. */
    vm_status (*put_summary)(vm_sink *sink, int c, const vm_run_summary *sum, int fitted,
                             vm_error *err);
    vm_status (*end_case)(vm_sink *sink, int c, int complete, vm_error *err);
} vm_sink_ops;

/* Implementations put this first in their struct. */
struct vm_sink {
    const vm_sink_ops *ops;
};

/* The HDF5 sink: case c is written under locs[c] (the file's root for `veinmorph run`, a
 * group per case for a sweep). `file` is flushed at most once a second after an output time
 * so that a killed run leaves readable data. With `sweep`, end_case of a complete case also
 * writes the group's `sweep_summary` attribute (for --resume) and flushes the file at once;
 * `path` names the file in messages. Every HDF5 call it makes is inside the OpenMP critical
 * section vm_hdf5, the one lock of the process's HDF5 calls (Debian's HDF5 is not
 * thread-safe). locs and path are borrowed for its life. */
vm_status vm_h5_sink_create(hid_t file, int n_cases, const hid_t *locs, int sweep,
                            const char *path, vm_sink **out, vm_error *err);
void vm_h5_sink_destroy(vm_sink *sink);

/* What /summary needs of a sweep's case: the `sweep_summary` attribute's entries. */
#define VM_SWEEP_SUMMARY_N 21
void vm_sweep_summary_pack(const vm_run_summary *s, double v[VM_SWEEP_SUMMARY_N]);
void vm_sweep_summary_unpack(const double v[VM_SWEEP_SUMMARY_N], vm_run_summary *s);

#endif
