/* Scene files: every number of one run, read from an INI file (docs/file-format.md, "Scene files"),
 * checked, and handed to the pipeline as a plain struct.
 *
 * One registry lists every key (section, key, type, default, allowed values, help); it drives
 * parsing, validation, `--set`, the key listing of `veinmorph run --help` and the list of
 * parameters "as given and as defaulted" that result files store.
 *
 * Where values come from, lowest to highest precedence:
 *   1. the registry defaults (docs/model.md),
 *   2. the design file named by `[design] file` (an INI file with only a `[design]` section),
 *   3. the scene file's own sections (so a scene's `[design] ratio = 100` overrides the design
 *      file's ratio),
 *   4. `--set SECTION.KEY=VALUE` overrides, in order (a repeated key: the last one wins).
 *
 * File syntax (Debian's libinih): `[section]` headers, `key = value` lines, comments on lines
 * starting with `;` or `#`, and inline comments after ` ;`. Sections and keys are case-
 * sensitive. A line holds at most VM_SCENE_MAX_LINE characters; a long list (rows, major,
 * store) continues on the following lines when they are indented. Unknown sections and keys,
 * a key given twice in one file, malformed lines and bad values are errors.
 *
 * Values:
 *   real     decimal number; nan, inf, hexadecimal and numbers beyond the range of double
 *            (such as 1e400 or 1e-400) are rejected. `-0` reads as 0 where 0 is allowed.
 *   integer  decimal, within the range of int; `-0` reads as 0 where 0 is allowed.
 *   boolean  true/false, yes/no, on/off, 1/0.
 *   name     one of a fixed list.
 *   path     relative paths are resolved against the directory of the file that names them
 *            (for `--set` and the default scene: against the current directory).
 *   lists    items separated by spaces (integers and names may also be separated by commas).
 *   edges    lattice edges `k,i-k,i` separated by spaces, e.g. `0,0-0,1 0,1-1,0`.
 *
 * Errors are one line, with the status VM_ERR_PARSE (syntax: malformed line, unknown section
 * or key, duplicate key), VM_ERR_INVALID (a value or a combination of values) or VM_ERR_IO
 * (a file that cannot be read):
 *   FILE:LINE: [section] key = value: what is wrong (allowed: ...)
 *   --set section.key=value: what is wrong (allowed: ...)
 *   FILE: cannot open: <strerror>
 *
 * A scene is read-only after loading, so threads may share it. */
#ifndef VEINMORPH_SCENE_H
#define VEINMORPH_SCENE_H

#include <stdio.h>

#include "veinmorph/design.h"
#include "veinmorph/status.h"

/* The longest line a scene or design file may hold (libinih's limit minus the newline). */
#define VM_SCENE_MAX_LINE 198

/* Per-time fields `[output] store` can keep, as bits of vm_scene_output.store. */
typedef enum vm_store_field {
    VM_STORE_PRESSURE = 1 << 0,
    VM_STORE_FLUID = 1 << 1,
    VM_STORE_RELATIVE_FLUID = 1 << 2,
    VM_STORE_POSITIONS = 1 << 3,
    VM_STORE_GAUSSIAN_CURVATURE = 1 << 4,
    VM_STORE_ALL = (1 << 5) - 1
} vm_store_field;

/* Names as the scene file spells them ("pressure", ...); NULL for anything but one bit. */
VM_API const char *vm_store_field_name(vm_store_field field);

typedef struct vm_scene_mesh {
    int midline;   /* M, nodes on the midline row, >= 2 */
    int half_rows; /* H, rows above and below the midline, 0 .. M-1 */
} vm_scene_mesh;

typedef struct vm_scene_flow {
    double C, Rc, Rp, Pp;   /* capacitance, capacitor resistance, source resistance and
                               pressure (docs/model.md §2); all > 0 */
    const char *integrator; /* "auto" (the flow library's default), "euler", "backward_euler",
                               "crank_nicolson", "bdf2", "exact", "chebyshev"; static storage */
    double dt;              /* time step, > 0, divides output_every */
    const char *initial;    /* "empty" (V(0) = 0) or "zero_pressure" (the paper's P(0) = 0) */
    double t_end;           /* last output time, > 0 */
    double output_every;    /* time between outputs, > 0, divides t_end */
    int n_outputs;          /* round(t_end / output_every) + 1: outputs at t = j*output_every */
} vm_scene_flow;

typedef struct vm_scene_mechanics {
    int enabled;             /* 0: flow only, no shapes */
    double eps, kappa;       /* stretching stiffness > 0, bending stiffness >= 0 */
    double rho0, m;          /* rest length rho = rho0 + (m/2)(w_j + w_k); rho0 > 0 */
    const char *minimizer;   /* "newton" or "lbfgs"; static storage */
    double gtol;             /* gradient-norm tolerance, > 0 */
    int max_iter;            /* per output time, >= 1 */
    int seed;                /* of the initial out-of-plane perturbation, >= 0 */
    double perturbation;     /* its amplitude, >= 0 */
    /* Prescribed relative fluid instead of a flow network: NULL when not given. */
    char *fluid_field_file;    /* resolved path of the .h5 or .csv file (it exists) */
    char *fluid_field_dataset; /* HDF5 dataset path ("/flow/relative_fluid"); NULL for CSV */
    const char *on_failure;  /* "continue" or "stop" when a shape solve does not converge */
    const char *contact;     /* "none" or "barrier"; static storage */
    double contact_gap;      /* > 0; default the thickness 2 sqrt(2 kappa / eps) */
} vm_scene_mechanics;

