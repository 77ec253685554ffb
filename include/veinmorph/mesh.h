/* The sheet: a hexagon-shaped patch of the unit triangular lattice (docs/model.md §1).
 *
 * Row k runs from -H to H and holds M - |k| nodes, column i = 0 .. M-1-|k|, at
 * x = i + |k|/2, y = k sqrt(3)/2. Nodes are numbered row by row from k = -H, then by
 * column, so two meshes of the same size number their nodes alike. The mesh is plain
 * read-only data after vm_mesh_create; every array is owned by the mesh. */
#ifndef VEINMORPH_MESH_H
#define VEINMORPH_MESH_H

#include "veinmorph/status.h"

typedef struct vm_mesh {
    int midline;            /* M: nodes on the midline row */
    int half_rows;          /* H: rows above (and below) the midline */
    int n_nodes, n_edges, n_faces, n_hinges, n_boundary;
    double *xy;             /* n_nodes x 2: flat positions */
    int *lattice;           /* n_nodes x 2: (k, i) */
    int *edges;             /* n_edges x 2: node indices a < b, sorted by (a, b) */
    int *faces;             /* n_faces x 3: counter-clockwise in the plane */
    unsigned char *boundary;/* n_nodes: 1 when the node has fewer than 6 neighbours */
    /* Hinges: one per interior edge, 4 nodes (a, b, c, d): faces (a, b, c) and (b, a, d),
     * both counter-clockwise, share the edge a-b. hinge_edge gives the edge index. */
    int *hinges;            /* n_hinges x 4 */
    int *hinge_edge;        /* n_hinges */
    /* Node adjacency in CSR form: neighbours of node v are adj[adj_ptr[v] .. adj_ptr[v+1]),
     * adj_edge gives the edge joining them. Neighbours are sorted by index. */
    int *adj_ptr, *adj, *adj_edge;
    /* Faces incident to each node, CSR: node_faces[node_face_ptr[v] .. node_face_ptr[v+1]). */
    int *node_face_ptr, *node_faces;
    int source;             /* node (k = 0, i = 0): where the fluid enters */
} vm_mesh;

/* Builds the mesh with `midline` >= 2 nodes on the midline and 0 <= `half_rows` <
 * `midline` rows on either side. On success *out owns a new mesh; on failure *out is NULL. */
VM_API vm_status vm_mesh_create(int midline, int half_rows, vm_mesh **out, vm_error *err);

/* Frees the mesh; accepts NULL. */
VM_API void vm_mesh_destroy(vm_mesh *mesh);

/* Index of the node at lattice row k, column i, or -1 when the mesh has none there. */
VM_API int vm_mesh_node(const vm_mesh *mesh, int k, int i);

/* Index of the edge joining nodes a and b (either order), or -1 when they are not
 * neighbours. */
VM_API int vm_mesh_edge(const vm_mesh *mesh, int a, int b);

#endif
