/// clusterspace HIL native core: numpy's PCG64 generator and its uniform doubles, so that C models draw exactly the
/// numbers a numpy.random.Generator(PCG64) would (numpy's `Generator.random()`: the top 53 bits of each 64-bit
/// output times 2^-53). The state is numpy's (``bit_generator.state["state"]``: 128-bit state and increment),
/// handed in as four 64-bit words; every value drawn here is the next the numpy generator would give.
#ifndef HIL_RNG_H
#define HIL_RNG_H

#include "hil_native.h"

typedef struct {
    uint64_t state_hi;
    uint64_t state_lo;
    uint64_t inc_hi;
    uint64_t inc_lo;
} hil_pcg64_t;

/// Sets g to numpy's state words: state (high, low 64 bits), increment (high, low). Does nothing for NULL.
void hil_pcg64_set(hil_pcg64_t *g, const uint64_t words[4]);

/// The next 64-bit output (state advanced first, then numpy's XSL-RR output of the new state).
uint64_t hil_pcg64_next64(hil_pcg64_t *g);

/// The next uniform double in [0, 1), numpy's Generator.random().
double hil_pcg64_next_double(hil_pcg64_t *g);

/// For the reference tests: n doubles of the generator whose state words are words[0..4) into out; the state
/// after them into words. Returns CS_OK or CS_ERR_ARGUMENT for NULL.
HIL_API int hil_pcg64_doubles(uint64_t *words, double *out, size_t n);

#endif
