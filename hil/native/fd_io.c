/// clusterspace HIL native core: the clock and bounded writes the lockstep links and the engine share (see fd_io.h).
#include "fd_io.h"

#include <errno.h>
#include <poll.h>
#include <time.h>
#include <unistd.h>

#include "cs_common.h"

/* Bound of the write loop beside its deadline: every pass either makes progress or sleeps in poll(). */
#define MAX_WAIT_PASSES 100000

uint64_t hil_monotonic_us(void) {
    struct timespec ts;
    (void)clock_gettime(CLOCK_MONOTONIC, &ts); /* cannot fail for this clock */
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

uint64_t hil_monotonic_ms(void) {
    return hil_monotonic_us() / 1000u;
}

int hil_remaining_ms(uint64_t deadline_ms) {
    const uint64_t now = hil_monotonic_ms();
    return now >= deadline_ms ? 0 : (int)(deadline_ms - now);
}

int hil_write_all(int fd, const uint8_t *bytes, size_t length, uint64_t deadline_ms) {
    size_t done = 0u;
    for (int pass = 0; pass < MAX_WAIT_PASSES && done < length; pass++) {
        const ssize_t n = write(fd, bytes + done, length - done);
        if (n > 0) {
            done += (size_t)n;
            continue;
        }
        if (n < 0 && errno == EPIPE) {
            return CS_ERR_CLOSED;
        }
        if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
            return CS_ERR_IO;
        }
        const int wait_ms = hil_remaining_ms(deadline_ms);
        struct pollfd p = {fd, POLLOUT, 0};
        if (wait_ms == 0 || poll(&p, 1, wait_ms) == 0) {
            return CS_ERR_TIMEOUT;
        }
    }
    return done == length ? CS_OK : CS_ERR_TIMEOUT;
}

