/* Command-line conventions shared by every command: getopt_long parsing with one-line
 * usage errors, checked numbers, --version, and the options that `run`, `sweep` and
 * `design` have in common, parsed in one place so that the three spell and check them the
 * same way. Linked by the bench programs too, so it depends on nothing else of the CLI. */
#include <errno.h>
#include <dlfcn.h>
#include <getopt.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
#include "veinmorph/version.h"
#include "vm_config.h"
#include "vm_git.h"

int vm_cli_usage(const char *cmd, const char *fmt, ...)
{
    fprintf(stderr, "veinmorph %s: ", cmd);
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    return VM_EXIT_USAGE;
}

/* Which BLAS CHOLMOD calls: the one the build linked (meson option blas) and, as loaded now,
 * OpenBLAS's own configuration string when its symbols are in the process (LD_LIBRARY_PATH
 * or the libblas.so.3 alternative can change it). Rounding, and so the last bits of every
 * shape, depends on it. */
static void print_blas(void)
{
    printf("BLAS linked: %s\n", VM_BLAS_LINKED);
    void *self = dlopen(NULL, RTLD_LAZY);
    const char *(*config)(void) = NULL;
    if (self) {
        void *sym = dlsym(self, "openblas_get_config");
        memcpy(&config, &sym, sizeof config); /* object to function pointer, POSIX style */
    }
    printf("BLAS: %s\n", config ? config() : "not OpenBLAS (reference or other libblas.so.3)");
    if (self)
        dlclose(self);
}

int vm_cli_version(void)
{
    if (strcmp(VM_GIT_COMMIT, "unknown") != 0)
        printf("veinmorph %s (git %s)\n", vm_version(), VM_GIT_COMMIT);
    else
        printf("veinmorph %s\n", vm_version());
    print_blas();
    return VM_EXIT_OK;
}

/* 42.0 s, 3 min 05 s, 2 h 07 min */
static void format_duration(char *buf, size_t size, double s)
{
    if (!(s >= 0))
        s = 0;
    if (s > 3.6e8) /* 100,000 h: an estimate that long says only "very long" */
        s = 3.6e8;
    if (s < 100)
        snprintf(buf, size, "%.1f s", s);
    else if (s < 3600)
        snprintf(buf, size, "%d min %02d s", (int)(s / 60), (int)fmod(s, 60));
    else
        snprintf(buf, size, "%d h %02d min", (int)(s / 3600), (int)fmod(s / 60, 60));
}

void vm_cli_eta(char *buf, size_t size, double elapsed, double done, double total,
                double limit)
{
    char e[32], l[32];
    format_duration(e, sizeof e, elapsed);
    if (!(done > 0) || done >= total) {
        snprintf(buf, size, "%s", e);
        return;
    }
    double left = elapsed / done * (total - done);
    const int capped = limit > 0 && left > limit - elapsed;
    if (capped)
        left = limit - elapsed;
    format_duration(l, sizeof l, left);
    snprintf(buf, size, "%s, %s%s left", e, capped ? "at most " : "~", l);
}

void vm_cli_getopt_begin(void)
{
    optind = 0; /* glibc: 0 restarts the scan from argv[1] with fresh internal state */
    opterr = 0; /* the messages are ours (vm_cli_next_option) */
}

int vm_cli_next_option(const char *cmd, int argc, char **argv, const char *shortopts,
                       const struct option *longopts)
{
    const int c = getopt_long(argc, argv, shortopts, longopts, NULL);
    if (c != '?' && c != ':')
        return c;
    /* optind has moved past the offending word: name it as it was typed. */
    const char *word = optind >= 1 && optind - 1 < argc ? argv[optind - 1] : "";
    if (strncmp(word, "--", 2) == 0) {
        const size_t len = strcspn(word, "=");
        if (c == ':')
            vm_cli_usage(cmd, "option %s needs a value (see --help)", word);
        else if (word[len] == '=' && optopt)
            vm_cli_usage(cmd, "option %.*s takes no value (got %s)", (int)len, word, word);
        else
            vm_cli_usage(cmd, "unknown option %.*s (see --help)", (int)len, word);
    } else if (c == ':') {
        vm_cli_usage(cmd, "option -%c needs a value (see --help)", optopt);
    } else {
        vm_cli_usage(cmd, "unknown option -%c (see --help)", optopt);
    }
    return VM_CLI_BAD_OPTION;
}

