/* Designs: the conserved cost, the generators' major-edge sets, mirror symmetry, and the
 * refusals (edges off the mesh, veins cut off from the source, bad values). */
#include "veinmorph/design.h"
#include "vmtest.h"

#include <stdlib.h>
#include <string.h>

static const vm_mesh *mesh;

static double relative_cost_error(const vm_design *d, double R0)
{
    const double want = mesh->n_edges / sqrt(R0);
    return fabs(d->cost - want) / want;
}

/* The major mask is symmetric under k -> -k. */
static int mirror_asymmetries(const vm_design *d)
{
    int bad = 0;
    for (int e = 0; e < mesh->n_edges; e++) {
        const int *a = mesh->lattice + 2 * mesh->edges[2 * e];
        const int *b = mesh->lattice + 2 * mesh->edges[2 * e + 1];
        const int e2 = vm_mesh_edge(mesh, vm_mesh_node(mesh, -a[0], a[1]),
                                    vm_mesh_node(mesh, -b[0], b[1]));
        if (e2 < 0 || d->major[e2] != d->major[e])
            bad++;
    }
    return bad;
}

static vm_design *build(const vm_design_params *p)
{
    vm_design *d = NULL;
    vm_error err;
    const vm_status st = vm_design_build(mesh, p, &d, &err);
    CHECK(st == VM_OK, "family %s: %s", vm_family_name(p->family), err.message);
    return d;
}

static void test_generators(void)
{
    const int M = mesh->midline, H = mesh->half_rows;
    vm_design_params p;

    /* fork c: spine of 2H edges plus rows 0, +-8, +-16 of (M - |k| - 1) edges each. */
    vm_design_params_default(&p);
    p.family = VM_FAMILY_FORK;
    p.n_rows = 3;
    p.rows[0] = 0, p.rows[1] = 8, p.rows[2] = 16;
    vm_design *d = build(&p);
    if (d) {
        const int want = 2 * H + (M - 1) + 2 * (M - 9) + 2 * (M - 17);
        /* The spine and a row share no edge (the spine is not horizontal). */
        CHECK(d->n_major == want, "fork c majors %d, want %d", d->n_major, want);
        CHECK(relative_cost_error(d, 0.2) < 1e-12, "cost error %.3g", relative_cost_error(d, 0.2));
        CHECK_NEAR(d->R_min / d->R_maj, 1000.0, 1e-9);
        CHECK(d->R_min > 0.2 && d->R_maj < 0.2, "R_min %g R_maj %g", d->R_min, d->R_maj);
        CHECK(mirror_asymmetries(d) == 0, "asymmetric fork");
        vm_design_destroy(d);
    }
    /* fork d: rows +-4, +-12 only, the midline stays minor. */
    p.n_rows = 2;
    p.rows[0] = 4, p.rows[1] = 12;
    d = build(&p);
    if (d) {
        const int e0 = vm_mesh_edge(mesh, vm_mesh_node(mesh, 0, 5), vm_mesh_node(mesh, 0, 6));
        const int e4 = vm_mesh_edge(mesh, vm_mesh_node(mesh, 4, 5), vm_mesh_node(mesh, 4, 6));
        CHECK(!d->major[e0] && d->major[e4], "fork d: midline %d, row 4 %d", d->major[e0],
              d->major[e4]);
        vm_design_destroy(d);
    }

    /* leaf s = 4: midline (M-1 edges) + for each branch column i, up and down veins of
     * min(H, M-1-i) edges each (the column survives while i <= M-1-|k|). */
    vm_design_params_default(&p);
    p.family = VM_FAMILY_LEAF;
    p.spacing = 4;
    d = build(&p);
    if (d) {
        int want = M - 1;
        for (int i = 4; i < M - 1; i += 4) {
            const int len = (M - 1 - i) < H ? (M - 1 - i) : H;
            want += 2 * len;
        }
        CHECK(d->n_major == want, "leaf b majors %d, want %d", d->n_major, want);
        CHECK(mirror_asymmetries(d) == 0, "asymmetric leaf");
        CHECK(relative_cost_error(d, 0.2) < 1e-12, "cost error %.3g", relative_cost_error(d, 0.2));
        vm_design_destroy(d);
    }

    /* loop: leaf plus rows; more majors than the leaf alone, cost still conserved. */
    p.family = VM_FAMILY_LOOP;
    p.n_rows = 2;
    p.rows[0] = 8, p.rows[1] = 16;
    p.spacing = 18;
    d = build(&p);
    if (d) {
        CHECK(d->n_major > M - 1, "loop majors %d", d->n_major);
        CHECK(relative_cost_error(d, 0.2) < 1e-12, "cost error %.3g", relative_cost_error(d, 0.2));
        CHECK(mirror_asymmetries(d) == 0, "asymmetric loop");
        vm_design_destroy(d);
    }

    /* uniform: every edge at R, the cost E / sqrt(R). */
    vm_design_params_default(&p);
    p.R = 0.05;
    d = build(&p);
    if (d) {
        CHECK(d->n_major == 0 && d->resistance[17] == 0.05, "uniform");
        CHECK(relative_cost_error(d, 0.05) < 1e-12, "cost error %.3g",
              relative_cost_error(d, 0.05));
        vm_design_destroy(d);
    }

    /* explicit: the first two midline edges; conserved cost with a large ratio too. */
    vm_design_params_default(&p);
    p.family = VM_FAMILY_EXPLICIT;
    const vm_lattice_edge edges[] = {{0, 0, 0, 1}, {0, 2, 0, 1}};
    p.major_edges = edges;
    p.n_major_edges = 2;
    p.ratio = 1e9;
    d = build(&p);
    if (d) {
        CHECK(d->n_major == 2, "explicit majors %d", d->n_major);
        CHECK(relative_cost_error(d, 0.2) < 1e-12, "cost error %.3g", relative_cost_error(d, 0.2));
        vm_design_destroy(d);
    }
}

