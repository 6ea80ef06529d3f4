/// clusterspace HIL native core: laying out one object and its arrays in a block of caller memory (libcanard's
/// rule: the caller supplies the memory, nothing is allocated). The object comes first, 16-byte aligned from the
/// block's start whatever the block's own alignment; each array after it is 16-byte aligned too. One function per
/// object walks the same layout twice: without a base to count the size, with one to place the pointers.
#ifndef HIL_LAYOUT_H
#define HIL_LAYOUT_H

#include <stddef.h>
#include <stdint.h>

#define HIL_LAYOUT_ALIGN 16u

typedef struct {
    uint8_t *base;   /* the block's first aligned byte; NULL while only counting */
    size_t used;     /* bytes from there */
} hil_layout_t;

static inline size_t hil_layout_slack(const void *base) {
    return (HIL_LAYOUT_ALIGN - (size_t)((uintptr_t)base % HIL_LAYOUT_ALIGN)) % HIL_LAYOUT_ALIGN;
}

static inline void hil_layout_begin(hil_layout_t *l, void *base) {
    l->base = base == NULL ? NULL : (uint8_t *)base + hil_layout_slack(base);
    l->used = 0u;
}

/// The next array of bytes bytes (NULL while counting).
static inline void *hil_layout_take(hil_layout_t *l, size_t bytes) {
    l->used = (l->used + HIL_LAYOUT_ALIGN - 1u) / HIL_LAYOUT_ALIGN * HIL_LAYOUT_ALIGN;
    void *p = l->base == NULL ? NULL : (void *)(l->base + l->used);
    l->used += bytes;
    return p;
}

/// The block size the layout needs, for the worst alignment of a block.
static inline size_t hil_layout_size(const hil_layout_t *l) {
    return l->used + HIL_LAYOUT_ALIGN - 1u;
}

/// The object at the start of a block laid out with hil_layout_begin.
static inline void *hil_layout_first(void *base) {
    return (uint8_t *)base + hil_layout_slack(base);
}

static inline const void *hil_layout_first_const(const void *base) {
    return (const uint8_t *)base + hil_layout_slack(base);
}

#endif
