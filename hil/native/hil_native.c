/// clusterspace HIL native core: the library's version (see hil_native.h).
#include "hil_native.h"

int hil_native_abi_version(void) {
    return HIL_NATIVE_ABI_VERSION;
}
