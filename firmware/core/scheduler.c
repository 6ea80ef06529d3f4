#include "scheduler.h"

#include <string.h>

#define CS_SCHEDULER_NAME_MAX 32u

int cs_scheduler_init(cs_scheduler_t *sched, uint32_t base_hz) {
    if (sched == NULL || base_hz == 0u) {
        return CS_ERR_ARGUMENT;
    }
    sched->base_hz = base_hz;
    sched->ticks = 0;
    sched->count = 0;
    return CS_OK;
}

static bool same_name(const char *a, const char *b) {
    return strncmp(a, b, CS_SCHEDULER_NAME_MAX) == 0;
}

int cs_scheduler_find(const cs_scheduler_t *sched, const char *name) {
    if (sched == NULL || name == NULL) {
        return CS_ERR_NOT_FOUND;
    }
    for (size_t i = 0; i < sched->count && i < CS_SCHEDULER_MAX_RATES; i++) {
        if (same_name(sched->rates[i].name, name)) {
            return (int)i;
        }
    }
    return CS_ERR_NOT_FOUND;
}

int cs_scheduler_add(cs_scheduler_t *sched, const char *name, uint32_t rate_hz) {
    if (sched == NULL || name == NULL || rate_hz == 0u || rate_hz > sched->base_hz ||
        sched->base_hz % rate_hz != 0u) {
        return CS_ERR_ARGUMENT;
    }
    if (cs_scheduler_find(sched, name) >= 0) {
        return CS_ERR_STATE;
    }
    if (sched->count >= CS_SCHEDULER_MAX_RATES) {
        return CS_ERR_CAPACITY;
    }
    cs_scheduler_rate_t *r = &sched->rates[sched->count];
    r->name = name;
    r->divider = sched->base_hz / rate_hz;
    r->countdown = 0;
    r->due = false;
    r->runs = 0;
    sched->count++;
    return (int)(sched->count - 1u);
}

int cs_scheduler_set_divider(cs_scheduler_t *sched, int id, uint32_t divider) {
    if (sched == NULL || id < 0 || (size_t)id >= sched->count || divider == 0u || divider > sched->base_hz) {
        return CS_ERR_ARGUMENT;
    }
    cs_scheduler_rate_t *r = &sched->rates[id];
    r->divider = divider;
    if (r->countdown >= divider) {
        r->countdown = divider - 1u;
    }
    return CS_OK;
}

int cs_scheduler_stagger(cs_scheduler_t *sched, int id, uint32_t slot) {
    if (sched == NULL || id < 0 || (size_t)id >= sched->count) {
        return CS_ERR_ARGUMENT;
    }
    cs_scheduler_rate_t *r = &sched->rates[id];
    r->countdown = (uint32_t)(((uint64_t)slot * CS_SCHEDULER_STAGGER_TICKS) % r->divider);
    return CS_OK;
}

void cs_scheduler_tick(cs_scheduler_t *sched) {
    if (sched == NULL) {
        return;
    }
    sched->ticks++;
    for (size_t i = 0; i < sched->count && i < CS_SCHEDULER_MAX_RATES; i++) {
        cs_scheduler_rate_t *r = &sched->rates[i];
        r->due = r->countdown == 0u;
        if (r->due) {
            r->countdown = r->divider - 1u;
            r->runs++;
        } else {
            r->countdown--;
        }
    }
}

static const cs_scheduler_rate_t *rate_of(const cs_scheduler_t *sched, int id) {
    if (sched == NULL || id < 0 || (size_t)id >= sched->count) {
        return NULL;
    }
    return &sched->rates[id];
}

bool cs_scheduler_due(const cs_scheduler_t *sched, int id) {
    const cs_scheduler_rate_t *r = rate_of(sched, id);
    return r != NULL && r->due;
}

float cs_scheduler_dt_s(const cs_scheduler_t *sched, int id) {
    const cs_scheduler_rate_t *r = rate_of(sched, id);
    return r == NULL ? 0.0f : (float)r->divider / (float)sched->base_hz;
}
