/* Deterministic pseudo-random noise for the firmware tests (no libc rand, so runs match on host and QEMU). */
#ifndef CS_TEST_NOISE_H
#define CS_TEST_NOISE_H

#include <stdint.h>

typedef struct {
    uint32_t state;
} test_noise_t;

/* Uniform in [0, 1). */
static inline float test_noise_uniform(test_noise_t *n) {
    n->state = n->state * 1664525u + 1013904223u;
    return (float)(n->state >> 8) / 16777216.0f;
}

/* Approximately normal, zero mean, standard deviation sigma (sum of 4 uniforms, so bounded at +-3.46 sigma). */
static inline float test_noise_gauss(test_noise_t *n, float sigma) {
    float sum = test_noise_uniform(n) + test_noise_uniform(n) + test_noise_uniform(n) + test_noise_uniform(n);
    return (sum - 2.0f) * 1.7320508f * sigma;
}

#endif