typedef struct vm_scene_analysis {
    int curvature, regression, tau_fit;        /* booleans */
    double regression_t_min, regression_t_max; /* window of output times, min <= max */
} vm_scene_analysis;

typedef struct vm_scene_output {
    char *file;   /* resolved path, or NULL: the command line's -o decides */
    unsigned store; /* OR of vm_store_field bits */
} vm_scene_output;

/* A loaded scene. Every pointer belongs to the scene and lives until vm_scene_destroy. Only
 * vm_scene_load/vm_scene_default make one (the object is larger than this struct: it also
 * holds where each value came from), so never destroy a copy. */
typedef struct vm_scene {
    char *path;         /* the scene file as given, or NULL for vm_scene_default */
    vm_scene_mesh mesh;
    /* The design as vm_design_build takes it. design.major_edges and design.edge_resistance
     * point into storage owned by the scene. For an explicit design with a resistance file,
     * edge_resistance holds one value per edge of the scene's mesh, in mesh edge order. */
    vm_design_params design;
    char *design_file;     /* resolved path of `[design] file`, or NULL for an inline design */
    char *resistance_file; /* resolved path of `[design] resistance_file`, or NULL */
    vm_scene_flow flow;
    vm_scene_mechanics mechanics;
    vm_scene_analysis analysis;
    vm_scene_output output;
} vm_scene;

/* Reads the scene file `path` (NULL: no file, defaults only) and applies `n_overrides`
 * strings "SECTION.KEY=VALUE" from --set (may be NULL when n_overrides is 0). On success
 * *out owns a new scene; on failure *out is NULL and err says what to change. */
VM_API vm_status vm_scene_load(const char *path, const char *const *overrides, int n_overrides,
                               vm_scene **out, vm_error *err);

/* The scene of all defaults (docs/model.md), as vm_scene_load(NULL, NULL, 0, ...). */
VM_API vm_status vm_scene_default(vm_scene **out, vm_error *err);

/* Frees the scene; accepts NULL. */
VM_API void vm_scene_destroy(vm_scene *scene);

/* One parameter of a loaded scene, for the result file's attributes. */
typedef struct vm_scene_param {
    const char *section, *key; /* "flow", "dt" */
    const char *value;  /* the value as written (trimmed), or the default's text; paths are
                           given resolved; "" for a key that is unset and has no default
                           (e.g. design.file for an inline design) */
    int given;          /* 1 when a file or --set gave the value, 0 when defaulted */
    const char *origin; /* "default", "design file", "scene" or "--set" */
} vm_scene_param;

/* Number of parameters: every key of the registry, in registry order. */
VM_API int vm_scene_n_params(const vm_scene *scene);

/* Parameter `index` (0 .. vm_scene_n_params - 1) of `scene`; the strings belong to the scene
 * or are static. Returns VM_ERR_INVALID for an index out of range. */
VM_API vm_status vm_scene_param_get(const vm_scene *scene, int index, vm_scene_param *out);

/* Prints every key, its type, default, allowed values and help, grouped by section, for
 * `veinmorph run --help`. */
VM_API void vm_scene_print_keys(FILE *stream);

/* Flow integrator names a scene accepts, NULL-terminated; the first is the default. */
VM_API const char *const *vm_scene_integrator_names(void);

/* ---- Sweep files: many scenes in one run (docs/file-format.md, "Sweep files").
 *
 *   [sweep]
 *   scenes = fork_a.ini fork_b.ini     ; paths relative to the sweep file; case = file stem
 * or
 *   [sweep]
 *   base = fork_c.ini
 *   [vary]
 *   flow.Rp = 0.001 0.2                ; scene keys, space-separated values
 *   design.ratio = 100 1000            ; the Cartesian product, first key slowest
 *
 * A vary case is named after the base's stem and each varied key and value,
 * "fork_c_Rp=0.2_ratio=100" ('/' in a value becomes '_'). A varied value cannot hold spaces,
 * so lists (rows, major, store) cannot be varied. Lists continue on indented lines. */
typedef struct vm_sweep_case {
    char *name;       /* the group name in the result file */
    char *scene_path; /* resolved path of the scene file */
    int n_overrides;
    char **overrides; /* "section.key=value", applied after the scene file */
} vm_sweep_case;

typedef struct vm_sweep {
    char *path;       /* the sweep file as given */
    int n_cases;
    vm_sweep_case *cases; /* everything owned by the sweep */
} vm_sweep;

/* Reads a sweep file: checks its syntax, that every scene file exists, that varied keys are
 * scene keys with valid values and that case names are unique. Scene values are checked
 * when a case is loaded; load every case before a long run to fail early. */
VM_API vm_status vm_sweep_load(const char *path, vm_sweep **out, vm_error *err);

/* Frees the sweep; accepts NULL. */
VM_API void vm_sweep_destroy(vm_sweep *sweep);

/* Loads case `index`: its scene file with the command line's `overrides` first and the
 * case's own overrides after them, so that what the sweep varies wins. An error message is
 * prefixed with "sweep case NAME: ". */
VM_API vm_status vm_sweep_case_load(const vm_sweep *sweep, int index, const char *const *overrides,
                                    int n_overrides, vm_scene **out, vm_error *err);

#endif
