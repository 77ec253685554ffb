/* The options that `run`, `sweep` and `design` share, parsed in one place so that the three
 * commands spell and check them the same way. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"

static int is(const char *arg, const char *short_name, const char *long_name)
{
    return (short_name && strcmp(arg, short_name) == 0) || strcmp(arg, long_name) == 0;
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
    for (int a = 0; a < argc; a++) {
        const char *arg = argv[a];
        if (is(arg, "-h", "--help")) {
            o->help = 1;
            return VM_CLI_PARSED;
        } else if (is(arg, "-q", "--quiet")) {
            o->quiet = 1;
        } else if ((allow & VM_CLI_RESUME) && is(arg, NULL, "--resume")) {
            o->resume = 1;
        } else if (is(arg, "-o", "--output")) {
            if (++a == argc)
                return vm_cli_usage(cmd, "%s needs a file name", arg);
            o->output = argv[a];
        } else if ((allow & VM_CLI_THREADS) && is(arg, "-j", "--threads")) {
            char *end = NULL;
            const long n = ++a < argc ? strtol(argv[a], &end, 10) : 0;
            if (a == argc || *end != '\0' || n < 1 || n > 1024)
                return vm_cli_usage(cmd, "%s needs a whole number of threads, 1 .. 1024", arg);
            o->threads = (int)n;
        } else if (is(arg, NULL, "--set")) {
            if (++a == argc)
                return vm_cli_usage(cmd, "--set needs SECTION.KEY=VALUE");
            o->sets[o->n_sets++] = argv[a];
        } else if (strncmp(arg, "--set=", 6) == 0) {
            o->sets[o->n_sets++] = arg + 6;
        } else if (arg[0] == '-' && arg[1] != '\0') {
            return vm_cli_usage(cmd, "unknown option %s (see --help)", arg);
        } else if (!o->input) {
            o->input = arg;
        } else {
            return vm_cli_usage(cmd, "one %s at a time (got %s and %s)", what, o->input, arg);
        }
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
