/* veinmorph: the command-line face. Turns arguments into calls and status codes into one
 * clear line on stderr. */
#include <stdio.h>
#include <string.h>

#include "vm_config.h"

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "--version") == 0) {
        printf("veinmorph %s\n", VM_VERSION_STRING);
        return 0;
    }
    fprintf(stderr, "veinmorph: no command given (try 'veinmorph --help')\n");
    return 2;
}
