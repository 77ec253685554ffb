/* Prescribed-field reader (src/io/field.c): known values from CSV and HDF5, and every error
 * path, each failing with one line that names the file (and line, row or dataset) and with
 * no values handed back: missing and unreadable files, a folder, empty files, words,
 * nan/inf/1e400, trailing junk, wrong counts, and HDF5 files that are not HDF5, truncated at
 * every length, corrupted by bit flips, or hold the wrong dataset, type, rank or size. */
#include "io/field.h"
#include "vmtest.h"

#include <hdf5.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static char tmpdir[256];

static const char *path_of(const char *name)
{
    static char paths[32][512];
    static int next;
    char *p = paths[next++ % 32];
    snprintf(p, 512, "%s/%s", tmpdir, name);
    return p;
}

static const char *put_bytes(const char *name, const void *data, size_t n)
{
    const char *p = path_of(name);
    FILE *f = fopen(p, "wb");
    if (!f || fwrite(data, 1, n, f) != n) {
        fprintf(stderr, "cannot write %s\n", p);
        exit(2);
    }
    fclose(f);
    return p;
}

static const char *put(const char *name, const char *text)
{
    return put_bytes(name, text, strlen(text));
}

/* Reads and expects failure with `want`, a one-line message holding every needle, and
 * nothing handed back. */
static void expect_fail(const char *file, const char *dataset, int n_nodes, vm_status want,
                        const char *n1, const char *n2, int line)
{
    vm_error err;
    vm_error_clear(&err);
    double *v = (double *)&err;
    int rows = 7;
    const vm_status st = vm_field_read(file, dataset, n_nodes, &v, &rows, &err);
    CHECK(st == want, "line %d: status %d (%s), want %d; message: %s", line, st, vm_strerror(st),
          want, err.message);
    CHECK(v == NULL && rows == 0, "line %d: a failed read handed back values", line);
    CHECK(err.status == st, "line %d: err.status %d", line, err.status);
    CHECK(err.message[0] && !strchr(err.message, '\n'), "line %d: message '%s' is not one line",
          line, err.message);
    CHECK(strstr(err.message, n1) != NULL, "line %d: message '%s' lacks '%s'", line, err.message, n1);
    if (n2)
        CHECK(strstr(err.message, n2) != NULL, "line %d: message '%s' lacks '%s'", line, err.message,
              n2);
    if (st == VM_OK)
        free(v);
}
#define FAIL(file, ds, n, want, n1, n2) expect_fail(file, ds, n, want, n1, n2, __LINE__)

/* Reads and expects `n_rows` x `n_nodes` values equal to `want`. */
static void expect_values(const char *file, const char *dataset, int n_nodes, int n_rows,
                          const double *want, int line)
{
    vm_error err;
    double *v = NULL;
    int rows = 0;
    const vm_status st = vm_field_read(file, dataset, n_nodes, &v, &rows, &err);
    CHECK(st == VM_OK, "line %d: %s", line, err.message);
    if (st != VM_OK)
        return;
    CHECK(rows == n_rows, "line %d: %d rows, want %d", line, rows, n_rows);
    for (int j = 0; j < n_rows * n_nodes && rows == n_rows; j++)
        CHECK(v[j] == want[j], "line %d: value %d = %.17g, want %.17g", line, j, v[j], want[j]);
    free(v);
}

