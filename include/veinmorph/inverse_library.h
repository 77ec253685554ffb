/* Inverse design, the layout library: the two-level layouts a folder of design files holds
 * (the lettered designs the toolkit ships in designs/) and the uniform network, as corners of
 * the edges space's box, run on the full path against a target. It is the edges search's
 * `start = library`: the entry with the lowest verified objective becomes the search's start.
 * Part of veinmorph/inverse.h. */
#ifndef VEINMORPH_INVERSE_LIBRARY_H
#define VEINMORPH_INVERSE_LIBRARY_H

#include "veinmorph/inverse_search.h"

typedef struct vm_layout_library {
    int n;             /* entries: the uniform network first, then the folder's layouts */
    int n_edges;
    char (*name)[64];  /* n: "uniform", then each file's name without ".ini" */
    double *x;         /* n x n_edges: the edges-space points, hi on a layout's major edges
                          and lo on the others (the uniform network: all 0) */
    int n_skipped;     /* design files of the folder without a major edge (the uniform
                          network already stands for them) */
    int n_unfit;       /* design files whose design does not build on this mesh (a vein
                          beyond a smaller mesh's rows), left out */
} vm_layout_library;

/* Reads every `*.ini` of folder `dir` (in name order) as a design (a scene file's [design])
 * on `mesh` and places its major-edge mask on the corner of `space`'s box (the edges space).
 * A design that does not fit the mesh is left out (n_unfit). A file that does not load, a
 * space that is not the edges space, a folder that cannot be read or that holds no design
 * with a major edge on this mesh: a clear error naming it. */
VM_API vm_status vm_layout_library_load(const vm_mesh *mesh, const vm_space *space,
                                        const char *dir, vm_layout_library **out,
                                        vm_error *err);
VM_API void vm_layout_library_destroy(vm_layout_library *lib);

/* Runs every entry through `model` (the full path from t = 0: a vm_forward_real with
 * continuation off) against `target`, on n_threads OpenMP threads (one workspace each); the
 * results do not depend on the thread count. res (n) receives each entry's objective and
 * summaries; K and w (each n x n_times x n_nodes, may be NULL) its fields. An entry whose
 * forward solve fails gets objective +inf (res[i].converged = 0) rather than an error.
 * When stop is not NULL and becomes nonzero, the entries not yet begun are not run (their
 * objective is NaN and their fields are not written), and the call returns VM_WARN_STOPPED
 * once those begun have finished; the entries are begun in order, so the run ones up to the
 * first NaN are a prefix. */
VM_API vm_status vm_layout_library_run(const vm_layout_library *lib, const vm_mesh *mesh,
                                       const vm_space *space, const vm_target *target,
                                       const vm_forward_model *model, int n_threads,
                                       volatile sig_atomic_t *stop, vm_eval_result *res,
                                       double *K, double *w, vm_error *err);

/* The entry with the lowest finite objective of res (n entries), or -1 when none is finite;
 * ties go to the earlier entry. */
VM_API int vm_layout_library_best(const vm_eval_result *res, int n);

#endif
