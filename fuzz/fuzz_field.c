/* Fuzz target: prescribed-field files (CSV or HDF5). Byte 0 picks the format (bit 0: HDF5)
 * and the dataset (bit 1: "/w", else "/flow/relative_fluid"); byte 1 the node count
 * (1 + byte % 64); the rest is the file. A read must give finite values in at least one
 * row, or fail in one line with an error code. */
#include "fuzz_common.h"
#include "io/field.h"

#include <math.h>
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    vm_init(); /* once; later calls return at once */
    if (size < 2)
        return 0;
    const int h5 = data[0] & 1;
    const char *dataset = h5 ? ((data[0] & 2) ? "/w" : "/flow/relative_fluid") : NULL;
    const int n_nodes = 1 + data[1] % 64;
    const vm_fuzz_part body = {data + 2, size - 2};
    const char *path = vm_fuzz_write(0, h5 ? "field.h5" : "field.csv", &body);
    vm_error err;
    vm_error_clear(&err);
    double *v = NULL;
    int rows = -1;
    const vm_status st = vm_field_read(path, dataset, n_nodes, &v, &rows, &err);
    if (st != VM_OK) {
        vm_fuzz_check_error("vm_field_read", st, &err);
        if (v || rows != 0)
            vm_fuzz_fail("failed read left values (%d rows)", rows);
        return 0;
    }
    if (!v || rows < 1)
        vm_fuzz_fail("successful read of %d rows", rows);
    for (long j = 0; j < (long)rows * n_nodes; j++)
        if (!isfinite(v[j]))
            vm_fuzz_fail("value %ld is %g", j, v[j]);
    free(v);
    return 0;
}