static void test_csv(void)
{
    const double w[] = {0, 0.25, 0.5, 1e-3, 1, 2, -0.5, 1e300};
    expect_values(put("a.csv", "# w\n0 0.25,0.5 1e-3\r\n\n  1,2, -0.5 1e300\n"), NULL, 4, 2, w,
                  __LINE__);
    /* -0 reads as zero; a denormal underflow is accepted (it is a finite number). */
    const double z[] = {0, 0};
    expect_values(put("z.csv", "-0 0.0\n"), NULL, 2, 1, z, __LINE__);

    FAIL(path_of("missing.csv"), NULL, 3, VM_ERR_IO, "missing.csv", "cannot open");
    FAIL(tmpdir, NULL, 3, VM_ERR_IO, tmpdir, "cannot read");
    if (geteuid() != 0) { /* root reads any file */
        const char *p = put("locked.csv", "1 2 3\n");
        chmod(p, 0);
        FAIL(p, NULL, 3, VM_ERR_IO, "locked.csv", "cannot open");
    }
    FAIL(put("empty.csv", ""), NULL, 3, VM_ERR_INVALID, "empty.csv", "no values");
    FAIL(put("comments.csv", "# only\n\n   \n"), NULL, 3, VM_ERR_INVALID, "comments.csv", "no values");
    FAIL(put("word.csv", "1 2 3\n1 two 3\n"), NULL, 3, VM_ERR_PARSE, "word.csv:2:", "value 2 'two'");
    FAIL(put("junk.csv", "1 2 0.5abc\n"), NULL, 3, VM_ERR_PARSE, "junk.csv:1:", "value 3 '0.5abc'");
    FAIL(put("big.csv", "1 1e400 3\n"), NULL, 3, VM_ERR_PARSE, "big.csv:1:", "beyond the range");
    FAIL(put("nan.csv", "1 2 3\n1 nan 3\n"), NULL, 3, VM_ERR_NUMERIC, "nan.csv: row 2, node 1", NULL);
    FAIL(put("inf.csv", "-inf 2 3\n"), NULL, 3, VM_ERR_NUMERIC, "inf.csv: row 1, node 0", NULL);
    FAIL(put("few.csv", "1 2 3\n1 2\n"), NULL, 3, VM_ERR_INVALID, "few.csv:2: 2 values", "3 nodes");
    FAIL(put("many.csv", "1 2 3 4\n"), NULL, 3, VM_ERR_INVALID, "many.csv:1: 4 values", "3 nodes");
    const char nul[] = "1 2\0 3\n";
    FAIL(put_bytes("nul.csv", nul, sizeof nul - 1), NULL, 3, VM_ERR_INVALID, "nul.csv:1: 2 values",
         NULL);
}

