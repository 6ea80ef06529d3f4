/// clusterspace HIL native core: the library's version and the sizes of the structs Python mirrors (see
/// hil_native.h).
#include "hil_native.h"

#include "canbus_model.h"
#include "engine.h"
#include "radio_model.h"
#include "robot_lib.h"
#include "sensors_model.h"

int hil_native_abi_version(void) {
    return HIL_NATIVE_ABI_VERSION;
}

int hil_native_struct_sizes(size_t *out, size_t count) {
    const size_t sizes[HIL_NATIVE_STRUCTS] = {sizeof(hil_radio_config_t), sizeof(hil_canbus_config_t),
                                              sizeof(hil_sensors_config_t), sizeof(hil_engine_config_t),
                                              sizeof(hil_engine_outputs_t), sizeof(cs_lib_options_t)};
    if (out == NULL || count < HIL_NATIVE_STRUCTS) {
        return CS_ERR_ARGUMENT;
    }
    for (size_t i = 0; i < HIL_NATIVE_STRUCTS; i++) {
        out[i] = sizes[i];
    }
    return (int)HIL_NATIVE_STRUCTS;
}
