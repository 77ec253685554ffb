/* Units and descriptions of every dataset a run or a sweep writes (docs/file-format.md),
 * in one table so a new dataset gets its row here beside the others.
 *
 * Units are those of the model (docs/model.md §2, §4): lengths in the unit of rho0 and m
 * (rho0 = 1 by default, the paper's length unit; the flat sheet at t = 0 is rho0 times the
 * unit lattice of /mesh/xy), time in the unit in which C and Rc are given (C Rc / 2 at the
 * paper's C = 2, Rc = 1, so the paper's time unit), pressure in the unit of Pp and Ps,
 * resistance in the unit of R, Rc and Rp, energy in eps times a squared length. "1" marks
 * counts, indices, flags and ratios. */
#include "pipeline/run_internal.h"

#include <string.h>

#include "io/h5.h"

#define LEN "length (unit of rho0; rho0 = 1 by default)"
#define TIME "model time unit (= C Rc / 2 at the default C = 2, Rc = 1)"
#define CURV "1/length^2 (length in the unit of rho0)"
#define ENERGY "eps length^2 (length in the unit of rho0)"

typedef struct described {
    const char *path, *units, *description;
} described;

static const described datasets[] = {
    /* /mesh */
    {"mesh/xy", "lattice spacing", "position (x, y) of each node on the unit lattice: x = i + "
                                   "|k|/2, y = k sqrt(3)/2 (the flat sheet is rho0 times this)"},
    {"mesh/lattice", "1", "lattice coordinates (row k, column i) of each node"},
    {"mesh/edges", "1", "the two node indices (0-based) of each edge"},
    {"mesh/faces", "1", "the three node indices (0-based) of each triangle, counter-clockwise "
                        "in the flat sheet"},
    {"mesh/boundary", "1", "1 for a boundary node (fewer than 6 neighbours), else 0"},
    /* /design */
    {"design/resistance", "resistance (unit of Rc and Rp)", "hydraulic resistance R_e of "
                                                            "each edge"},
    {"design/major", "1", "1 for a major vein edge (R_maj = R_min / ratio), else 0"},
    /* /flow: one row per output time */
    {"flow/time", TIME, "output times"},
    {"flow/pressure", "pressure (unit of Pp)", "node pressure P at each output time"},
    {"flow/fluid", "capacitance x pressure (unit of C Pp)",
     "fluid stored at each node, W = C V (V the capacitor's pressure), at each output time"},
    {"flow/relative_fluid", "1", "relative fluid content w = W / (C (Pp - Ps)) of each node at "
                                 "each output time; 0 empty, 1 full"},
    /* /shape: one row per output time */
    {"shape/positions", LEN, "3D position of each node in the least-energy shape at each "
                             "output time (rest lengths rho = rho0 + (m/2)(w_j + w_k))"},
    {"shape/energy", ENERGY, "total energy of the shape: stretching + bending (+ contact with "
                             "contact = barrier)"},
    {"shape/energy_stretch", ENERGY, "stretching energy: sum over edges of eps/2 (l - rho)^2"},
    {"shape/energy_bend", ENERGY, "bending energy: sum over hinges of kappa (1 - n_a . n_b)"},
    {"shape/energy_contact", ENERGY, "contact = barrier only: the contact barrier's energy, "
                                     "included in energy"},
    {"shape/contact_pairs", "1", "contact = barrier only: element pairs within contact_gap"},
    {"shape/contact_distance", LEN, "contact = barrier only: smallest distance between "
                                    "elements the barrier acts on, when below contact_gap "
                                    "(inf otherwise)"},
    {"shape/gradient_norm", "eps length (length in the unit of rho0)",
     "largest absolute component of the energy's gradient at the returned shape"},
    {"shape/iterations", "1", "iterations of the minimiser for this output time"},
    {"shape/converged", "1", "1 when the minimiser met its tolerance; a 0 row is not a valid "
                             "equilibrium shape"},
    {"shape/gaussian_curvature", CURV,
     "Gaussian curvature K of each node by angle deficit, (2 pi - sum of angles) / (one "
     "third of the incident area); 0 on boundary nodes"},
    {"shape/self_intersections", "1",
     "edge-triangle crossings between elements sharing no node: the sheet passes through "
     "itself where > 0, a shape no real sheet can take"},
    {"shape/min_gap", LEN, "smallest node-triangle or edge-edge distance between elements "
                           "sharing no node; 0 when the sheet crosses itself"},
    {"shape/stable", "1",
     "stability test of the shape: 1 a stable equilibrium (no Hessian eigenvalue below -1e-9 "
     "of the larger modulus off the six rigid motions); 0 an unstable one, a saddle no real "
     "sheet stays at (mechanics.escape = false, or no escape lowered the energy); -1 not "
     "tested (the solve did not converge, or the test broke down numerically)"},
    {"shape/lowest_eigenvalue", "eps (energy per length^2)",
     "lowest Hessian eigenvalue off the rigid motions, by inverse iteration, when H + mu I "
     "was not positive definite at the smallest shift (1e-10 of the modulus); NaN when not "
     "computed: the test found no eigenvalue below about -1e-10 of the modulus without it "
     "(that factorisation, or Newton's last one with the bound of Weyl's inequality), or "
     "the solve did not converge"},
    /* /regression: one row per output time in the regression window */
    {"regression/time", TIME, "output times of the regression window"},
    {"regression/slope", CURV, "slope of the least-squares line K = slope w + intercept over "
                               "the interior nodes"},
    {"regression/intercept", CURV, "intercept of the line K = slope w + intercept"},
    {"regression/r", "1", "Pearson correlation of K and w over the interior nodes"},
    /* /summary of a sweep file: one row per case */
    {"summary/name", "1", "case name (the case's group in this file)"},
    {"summary/message", "1", "why the case failed; empty when it ran"},
    {"summary/status", "1", "the case's status code: 0 ran, else the veinmorph error code"},
    {"summary/tau", TIME, "time constant of the mean relative fluid, fit a - B exp(-t/tau); "
                          "NaN when not fitted"},
    {"summary/peak_r", "1", "largest Pearson r of K on w over the regression window"},
    {"summary/peak_r_time", TIME, "the output time of peak_r"},
    {"summary/peak_slope", CURV, "regression slope at peak_r_time"},
    {"summary/peak_intercept", CURV, "regression intercept at peak_r_time"},
    {"summary/max_abs_K", CURV, "largest |K| over the interior nodes and output times"},
    {"summary/max_extent", LEN, "largest out-of-plane extent of the shapes: the spread of "
                                "the positions along their least principal axis"},
    {"summary/converged_fraction", "1", "fraction of the shape solves that converged"},
    {"summary/wall_time", "s", "wall-clock seconds of the case"},
    {"summary/self_intersecting_times", "1", "output times at which the case's sheet crosses "
                                             "itself"},
    {"summary/min_gap", LEN, "smallest gap between non-adjacent elements over the case's "
                             "output times"},
    {"summary/unstable_times", "1", "output times at which the case's shape is an unstable "
                                    "equilibrium (/shape/stable = 0)"},
    {"summary/stability_factorizations", "1", "factorisations of the case's stability tests "
                                              "(beside the minimiser's own)"},
    /* a design search (veinmorph design): docs/inverse.md#outputs */
    {"target/time", TIME, "target times"},
    {"target/weight", "1", "weight of each target time in the objective"},
    {"target/gaussian_curvature", CURV, "target Gaussian curvature K* of each node at each "
                                        "target time; 0 on boundary nodes"},
    {"search/lower", "unit of each parameter", "lower bound of each search parameter"},
    {"search/upper", "unit of each parameter", "upper bound of each search parameter"},
    {"trials/start", "1", "start index of the trial"},
    {"trials/eval", "1", "evaluation index within its start (0-based); written last, so its "
                         "length counts the complete rows"},
    {"trials/params", "unit of each parameter", "the trial's parameters, in the order of "
                                                 "/search param_names"},
    {"trials/mask", "1", "major edges of the trial's layout (edges space: above the middle of "
                         "the bounds)"},
    {"trials/cost", "1/sqrt(resistance)", "vein cost sum_e 1/sqrt(R_e) of the layout"},
    {"trials/n_major", "1", "major edges of the layout"},
    {"trials/objective", "1", "sum over target times of weight x relative L2 error of K "
                              "(+inf: the evaluation failed)"},
    {"trials/error", "1", "relative L2 error ||K - K*|| / ||K*|| over interior nodes, per "
                          "target time"},
    {"trials/slope", CURV, "slope of K = slope w + intercept per target time"},
    {"trials/intercept", CURV, "intercept of K = slope w + intercept per target time"},
    {"trials/r", "1", "Pearson r of K on w per target time"},
    {"trials/converged", "1", "1 when every shape solve of the evaluation converged"},
    {"trials/cached", "1", "1 when the result came from the mask cache"},
    {"trials/wall", "s", "wall-clock seconds of the evaluation (0 for a cache hit)"},
    {"trials/elapsed", "s", "seconds since the search began"},
    {"trials/gradient", "1 / unit of each parameter", "gradient of the objective with "
                                                       "respect to the parameters (NaN: none "
                                                       "computed)"},
    {"trials/gradient_norm", "1 / unit of each parameter", "2-norm of the gradient over the "
                                                            "free parameters"},
    {"trials/verified", "1", "1 when K came from the full path from t = 0, as veinmorph run"},
    {"trials/branch_jump", "1", "1 when the continuation state and the full path disagreed"},
    {"trials/self_intersections", "1", "edge-triangle crossings of the shapes at the target "
                                       "times, summed: > 0 is a sheet passing through itself "
                                       "(-1: not counted)"},
    {"best/params", "unit of each parameter", "parameters of the best layout found"},
    {"best/major", "1", "major edges of the best layout"},
    {"best/resistance", "resistance (unit of Rc and Rp)", "resistance of each edge in the "
                                                           "best layout"},
    {"best/error", "1", "relative L2 error of the best layout per target time"},
    {"best/slope", CURV, "regression slope of the best layout per target time"},
    {"best/intercept", CURV, "regression intercept of the best layout per target time"},
    {"best/r", "1", "Pearson r of the best layout per target time"},
    {"best_two_level/major", "1", "major edges of the two-level layout (levels = two)"},
    {"best_two_level/resistance", "resistance (unit of Rc and Rp)",
     "resistance of each edge in the two-level layout"},
    {"best_two_level/error", "1", "full-path relative L2 error of the two-level layout per "
                                  "target time"},
    {"best_two_level/stage_objective", "1", "best penalised objective of each continuation "
                                            "stage"},
    {"best_two_level/stage_penalty", "1", "penalty weight of each continuation stage"},
    {"forward/target_error", "1", "relative L2 error of the forward run of the best layout "
                                  "per target time"},
};

/* 1 when every group on path (and the object itself) exists under loc. */
static int exists(hid_t loc, const char *path)
{
    char prefix[128];
    for (const char *p = path;; p++) {
        if (*p == '/' || *p == '\0') {
            const size_t len = (size_t)(p - path);
            if (len >= sizeof prefix)
                return 0;
            memcpy(prefix, path, len);
            prefix[len] = '\0';
            if (H5Lexists(loc, prefix, H5P_DEFAULT) <= 0)
                return 0;
        }
        if (*p == '\0')
            return 1;
    }
}

vm_status vm_run_describe(hid_t loc, vm_error *err)
{
    for (size_t k = 0; k < sizeof datasets / sizeof datasets[0]; k++) {
        const described *d = &datasets[k];
        if (!exists(loc, d->path))
            continue;
        const vm_status st = vm_h5_describe_at(loc, d->path, d->units, d->description, err);
        if (st != VM_OK)
            return st;
    }
    return VM_OK;
}
