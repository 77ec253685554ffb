/* XDMF writer (see xdmf.h): a temporal collection whose Grids point into a result file
 * through row selections (XDMF 3) or hyperslabs (XDMF 2), plus the relative-path logic that
 * keeps the .xmf/.h5 pair movable. */
/* realpath is X/Open, not plain POSIX 2008 (the build defines _POSIX_C_SOURCE). */
#define _XOPEN_SOURCE 700

#include "veinmorph/xdmf.h"
#include "io/h5.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <hdf5.h>

#ifndef PATH_MAX
#define PATH_MAX 4096
#endif

/* ---- paths ------------------------------------------------------------------------------ */

/* Splits a '/'-separated path into components in place, dropping "" and "." and folding
 * "x/.." (a leading ".." of a relative path is kept: it cannot be folded lexically). */
static int split_path(char *s, char **comp, int max)
{
    int n = 0;
    char *save = NULL; /* strtok_r, not strtok: writers may run in several threads */
    for (char *tok = strtok_r(s, "/", &save); tok; tok = strtok_r(NULL, "/", &save)) {
        if (strcmp(tok, ".") == 0)
            continue;
        if (strcmp(tok, "..") == 0 && n > 0 && strcmp(comp[n - 1], "..") != 0) {
            n--;
            continue;
        }
        if (n == max)
            return -1;
        comp[n++] = tok;
    }
    return n;
}

vm_status vm_xdmf_relative_path(const char *target, const char *from_dir, char *out,
                                size_t out_size, vm_error *err)
{
    if (!target || !from_dir || !out || out_size == 0)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: relative path of a NULL path");
    if ((target[0] == '/') != (from_dir[0] == '/'))
        return vm_error_set(err, VM_ERR_INVALID,
                            "xdmf: cannot relate %s to %s (one absolute, one relative); pass "
                            "both absolute",
                            target, from_dir);
    vm_status st = VM_OK;
    const size_t lt = strlen(target), lf = strlen(from_dir);
    char *t = malloc(lt + 1), *f = malloc(lf + 1);
    char **ct = malloc(sizeof(char *) * (lt / 2 + 2));
    char **cf = malloc(sizeof(char *) * (lf / 2 + 2));
    if (!t || !f || !ct || !cf) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    memcpy(t, target, lt + 1);
    memcpy(f, from_dir, lf + 1);
    const int nt = split_path(t, ct, (int)(lt / 2 + 2));
    const int nf = split_path(f, cf, (int)(lf / 2 + 2));
    if (nt <= 0 || nf < 0) {
        st = vm_error_set(err, VM_ERR_INVALID, "xdmf: %s names no file", target);
        goto done;
    }
    int c = 0;
    while (c < nf && c < nt - 1 && strcmp(ct[c], cf[c]) == 0)
        c++;
    for (int k = c; k < nf; k++)
        if (strcmp(cf[k], "..") == 0) {
            /* from_dir climbs above the common part: its name there is unknown lexically. */
            st = vm_error_set(err, VM_ERR_INVALID,
                              "xdmf: cannot relate %s to %s lexically; pass absolute paths",
                              target, from_dir);
            goto done;
        }
    size_t len = 0;
    out[0] = '\0';
    for (int k = c; k < nf + nt - c; k++) {
        const char *piece = k < nf ? ".." : ct[k - nf + c];
        const size_t lp = strlen(piece);
        if (len + lp + (len > 0) + 1 > out_size) {
            st = vm_error_set(err, VM_ERR_INVALID,
                              "xdmf: relative path of %s from %s is longer than %zu bytes",
                              target, from_dir, out_size - 1);
            out[0] = '\0';
            goto done;
        }
        if (len > 0)
            out[len++] = '/';
        memcpy(out + len, piece, lp + 1);
        len += lp;
    }
done:
    free(t);
    free(f);
    free(ct);
    free(cf);
    return st;
}

/* The folder part of a path ("." for a bare name), into out. */
static void dir_of(const char *path, char *out, size_t size)
{
    const char *slash = strrchr(path, '/');
    if (!slash)
        snprintf(out, size, ".");
    else if (slash == path)
        snprintf(out, size, "/");
    else
        snprintf(out, size, "%.*s", (int)(slash - path), path);
}

/* An absolute form of folder `dir`: realpath when it exists (so symbolic links do not
 * defeat the comparison), else the working folder joined with it. */
