/* Tests of the XDMF writer: for small result files written here with the HDF5 API (a run at
 * the root, a sweep case in a group, a flow-only run), the .xmf must hold one Grid per
 * output time with the right Time values, every HDF reference must name a dataset that
 * exists in the file it points to (resolved from the .xmf's folder) with the declared
 * dimensions and number type, and every row selection (XDMF 3: in the HDF reference;
 * XDMF 2: a HyperSlab item) must select row j of its dataset for the j-th time, inside the
 * dataset. Both forms are checked. xmllint, when installed, checks well-formedness.
 * Also the relative-path rule and each error path. */
#include "veinmorph/xdmf.h"

#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "io/h5.h"
#include "veinmorph/mesh.h"
#include "vmtest.h"

static char tmpdir[64];

/* ---- a tiny result file ------------------------------------------------------------------ */

/* T flow rows; T_shape shape rows (0: no shape group, as a flow-only run). */
static const double test_times[4] = {0.0, 1.0, 2.5, 1e-3 + 3.0};

static int write_result(const char *path, const char *group, const vm_mesh *m, int T,
                        int T_shape)
{
    hid_t file, loc, g;
    if (vm_h5_create(path, &file, NULL) != VM_OK)
        return -1;
    loc = file;
    if (*group && vm_h5_group(file, group, &loc, NULL) != VM_OK)
        return -1;
    const int N = m->n_nodes;
    const hsize_t n2[2] = {(hsize_t)N, 2}, f3[2] = {(hsize_t)m->n_faces, 3};
    const hsize_t tn[2] = {(hsize_t)T, (hsize_t)N};
    const hsize_t sn[2] = {(hsize_t)T_shape, (hsize_t)N}, sn3[3] = {(hsize_t)T_shape, (hsize_t)N, 3};
    const hsize_t t1[1] = {(hsize_t)T};
    double *buf = calloc((size_t)T * N * 3, sizeof(double));
    int rc = 0;
    for (int j = 0; j < T; j++)
        for (int v = 0; v < N; v++) {
            buf[3 * (j * N + v)] = m->xy[2 * v];
            buf[3 * (j * N + v) + 1] = m->xy[2 * v + 1];
        }
    vm_h5_group(loc, "mesh", &g, NULL);
    rc |= vm_h5_write(g, "xy", H5T_NATIVE_DOUBLE, 2, n2, m->xy, NULL);
    rc |= vm_h5_write(g, "faces", H5T_NATIVE_INT32, 2, f3, m->faces, NULL);
    H5Gclose(g);
    vm_h5_group(loc, "flow", &g, NULL);
    rc |= vm_h5_write(g, "time", H5T_NATIVE_DOUBLE, 1, t1, test_times, NULL);
    rc |= vm_h5_write(g, "relative_fluid", H5T_NATIVE_DOUBLE, 2, tn, buf, NULL);
    H5Gclose(g);
    if (T_shape > 0) {
        vm_h5_group(loc, "shape", &g, NULL);
        rc |= vm_h5_write(g, "positions", H5T_NATIVE_DOUBLE, 3, sn3, buf, NULL);
        rc |= vm_h5_write(g, "gaussian_curvature", H5T_NATIVE_DOUBLE, 2, sn, buf, NULL);
        H5Gclose(g);
    }
    free(buf);
    if (loc != file)
        H5Gclose(loc);
    H5Fclose(file);
    return rc ? -1 : 0;
}

/* ---- a minimal scan of the .xmf ------------------------------------------------------------ */

static char *slurp(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    fseek(fp, 0, SEEK_END);
    const long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *s = malloc((size_t)n + 1);
    if (s && fread(s, 1, (size_t)n, fp) != (size_t)n) {
        free(s);
        s = NULL;
    }
    if (s)
        s[n] = '\0';
    fclose(fp);
    return s;
}

static int count_of(const char *s, const char *needle)
{
    int n = 0;
    for (const char *p = strstr(s, needle); p; p = strstr(p + 1, needle))
        n++;
    return n;
}

