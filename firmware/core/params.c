#include "params.h"

#include <string.h>

/* Constant data (not state): one row per cs_param_id_t, in the same order. */
static const cs_param_def_t k_defs[CS_PARAM_COUNT] = {
    [CS_PARAM_WHL_KP] = {"WHL_KP", 0.0f, 1.0f, 0.05f},
    [CS_PARAM_WHL_KI] = {"WHL_KI", 0.0f, 10.0f, 0.6f},
    [CS_PARAM_WHL_KD] = {"WHL_KD", 0.0f, 0.1f, 0.0f},
    [CS_PARAM_WHL_I_MAX] = {"WHL_I_MAX", 0.0f, 1.0f, 0.5f},
    [CS_PARAM_WHL_FILT_S] = {"WHL_FILT_S", 0.0f, 0.5f, 0.02f},
    [CS_PARAM_VT_HEAD_KP] = {"VT_HEAD_KP", 0.1f, 20.0f, 3.0f},
    [CS_PARAM_VT_V_MAX] = {"VT_V_MAX", 0.01f, 1.2f, 0.8f},
    [CS_PARAM_VT_W_MAX] = {"VT_W_MAX", 0.1f, 10.0f, 3.0f},
    [CS_PARAM_VT_HOLD_MPS] = {"VT_HOLD_MPS", 0.0f, 0.5f, 0.02f},
    [CS_PARAM_CMD_MAX_MPS] = {"CMD_MAX_MPS", 0.01f, 2.0f, 1.0f},
    [CS_PARAM_AV_K] = {"AV_K", 0.0f, 1.0f, 0.05f},
    [CS_PARAM_AV_GRAD_MAX] = {"AV_GRAD_MAX", 0.1f, 100.0f, 16.0f},
    [CS_PARAM_AV_R_DETECT] = {"AV_R_DETECT", 0.1f, 10.0f, 1.2f},
    [CS_PARAM_AV_R_AVOID] = {"AV_R_AVOID", 0.05f, 5.0f, 0.6f},
    [CS_PARAM_EST_SIG_V] = {"EST_SIG_V", 0.001f, 1.0f, 0.05f},
    [CS_PARAM_EST_SIG_W] = {"EST_SIG_W", 0.001f, 1.0f, 0.02f},
    [CS_PARAM_EST_SIG_UWB] = {"EST_SIG_UWB", 0.005f, 2.0f, 0.05f},
    [CS_PARAM_EST_SIG_CMP] = {"EST_SIG_CMP", 0.001f, 1.0f, 0.05f},
    [CS_PARAM_EST_GATE_UWB] = {"EST_GATE_UWB", 1.0f, 1000.0f, 13.8f},
    [CS_PARAM_EST_GATE_CMP] = {"EST_GATE_CMP", 1.0f, 1000.0f, 10.8f},
    [CS_PARAM_EST_FIX_TMO] = {"EST_FIX_TMO", 0.1f, 60.0f, 2.0f},
    /* The watchdog is a safety promise ("stopped within WD_TIMEOUT of the last command"): at most 1 s. */
    [CS_PARAM_WD_TIMEOUT] = {"WD_TIMEOUT", 0.05f, 1.0f, 0.5f},
    /* 10 Hz by default: three robots at 20 Hz overfill a 57600-baud radio (README, link budget). */
    [CS_PARAM_TELEM_HZ] = {"TELEM_HZ", 1.0f, 50.0f, 10.0f},
    /* Above the radio's queueing delay (tens of ms at 57600 baud), below the watchdog's longest. */
    [CS_PARAM_CMD_MAX_AGE] = {"CMD_MAX_AGE", 0.05f, 1.0f, 0.2f},
    /* Diagnostics every second by default; 5 s lets 8 robots share a 57600-baud radio (README, link budget). */
    [CS_PARAM_LSTAT_PERIOD] = {"LSTAT_PERIOD", 1.0f, 60.0f, 1.0f},
};

void cs_params_init(cs_params_t *params) {
    if (params == NULL) {
        return;
    }
    for (size_t i = 0; i < CS_PARAM_COUNT; i++) {
        params->values[i] = k_defs[i].default_value;
    }
}

const cs_param_def_t *cs_params_def(size_t index) {
    return index < CS_PARAM_COUNT ? &k_defs[index] : NULL;
}

int cs_params_find(const char *name) {
    if (name == NULL) {
        return CS_ERR_NOT_FOUND;
    }
    for (size_t i = 0; i < CS_PARAM_COUNT; i++) {
        /* strncmp stops at the first NUL of either string and reads at most 16 characters of name. */
        const char *def = k_defs[i].name;
        if (strncmp(def, name, CS_PARAM_NAME_MAX) == 0) {
            return (int)i;
        }
    }
    return CS_ERR_NOT_FOUND;
}

int cs_params_get(const cs_params_t *params, size_t index, float *value) {
    if (params == NULL || value == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (index >= CS_PARAM_COUNT) {
        return CS_ERR_NOT_FOUND;
    }
    *value = params->values[index];
    return CS_OK;
}

int cs_params_set(cs_params_t *params, size_t index, float value) {
    if (params == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (index >= CS_PARAM_COUNT) {
        return CS_ERR_NOT_FOUND;
    }
    if (!cs_is_finite_f(value) || value < k_defs[index].min || value > k_defs[index].max) {
        return CS_ERR_ARGUMENT;
    }
    float detect = index == CS_PARAM_AV_R_DETECT ? value : params->values[CS_PARAM_AV_R_DETECT];
    float avoid = index == CS_PARAM_AV_R_AVOID ? value : params->values[CS_PARAM_AV_R_AVOID];
    if (!(avoid < detect)) {
        return CS_ERR_REJECTED;
    }
    params->values[index] = value;
    return CS_OK;
}
