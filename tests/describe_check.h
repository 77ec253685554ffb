/* Checks shared by test_run.c and test_sweep.c: every dataset of a result file carries
 * non-empty `units` and `description` attributes (variable-length UTF-8 strings), and the
 * file's root carries the provenance attributes. Include after vmtest.h. */
#ifndef VM_TEST_DESCRIBE_CHECK_H
#define VM_TEST_DESCRIBE_CHECK_H

#include <ctype.h>
#include <hdf5.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

/* A scalar attribute stored as a variable-length UTF-8 string, copied into out (""
 * and -1 when absent or of another type). */
static int vm_test_text_attr(hid_t obj, const char *name, char *out, size_t size)
{
    out[0] = '\0';
    if (H5Aexists(obj, name) <= 0)
        return -1;
    hid_t a = H5Aopen(obj, name, H5P_DEFAULT);
    hid_t ty = H5Aget_type(a), sp = H5Aget_space(a);
    int rc = -1;
    if (H5Tget_class(ty) == H5T_STRING && H5Tis_variable_str(ty) > 0 &&
        H5Tget_cset(ty) == H5T_CSET_UTF8 && H5Sget_simple_extent_type(sp) == H5S_SCALAR) {
        char *text = NULL;
        if (H5Aread(a, ty, &text) >= 0 && text) {
            snprintf(out, size, "%s", text);
            H5free_memory(text);
            rc = 0;
        }
    }
    H5Sclose(sp);
    H5Tclose(ty);
    H5Aclose(a);
    return rc;
}

typedef struct vm_test_described {
    int n_datasets, n_described;
} vm_test_described;

static herr_t vm_test_check_one(hid_t root, const char *name, const H5O_info_t *info,
                                void *data)
{
    if (info->type != H5O_TYPE_DATASET)
        return 0;
    vm_test_described *c = data;
    c->n_datasets++;
    hid_t d = H5Oopen(root, name, H5P_DEFAULT);
    char units[256], desc[512];
    const int ru = vm_test_text_attr(d, "units", units, sizeof units);
    const int rd = vm_test_text_attr(d, "description", desc, sizeof desc);
    CHECK(ru == 0 && rd == 0 && units[0] && strlen(desc) >= 8,
          "/%s: units '%s', description '%s' (both must be UTF-8 strings, not empty)", name,
          units, desc);
    if (ru == 0 && rd == 0 && units[0] && strlen(desc) >= 8)
        c->n_described++;
    H5Oclose(d);
    return 0;
}

/* Every dataset under the file is described; returns how many datasets there are. */
static int vm_test_check_described(hid_t file)
{
    vm_test_described c = {0, 0};
    H5Ovisit2(file, H5_INDEX_NAME, H5_ITER_INC, vm_test_check_one, &c, H5O_INFO_BASIC);
    CHECK(c.n_datasets > 0 && c.n_described == c.n_datasets, "%d of %d datasets described",
          c.n_described, c.n_datasets);
    return c.n_datasets;
}

/* The root's git_commit (40 hex digits, maybe "-dirty", or "unknown"), created (UTC ISO
 * 8601 between t_start - 1 and now + 1), host (this machine's name) and command_line. */
static void vm_test_check_provenance(hid_t file, const char *command_line, time_t t_start)
{
    char commit[128], created[64], host[256], cmd[1024], me[256] = "";
    CHECK(vm_test_text_attr(file, "git_commit", commit, sizeof commit) == 0, "git_commit");
    int hex = 0;
    while (isxdigit((unsigned char)commit[hex]))
        hex++;
    CHECK(strcmp(commit, "unknown") == 0 ||
              (hex == 40 && (commit[40] == '\0' || strcmp(commit + 40, "-dirty") == 0)),
          "git_commit '%s' is neither a commit nor 'unknown'", commit);
    CHECK(vm_test_text_attr(file, "created", created, sizeof created) == 0, "created");
    struct tm tm = {0};
    int n = 0;
    CHECK(sscanf(created, "%4d-%2d-%2dT%2d:%2d:%2dZ%n", &tm.tm_year, &tm.tm_mon, &tm.tm_mday,
                 &tm.tm_hour, &tm.tm_min, &tm.tm_sec, &n) == 6 &&
              n == (int)strlen(created),
          "created '%s' is not YYYY-MM-DDTHH:MM:SSZ", created);
    tm.tm_year -= 1900;
    tm.tm_mon -= 1;
    /* timegm is not POSIX: days from the civil date, as UTC. */
    const int y = tm.tm_year + 1900 - (tm.tm_mon < 2), m = (tm.tm_mon + 10) % 12;
    const long days = 365L * y + y / 4 - y / 100 + y / 400 + (153 * m + 2) / 5 + tm.tm_mday -
                      719469L;
    const time_t t = (time_t)(days * 86400L + tm.tm_hour * 3600L + tm.tm_min * 60L + tm.tm_sec);
    CHECK(t >= t_start - 1 && t <= time(NULL) + 1, "created %s is not the time of the run",
          created);
    CHECK(vm_test_text_attr(file, "host", host, sizeof host) == 0, "host");
    gethostname(me, sizeof me - 1);
    CHECK(strcmp(host, me) == 0, "host '%s', this machine is '%s'", host, me);
    CHECK(vm_test_text_attr(file, "command_line", cmd, sizeof cmd) == 0 &&
              strcmp(cmd, command_line) == 0,
          "command_line '%s', expected '%s'", cmd, command_line);
}

#endif
