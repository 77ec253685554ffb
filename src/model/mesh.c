/* Lattice construction: nodes, edges, faces, hinges and adjacency of the hexagonal patch. */
#include "veinmorph/mesh.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* First node index of row k; rows are stored from k = -H upward. In closed form,
 * sum over r = -H .. k-1 of (M - |r|), because vm_mesh_node is called for every node while
 * the mesh is built: a loop over rows here made building O(N H), hours for the largest
 * mesh vm_mesh_create accepts. */
static int row_start(const vm_mesh *mesh, int k)
{
    const long M = mesh->midline, H = mesh->half_rows, a = labs((long)k);
    const long sum_abs = k <= 0 ? (H * (H + 1) - a * (a + 1)) / 2 : H * (H + 1) / 2 + a * (a - 1) / 2;
    return (int)((k + H) * M - sum_abs);
}

int vm_mesh_node(const vm_mesh *mesh, int k, int i)
{
    if (!mesh || k < -mesh->half_rows || k > mesh->half_rows)
        return -1;
    if (i < 0 || i > mesh->midline - 1 - abs(k))
        return -1;
    return row_start(mesh, k) + i;
}

int vm_mesh_edge(const vm_mesh *mesh, int a, int b)
{
    if (!mesh || a < 0 || b < 0 || a >= mesh->n_nodes || b >= mesh->n_nodes)
        return -1;
    for (int p = mesh->adj_ptr[a]; p < mesh->adj_ptr[a + 1]; p++)
        if (mesh->adj[p] == b)
            return mesh->adj_edge[p];
    return -1;
}

void vm_mesh_destroy(vm_mesh *mesh)
{
    if (!mesh)
        return;
    free(mesh->xy);
    free(mesh->lattice);
    free(mesh->edges);
    free(mesh->faces);
    free(mesh->boundary);
    free(mesh->hinges);
    free(mesh->hinge_edge);
    free(mesh->adj_ptr);
    free(mesh->adj);
    free(mesh->adj_edge);
    free(mesh->node_face_ptr);
    free(mesh->node_faces);
    free(mesh);
}

/* Neighbours of (k, i) that come later in node order: right in the same row, and the
 * two touching nodes of row k + 1. Writes up to 3 indices, returns how many. */
static int forward_neighbours(const vm_mesh *mesh, int k, int i, int out[3])
{
    int n = 0, v;
    if ((v = vm_mesh_node(mesh, k, i + 1)) >= 0)
        out[n++] = v;
    /* Row k+1 is shifted by +1/2 when it is further from the midline, -1/2 otherwise. */
    const int lo = k >= 0 ? i - 1 : i;
    for (int j = lo; j <= lo + 1; j++)
        if ((v = vm_mesh_node(mesh, k + 1, j)) >= 0)
            out[n++] = v;
    return n;
}

static int cmp_edge(const void *pa, const void *pb)
{
    const int *a = pa, *b = pb;
    if (a[0] != b[0])
        return a[0] < b[0] ? -1 : 1;
    return (a[1] > b[1]) - (a[1] < b[1]);
}