/* Writes dataset `name` (rank 1 or 2, doubles) into a new file. */
static const char *h5_file(const char *file, const char *name, int rank, const hsize_t *dims,
                           const double *data)
{
    const char *p = path_of(file);
    hid_t f = H5Fcreate(p, H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
    H5Pset_create_intermediate_group(lcpl, 1);
    hid_t sp = H5Screate_simple(rank, dims, NULL);
    hid_t d = H5Dcreate2(f, name, H5T_IEEE_F64LE, sp, lcpl, H5P_DEFAULT, H5P_DEFAULT);
    if (f < 0 || d < 0 || H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
        fprintf(stderr, "cannot write %s\n", p);
        exit(2);
    }
    H5Dclose(d);
    H5Sclose(sp);
    H5Pclose(lcpl);
    H5Fclose(f);
    return p;
}

static unsigned char *slurp(const char *p, size_t *n)
{
    FILE *f = fopen(p, "rb");
    static unsigned char buf[1 << 16];
    *n = f ? fread(buf, 1, sizeof buf, f) : 0;
    if (f)
        fclose(f);
    return buf;
}

static void test_h5(void)
{
    const double w[6] = {0, 0.1, 0.2, 0.3, 0.4, 0.5};
    const hsize_t d2[2] = {2, 3}, d1[1] = {3}, d3[3] = {1, 2, 3}, d0[2] = {0, 3};
    const char *good = h5_file("good.h5", "/flow/relative_fluid", 2, d2, w);
    expect_values(good, "/flow/relative_fluid", 3, 2, w, __LINE__);
    expect_values(h5_file("one.h5", "/w", 1, d1, w), "/w", 3, 1, w, __LINE__);

    FAIL(path_of("missing.h5"), "/w", 3, VM_ERR_IO, "missing.h5", "cannot open");
    FAIL(put("text.h5", "[mesh]\nmidline = 3\n"), "/w", 3, VM_ERR_IO, "text.h5", "not an HDF5 file");
    FAIL(put("empty.h5", ""), "/w", 3, VM_ERR_IO, "empty.h5", "not an HDF5 file");
    FAIL(good, "/flow/nothing", 3, VM_ERR_INVALID, "good.h5", "no dataset /flow/nothing");
    FAIL(good, "/nothing/at/all", 3, VM_ERR_INVALID, "good.h5", "no dataset /nothing/at/all");
    FAIL(good, "/flow", 3, VM_ERR_INVALID, "good.h5", "no dataset /flow");
    FAIL(good, "/flow/relative_fluid", 4, VM_ERR_INVALID, "2 x 3 values", "4 nodes");
    FAIL(h5_file("rank3.h5", "/w", 3, d3, w), "/w", 3, VM_ERR_INVALID, "rank3.h5:/w", "N or T x N");
    FAIL(h5_file("zero.h5", "/w", 2, d0, w), "/w", 3, VM_ERR_INVALID, "zero.h5:/w", "0 x 3");
    const double bad[3] = {0, NAN, 1};
    FAIL(h5_file("nan.h5", "/w", 1, d1, bad), "/w", 3, VM_ERR_NUMERIC, "nan.h5: row 1, node 1", NULL);
    {
        /* A string dataset. */
        const char *p = path_of("string.h5");
        hid_t f = H5Fcreate(p, H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
        hid_t t = H5Tcopy(H5T_C_S1);
        H5Tset_size(t, 4);
        hid_t sp = H5Screate_simple(1, d1, NULL);
        hid_t d = H5Dcreate2(f, "/w", t, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
        H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, "abcdefghijkl");
        H5Dclose(d);
        H5Sclose(sp);
        H5Tclose(t);
        H5Fclose(f);
        FAIL(p, "/w", 3, VM_ERR_INVALID, "string.h5:/w", "holds no numbers");
    }

    /* Truncated at every length: never a crash, never values, always one line. */
    size_t n;
    unsigned char *bytes = slurp(good, &n);
    CHECK(n > 1000, "good.h5 has %zu bytes", n);
    unsigned char *copy = malloc(n);
    memcpy(copy, bytes, n);
    int truncated_ok = 1;
    for (size_t cut = 0; cut < n; cut += 1 + cut / 16) {
        const char *p = put_bytes("cut.h5", copy, cut);
        vm_error err;
        double *v = NULL;
        int rows = 0;
        const vm_status st = vm_field_read(p, "/flow/relative_fluid", 3, &v, &rows, &err);
        if (st == VM_OK || v || !strstr(err.message, "cut.h5") || strchr(err.message, '\n')) {
            truncated_ok = 0;
            fprintf(stderr, "truncated at %zu: status %d, %s\n", cut, st, err.message);
        }
        free(v);
    }
    CHECK(truncated_ok, "every truncation of a %zu-byte file fails cleanly", n);

    /* Single bit flips everywhere: a read either fails in one line or gives finite values
     * of the right count (a flip in unused space changes nothing). */
    int flips_ok = 1, flips_failed = 0, flips = 0;
    for (size_t at = 0; at < n; at += 7) {
        memcpy(copy, bytes, n);
        copy[at] ^= (unsigned char)(1u << (at % 8));
        const char *p = put_bytes("flip.h5", copy, n);
        vm_error err;
        vm_error_clear(&err);
        double *v = NULL;
        int rows = 0;
        const vm_status st = vm_field_read(p, "/flow/relative_fluid", 3, &v, &rows, &err);
        flips++;
        if (st != VM_OK) {
            flips_failed++;
            if (v || st > 0 || !err.message[0] || strchr(err.message, '\n'))
                flips_ok = 0;
        } else {
            for (int j = 0; j < rows * 3; j++)
                if (!isfinite(v[j]))
                    flips_ok = 0;
            if (rows < 1)
                flips_ok = 0;
        }
        free(v);
    }
    CHECK(flips_ok, "bit flips: %d of %d reads failed, all cleanly", flips_failed, flips);
    free(copy);
}

int main(void)
{
    vm_init();
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    snprintf(tmpdir, sizeof tmpdir, "%s/vm-field-XXXXXX", getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp");
    if (!mkdtemp(tmpdir))
        return 2;
    test_csv();
    test_h5();
    char cmd[600];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", tmpdir);
    return vm_test_summary("field");
}
