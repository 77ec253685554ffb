/* Design generators and the conserved vein cost (docs/model.md §3).
 *
 * Every two-level design is a major-edge mask turned into resistances by one rule:
 * R_maj = R_min / ratio and R_min = R0 (n_maj sqrt(ratio) + n_min)^2 / E^2, so that
 * sum_e 1/sqrt(R_e) = E / sqrt(R0) whatever the mask. */
#include "veinmorph/design.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static const char *const family_names[] = {
    [VM_FAMILY_UNIFORM] = "uniform", [VM_FAMILY_FORK] = "fork",         [VM_FAMILY_LEAF] = "leaf",
    [VM_FAMILY_LOOP] = "loop",       [VM_FAMILY_EXPLICIT] = "explicit",
};

const char *vm_family_name(vm_family family)
{
    if ((unsigned)family >= sizeof family_names / sizeof family_names[0])
        return NULL;
    return family_names[family];
}

vm_status vm_family_from_name(const char *name, vm_family *family)
{
    for (size_t f = 0; name && f < sizeof family_names / sizeof family_names[0]; f++)
        if (strcmp(name, family_names[f]) == 0) {
            *family = (vm_family)f;
            return VM_OK;
        }
    return VM_ERR_INVALID;
}

void vm_design_params_default(vm_design_params *params)
{
    memset(params, 0, sizeof *params);
    params->family = VM_FAMILY_UNIFORM;
    params->R0 = 0.2;
    params->R = 0.2;
    params->ratio = 1000.0;
    params->spine = 1;
    params->spacing = 4;
}

void vm_design_destroy(vm_design *design)
{
    if (!design)
        return;
    free(design->resistance);
    free(design->major);
    free(design);
}

static vm_design *design_alloc(int n_edges)
{
    vm_design *d = calloc(1, sizeof *d);
    if (!d)
        return NULL;
    d->n_edges = n_edges;
    d->resistance = malloc(sizeof(double) * (size_t)(n_edges > 0 ? n_edges : 1));
    d->major = calloc((size_t)(n_edges > 0 ? n_edges : 1), 1);
    if (!d->resistance || !d->major) {
        vm_design_destroy(d);
        return NULL;
    }
    return d;
}

static double design_cost(const vm_design *d)
{
    double cost = 0.0;
    for (int e = 0; e < d->n_edges; e++)
        cost += 1.0 / sqrt(d->resistance[e]);
    return cost;
}

static int positive_finite(double x)
{
    return isfinite(x) && x > 0.0;
}

vm_status vm_design_from_mask(const vm_mesh *mesh, const unsigned char *major, double R0,
                              double ratio, vm_design **out, vm_error *err)
{
    if (!out || !mesh || !major)
        return vm_error_set(err, VM_ERR_INVALID, "vm_design_from_mask: NULL argument");
    *out = NULL;
    if (!positive_finite(R0))
        return vm_error_set(err, VM_ERR_INVALID, "design.R0 = %g must be positive and finite", R0);
    if (!isfinite(ratio) || ratio < 1.0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "design.ratio = %g must be finite and >= 1 (R_min / R_maj)", ratio);
    vm_design *d = design_alloc(mesh->n_edges);
    if (!d)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a design of %d edges",
                            mesh->n_edges);
    int n_major = 0;
    for (int e = 0; e < mesh->n_edges; e++) {
        d->major[e] = major[e] != 0;
        n_major += d->major[e];
    }
    const double E = mesh->n_edges, n_min = E - n_major;
    const double s = (n_major * sqrt(ratio) + n_min) / E;
    d->R0 = R0;
    d->ratio = ratio;
    d->R_min = R0 * s * s;
    d->R_maj = d->R_min / ratio;
    d->n_major = n_major;
    for (int e = 0; e < mesh->n_edges; e++)
        d->resistance[e] = d->major[e] ? d->R_maj : d->R_min;
    d->cost = design_cost(d);
    *out = d;
    return VM_OK;
}

/* Marks the edge between (k0, i0) and (k1, i1); both nodes must be on the mesh and be
 * lattice neighbours. */