vm_status vm_mesh_create(int midline, int half_rows, vm_mesh **out, vm_error *err)
{
    if (!out)
        return vm_error_set(err, VM_ERR_INVALID, "vm_mesh_create: out is NULL");
    *out = NULL;
    if (midline < 2 || midline > 100000)
        return vm_error_set(err, VM_ERR_INVALID,
                            "mesh.midline = %d is out of range (allowed: 2 .. 100000)", midline);
    if (half_rows < 0 || half_rows >= midline)
        return vm_error_set(err, VM_ERR_INVALID,
                            "mesh.half_rows = %d is out of range (allowed: 0 .. midline-1 = %d)",
                            half_rows, midline - 1);

    vm_mesh *mesh = calloc(1, sizeof *mesh);
    if (!mesh)
        goto nomem;
    mesh->midline = midline;
    mesh->half_rows = half_rows;
    const int M = midline, H = half_rows;

    long n_nodes = 0;
    for (int k = -H; k <= H; k++)
        n_nodes += M - abs(k);
    if (n_nodes > 50000000L) {
        vm_mesh_destroy(mesh);
        return vm_error_set(err, VM_ERR_INVALID,
                            "mesh of %ld nodes is too large (at most 50000000)", n_nodes);
    }
    const int N = (int)n_nodes;
    mesh->n_nodes = N;
    mesh->xy = malloc(sizeof(double) * 2 * (size_t)N);
    mesh->lattice = malloc(sizeof(int) * 2 * (size_t)N);
    if (!mesh->xy || !mesh->lattice)
        goto nomem;
    const double ry = sqrt(3.0) / 2.0;
    for (int k = -H, v = 0; k <= H; k++)
        for (int i = 0; i < M - abs(k); i++, v++) {
            mesh->xy[2 * v] = i + 0.5 * abs(k);
            mesh->xy[2 * v + 1] = k * ry;
            mesh->lattice[2 * v] = k;
            mesh->lattice[2 * v + 1] = i;
        }
    mesh->source = vm_mesh_node(mesh, 0, 0);

    /* Edges: each node links forward to at most three later nodes. */
    int *edges = malloc(sizeof(int) * 6 * (size_t)N);
    if (!edges)
        goto nomem;
    mesh->edges = edges;
    int E = 0;
    for (int v = 0; v < N; v++) {
        int nb[3];
        const int n = forward_neighbours(mesh, mesh->lattice[2 * v], mesh->lattice[2 * v + 1], nb);
        for (int j = 0; j < n; j++) {
            edges[2 * E] = v < nb[j] ? v : nb[j];
            edges[2 * E + 1] = v < nb[j] ? nb[j] : v;
            E++;
        }
    }
    qsort(edges, (size_t)E, 2 * sizeof(int), cmp_edge);
    mesh->n_edges = E;

    /* Adjacency (CSR), neighbours sorted by index. */
    mesh->adj_ptr = calloc((size_t)N + 1, sizeof(int));
    mesh->adj = malloc(sizeof(int) * 2 * (size_t)E);
    mesh->adj_edge = malloc(sizeof(int) * 2 * (size_t)E);
    mesh->boundary = malloc((size_t)N);
    if (!mesh->adj_ptr || !mesh->adj || !mesh->adj_edge || !mesh->boundary)
        goto nomem;
    for (int e = 0; e < E; e++) {
        mesh->adj_ptr[edges[2 * e] + 1]++;
        mesh->adj_ptr[edges[2 * e + 1] + 1]++;
    }
    for (int v = 0; v < N; v++)
        mesh->adj_ptr[v + 1] += mesh->adj_ptr[v];
    {
        int *fill = malloc(sizeof(int) * (size_t)N);
        if (!fill)
            goto nomem;
        memcpy(fill, mesh->adj_ptr, sizeof(int) * (size_t)N);
        for (int e = 0; e < E; e++) {
            const int a = edges[2 * e], b = edges[2 * e + 1];
            mesh->adj[fill[a]] = b;
            mesh->adj_edge[fill[a]++] = e;
            mesh->adj[fill[b]] = a;
            mesh->adj_edge[fill[b]++] = e;
        }
        free(fill);
    }
    /* Sort each neighbour list by index (lists hold at most 6 entries). */
    for (int v = 0; v < N; v++) {
        const int lo = mesh->adj_ptr[v], hi = mesh->adj_ptr[v + 1];
        for (int p = lo + 1; p < hi; p++)
            for (int q = p; q > lo && mesh->adj[q - 1] > mesh->adj[q]; q--) {
                int t = mesh->adj[q];
                mesh->adj[q] = mesh->adj[q - 1];
                mesh->adj[q - 1] = t;
                t = mesh->adj_edge[q];
                mesh->adj_edge[q] = mesh->adj_edge[q - 1];
                mesh->adj_edge[q - 1] = t;
            }
    }
    int n_boundary = 0;
    for (int v = 0; v < N; v++) {
        mesh->boundary[v] = (mesh->adj_ptr[v + 1] - mesh->adj_ptr[v]) < 6;
        n_boundary += mesh->boundary[v];
    }
    mesh->n_boundary = n_boundary;

    /* Faces: triangles a < b < c of mutual neighbours, oriented counter-clockwise. */
    mesh->faces = malloc(sizeof(int) * 3 * 2 * (size_t)N);
    if (!mesh->faces)
        goto nomem;
    int F = 0;
    for (int a = 0; a < N; a++)
        for (int p = mesh->adj_ptr[a]; p < mesh->adj_ptr[a + 1]; p++) {
            const int b = mesh->adj[p];
            if (b <= a)
                continue;
            for (int q = p + 1; q < mesh->adj_ptr[a + 1]; q++) {
                const int c = mesh->adj[q];
                if (vm_mesh_edge(mesh, b, c) < 0)
                    continue;
                const double *pa = mesh->xy + 2 * a, *pb = mesh->xy + 2 * b, *pc = mesh->xy + 2 * c;
                const double cross =
                    (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
                int *f = mesh->faces + 3 * F++;
                f[0] = a;
                f[1] = cross > 0 ? b : c;
                f[2] = cross > 0 ? c : b;
            }
        }
    mesh->n_faces = F;

    mesh->node_face_ptr = calloc((size_t)N + 1, sizeof(int));
    mesh->node_faces = malloc(sizeof(int) * 3 * (size_t)(F > 0 ? F : 1));
    if (!mesh->node_face_ptr || !mesh->node_faces)
        goto nomem;
    for (int f = 0; f < F; f++)
        for (int j = 0; j < 3; j++)
            mesh->node_face_ptr[mesh->faces[3 * f + j] + 1]++;
    for (int v = 0; v < N; v++)
        mesh->node_face_ptr[v + 1] += mesh->node_face_ptr[v];
    {
        int *fill = malloc(sizeof(int) * (size_t)N);
        if (!fill)
            goto nomem;
        memcpy(fill, mesh->node_face_ptr, sizeof(int) * (size_t)N);
        for (int f = 0; f < F; f++)
            for (int j = 0; j < 3; j++) {
                const int v = mesh->faces[3 * f + j];
                mesh->node_faces[fill[v]++] = f;
            }
        free(fill);
    }

    /* Hinges: for each edge, the faces on its two sides. Face (x, y, z) counter-clockwise
     * has directed edges x->y, y->z, z->x; the face holding a->b is on the left of a->b. */
    {
        int *left = malloc(sizeof(int) * (size_t)(E > 0 ? E : 1));
        int *right = malloc(sizeof(int) * (size_t)(E > 0 ? E : 1));
        mesh->hinges = malloc(sizeof(int) * 4 * (size_t)(E > 0 ? E : 1));
        mesh->hinge_edge = malloc(sizeof(int) * (size_t)(E > 0 ? E : 1));
        if (!left || !right || !mesh->hinges || !mesh->hinge_edge) {
            free(left);
            free(right);
            goto nomem;
        }
        for (int e = 0; e < E; e++)
            left[e] = right[e] = -1;
        for (int f = 0; f < F; f++)
            for (int j = 0; j < 3; j++) {
                const int x = mesh->faces[3 * f + j], y = mesh->faces[3 * f + (j + 1) % 3];
                const int z = mesh->faces[3 * f + (j + 2) % 3];
                const int e = vm_mesh_edge(mesh, x, y);
                /* Store the opposite node, on the side of the directed edge min->max. */
                if (x < y)
                    left[e] = z;
                else
                    right[e] = z;
            }
        int nh = 0;
        for (int e = 0; e < E; e++) {
            if (left[e] < 0 || right[e] < 0)
                continue;
            int *h = mesh->hinges + 4 * nh;
            h[0] = edges[2 * e];     /* a */
            h[1] = edges[2 * e + 1]; /* b */
            h[2] = left[e];          /* (a, b, c) counter-clockwise */
            h[3] = right[e];         /* (b, a, d) counter-clockwise */
            mesh->hinge_edge[nh++] = e;
        }
        mesh->n_hinges = nh;
        free(left);
        free(right);
    }

    *out = mesh;
    return VM_OK;

nomem:
    vm_mesh_destroy(mesh);
    return vm_error_set(err, VM_ERR_NOMEM, "out of memory building a %d x %d mesh", midline,
                        half_rows);
}
