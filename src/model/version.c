/* The library's version, as its headers were configured. */
#include "veinmorph/version.h"

const char *vm_version(void)
{
    return VM_VERSION_STRING;
}