/* Value of attribute key in a tag's attribute text, or "" when absent. */
static void attr(const char *tag, const char *key, char *out, size_t size)
{
    char pat[64];
    snprintf(pat, sizeof pat, " %s=\"", key);
    const char *p = strstr(tag, pat);
    out[0] = '\0';
    if (!p)
        return;
    p += strlen(pat);
    const char *q = strchr(p, '"');
    snprintf(out, size, "%.*s", (int)(q - p), p);
}

typedef struct item {
    char tag[512];  /* attributes up to '>' */
    char text[512]; /* content up to the next '<', trimmed */
} item;

static int scan_items(const char *s, item *items, int max)
{
    int n = 0;
    for (const char *p = strstr(s, "<DataItem"); p && n < max; p = strstr(p + 1, "<DataItem")) {
        const char *gt = strchr(p, '>');
        snprintf(items[n].tag, sizeof items[n].tag, "%.*s", (int)(gt - p), p);
        const char *b = gt + 1, *e = strchr(b, '<');
        while (b < e && (*b == ' ' || *b == '\n'))
            b++;
        while (e > b && (e[-1] == ' ' || e[-1] == '\n'))
            e--;
        snprintf(items[n].text, sizeof items[n].text, "%.*s", (int)(e - b), b);
        n++;
    }
    return n;
}

static int parse_ints(const char *s, long *v, int max)
{
    int n = 0;
    char *end;
    for (;;) {
        const long x = strtol(s, &end, 10);
        if (end == s || n == max)
            return n;
        v[n++] = x;
        s = end;
    }
}

/* Checks one HDF reference: the file (relative to xmf_dir) is expect_file, the dataset
 * exists with the declared dimensions and number type; fills dims/rank. */
