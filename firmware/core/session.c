/// clusterspace firmware: the robot's session with the station (see session.h).
#include "session.h"

#include <string.h>

int cs_session_init(cs_session_t *s, uint32_t boot_nonce) {
    if (s == NULL || boot_nonce == 0u) {
        return CS_ERR_ARGUMENT;
    }
    memset(s, 0, sizeof(*s));
    s->boot_nonce = boot_nonce;
    return CS_OK;
}

int cs_session_open(cs_session_t *s, uint32_t quoted_nonce, uint64_t station_time_us, uint64_t local_us) {
    if (s == NULL || station_time_us > CS_SESSION_TIME_MAX_US || local_us > CS_SESSION_TIME_MAX_US) {
        return CS_ERR_ARGUMENT;
    }
    if (quoted_nonce != s->boot_nonce) {
        return CS_ERR_REJECTED;
    }
    s->open = true;
    s->opened_station_us = station_time_us;
    s->opened_local_us = local_us;
    s->offset_us = (int64_t)station_time_us - (int64_t)local_us;
    s->offset_local_us = local_us;
    s->openings++;
    return CS_OK;
}

uint64_t cs_session_station_now_us(const cs_session_t *s, uint64_t local_us) {
    if (s == NULL || !s->open || local_us > CS_SESSION_TIME_MAX_US) {
        return 0u;
    }
    const int64_t now = (int64_t)local_us + s->offset_us; /* both terms below 2^62: no overflow */
    return now > 0 ? (uint64_t)now : 0u;
}

int cs_session_take_command(cs_session_t *s, uint64_t station_time_us, uint64_t local_us, uint64_t max_age_us) {
    if (s == NULL || station_time_us > CS_SESSION_TIME_MAX_US || local_us > CS_SESSION_TIME_MAX_US ||
        max_age_us > CS_SESSION_TIME_MAX_US) {
        return CS_ERR_ARGUMENT;
    }
    if (!s->open) {
        return CS_ERR_STATE;
    }
    const int64_t station_now = (int64_t)local_us + s->offset_us;
    if (station_now - (int64_t)station_time_us > (int64_t)max_age_us) {
        return CS_ERR_REJECTED;
    }
    /* Local time never goes backwards in the ports; a smaller value only means no elapsed time. */
    const uint64_t elapsed = local_us > s->offset_local_us ? local_us - s->offset_local_us : 0u;
    const int64_t drift = (int64_t)(elapsed / (1000000u / CS_SESSION_DRIFT_PPM));
    const int64_t lowest = s->offset_us - drift;
    const int64_t shown = (int64_t)station_time_us - (int64_t)local_us;
    s->offset_us = shown > lowest ? shown : lowest;
    s->offset_local_us = local_us;
    return CS_OK;
}