static vm_status absolute_dir(const char *dir, char *out, size_t size, vm_error *err)
{
    char buf[PATH_MAX];
    if (realpath(dir, buf)) {
        if ((size_t)snprintf(out, size, "%s", buf) >= size)
            return vm_error_set(err, VM_ERR_INVALID, "xdmf: path %s is too long", buf);
        return VM_OK;
    }
    if (dir[0] == '/') {
        if ((size_t)snprintf(out, size, "%s", dir) >= size)
            return vm_error_set(err, VM_ERR_INVALID, "xdmf: path %s is too long", dir);
        return VM_OK;
    }
    if (!getcwd(buf, sizeof buf))
        return vm_error_set(err, VM_ERR_IO, "xdmf: cannot read the working folder: %s",
                            strerror(errno));
    if ((size_t)snprintf(out, size, "%s/%s", buf, dir) >= size)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: path %s/%s is too long", buf, dir);
    return VM_OK;
}

/* ---- XML -------------------------------------------------------------------------------- */

/* Writes s with the five XML special characters escaped. */
static void put_escaped(FILE *fp, const char *s)
{
    for (; *s; s++) {
        switch (*s) {
        case '&': fputs("&amp;", fp); break;
        case '<': fputs("&lt;", fp); break;
        case '>': fputs("&gt;", fp); break;
        case '"': fputs("&quot;", fp); break;
        case '\'': fputs("&apos;", fp); break;
        default: fputc(*s, fp);
        }
    }
}

/* A whole-dataset reference: <DataItem ...>file:group/name</DataItem>. */
static void put_dataset(FILE *fp, const char *indent, const char *dims, const char *number_type,
                        int precision, const char *file, const char *group, const char *name)
{
    fprintf(fp, "%s<DataItem Dimensions=\"%s\" NumberType=\"%s\" Precision=\"%d\" Format=\"HDF\">",
            indent, dims, number_type, precision);
    put_escaped(fp, file);
    fputc(':', fp);
    put_escaped(fp, group);
    fprintf(fp, "/%s</DataItem>\n", name);
}

/* Row j of a T x N (rank 2) or T x N x 3 (rank 3) float64 dataset.
 *
 * XDMF 3 form: one HDF DataItem whose content carries the selection after the path,
 * "file:path|start:stride:count:dims" (each a space-separated list, one entry per axis).
 * This is the XDMF 3 library's own syntax for part of a dataset, and the one ParaView's
 * Xdmf3 readers understand: they cannot read a HyperSlab item, whose number type they ask
 * for before it is read ("Skipping unrecognized array type [None]", no points).
 *
 * XDMF 2 form: a HyperSlab item with two children, the slab block (start, stride and count,
 * one row each, one column per axis) and the whole dataset. ParaView's legacy XDMF reader
 * and other XDMF 2 readers need this form and cannot read the first. */
static void put_row_slab(FILE *fp, vm_xdmf_form form, const char *indent, int rank, int j,
                         int n_rows, int n_nodes, const char *file, const char *group,
                         const char *name)
{
    char inner[64], dims[64];
    if (form == VM_XDMF_FORM_XDMF3) {
        if (rank == 2)
            fprintf(fp, "%s<DataItem Dimensions=\"1 %d\" NumberType=\"Float\" Precision=\"8\" "
                        "Format=\"HDF\">",
                    indent, n_nodes);
        else
            fprintf(fp, "%s<DataItem Dimensions=\"1 %d 3\" NumberType=\"Float\" "
                        "Precision=\"8\" Format=\"HDF\">",
                    indent, n_nodes);
        put_escaped(fp, file);
        fputc(':', fp);
        put_escaped(fp, group);
        if (rank == 2)
            fprintf(fp, "/%s|%d 0:1 1:1 %d:%d %d</DataItem>\n", name, j, n_nodes, n_rows,
                    n_nodes);
        else
            fprintf(fp, "/%s|%d 0 0:1 1 1:1 %d 3:%d %d 3</DataItem>\n", name, j, n_nodes,
                    n_rows, n_nodes);
        return;
    }
    snprintf(inner, sizeof inner, "%s  ", indent);
    if (rank == 2) {
        fprintf(fp, "%s<DataItem ItemType=\"HyperSlab\" Type=\"HyperSlab\" Dimensions=\"1 %d\">\n",
                indent, n_nodes);
        fprintf(fp, "%s<DataItem Dimensions=\"3 2\" NumberType=\"Int\" Format=\"XML\">%d 0 1 1 1 %d"
                    "</DataItem>\n",
                inner, j, n_nodes);
        snprintf(dims, sizeof dims, "%d %d", n_rows, n_nodes);
    } else {
        fprintf(fp,
                "%s<DataItem ItemType=\"HyperSlab\" Type=\"HyperSlab\" Dimensions=\"1 %d 3\">\n",
                indent, n_nodes);
        fprintf(fp, "%s<DataItem Dimensions=\"3 3\" NumberType=\"Int\" Format=\"XML\">%d 0 0 1 1 1 "
                    "1 %d 3</DataItem>\n",
                inner, j, n_nodes);
        snprintf(dims, sizeof dims, "%d %d 3", n_rows, n_nodes);
    }
    put_dataset(fp, inner, dims, "Float", 8, file, group, name);
    fprintf(fp, "%s</DataItem>\n", indent);
}