static vm_status mark_lattice_edge(const vm_mesh *mesh, unsigned char *major, int k0, int i0,
                                   int k1, int i1, vm_error *err)
{
    const int a = vm_mesh_node(mesh, k0, i0), b = vm_mesh_node(mesh, k1, i1);
    if (a < 0 || b < 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "major edge %d,%d-%d,%d: node %d,%d is not on the %d x %d mesh", k0,
                            i0, k1, i1, a < 0 ? k0 : k1, a < 0 ? i0 : i1, mesh->midline,
                            mesh->half_rows);
    const int e = vm_mesh_edge(mesh, a, b);
    if (e < 0)
        return vm_error_set(err, VM_ERR_INVALID,
                            "major edge %d,%d-%d,%d: the two nodes are not lattice neighbours", k0,
                            i0, k1, i1);
    major[e] = 1;
    return VM_OK;
}

/* Every edge within row k (both k and -k when asked), when the row exists. */
static void mark_row(const vm_mesh *mesh, unsigned char *major, int k)
{
    for (int i = 0;; i++) {
        const int a = vm_mesh_node(mesh, k, i), b = vm_mesh_node(mesh, k, i + 1);
        if (a < 0 || b < 0)
            return;
        major[vm_mesh_edge(mesh, a, b)] = 1;
    }
}

/* From midline column i, veins up-right (k, i) -> (k+1, i) and down-right (k, i) -> (k-1, i)
 * to the boundary: rows further from the midline shift right by 1/2, so the column index
 * stays fixed along the 60-degree direction away from the midline. */
static void mark_branches(const vm_mesh *mesh, unsigned char *major, int i)
{
    for (int dir = -1; dir <= 1; dir += 2)
        for (int k = 0;; k += dir) {
            const int a = vm_mesh_node(mesh, k, i), b = vm_mesh_node(mesh, k + dir, i);
            if (a < 0 || b < 0)
                break;
            major[vm_mesh_edge(mesh, a, b)] = 1;
        }
}

static vm_status check_rows(const vm_mesh *mesh, const vm_design_params *p, vm_error *err)
{
    if (p->n_rows < 0 || p->n_rows > VM_DESIGN_MAX_ROWS)
        return vm_error_set(err, VM_ERR_INVALID, "design.rows: %d entries (allowed: 0 .. %d)",
                            p->n_rows, VM_DESIGN_MAX_ROWS);
    for (int r = 0; r < p->n_rows; r++)
        if (p->rows[r] < 0 || p->rows[r] > mesh->half_rows)
            return vm_error_set(err, VM_ERR_INVALID,
                                "design.rows: row %d is not on the mesh (allowed: 0 .. half_rows "
                                "= %d)",
                                p->rows[r], mesh->half_rows);
    return VM_OK;
}

/* Nodes touched by major edges must reach the source through major edges: a vein that
 * floats free of the supply is almost certainly a mistake in a design file. */
static vm_status check_connected(const vm_mesh *mesh, const unsigned char *major, vm_error *err)
{
    const int N = mesh->n_nodes;
    int *stack = malloc(sizeof(int) * (size_t)N);
    unsigned char *seen = calloc((size_t)N, 1);
    if (!stack || !seen) {
        free(stack);
        free(seen);
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory checking design connectivity");
    }
    int top = 0;
    stack[top++] = mesh->source;
    seen[mesh->source] = 1;
    while (top > 0) {
        const int v = stack[--top];
        for (int p = mesh->adj_ptr[v]; p < mesh->adj_ptr[v + 1]; p++) {
            const int u = mesh->adj[p];
            if (major[mesh->adj_edge[p]] && !seen[u]) {
                seen[u] = 1;
                stack[top++] = u;
            }
        }
    }
    vm_status st = VM_OK;
    for (int e = 0; e < mesh->n_edges && st == VM_OK; e++)
        if (major[e] && !seen[mesh->edges[2 * e]]) {
            const int *l = mesh->lattice + 2 * mesh->edges[2 * e];
            const int *m = mesh->lattice + 2 * mesh->edges[2 * e + 1];
            st = vm_error_set(err, VM_ERR_INVALID,
                              "major edge %d,%d-%d,%d has no path of major veins from the source "
                              "(0,0)",
                              l[0], l[1], m[0], m[1]);
        }
    free(stack);
    free(seen);
    return st;
}

