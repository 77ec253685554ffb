/* The command line as one string, for the result files' provenance (see cli.h). */
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"

/* 1 when s needs quoting for a POSIX shell (empty, or a character outside a safe set). */
static int needs_quotes(const char *s)
{
    if (!*s)
        return 1;
    for (; *s; s++)
        if (!strchr("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_./=:,+-@%",
                     *s))
            return 1;
    return 0;
}

/* The line as main received it, before any command's getopt_long permuted its argv. */
static char *remembered;

static char *join(int argc, char **argv)
{
    /* Worst case: every character a quote, each written as '\'' (4 bytes), plus the pair of
     * quotes and a space per argument. */
    size_t size = strlen("veinmorph") + 1;
    for (int a = 0; a < argc; a++)
        size += 4 * strlen(argv[a]) + 3;
    char *out = malloc(size);
    if (!out)
        return NULL;
    char *p = out;
    p += sprintf(p, "veinmorph");
    for (int a = 0; a < argc; a++) {
        *p++ = ' ';
        if (!needs_quotes(argv[a])) {
            p += sprintf(p, "%s", argv[a]);
            continue;
        }
        *p++ = '\'';
        for (const char *c = argv[a]; *c; c++) {
            if (*c == '\'') {
                memcpy(p, "'\\''", 4);
                p += 4;
            } else {
                *p++ = *c;
            }
        }
        *p++ = '\'';
    }
    *p = '\0';
    return out;
}

void vm_cli_remember_command_line(int argc, char **argv)
{
    free(remembered);
    remembered = join(argc, argv);
}

char *vm_cli_command_line(void)
{
    return remembered ? strdup(remembered) : join(0, NULL);
}
