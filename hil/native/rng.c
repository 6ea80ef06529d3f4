/// clusterspace HIL native core: numpy's PCG64 (see rng.h).
#include "rng.h"

/* PCG_DEFAULT_MULTIPLIER_128 of the PCG family, which numpy uses. */
#define MULT_HI 2549297995355413924ull
#define MULT_LO 4865540595714422341ull

/* The high 64 bits of a * b, in 32-bit halves (C99 has no 128-bit type). */
static uint64_t mul_hi64(uint64_t a, uint64_t b) {
    const uint64_t a_lo = a & 0xFFFFFFFFu, a_hi = a >> 32;
    const uint64_t b_lo = b & 0xFFFFFFFFu, b_hi = b >> 32;
    const uint64_t lo_lo = a_lo * b_lo;
    const uint64_t hi_lo = a_hi * b_lo;
    const uint64_t lo_hi = a_lo * b_hi;
    const uint64_t hi_hi = a_hi * b_hi;
    const uint64_t cross = (lo_lo >> 32) + (hi_lo & 0xFFFFFFFFu) + lo_hi;
    return hi_hi + (hi_lo >> 32) + (cross >> 32);
}

void hil_pcg64_set(hil_pcg64_t *g, const uint64_t words[4]) {
    if (g == NULL || words == NULL) {
        return;
    }
    g->state_hi = words[0];
    g->state_lo = words[1];
    g->inc_hi = words[2];
    g->inc_lo = words[3];
}

uint64_t hil_pcg64_next64(hil_pcg64_t *g) {
    /* state = state * MULT + inc (mod 2^128) */
    const uint64_t lo = g->state_lo * MULT_LO;
    uint64_t hi = mul_hi64(g->state_lo, MULT_LO) + g->state_lo * MULT_HI + g->state_hi * MULT_LO;
    const uint64_t sum_lo = lo + g->inc_lo;
    hi += g->inc_hi + (sum_lo < lo ? 1u : 0u);
    g->state_lo = sum_lo;
    g->state_hi = hi;
    /* XSL-RR: rotate (high ^ low) right by the top 6 bits */
    const uint64_t x = hi ^ sum_lo;
    const unsigned rot = (unsigned)(hi >> 58);
    return (x >> rot) | (x << ((64u - rot) & 63u));
}

double hil_pcg64_next_double(hil_pcg64_t *g) {
    return (double)(hil_pcg64_next64(g) >> 11) * (1.0 / 9007199254740992.0);
}

int hil_pcg64_doubles(uint64_t *words, double *out, size_t n) {
    if (words == NULL || (out == NULL && n > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    hil_pcg64_t g;
    hil_pcg64_set(&g, words);
    for (size_t i = 0; i < n; i++) {
        out[i] = hil_pcg64_next_double(&g);
    }
    words[0] = g.state_hi;
    words[1] = g.state_lo;
    words[2] = g.inc_hi;
    words[3] = g.inc_lo;
    return CS_OK;
}
