/* The library side of vm_init (veinmorph/status.h). */
#ifndef VM_MODEL_INIT_H
#define VM_MODEL_INIT_H

#include "veinmorph/status.h"

/* VM_OK once vm_init has run; otherwise VM_ERR_INVALID with a message naming `who` (the
 * public function that needs GSL's abort-on-error handler to be off). */
vm_status vm_require_init(const char *who, vm_error *err);

#endif
