/// clusterspace HIL native core: the monotonic clock and the bounded writes on non-blocking descriptors that the
/// lockstep links (lockstep.c) and the engine (engine.c) share. Internal: nothing here is exported.
#ifndef HIL_FD_IO_H
#define HIL_FD_IO_H

#include <stddef.h>
#include <stdint.h>

/// Monotonic time in microseconds and milliseconds.
uint64_t hil_monotonic_us(void);
uint64_t hil_monotonic_ms(void);

/// Milliseconds left until deadline_ms (0 when it has passed).
int hil_remaining_ms(uint64_t deadline_ms);

/// Writes all of bytes[0..length) to a non-blocking descriptor (or one whole datagram to a SOCK_SEQPACKET socket),
/// waiting in poll() for room until deadline_ms. Returns CS_OK, CS_ERR_CLOSED (the peer is gone), CS_ERR_TIMEOUT or
/// CS_ERR_IO.
int hil_write_all(int fd, const uint8_t *bytes, size_t length, uint64_t deadline_ms);

#endif
