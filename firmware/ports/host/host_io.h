/// clusterspace host port: endpoints (loopback TCP, Unix sockets, a pty, stdio, SocketCAN), bounded byte and CAN
/// frame I/O on file descriptors, and the signing key file. The only host code that touches the OS besides main.c.
///
/// Every wait is bounded: functions that wait take a timeout in milliseconds. Set-up errors are reported as one line
/// into the caller's buffer (host_err_t), never printed here; the I/O functions return the firmware's CS_ERR_* codes
/// (cs_common.h).
#ifndef HOST_IO_H
#define HOST_IO_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "cs_common.h"
#include "hal.h"

#define HOST_ERR_LEN 512u
#define HOST_ENDPOINT_TEXT 200u

typedef struct {
    char text[HOST_ERR_LEN];
} host_err_t;

typedef enum {
    HOST_EP_NONE = 0,
    HOST_EP_TCP,        ///< tcp:HOST:PORT, connect.
    HOST_EP_TCPIN,      ///< tcpin:HOST:PORT, listen and accept one client at a time.
    HOST_EP_UNIX,       ///< unix:PATH, connect (SOCK_STREAM for byte links, SOCK_SEQPACKET for CAN).
    HOST_EP_PTY,        ///< pty: a pseudo-terminal whose slave path is printed.
    HOST_EP_STDIO,      ///< stdin / stdout.
    HOST_EP_SOCKETCAN,  ///< socketcan:IFACE, a raw CAN FD socket.
} host_ep_kind_t;

typedef struct {
    host_ep_kind_t kind;
    char host[64];
    uint16_t port;
    char path[HOST_ENDPOINT_TEXT];
    int listen_fd;   ///< HOST_EP_TCPIN: the listening socket, else -1.
    int fd;          ///< Connected descriptor for reading, -1 when none.
    int out_fd;      ///< Descriptor for writing (differs from fd only for stdio).
    int keep_fd;     ///< HOST_EP_PTY: our own open slave, so reads never see a hang-up; else -1.
} host_ep_t;

/// Parses text into ep (nothing opened). allowed is a mask of (1u << kind) values the option accepts; option names
/// the option in the message. TCP hosts must be loopback (127.0.0.1, ::1, localhost).
/// Returns true, or false with a one-line message in err.
bool host_ep_parse(host_ep_t *ep, const char *text, uint32_t allowed, const char *option, host_err_t *err);

/// Opens ep: connects (retrying for up to timeout_ms while refused), listens, creates the pty (writes its slave
/// path into pty_path) or takes stdio. can selects SOCK_SEQPACKET for unix:. Returns true, or false with err.
bool host_ep_open(host_ep_t *ep, bool can, int timeout_ms, char *pty_path, size_t pty_path_len, host_err_t *err);

/// HOST_EP_TCPIN: accepts a waiting client when none is connected, waiting at most timeout_ms. True when connected.
bool host_ep_accept(host_ep_t *ep, int timeout_ms);

/// Drops the connected client (tcpin goes back to listening). Closes nothing else.
void host_ep_drop(host_ep_t *ep);

/// Closes every descriptor of ep.
void host_ep_close(host_ep_t *ep);

/// Reads up to capacity bytes, waiting at most timeout_ms for the first. Returns the count (> 0), 0 on timeout,
/// CS_ERR_CLOSED at the end of the stream or when not connected, CS_ERR_IO on an error (both drop the connection).
int host_read_bytes(host_ep_t *ep, uint8_t *buffer, size_t capacity, int timeout_ms);

/// host_spin_until_readable results.
#define HOST_SPIN_READABLE 1
#define HOST_SPIN_EXPIRED 0
#define HOST_SPIN_CONTENDED 2

/// Polls ep for input without sleeping, yielding the CPU between polls, for at most spin_us. Returns
/// HOST_SPIN_READABLE as soon as input is waiting (or the stream ended), HOST_SPIN_EXPIRED when spin_us passed
/// without any, HOST_SPIN_CONTENDED when one yield took longer than CS_SPIN_CONTENDED_YIELD_US: then spinning only
/// delays this process behind the others (spin_backoff.h says when to spin again).
int host_spin_until_readable(const host_ep_t *ep, uint32_t spin_us);

/// Writes all bytes, waiting at most timeout_ms in total. Returns length, or (nothing more can be sent)
/// CS_ERR_CLOSED when not connected or the peer closed, CS_ERR_TIMEOUT, CS_ERR_IO on an error.
int host_write_bytes(host_ep_t *ep, const uint8_t *bytes, size_t length, int timeout_ms);

/// Reads one CAN frame (72-byte canfd_frame or 16-byte can_frame, converted), waiting at most timeout_ms.
/// Returns 1, 0 on timeout, CS_ERR_CLOSED at the end or when not connected, CS_ERR_IO on an error, CS_ERR_PROTOCOL
/// for a datagram of another size (dropped; the connection stays).
int host_read_frame(host_ep_t *ep, cs_canfd_frame_t *frame, int timeout_ms);

/// Writes one 72-byte canfd_frame, waiting at most timeout_ms. Returns 1, or CS_ERR_CLOSED when not connected,
/// CS_ERR_TIMEOUT, CS_ERR_IO.
int host_write_frame(host_ep_t *ep, const cs_canfd_frame_t *frame, int timeout_ms);

/// Reads a 32-byte signing key from path: a regular file of exactly 32 bytes, not accessible by group or others.
/// Returns true, or false with err naming the file and the reason.
bool host_load_key(const char *path, uint8_t key[32], host_err_t *err);

/// Monotonic wall-clock time in microseconds.
uint64_t host_monotonic_us(void);

/// Signing time now: 10 us units since the MAVLink epoch (2015-01-01 UTC).
uint64_t host_unix_timestamp_10us(void);

/// Draws this boot's random nonce from the kernel (getrandom(2), blocking only until the kernel's pool is
/// initialised, at most a few tries), never 0. Returns true, or false with err saying why.
bool host_boot_nonce(uint32_t *nonce, host_err_t *err);

#endif