/* The writer behind both entry points. rows[] are the stored rows of positions, relative
 * fluid and curvature (each >= n_times), declared as the datasets' true first dimension. */
static vm_status write_xmf(const char *xmf_path, const char *h5_path, const char *group,
                           vm_xdmf_form form, int n_nodes, int n_faces, int n_times,
                           const double *times, int has_positions, int has_curvature, int has_fluid,
                           const int rows[3], vm_error *err)
{
    if (!xmf_path || !h5_path || !*xmf_path || !*h5_path)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: the .xmf and .h5 paths must be given");
    if (form != VM_XDMF_FORM_XDMF3 && form != VM_XDMF_FORM_XDMF2)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: unknown form %d", (int)form);
    if (n_nodes < 3 || n_faces < 1)
        return vm_error_set(err, VM_ERR_INVALID,
                            "xdmf: %d nodes and %d faces: need at least 3 nodes and 1 face",
                            n_nodes, n_faces);
    if (n_times < 1 || !times)
        return vm_error_set(err, VM_ERR_INVALID,
                            "xdmf: %d output times: need at least one, with their values",
                            n_times);
    for (int k = 0; k < 3; k++)
        if (rows[k] < n_times)
            return vm_error_set(err, VM_ERR_INVALID,
                                "xdmf: a per-time dataset holds %d rows, fewer than the %d times",
                                rows[k], n_times);
    for (int j = 0; j < n_times; j++)
        if (!isfinite(times[j]))
            return vm_error_set(err, VM_ERR_INVALID, "xdmf: output time %d is %g, not finite",
                                j, times[j]);

    /* Group as "" or "/name" with no trailing slash. */
    char grp[512];
    const char *g = group ? group : "";
    while (*g == '/')
        g++;
    size_t lg = strlen(g);
    while (lg > 0 && g[lg - 1] == '/')
        lg--;
    if (lg + 2 > sizeof grp)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: group name %s is too long", group);
    if (lg == 0)
        grp[0] = '\0';
    else
        snprintf(grp, sizeof grp, "/%.*s", (int)lg, g);
    if (strchr(grp, ':') || strchr(grp, '|'))
        return vm_error_set(err, VM_ERR_INVALID,
                            "xdmf: group %s holds ':' or '|', which XDMF's file:path reference "
                            "cannot carry",
                            grp);

    /* The .h5 reference, relative to the .xmf file's folder. */
    char xdir[PATH_MAX], hdir[PATH_MAX], xabs[PATH_MAX], habs[PATH_MAX], rel[PATH_MAX];
    dir_of(xmf_path, xdir, sizeof xdir);
    dir_of(h5_path, hdir, sizeof hdir);
    const char *base = strrchr(h5_path, '/');
    base = base ? base + 1 : h5_path;
    if (!*base)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: %s names a folder, not a file", h5_path);
    vm_status st;
    if ((st = absolute_dir(xdir, xabs, sizeof xabs, err)) != VM_OK ||
        (st = absolute_dir(hdir, habs, sizeof habs, err)) != VM_OK)
        return st;
    char htarget[PATH_MAX];
    if ((size_t)snprintf(htarget, sizeof htarget, "%s/%s", habs, base) >= sizeof htarget)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: path %s/%s is too long", habs, base);
    if ((st = vm_xdmf_relative_path(htarget, xabs, rel, sizeof rel, err)) != VM_OK)
        return st;
    if (strchr(rel, ':') || strchr(rel, '|'))
        return vm_error_set(err, VM_ERR_INVALID,
                            "xdmf: the result file's path %s holds ':' or '|', which XDMF's "
                            "file:path reference cannot carry; rename or move the file",
                            rel);

    FILE *fp = fopen(xmf_path, "w");
    if (!fp)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot create: %s", xmf_path, strerror(errno));

    char fdims[64], xydims[64];
    snprintf(fdims, sizeof fdims, "%d 3", n_faces);
    snprintf(xydims, sizeof xydims, "%d 2", n_nodes);
    fprintf(fp,
            "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n"
            "<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
            "<Xdmf Version=\"%s\" xmlns:xi=\"http://www.w3.org/2001/XInclude\">\n"
            "  <Domain>\n"
            "    <Grid Name=\"",
            form == VM_XDMF_FORM_XDMF3 ? "3.0" : "2.0");
    put_escaped(fp, lg ? grp + 1 : "veinmorph");
    fputs("\" GridType=\"Collection\" CollectionType=\"Temporal\">\n", fp);
    for (int j = 0; j < n_times; j++) {
        fprintf(fp, "      <Grid Name=\"t=%.17g\" GridType=\"Uniform\">\n", times[j]);
        fprintf(fp, "        <Time Value=\"%.17g\"/>\n", times[j]);
        fprintf(fp, "        <Topology TopologyType=\"Triangle\" NumberOfElements=\"%d\">\n",
                n_faces);
        put_dataset(fp, "          ", fdims, "Int", 4, rel, grp, "mesh/faces");
        fputs("        </Topology>\n", fp);
        if (has_positions) {
            fputs("        <Geometry GeometryType=\"XYZ\">\n", fp);
            put_row_slab(fp, form, "          ", 3, j, rows[0], n_nodes, rel, grp,
                         "shape/positions");
        } else {
            fputs("        <Geometry GeometryType=\"XY\">\n", fp);
            put_dataset(fp, "          ", xydims, "Float", 8, rel, grp, "mesh/xy");
        }
        fputs("        </Geometry>\n", fp);
        if (has_fluid) {
            fputs("        <Attribute Name=\"relative_fluid\" AttributeType=\"Scalar\" "
                  "Center=\"Node\">\n",
                  fp);
            put_row_slab(fp, form, "          ", 2, j, rows[1], n_nodes, rel, grp,
                         "flow/relative_fluid");
            fputs("        </Attribute>\n", fp);
        }
        if (has_curvature) {
            fputs("        <Attribute Name=\"gaussian_curvature\" AttributeType=\"Scalar\" "
                  "Center=\"Node\">\n",
                  fp);
            put_row_slab(fp, form, "          ", 2, j, rows[2], n_nodes, rel, grp,
                         "shape/gaussian_curvature");
            fputs("        </Attribute>\n", fp);
        }
        fputs("      </Grid>\n", fp);
    }
    fputs("    </Grid>\n  </Domain>\n</Xdmf>\n", fp);
    const int bad = ferror(fp);
    if (fclose(fp) != 0 || bad)
        return vm_error_set(err, VM_ERR_IO, "%s: write failed (disk full?): %s", xmf_path,
                            strerror(errno));
    return VM_OK;
}

