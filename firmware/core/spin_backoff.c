/// clusterspace: spin or sleep for the next lockstep message (see spin_backoff.h).
#include "spin_backoff.h"

int cs_spin_backoff_init(cs_spin_backoff_t *backoff) {
    if (backoff == NULL) {
        return CS_ERR_ARGUMENT;
    }
    backoff->pause_waits = 0u;
    backoff->next_pause = CS_SPIN_BACKOFF_MIN_WAITS;
    backoff->contended_in_a_row = 0u;
    return CS_OK;
}

bool cs_spin_backoff_may_spin(cs_spin_backoff_t *backoff) {
    if (backoff == NULL) {
        return false;
    }
    if (backoff->pause_waits > 0u) {
        backoff->pause_waits--;
        return false;
    }
    return true;
}

void cs_spin_backoff_report(cs_spin_backoff_t *backoff, bool contended) {
    if (backoff == NULL) {
        return;
    }
    if (!contended) {
        backoff->contended_in_a_row = 0u;
        backoff->next_pause = CS_SPIN_BACKOFF_MIN_WAITS;
        return;
    }
    backoff->contended_in_a_row++;
    if (backoff->contended_in_a_row < CS_SPIN_BACKOFF_IN_A_ROW) {
        return;
    }
    /* The first spin after a pause that finds contention again makes the next pause twice as long. */
    backoff->contended_in_a_row = CS_SPIN_BACKOFF_IN_A_ROW - 1u;
    backoff->pause_waits = backoff->next_pause;
    if (backoff->next_pause < CS_SPIN_BACKOFF_MAX_WAITS) {
        backoff->next_pause *= 2u;
    }
}