static void test_refusals(void)
{
    vm_design_params p;
    vm_design *d = NULL;
    vm_error err;

    vm_design_params_default(&p);
    p.family = VM_FAMILY_EXPLICIT;
    const vm_lattice_edge off_mesh[] = {{0, 0, 0, 1}, {0, 36, 0, 37}};
    p.major_edges = off_mesh;
    p.n_major_edges = 2;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID && d == NULL, "off mesh");
    CHECK(strstr(err.message, "0,37") && strstr(err.message, "not on"), "message: %s",
          err.message);

    const vm_lattice_edge not_adjacent[] = {{0, 0, 0, 2}};
    p.major_edges = not_adjacent;
    p.n_major_edges = 1;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "not adjacent");
    CHECK(strstr(err.message, "neighbours") != NULL, "message: %s", err.message);

    const vm_lattice_edge floating[] = {{0, 0, 0, 1}, {4, 3, 4, 4}};
    p.major_edges = floating;
    p.n_major_edges = 2;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "no path from source");
    CHECK(strstr(err.message, "4,3-4,4") && strstr(err.message, "source"), "message: %s",
          err.message);

    vm_design_params_default(&p);
    p.family = VM_FAMILY_FORK;
    p.n_rows = 1;
    p.rows[0] = 17;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "row off mesh");
    /* fork rows without the spine are cut off from the source, except the midline. */
    p.rows[0] = 8;
    p.spine = 0;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "fork without spine");

    vm_design_params_default(&p);
    p.R = -1.0;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "negative R");
    p.R = NAN;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "NaN R");
    vm_design_params_default(&p);
    p.family = VM_FAMILY_LEAF;
    p.ratio = 0.5;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "ratio < 1");
    p.ratio = 1000;
    p.spacing = 0;
    CHECK(vm_design_build(mesh, &p, &d, &err) == VM_ERR_INVALID, "spacing 0");
    vm_design_destroy(NULL);

    vm_family f;
    CHECK(vm_family_from_name("loop", &f) == VM_OK && f == VM_FAMILY_LOOP, "loop name");
    CHECK(vm_family_from_name("tree", &f) == VM_ERR_INVALID, "unknown name");
}

int main(void)
{
    vm_init();
    vm_mesh *m = NULL;
    vm_error err;
    if (vm_mesh_create(37, 16, &m, &err) != VM_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    mesh = m;
    test_generators();
    test_refusals();
    vm_mesh_destroy(m);
    return vm_test_summary("test_design");
}
