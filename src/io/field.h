/* Reading a prescribed relative-fluid field: one value per mesh node, one row per output
 * time (or a single row), from a CSV file or an HDF5 dataset (N or T x N). */
#ifndef VM_IO_FIELD_H
#define VM_IO_FIELD_H

#include "veinmorph/status.h"

/* Reads the field; dataset NULL means CSV. On success *values (n_rows x n_nodes, row-major,
 * caller frees) holds finite numbers only. Fails naming the file, the row and the node of
 * a bad value, or the count found when a row does not hold n_nodes values. */
vm_status vm_field_read(const char *file, const char *dataset, int n_nodes, double **values,
                        int *n_rows, vm_error *err);

#endif