vm_status vm_xdmf_write(const char *xmf_path, const char *h5_path, const char *group,
                        vm_xdmf_form form, int n_nodes, int n_faces, int n_times,
                        const double *times, int has_positions, int has_curvature, int has_fluid,
                        vm_error *err)
{
    const int rows[3] = {n_times, n_times, n_times};
    return write_xmf(xmf_path, h5_path, group, form, n_nodes, n_faces, n_times, times,
                     has_positions, has_curvature, has_fluid, rows, err);
}

/* ---- from a result file ---------------------------------------------------------------- */

/* First dimension of dataset `name` under loc and its rank, or 0 rows when it is absent. */
static vm_status dataset_rows(hid_t loc, const char *name, int want_rank, hsize_t *dims,
                              const char *where, vm_error *err)
{
    dims[0] = 0;
    /* H5Lexists fails on a missing intermediate group; probe the group first. */
    const char *slash = strchr(name, '/');
    if (slash) {
        char head[64];
        snprintf(head, sizeof head, "%.*s", (int)(slash - name), name);
        if (H5Lexists(loc, head, H5P_DEFAULT) <= 0)
            return VM_OK;
    }
    if (H5Lexists(loc, name, H5P_DEFAULT) <= 0)
        return VM_OK;
    vm_status st = VM_OK;
    hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
    hid_t sp = d >= 0 ? H5Dget_space(d) : H5I_INVALID_HID;
    const int rank = sp >= 0 ? H5Sget_simple_extent_ndims(sp) : -1;
    if (rank != want_rank || H5Sget_simple_extent_dims(sp, dims, NULL) < 0)
        st = vm_error_set(err, VM_ERR_PARSE, "%s/%s: expected a rank-%d dataset, found rank %d",
                          where, name, want_rank, rank);
    if (sp >= 0)
        H5Sclose(sp);
    if (d >= 0)
        H5Dclose(d);
    return st;
}

static vm_status write_result(const char *xmf_path, const char *h5_path, const char *group,
                              vm_xdmf_form form, int *n_times_out, vm_error *err);