vm_status vm_design_build(const vm_mesh *mesh, const vm_design_params *p, vm_design **out,
                          vm_error *err)
{
    if (!out || !mesh || !p)
        return vm_error_set(err, VM_ERR_INVALID, "vm_design_build: NULL argument");
    *out = NULL;
    const int E = mesh->n_edges;

    if (p->family == VM_FAMILY_UNIFORM) {
        if (!positive_finite(p->R))
            return vm_error_set(err, VM_ERR_INVALID, "design.R = %g must be positive and finite",
                                p->R);
        vm_design *d = design_alloc(E);
        if (!d)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a design of %d edges", E);
        for (int e = 0; e < E; e++)
            d->resistance[e] = p->R;
        /* A uniform network is its own reference: its cost sets R0. */
        d->R0 = d->R_min = d->R_maj = p->R;
        d->ratio = 1.0;
        d->cost = design_cost(d);
        *out = d;
        return VM_OK;
    }

    if (p->family == VM_FAMILY_EXPLICIT && p->edge_resistance) {
        vm_design *d = design_alloc(E);
        if (!d)
            return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a design of %d edges", E);
        double lo = INFINITY, hi = 0.0;
        for (int e = 0; e < E; e++) {
            const double R = p->edge_resistance[e];
            if (!positive_finite(R)) {
                vm_design_destroy(d);
                return vm_error_set(err, VM_ERR_INVALID,
                                    "edge %d: resistance %g must be positive and finite", e, R);
            }
            d->resistance[e] = R;
            lo = fmin(lo, R);
            hi = fmax(hi, R);
        }
        /* Edges at the lowest resistance count as major when there are two levels or more. */
        for (int e = 0; e < E; e++) {
            d->major[e] = hi > lo && d->resistance[e] == lo;
            d->n_major += d->major[e];
        }
        d->R0 = p->R0;
        d->ratio = hi / lo;
        d->R_min = hi;
        d->R_maj = lo;
        d->cost = design_cost(d);
        *out = d;
        return VM_OK;
    }

    unsigned char *major = calloc((size_t)(E > 0 ? E : 1), 1);
    if (!major)
        return vm_error_set(err, VM_ERR_NOMEM, "out of memory for a design of %d edges", E);
    vm_status st = VM_OK;
    switch (p->family) {
    case VM_FAMILY_FORK:
        if ((st = check_rows(mesh, p, err)) != VM_OK)
            break;
        if (p->spine)
            for (int k = -mesh->half_rows; k < mesh->half_rows && st == VM_OK; k++)
                st = mark_lattice_edge(mesh, major, k, 0, k + 1, 0, err);
        for (int r = 0; r < p->n_rows; r++) {
            mark_row(mesh, major, p->rows[r]);
            mark_row(mesh, major, -p->rows[r]);
        }
        break;
    case VM_FAMILY_LEAF:
    case VM_FAMILY_LOOP:
        if (p->spacing < 1) {
            st = vm_error_set(err, VM_ERR_INVALID, "design.spacing = %d must be >= 1", p->spacing);
            break;
        }
        if ((st = check_rows(mesh, p, err)) != VM_OK)
            break;
        mark_row(mesh, major, 0);
        for (int i = p->spacing; i < mesh->midline - 1; i += p->spacing)
            mark_branches(mesh, major, i);
        if (p->family == VM_FAMILY_LOOP)
            for (int r = 0; r < p->n_rows; r++) {
                mark_row(mesh, major, p->rows[r]);
                mark_row(mesh, major, -p->rows[r]);
            }
        break;
    case VM_FAMILY_EXPLICIT:
        if (p->n_major_edges < 0 || (p->n_major_edges > 0 && !p->major_edges)) {
            st = vm_error_set(err, VM_ERR_INVALID, "design.major: no edge list given");
            break;
        }
        for (int j = 0; j < p->n_major_edges && st == VM_OK; j++) {
            const vm_lattice_edge *le = p->major_edges + j;
            st = mark_lattice_edge(mesh, major, le->k0, le->i0, le->k1, le->i1, err);
        }
        break;
    default:
        st = vm_error_set(err, VM_ERR_INVALID, "design.family: unknown family %d", (int)p->family);
    }
    if (st == VM_OK)
        st = check_connected(mesh, major, err);
    if (st == VM_OK)
        st = vm_design_from_mask(mesh, major, p->R0, p->ratio, out, err);
    free(major);
    return st;
}