int vm_cli_int(const char *cmd, const char *opt, const char *text, long lo, long hi, int *out)
{
    char *end = NULL;
    errno = 0;
    const long v = strtol(text, &end, 10);
    if (end == text || *end != '\0' || errno == ERANGE || v < lo || v > hi) {
        if (end == text || *end != '\0')
            return vm_cli_usage(cmd, "%s %s: not an integer (allowed: integer %ld .. %ld)", opt,
                                text, lo, hi);
        return vm_cli_usage(cmd, "%s %s: out of range (allowed: integer %ld .. %ld)", opt, text,
                            lo, hi);
    }
    *out = (int)v;
    return VM_CLI_PARSED;
}

int vm_cli_output_name(const char *cmd, const char *opt, const char *name)
{
    if (strcmp(name, "-") == 0)
        return vm_cli_usage(cmd,
                            "%s -: writing to standard output is not supported; give a file "
                            "name (./- for a file named '-')",
                            opt);
    if (name[0] == '\0')
        return vm_cli_usage(cmd, "%s needs a non-empty file name", opt);
    return VM_CLI_PARSED;
}

int vm_cli_parse(const char *cmd, const char *what, unsigned allow, int argc, char **argv,
                 vm_cli_options *o)
{
    memset(o, 0, sizeof *o);
    o->threads = 1;
    o->sets = calloc((size_t)argc + 1, sizeof *o->sets);
    if (!o->sets) {
        fprintf(stderr, "veinmorph %s: out of memory for the arguments\n", cmd);
        return VM_EXIT_FAILED;
    }
    enum { OPT_SET = 256, OPT_RESUME };
    const struct option all[] = {
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {"quiet", no_argument, NULL, 'q'},
        {"output", required_argument, NULL, 'o'},
        {"set", required_argument, NULL, OPT_SET},
        {"threads", required_argument, NULL, 'j'},
        {"resume", no_argument, NULL, OPT_RESUME},
        {NULL, 0, NULL, 0},
    };
    /* Only the options this command takes: the others are unknown to getopt, as typed. */
    struct option longopts[sizeof all / sizeof all[0]];
    int n_long = 0;
    for (const struct option *p = all; p->name; p++)
        if ((p->val != 'j' || (allow & VM_CLI_THREADS)) &&
            (p->val != OPT_RESUME || (allow & VM_CLI_RESUME)))
            longopts[n_long++] = *p;
    longopts[n_long] = all[sizeof all / sizeof all[0] - 1];
    const char *shortopts = (allow & VM_CLI_THREADS) ? ":hVqo:j:" : ":hVqo:";

    vm_cli_getopt_begin();
    int c;
    while ((c = vm_cli_next_option(cmd, argc, argv, shortopts, longopts)) != -1) {
        switch (c) {
        case 'h':
            o->help = 1;
            return VM_CLI_PARSED;
        case 'V':
            o->version = 1;
            return VM_CLI_PARSED;
        case 'q':
            o->quiet = 1;
            break;
        case OPT_RESUME:
            o->resume = 1;
            break;
        case 'o': {
            const int rc = vm_cli_output_name(cmd, "-o", optarg);
            if (rc != VM_CLI_PARSED)
                return rc;
            o->output = optarg;
            break;
        }
        case 'j': {
            const int rc = vm_cli_int(cmd, "-j", optarg, 1, 1024, &o->threads);
            if (rc != VM_CLI_PARSED)
                return rc;
            break;
        }
        case OPT_SET:
            o->sets[o->n_sets++] = optarg;
            break;
        default: /* VM_CLI_BAD_OPTION: the message is out */
            return VM_EXIT_USAGE;
        }
    }
    /* getopt has moved the operands (and everything after "--") to the end. */
    for (int a = optind; a < argc; a++) {
        if (!o->input)
            o->input = argv[a];
        else
            return vm_cli_usage(cmd, "one %s at a time (got %s and %s)", what, o->input, argv[a]);
    }
    if (!o->input)
        return vm_cli_usage(cmd, "no %s given (see --help)", what);
    return VM_CLI_PARSED;
}

void vm_cli_options_free(vm_cli_options *o)
{
    free(o->sets);
    o->sets = NULL;
}
