/* Mesh: the paper's counts, lattice geometry, orientation and hinge consistency. */
#include "veinmorph/mesh.h"
#include "vmtest.h"

#include <stdlib.h>

static void check_geometry(const vm_mesh *m)
{
    /* Every edge has unit length in the plane. */
    int bad = 0;
    for (int e = 0; e < m->n_edges; e++) {
        const double *a = m->xy + 2 * m->edges[2 * e], *b = m->xy + 2 * m->edges[2 * e + 1];
        if (fabs(hypot(a[0] - b[0], a[1] - b[1]) - 1.0) > 1e-12)
            bad++;
    }
    CHECK(bad == 0, "%d edges not of unit length", bad);
    /* Every face is counter-clockwise with the unit triangle's area. */
    bad = 0;
    for (int f = 0; f < m->n_faces; f++) {
        const double *a = m->xy + 2 * m->faces[3 * f], *b = m->xy + 2 * m->faces[3 * f + 1],
                     *c = m->xy + 2 * m->faces[3 * f + 2];
        const double area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if (fabs(area2 - sqrt(3.0) / 2.0) > 1e-12)
            bad++;
    }
    CHECK(bad == 0, "%d faces not counter-clockwise unit triangles", bad);
    /* Euler characteristic of a disc: V - E + F = 1. */
    CHECK(m->n_nodes - m->n_edges + m->n_faces == 1, "V - E + F = %d",
          m->n_nodes - m->n_edges + m->n_faces);
    /* Hinges: (a,b,c) and (b,a,d) are faces of the mesh in that orientation. */
    bad = 0;
    for (int h = 0; h < m->n_hinges; h++) {
        const int *q = m->hinges + 4 * h;
        const double *a = m->xy + 2 * q[0], *b = m->xy + 2 * q[1], *c = m->xy + 2 * q[2],
                     *d = m->xy + 2 * q[3];
        const double s1 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        const double s2 = (a[0] - b[0]) * (d[1] - b[1]) - (a[1] - b[1]) * (d[0] - b[0]);
        if (s1 <= 0 || s2 <= 0 || q[2] == q[3] || vm_mesh_edge(m, q[0], q[1]) != m->hinge_edge[h])
            bad++;
    }
    CHECK(bad == 0, "%d inconsistent hinges", bad);
    /* On a patch with a hexagonal outline, boundary edges and boundary nodes are as many. */
    if (m->half_rows >= 1)
        CHECK(m->n_hinges == m->n_edges - m->n_boundary, "hinges %d, interior edges %d",
              m->n_hinges, m->n_edges - m->n_boundary);
    /* Node order: row k from -H upward, then column. */
    bad = 0;
    for (int v = 1; v < m->n_nodes; v++) {
        const int *p = m->lattice + 2 * (v - 1), *q = m->lattice + 2 * v;
        if (!(q[0] > p[0] || (q[0] == p[0] && q[1] == p[1] + 1)))
            bad++;
        if (vm_mesh_node(m, q[0], q[1]) != v)
            bad++;
    }
    CHECK(bad == 0, "%d nodes out of order", bad);
    /* Incident-face lists: each node's faces contain it. */
    bad = 0;
    for (int v = 0; v < m->n_nodes; v++)
        for (int p = m->node_face_ptr[v]; p < m->node_face_ptr[v + 1]; p++) {
            const int *f = m->faces + 3 * m->node_faces[p];
            if (f[0] != v && f[1] != v && f[2] != v)
                bad++;
        }
    CHECK(bad == 0, "%d wrong node-face incidences", bad);
}

int main(void)
{
    vm_init();
    vm_mesh *m = NULL;
    vm_error err;
    CHECK(vm_mesh_create(37, 16, &m, &err) == VM_OK, "%s", err.message);
    if (m) {
        CHECK(m->n_nodes == 949, "nodes %d", m->n_nodes);
        CHECK(m->n_edges == 2740, "edges %d", m->n_edges);
        CHECK(m->n_faces == 1792, "faces %d", m->n_faces);
        CHECK(m->n_boundary == 104, "boundary %d", m->n_boundary);
        CHECK(m->n_hinges == 2636, "hinges %d", m->n_hinges);
        CHECK(m->lattice[2 * m->source] == 0 && m->lattice[2 * m->source + 1] == 0,
              "source at (%d, %d)", m->lattice[2 * m->source], m->lattice[2 * m->source + 1]);
        check_geometry(m);
        CHECK(vm_mesh_node(m, 17, 0) == -1 && vm_mesh_node(m, 0, 37) == -1 &&
                  vm_mesh_node(m, 16, 21) == -1 && vm_mesh_node(m, 16, 20) == 948,
              "nodes off the mesh must map to -1");
        vm_mesh_destroy(m);
    }
    /* Other sizes, including degenerate thin ones. */
    const int sizes[][2] = {{3, 0}, {3, 1}, {5, 2}, {101, 43}, {201, 87}};
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
        m = NULL;
        CHECK(vm_mesh_create(sizes[s][0], sizes[s][1], &m, &err) == VM_OK, "%s", err.message);
        if (m) {
            check_geometry(m);
            if (sizes[s][0] == 201)
                CHECK(m->n_nodes == 27519, "nodes %d", m->n_nodes);
            vm_mesh_destroy(m);
        }
    }
    /* Bad sizes are refused, with nothing allocated. */
    m = (vm_mesh *)&err;
    CHECK(vm_mesh_create(1, 0, &m, &err) == VM_ERR_INVALID && m == NULL, "midline 1");
    CHECK(vm_mesh_create(10, 10, &m, &err) == VM_ERR_INVALID, "half_rows = midline");
    CHECK(vm_mesh_create(10, -1, &m, &err) == VM_ERR_INVALID, "half_rows < 0");
    CHECK(vm_mesh_create(100000, 99999, &m, &err) == VM_ERR_INVALID, "absurd size: %s",
          err.message);
    vm_mesh_destroy(NULL);
    return vm_test_summary("test_mesh");
}