static int check_reference(const item *it, const char *xmf_dir, const char *expect_file,
                           hsize_t *dims, int *rank, char *dset_path, size_t dp_size)
{
    const char *colon = strchr(it->text, ':');
    CHECK(colon != NULL, "reference %s has no file:path form", it->text);
    if (!colon)
        return -1;
    char file[256], full[512];
    snprintf(file, sizeof file, "%.*s", (int)(colon - it->text), it->text);
    snprintf(dset_path, dp_size, "%s", colon + 1);
    CHECK(strcmp(file, expect_file) == 0, "reference file %s, expected %s", file, expect_file);
    snprintf(full, sizeof full, "%s/%s", xmf_dir, file);
    hid_t f = H5Fopen(full, H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(f >= 0, "%s (from %s) does not open", full, it->text);
    if (f < 0)
        return -1;
    /* H5Lexists needs every intermediate group to exist: test each prefix in turn. */
    int exists = 1;
    char prefix[256];
    for (const char *p = strchr(dset_path + 1, '/');; p = strchr(p + 1, '/')) {
        const size_t len = p ? (size_t)(p - dset_path) : strlen(dset_path);
        snprintf(prefix, sizeof prefix, "%.*s", (int)len, dset_path);
        if (H5Lexists(f, prefix, H5P_DEFAULT) <= 0) {
            exists = 0;
            break;
        }
        if (!p)
            break;
    }
    CHECK(exists, "%s: no %s (stopped at %s)", full, dset_path, prefix);
    int rc = -1;
    if (exists) {
        hid_t d = H5Dopen2(f, dset_path, H5P_DEFAULT);
        hid_t sp = H5Dget_space(d), ty = H5Dget_type(d);
        *rank = H5Sget_simple_extent_ndims(sp);
        H5Sget_simple_extent_dims(sp, dims, NULL);
        char dstr[64], nt[32], prec[8];
        attr(it->tag, "Dimensions", dstr, sizeof dstr);
        attr(it->tag, "NumberType", nt, sizeof nt);
        attr(it->tag, "Precision", prec, sizeof prec);
        long decl[4];
        const int nd = parse_ints(dstr, decl, 4);
        CHECK(nd == *rank, "%s: declared rank %d, dataset rank %d", dset_path, nd, *rank);
        for (int a = 0; a < nd && a < *rank; a++)
            CHECK(decl[a] == (long)dims[a], "%s: axis %d declared %ld, dataset %llu", dset_path,
                  a, decl[a], (unsigned long long)dims[a]);
        const H5T_class_t cls = H5Tget_class(ty);
        CHECK((strcmp(nt, "Float") == 0 && cls == H5T_FLOAT) ||
                  (strcmp(nt, "Int") == 0 && cls == H5T_INTEGER),
              "%s: NumberType %s does not match the stored class", dset_path, nt);
        CHECK((size_t)atoi(prec) == H5Tget_size(ty), "%s: Precision %s, stored size %zu",
              dset_path, prec, H5Tget_size(ty));
        H5Tclose(ty);
        H5Sclose(sp);
        H5Dclose(d);
        rc = 0;
    }
    H5Fclose(f);
    return rc;
}

typedef struct expect {
    int n_times;
    const double *times;
    int has_positions, has_curvature, has_fluid;
    const char *group; /* as it must appear in the references: "" or "/name" */
    const char *file;  /* the reference's file part */
    vm_xdmf_form form;
} expect;

/* One selected row of dataset `path` (rank, dims): v holds start, stride and count (rank
 * entries each), outer the selection's declared dimensions. It must be one whole row j,
 * the j-th of its dataset in the file's order; counts it in slab_rows. */
static void check_row(const char *path, int rank, const hsize_t *dims, const long *v, int nv,
                      const long *outer, int no, const expect *ex, int slab_rows[3])
{
    static const char *const slab_names[3] = {"shape/positions", "flow/relative_fluid",
                                              "shape/gaussian_curvature"};
    CHECK(nv == 3 * rank, "selection of %s holds %d numbers, expected %d", path, nv, 3 * rank);
    CHECK(no == rank, "selection of %s declares %d dims, dataset rank %d", path, no, rank);
    if (nv != 3 * rank || no != rank)
        return;
    for (int a = 0; a < rank; a++) {
        const long start = v[a], stride = v[rank + a], count = v[2 * rank + a];
        CHECK(count == outer[a], "%s axis %d: count %ld, selection declares %ld", path, a,
              count, outer[a]);
        CHECK(start >= 0 && stride >= 1 && start + stride * (count - 1) < (long)dims[a],
              "%s axis %d: start %ld stride %ld count %ld beyond %llu", path, a, start, stride,
              count, (unsigned long long)dims[a]);
        if (a > 0)
            CHECK(start == 0 && count == (long)dims[a], "%s axis %d: not the whole axis", path,
                  a);
    }
    CHECK(v[2 * rank] == 1, "%s: selection of %ld rows, expected one time", path, v[2 * rank]);
    int which = -1;
    for (int q = 0; q < 3; q++) {
        char want[128];
        snprintf(want, sizeof want, "%s/%s", ex->group, slab_names[q]);
        if (strcmp(path, want) == 0)
            which = q;
    }
    CHECK(which >= 0, "selection of unexpected dataset %s", path);
    if (which >= 0) {
        CHECK(v[0] == slab_rows[which], "%s: the %d-th selection starts at row %ld", path,
              slab_rows[which], v[0]);
        slab_rows[which]++;
    }
}

static void check_xmf(const char *xmf, const char *xmf_dir, const expect *ex)
{
    char *s = slurp(xmf);
    CHECK(s != NULL, "%s was not written", xmf);
    if (!s)
        return;
    const int T = ex->n_times;
    CHECK(count_of(s, "<Grid ") == T + 1, "%d Grid elements, expected %d + the collection",
          count_of(s, "<Grid "), T);
    CHECK(count_of(s, "GridType=\"Uniform\"") == T, "%d uniform grids, expected %d",
          count_of(s, "GridType=\"Uniform\""), T);
    CHECK(count_of(s, "CollectionType=\"Temporal\"") == 1, "one temporal collection");
    CHECK(count_of(s, "</Grid>") == T + 1, "every Grid closed");
    int j = 0;
    for (const char *p = strstr(s, "<Time Value=\""); p; p = strstr(p + 1, "<Time Value=\""), j++)
        if (j < T)
            CHECK(strtod(p + 13, NULL) == ex->times[j], "time %d is %g, expected %.17g", j,
                  strtod(p + 13, NULL), ex->times[j]);
    CHECK(j == T, "%d Time elements, expected %d", j, T);

    item *items = malloc(sizeof(item) * 4096);
    const int n = scan_items(s, items, 4096);
    int n_faces_ref = 0, n_xy = 0, slab_rows[3] = {0, 0, 0}, n_slab_items = 0, n_row_refs = 0;
    for (int k = 0; k < n; k++) {
        char itype[32], fmt[16];
        attr(items[k].tag, "ItemType", itype, sizeof itype);
        attr(items[k].tag, "Format", fmt, sizeof fmt);
        hsize_t dims[4];
        int rank = 0;
        char path[256];
        if (strcmp(itype, "HyperSlab") == 0) {
            /* XDMF 2: <HyperSlab> <start/stride/count block> <whole dataset> */
            n_slab_items++;
            CHECK(k + 2 < n, "hyperslab %d lacks its two children", k);
            if (k + 2 >= n)
                break;
            const item *blk = &items[k + 1], *src = &items[k + 2];
            if (check_reference(src, xmf_dir, ex->file, dims, &rank, path, sizeof path) != 0) {
                k += 2;
                continue;
            }
            char bd[32], od[64];
            attr(blk->tag, "Dimensions", bd, sizeof bd);
            attr(items[k].tag, "Dimensions", od, sizeof od);
            long bdim[2], outer[4], v[12];
            CHECK(parse_ints(bd, bdim, 2) == 2 && bdim[0] == 3 && bdim[1] == rank,
                  "slab block of %s is %s, expected 3 %d", path, bd, rank);
            const int nv = parse_ints(blk->text, v, 12), no = parse_ints(od, outer, 4);
            check_row(path, rank, dims, v, nv, outer, no, ex, slab_rows);
            k += 2;
        } else if (strcmp(fmt, "HDF") == 0 && strchr(items[k].text, '|')) {
            /* XDMF 3: file:path|start:stride:count:dims, the item's Dimensions the count. */
            n_row_refs++;
            item whole;
            const char *bar = strchr(items[k].text, '|');
            snprintf(whole.text, sizeof whole.text, "%.*s", (int)(bar - items[k].text),
                     items[k].text);
            char sel[4][128] = {{0}}, nt[32], prec[8], od[64];
            int nsel = 0;
            for (const char *q = bar + 1; nsel < 4; nsel++) {
                const char *c = strchr(q, ':');
                const size_t len = c ? (size_t)(c - q) : strlen(q);
                snprintf(sel[nsel], sizeof sel[nsel], "%.*s", (int)len, q);
                if (!c) {
                    nsel++;
                    break;
                }
                q = c + 1;
            }
            CHECK(nsel == 4, "%s: selection has %d fields, expected start:stride:count:dims",
                  items[k].text, nsel);
            if (nsel != 4)
                continue;
            attr(items[k].tag, "NumberType", nt, sizeof nt);
            attr(items[k].tag, "Precision", prec, sizeof prec);
            attr(items[k].tag, "Dimensions", od, sizeof od);
            /* The dataset must have the dims the selection declares, with this number type. */
            snprintf(whole.tag, sizeof whole.tag,
                     "<DataItem Dimensions=\"%s\" NumberType=\"%s\" Precision=\"%s\"", sel[3], nt,
                     prec);
            if (check_reference(&whole, xmf_dir, ex->file, dims, &rank, path, sizeof path) != 0)
                continue;
            long v[12], outer[4], cnt[4];
            int nv = 0;
            for (int f = 0; f < 3; f++) {
                const int got = parse_ints(sel[f], v + nv, 4);
                CHECK(got == rank, "%s: field %d has %d entries, dataset rank %d", path, f, got,
                      rank);
                nv += got;
            }
            const int no = parse_ints(od, outer, 4);
            CHECK(parse_ints(sel[2], cnt, 4) == no, "%s: count %s, item Dimensions %s", path,
                  sel[2], od);
            check_row(path, rank, dims, v, nv, outer, no, ex, slab_rows);
        } else if (strcmp(fmt, "HDF") == 0) {
            if (check_reference(&items[k], xmf_dir, ex->file, dims, &rank, path, sizeof path) !=
                0)
                continue;
            char want[128];
            snprintf(want, sizeof want, "%s/mesh/faces", ex->group);
            if (strcmp(path, want) == 0)
                n_faces_ref++;
            snprintf(want, sizeof want, "%s/mesh/xy", ex->group);
            if (strcmp(path, want) == 0)
                n_xy++;
        }
    }
    const int n_sel = slab_rows[0] + slab_rows[1] + slab_rows[2];
    CHECK(ex->form == VM_XDMF_FORM_XDMF3 ? n_slab_items == 0 && n_row_refs == n_sel
                                         : n_row_refs == 0 && n_slab_items == n_sel,
          "form %d: %d HyperSlab items and %d row references for %d selections", (int)ex->form,
          n_slab_items, n_row_refs, n_sel);
    CHECK(n_faces_ref == T, "%d topology references, expected %d", n_faces_ref, T);
    CHECK(n_xy == (ex->has_positions ? 0 : T), "%d flat-geometry references", n_xy);
    CHECK(slab_rows[0] == (ex->has_positions ? T : 0), "%d position slabs", slab_rows[0]);
    CHECK(slab_rows[1] == (ex->has_fluid ? T : 0), "%d fluid slabs", slab_rows[1]);
    CHECK(slab_rows[2] == (ex->has_curvature ? T : 0), "%d curvature slabs", slab_rows[2]);
    free(items);
    free(s);
}

/* Well-formedness by xmllint when it is installed (not a dependency). */
static void check_well_formed(const char *xmf)
{
    if (system("command -v xmllint >/dev/null 2>&1") != 0)
        return;
    char cmd[512];
    snprintf(cmd, sizeof cmd, "xmllint --noout '%s'", xmf);
    CHECK(system(cmd) == 0, "xmllint rejects %s", xmf);
}

/* ---- the cases ---------------------------------------------------------------------------- */

static void test_relative_path(void)
{
    char out[256];
    const struct {
        const char *target, *from, *want;
    } cases[] = {
        {"/a/b/run.h5", "/a/b", "run.h5"},
        {"/a/x/run.h5", "/a/b/c", "../../x/run.h5"},
        {"/run.h5", "/", "run.h5"},
        {"/a/run.h5", "/a/b/", "../run.h5"},
        {"a/./b/../run.h5", "a", "run.h5"},
        {"data/r.h5", "views", "../data/r.h5"},
        {"../r.h5", "..", "r.h5"},
        {"/a/b/run.h5", "/a/b/run.h5.d", "../run.h5"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        vm_error err;
        const vm_status st = vm_xdmf_relative_path(cases[k].target, cases[k].from, out,
                                                   sizeof out, &err);
        CHECK(st == VM_OK && strcmp(out, cases[k].want) == 0, "%s from %s: %s (%s), want %s",
              cases[k].target, cases[k].from, st == VM_OK ? out : "error",
              st == VM_OK ? "" : err.message, cases[k].want);
    }
    vm_error err;
    CHECK(vm_xdmf_relative_path("/a/r.h5", "b", out, sizeof out, &err) == VM_ERR_INVALID,
          "absolute against relative is refused");
    CHECK(vm_xdmf_relative_path("r.h5", "../b", out, sizeof out, &err) == VM_ERR_INVALID,
          "a folder above the common part cannot be named lexically");
    CHECK(vm_xdmf_relative_path("/a/x/run.h5", "/a/b", out, 5, &err) == VM_ERR_INVALID &&
              strstr(err.message, "longer") != NULL,
          "a too-small buffer is reported: %s", err.message);
}

static void test_files(const vm_mesh *m, vm_xdmf_form form)
{
    char path[512], xmf[512], dir[200];
    const double *times = test_times;
    const int T = 4;

    /* A run at the root, the .xmf beside it. */
    snprintf(path, sizeof path, "%s/run.h5", tmpdir);
    snprintf(xmf, sizeof xmf, "%s/run.xmf", tmpdir);
    CHECK(write_result(path, "", m, T, T) == 0, "writing %s", path);
    vm_error err;
    vm_status st =
        vm_xdmf_write(xmf, path, "", form, m->n_nodes, m->n_faces, T, times, 1, 1, 1, &err);
    CHECK(st == VM_OK, "root run: %s", err.message);
    expect e1 = {T, times, 1, 1, 1, "", "run.h5", form};
    check_xmf(xmf, tmpdir, &e1);
    check_well_formed(xmf);

    /* A sweep case, the .xmf in a sibling folder, group named without its slash. */
    snprintf(path, sizeof path, "%s/sweep.h5", tmpdir);
    snprintf(dir, sizeof dir, "%s/views", tmpdir);
    mkdir(dir, 0700);
    snprintf(xmf, sizeof xmf, "%s/fork_c.xmf", dir);
    CHECK(write_result(path, "fork_c", m, T, T) == 0, "writing %s", path);
    st = vm_xdmf_write(xmf, path, "fork_c", form, m->n_nodes, m->n_faces, T, times, 1, 1, 0, &err);
    CHECK(st == VM_OK, "sweep case: %s", err.message);
    expect e2 = {T, times, 1, 1, 0, "/fork_c", "../sweep.h5", form};
    check_xmf(xmf, dir, &e2);
    check_well_formed(xmf);

    /* From the file itself: a partial sweep case with 4 flow rows but 3 shapes is indexed
     * up to t[2], each dataset declared with its true size (check_xmf compares). */
    snprintf(path, sizeof path, "%s/partial.h5", tmpdir);
    snprintf(xmf, sizeof xmf, "%s/partial.xmf", tmpdir);
    CHECK(write_result(path, "leaf_b", m, T, 3) == 0, "writing %s", path);
    int n_indexed = -1;
    st = vm_xdmf_write_result(xmf, path, "/leaf_b", form, &n_indexed, &err);
    CHECK(st == VM_OK && n_indexed == 3, "partial case: %d times indexed: %s", n_indexed,
          err.message);
    expect e4 = {3, times, 1, 1, 1, "/leaf_b", "partial.h5", form};
    check_xmf(xmf, tmpdir, &e4);
    check_well_formed(xmf);
    CHECK(vm_xdmf_write_result(xmf, path, "", form, NULL, &err) == VM_ERR_PARSE &&
              strstr(err.message, "case group"),
          "a sweep file's root is not a run: %s", err.message);
    CHECK(vm_xdmf_write_result(xmf, path, "nope", form, NULL, &err) == VM_ERR_INVALID &&
              strstr(err.message, "/nope"),
          "missing group named: %s", err.message);
    snprintf(dir, sizeof dir, "%s/views", tmpdir);
    CHECK(vm_xdmf_write_result(xmf, "/nonexistent-dir-vm/r.h5", "", form, NULL, &err) == VM_ERR_IO,
          "missing result file: %s", err.message);

    /* A flow-only run: flat XY geometry, fluid only. A relative .h5 path from the working
     * folder must still resolve from the .xmf's folder. */
    snprintf(path, sizeof path, "%s/flow.h5", tmpdir);
    CHECK(write_result(path, "", m, T, 0) == 0, "writing %s", path);
    /* The same from the file: no shape group, so flat geometry and fluid only. */
    snprintf(xmf, sizeof xmf, "%s/flow2.xmf", tmpdir);
    st = vm_xdmf_write_result(xmf, path, "", form, &n_indexed, &err);
    CHECK(st == VM_OK && n_indexed == T, "flow-only from the file: %s", err.message);
    expect e5 = {T, times, 0, 0, 1, "", "flow.h5", form};
    check_xmf(xmf, tmpdir, &e5);
    char cwd[512];
    CHECK(getcwd(cwd, sizeof cwd) != NULL && chdir(tmpdir) == 0, "chdir to %s", tmpdir);
    st = vm_xdmf_write("views/flow.xmf", "flow.h5", "/", form, m->n_nodes, m->n_faces, T, times, 0,
                       0, 1, &err);
    CHECK(chdir(cwd) == 0, "chdir back");
    CHECK(st == VM_OK, "flow-only run: %s", err.message);
    snprintf(xmf, sizeof xmf, "%s/flow.xmf", dir);
    expect e3 = {T, times, 0, 0, 1, "", "../flow.h5", form};
    check_xmf(xmf, dir, &e3);
    check_well_formed(xmf);

    /* Special characters in a group name are escaped, so the file stays well-formed. */
    snprintf(xmf, sizeof xmf, "%s/odd.xmf", tmpdir);
    st = vm_xdmf_write(xmf, path, "/a&b<c>", form, m->n_nodes, m->n_faces, 1, times, 1, 1, 1, &err);
    CHECK(st == VM_OK, "odd group: %s", err.message);
    char *s = slurp(xmf);
    CHECK(s && strstr(s, "/a&amp;b&lt;c&gt;/mesh/faces") && !strstr(s, "a&b"),
          "group name escaped");
    free(s);
    check_well_formed(xmf);

    /* Errors. */
    snprintf(xmf, sizeof xmf, "%s/bad.xmf", tmpdir);
    CHECK(vm_xdmf_write(xmf, path, "", form, m->n_nodes, m->n_faces, 0, times, 1, 1, 1, &err) ==
                  VM_ERR_INVALID &&
              strstr(err.message, "0 output times"),
          "no times: %s", err.message);
    const double bad_times[2] = {0.0, NAN};
    CHECK(vm_xdmf_write(xmf, path, "", form, m->n_nodes, m->n_faces, 2, bad_times, 1, 1, 1, &err) ==
                  VM_ERR_INVALID &&
              strstr(err.message, "not finite"),
          "NaN time: %s", err.message);
    CHECK(vm_xdmf_write(xmf, path, "", form, 0, m->n_faces, 1, times, 1, 1, 1, &err) ==
              VM_ERR_INVALID,
          "no nodes");
    CHECK(vm_xdmf_write(NULL, path, "", form, m->n_nodes, m->n_faces, 1, times, 1, 1, 1, &err) ==
              VM_ERR_INVALID,
          "NULL path");
    CHECK(vm_xdmf_write(xmf, path, "/x:y", form, m->n_nodes, m->n_faces, 1, times, 1, 1, 1, &err) ==
              VM_ERR_INVALID,
          "':' in the group");
    CHECK(vm_xdmf_write(xmf, path, "/x|y", form, m->n_nodes, m->n_faces, 1, times, 1, 1, 1, &err) ==
              VM_ERR_INVALID,
          "'|' in the group");
    CHECK(vm_xdmf_write(xmf, path, "", (vm_xdmf_form)7, m->n_nodes, m->n_faces, 1, times, 1, 1, 1,
                        &err) == VM_ERR_INVALID &&
              strstr(err.message, "form"),
          "unknown form: %s", err.message);
    CHECK(vm_xdmf_write("/nonexistent-dir-vm/x.xmf", path, "", form, m->n_nodes, m->n_faces, 1,
                        times, 1, 1, 1, &err) == VM_ERR_IO &&
              strstr(err.message, "/nonexistent-dir-vm/x.xmf"),
          "unwritable path named: %s", err.message);
    CHECK(access(xmf, F_OK) != 0, "no file left by refused calls");

    const char *names[] = {"run.h5", "run.xmf", "sweep.h5", "flow.h5", "odd.xmf", "partial.h5",
                           "partial.xmf", "flow2.xmf",
                           "views/fork_c.xmf", "views/flow.xmf"};
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
        snprintf(path, sizeof path, "%s/%s", tmpdir, names[k]);
        remove(path);
    }
    rmdir(dir);
}

int main(void)
{
    vm_init();
    vm_h5_quiet();
    snprintf(tmpdir, sizeof tmpdir, "/tmp/vm_test_xdmf_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    vm_mesh *m = NULL;
    CHECK(vm_mesh_create(5, 2, &m, NULL) == VM_OK, "small mesh");
    test_relative_path();
    if (m) {
        test_files(m, VM_XDMF_FORM_XDMF3);
        test_files(m, VM_XDMF_FORM_XDMF2);
    }
    vm_mesh_destroy(m);
    rmdir(tmpdir);
    return vm_test_summary("xdmf");
}