vm_status vm_xdmf_write_result(const char *xmf_path, const char *h5_path, const char *group,
                               vm_xdmf_form form, int *n_times_out, vm_error *err)
{
    vm_h5_quiet_state quiet;
    vm_h5_quiet_begin(&quiet);
    const vm_status st = write_result(xmf_path, h5_path, group, form, n_times_out, err);
    vm_h5_quiet_end(&quiet);
    return st;
}

static vm_status write_result(const char *xmf_path, const char *h5_path, const char *group,
                              vm_xdmf_form form, int *n_times_out, vm_error *err)
{
    if (n_times_out)
        *n_times_out = 0;
    if (!xmf_path || !h5_path)
        return vm_error_set(err, VM_ERR_INVALID, "xdmf: the .xmf and .h5 paths must be given");
    const char *g = group ? group : "";
    while (*g == '/')
        g++;
    char where[PATH_MAX + 600];
    snprintf(where, sizeof where, "%s%s%s", h5_path, *g ? ":/" : "", g);
    vm_status st = VM_OK;
    double *times = NULL;
    hid_t loc = H5I_INVALID_HID;
    hid_t file = H5Fopen(h5_path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (file < 0)
        return vm_error_set(err, VM_ERR_IO, "%s: cannot open as HDF5 (missing or not a result "
                                            "file?)",
                            h5_path);
    loc = *g ? H5Gopen2(file, g, H5P_DEFAULT) : H5Gopen2(file, "/", H5P_DEFAULT);
    if (loc < 0) {
        st = vm_error_set(err, VM_ERR_INVALID, "%s: no group /%s", h5_path, g);
        goto done;
    }
    hsize_t xy[2], faces[2], t[1], pos[3], fl[2], cu[2];
    if ((st = dataset_rows(loc, "mesh/xy", 2, xy, where, err)) != VM_OK ||
        (st = dataset_rows(loc, "mesh/faces", 2, faces, where, err)) != VM_OK ||
        (st = dataset_rows(loc, "flow/time", 1, t, where, err)) != VM_OK ||
        (st = dataset_rows(loc, "shape/positions", 3, pos, where, err)) != VM_OK ||
        (st = dataset_rows(loc, "flow/relative_fluid", 2, fl, where, err)) != VM_OK ||
        (st = dataset_rows(loc, "shape/gaussian_curvature", 2, cu, where, err)) != VM_OK)
        goto done;
    if (xy[0] == 0 || faces[0] == 0) {
        st = vm_error_set(err, VM_ERR_PARSE, "%s: no mesh/xy or mesh/faces; not a run (a sweep "
                                             "file? name a case group)",
                          where);
        goto done;
    }
    /* A partial run may hold fewer shapes than flow times: index what every field has. */
    hsize_t T = t[0];
    if (pos[0] > 0 && pos[0] < T)
        T = pos[0];
    if (fl[0] > 0 && fl[0] < T)
        T = fl[0];
    if (cu[0] > 0 && cu[0] < T)
        T = cu[0];
    if (T == 0) {
        st = vm_error_set(err, VM_ERR_PARSE, "%s: no output time stored (/flow/time is empty)",
                          where);
        goto done;
    }
    if (T > (hsize_t)INT_MAX || xy[0] > (hsize_t)INT_MAX || faces[0] > (hsize_t)INT_MAX) {
        st = vm_error_set(err, VM_ERR_INVALID, "%s: too large to index", where);
        goto done;
    }
    times = malloc(sizeof(double) * (size_t)t[0]);
    if (!times) {
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
        goto done;
    }
    hid_t d = H5Dopen2(loc, "flow/time", H5P_DEFAULT);
    const herr_t rd = d >= 0 ? H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, times)
                             : -1;
    if (d >= 0)
        H5Dclose(d);
    if (rd < 0) {
        st = vm_error_set(err, VM_ERR_IO, "%s/flow/time: cannot read", where);
        goto done;
    }
    const int rows[3] = {pos[0] ? (int)pos[0] : (int)T, fl[0] ? (int)fl[0] : (int)T,
                         cu[0] ? (int)cu[0] : (int)T};
    st = write_xmf(xmf_path, h5_path, g, form, (int)xy[0], (int)faces[0], (int)T, times, pos[0] > 0,
                   cu[0] > 0, fl[0] > 0, rows, err);
    if (st == VM_OK && n_times_out)
        *n_times_out = (int)T;
done:
    free(times);
    if (loc >= 0)
        H5Gclose(loc);
    H5Fclose(file);
    return st;
}
