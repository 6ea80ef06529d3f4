/// clusterspace host port: endpoints and bounded I/O (see host_io.h).
#include "host_io.h"
#include "canfd_stream.h"
#include "spin_backoff.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#define MAVLINK_EPOCH_UNIX_S 1420070400ull

static void set_err(host_err_t *err, const char *fmt, const char *a, const char *b) {
    (void)snprintf(err->text, sizeof err->text, fmt, a, b); /* a longer message is cut, still one line */
}

static const char *kind_prefix(host_ep_kind_t kind) {
    switch (kind) {
    case HOST_EP_TCP: return "tcp:";
    case HOST_EP_TCPIN: return "tcpin:";
    case HOST_EP_UNIX: return "unix:";
    case HOST_EP_PTY: return "pty";
    case HOST_EP_STDIO: return "stdio";
    case HOST_EP_SOCKETCAN: return "socketcan:";
    default: return "none";
    }
}

static bool is_loopback(const char *host) {
    return strcmp(host, "127.0.0.1") == 0 || strcmp(host, "::1") == 0 || strcmp(host, "localhost") == 0;
}

/* HOST:PORT, HOST may be [::1]. */
static bool parse_host_port(host_ep_t *ep, const char *rest, const char *option, host_err_t *err) {
    const char *colon = strrchr(rest, ':');
    if (colon == NULL || colon == rest || colon[1] == '\0') {
        set_err(err, "%s %s: expected HOST:PORT", option, rest);
        return false;
    }
    size_t host_len = (size_t)(colon - rest);
    const char *host = rest;
    if (host_len >= 2u && rest[0] == '[' && rest[host_len - 1u] == ']') {
        host++;
        host_len -= 2u;
    }
    if (host_len >= sizeof ep->host) {
        set_err(err, "%s %s: host name too long", option, rest);
        return false;
    }
    memcpy(ep->host, host, host_len);
    ep->host[host_len] = '\0';
    char *end = NULL;
    long port = strtol(colon + 1, &end, 10);
    if (end == NULL || *end != '\0' || port < 1 || port > 65535) {
        set_err(err, "%s %s: port must be a number 1..65535", option, rest);
        return false;
    }
    if (!is_loopback(ep->host)) {
        set_err(err, "%s %s: only loopback hosts are allowed (127.0.0.1, ::1, localhost)", option, rest);
        return false;
    }
    ep->port = (uint16_t)port;
    return true;
}

bool host_ep_parse(host_ep_t *ep, const char *text, uint32_t allowed, const char *option, host_err_t *err) {
    memset(ep, 0, sizeof(*ep));
    ep->listen_fd = -1;
    ep->fd = -1;
    ep->out_fd = -1;
    ep->keep_fd = -1;
    static const host_ep_kind_t kinds[] = {HOST_EP_NONE, HOST_EP_TCP, HOST_EP_TCPIN, HOST_EP_UNIX,
                                           HOST_EP_PTY, HOST_EP_STDIO, HOST_EP_SOCKETCAN};
    for (size_t i = 0; i < sizeof kinds / sizeof kinds[0]; i++) {
        const char *prefix = kind_prefix(kinds[i]);
        size_t n = strlen(prefix);
        bool with_arg = prefix[n - 1u] == ':';
        if ((with_arg && strncmp(text, prefix, n) == 0) || (!with_arg && strcmp(text, prefix) == 0)) {
            if ((allowed & (1u << kinds[i])) == 0u) {
                set_err(err, "%s %s: this kind of endpoint is not supported for this option", option, text);
                return false;
            }
            ep->kind = kinds[i];
            const char *rest = text + n;
            if (kinds[i] == HOST_EP_TCP || kinds[i] == HOST_EP_TCPIN) {
                return parse_host_port(ep, rest, option, err);
            }
            if (with_arg) {
                if (*rest == '\0' || strlen(rest) >= sizeof ep->path ||
                    (kinds[i] == HOST_EP_UNIX && strlen(rest) >= sizeof(((struct sockaddr_un *)0)->sun_path))) {
                    set_err(err, "%s %s: missing or too long path or interface name", option, text);
                    return false;
                }
                strcpy(ep->path, rest);
            }
            return true;
        }
    }
    set_err(err, "%s %s: unknown endpoint (see --help)", option, text);
    return false;
}

static void set_nodelay(int fd) {
    int one = 1;
    (void)setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one); /* latency only: bytes are the same */
}

static struct addrinfo *resolve(const host_ep_t *ep, bool passive, host_err_t *err) {
    struct addrinfo hints;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = passive ? AI_PASSIVE : 0;
    char port[8];
    (void)snprintf(port, sizeof port, "%u", (unsigned)ep->port); /* at most 5 digits: fits */
    struct addrinfo *res = NULL;
    int rc = getaddrinfo(ep->host, port, &hints, &res);
    if (rc != 0) {
        set_err(err, "%s: %s", ep->host, gai_strerror(rc));
        return NULL;
    }
    return res;
}

/* Connects a new socket (domain, type) to addr, retrying while refused or absent until timeout_ms passed.
   Returns the descriptor, or -1 with the last errno in *last_errno. */
static int connect_retry(int domain, int type, const struct sockaddr *addr, socklen_t addr_len, int timeout_ms,
                         int *last_errno) {
    const uint64_t deadline = host_monotonic_us() + (uint64_t)timeout_ms * 1000u;
    for (;;) { /* bounded by the deadline */
        int fd = socket(domain, type, 0);
        if (fd >= 0 && connect(fd, addr, addr_len) == 0) {
            return fd;
        }
        *last_errno = errno;
        if (fd >= 0) {
            close(fd);
        }
        if (host_monotonic_us() >= deadline || (*last_errno != ECONNREFUSED && *last_errno != ENOENT)) {
            return -1;
        }
        struct timespec pause = {0, 20 * 1000 * 1000};
        (void)nanosleep(&pause, NULL); /* a signal cuts the pause short: the deadline still bounds the loop */
    }
}

static bool open_tcp(host_ep_t *ep, int timeout_ms, host_err_t *err) {
    struct addrinfo *res = resolve(ep, false, err);
    if (res == NULL) {
        return false;
    }
    int last_errno = 0;
    int fd = connect_retry(res->ai_family, res->ai_socktype, res->ai_addr, res->ai_addrlen, timeout_ms, &last_errno);
    freeaddrinfo(res);
    if (fd < 0) {
        char where[96];
        (void)snprintf(where, sizeof where, "tcp:%s:%u", ep->host, (unsigned)ep->port); /* host < 64: fits */
        set_err(err, "%s: cannot connect: %s", where, strerror(last_errno));
        return false;
    }
    set_nodelay(fd);
    ep->fd = fd;
    ep->out_fd = fd;
    return true;
}

static bool open_tcpin(host_ep_t *ep, host_err_t *err) {
    struct addrinfo *res = resolve(ep, true, err);
    if (res == NULL) {
        return false;
    }
    int fd = socket(res->ai_family, res->ai_socktype, res->ai_protocol);
    int one = 1;
    bool ok = fd >= 0 && setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) == 0 &&
              bind(fd, res->ai_addr, res->ai_addrlen) == 0 && listen(fd, 1) == 0;
    int saved = errno;
    freeaddrinfo(res);
    if (!ok) {
        if (fd >= 0) {
            close(fd);
        }
        char where[96];
        (void)snprintf(where, sizeof where, "tcpin:%s:%u", ep->host, (unsigned)ep->port); /* fits */
        set_err(err, "%s: cannot listen: %s", where, strerror(saved));
        return false;
    }
    ep->listen_fd = fd;
    return true;
}

static bool open_unix(host_ep_t *ep, bool can, int timeout_ms, host_err_t *err) {
    struct sockaddr_un addr;
    memset(&addr, 0, sizeof addr);
    addr.sun_family = AF_UNIX;
    strcpy(addr.sun_path, ep->path); /* length checked when parsed */
    int last_errno = 0;
    int fd = connect_retry(AF_UNIX, can ? SOCK_SEQPACKET : SOCK_STREAM, (const struct sockaddr *)&addr, sizeof addr,
                           timeout_ms, &last_errno);
    if (fd < 0) {
        set_err(err, "unix:%s: cannot connect: %s", ep->path, strerror(last_errno));
        return false;
    }
    ep->fd = fd;
    ep->out_fd = fd;
    return true;
}

static bool open_pty(host_ep_t *ep, char *pty_path, size_t pty_path_len, host_err_t *err) {
    int fd = posix_openpt(O_RDWR | O_NOCTTY);
    if (fd < 0 || grantpt(fd) != 0 || unlockpt(fd) != 0 || ptsname(fd) == NULL) {
        set_err(err, "pty: cannot create a pseudo-terminal: %s%s", strerror(errno), "");
        if (fd >= 0) {
            close(fd);
        }
        return false;
    }
    const char *slave = ptsname(fd);
    (void)snprintf(pty_path, pty_path_len, "%s", slave); /* the caller's buffer holds a pty path */
    /* Keep the slave open ourselves (raw mode), so the master never reports a hang-up while no one else has it. */
    int keep = open(slave, O_RDWR | O_NOCTTY);
    struct termios tio;
    if (keep >= 0 && tcgetattr(keep, &tio) == 0) {
        tio.c_iflag &= (tcflag_t) ~(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON);
        tio.c_oflag &= (tcflag_t)~OPOST;
        tio.c_lflag &= (tcflag_t) ~(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
        tio.c_cflag &= (tcflag_t) ~(CSIZE | PARENB);
        tio.c_cflag |= CS8;
        (void)tcsetattr(keep, TCSANOW, &tio); /* best effort: a cooked pty still carries the bytes */
    }
    ep->fd = fd;
    ep->out_fd = fd;
    ep->keep_fd = keep;
    return true;
}

static bool open_socketcan(host_ep_t *ep, host_err_t *err) {
    int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        set_err(err, "socketcan:%s: this kernel has no SocketCAN (socket(AF_CAN): %s); use unix:PATH of the HIL bus",
                ep->path, strerror(errno));
        return false;
    }
    int on = 1;
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    size_t name_len = strlen(ep->path);
    if (name_len >= sizeof ifr.ifr_name) {
        set_err(err, "socketcan:%s: %s", ep->path, "interface name too long");
        close(fd);
        return false;
    }
    memcpy(ifr.ifr_name, ep->path, name_len);
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    bool ok = setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) == 0 &&
              ioctl(fd, SIOCGIFINDEX, &ifr) == 0;
    if (ok) {
        addr.can_ifindex = ifr.ifr_ifindex;
        ok = bind(fd, (const struct sockaddr *)&addr, sizeof addr) == 0;
    }
    if (!ok) {
        set_err(err, "socketcan:%s: %s", ep->path, strerror(errno));
        close(fd);
        return false;
    }
    ep->fd = fd;
    ep->out_fd = fd;
    return true;
}

bool host_ep_open(host_ep_t *ep, bool can, int timeout_ms, char *pty_path, size_t pty_path_len, host_err_t *err) {
    switch (ep->kind) {
    case HOST_EP_TCP: return open_tcp(ep, timeout_ms, err);
    case HOST_EP_TCPIN: return open_tcpin(ep, err);
    case HOST_EP_UNIX: return open_unix(ep, can, timeout_ms, err);
    case HOST_EP_PTY: return open_pty(ep, pty_path, pty_path_len, err);
    case HOST_EP_STDIO:
        ep->fd = STDIN_FILENO;
        ep->out_fd = STDOUT_FILENO;
        return true;
    case HOST_EP_SOCKETCAN: return open_socketcan(ep, err);
    default: return true;
    }
}

bool host_ep_accept(host_ep_t *ep, int timeout_ms) {
    if (ep->fd >= 0) {
        return true;
    }
    if (ep->kind != HOST_EP_TCPIN || ep->listen_fd < 0) {
        return false;
    }
    struct pollfd p = {ep->listen_fd, POLLIN, 0};
    if (poll(&p, 1, timeout_ms) <= 0) {
        return false;
    }
    int fd = accept(ep->listen_fd, NULL, NULL);
    if (fd < 0) {
        return false;
    }
    set_nodelay(fd);
    ep->fd = fd;
    ep->out_fd = fd;
    return true;
}

void host_ep_drop(host_ep_t *ep) {
    if (ep->fd >= 0 && ep->kind != HOST_EP_STDIO) {
        close(ep->fd);
    }
    ep->fd = -1;
    ep->out_fd = -1;
}

void host_ep_close(host_ep_t *ep) {
    host_ep_drop(ep);
    if (ep->listen_fd >= 0) {
        close(ep->listen_fd);
        ep->listen_fd = -1;
    }
    if (ep->keep_fd >= 0) {
        close(ep->keep_fd);
        ep->keep_fd = -1;
    }
}

static int wait_fd(int fd, short events, int timeout_ms) {
    struct pollfd p = {fd, events, 0};
    int rc = poll(&p, 1, timeout_ms < 0 ? 0 : timeout_ms);
    if (rc < 0 && errno == EINTR) {
        return 0;
    }
    return rc;
}

int host_spin_until_readable(const host_ep_t *ep, uint32_t spin_us) {
    if (ep->fd < 0) {
        return HOST_SPIN_EXPIRED;
    }
    const uint64_t until_us = host_monotonic_us() + spin_us;
    for (uint32_t pass = 0u; pass <= spin_us; pass++) { /* a pass takes at least a microsecond (two system calls) */
        struct pollfd p = {ep->fd, POLLIN, 0};
        if (poll(&p, 1, 0) > 0) {
            return HOST_SPIN_READABLE;
        }
        const uint64_t before_us = host_monotonic_us();
        if (before_us >= until_us) {
            break;
        }
        (void)sched_yield(); /* always succeeds on Linux */
        if (host_monotonic_us() - before_us > CS_SPIN_CONTENDED_YIELD_US) {
            return HOST_SPIN_CONTENDED;
        }
    }
    return HOST_SPIN_EXPIRED;
}

/* The code of a read or write that moved nothing (n <= 0, not EINTR or EAGAIN): the end, or an error. */
static int end_or_error(ssize_t n) {
    return n == 0 || errno == EPIPE || errno == ECONNRESET ? CS_ERR_CLOSED : CS_ERR_IO;
}

int host_read_bytes(host_ep_t *ep, uint8_t *buffer, size_t capacity, int timeout_ms) {
    if (ep->fd < 0 || capacity == 0u) {
        return ep->fd < 0 ? CS_ERR_CLOSED : 0;
    }
    int ready = wait_fd(ep->fd, POLLIN, timeout_ms);
    if (ready <= 0) {
        return ready < 0 ? CS_ERR_IO : 0;
    }
    ssize_t n = read(ep->fd, buffer, capacity);
    if (n > 0) {
        return (int)n;
    }
    if (n < 0 && (errno == EINTR || errno == EAGAIN)) {
        return 0;
    }
    const int code = end_or_error(n);
    host_ep_drop(ep);
    return code;
}

int host_write_bytes(host_ep_t *ep, const uint8_t *bytes, size_t length, int timeout_ms) {
    if (ep->out_fd < 0) {
        return CS_ERR_CLOSED;
    }
    uint64_t deadline = host_monotonic_us() + (uint64_t)timeout_ms * 1000u;
    size_t done = 0;
    while (done < length) { /* bounded by the deadline */
        uint64_t now = host_monotonic_us();
        if (now >= deadline) {
            return CS_ERR_TIMEOUT;
        }
        if (wait_fd(ep->out_fd, POLLOUT, (int)((deadline - now) / 1000u) + 1) <= 0) {
            continue;
        }
        ssize_t n = write(ep->out_fd, bytes + done, length - done);
        if (n < 0 && (errno == EINTR || errno == EAGAIN)) {
            continue;
        }
        if (n <= 0) {
            const int code = end_or_error(n);
            host_ep_drop(ep);
            return code;
        }
        done += (size_t)n;
    }
    return (int)length;
}

int host_read_frame(host_ep_t *ep, cs_canfd_frame_t *frame, int timeout_ms) {
    if (ep->fd < 0) {
        return CS_ERR_CLOSED;
    }
    int ready = wait_fd(ep->fd, POLLIN, timeout_ms);
    if (ready <= 0) {
        return ready < 0 ? CS_ERR_IO : 0;
    }
    uint8_t raw[CS_CANFD_LINUX_BYTES + 1u];
    ssize_t n = recv(ep->fd, raw, sizeof raw, 0);
    if (n < 0 && (errno == EINTR || errno == EAGAIN)) {
        return 0;
    }
    if (n <= 0) { /* SOCK_SEQPACKET: a zero-length read is the peer closing */
        const int code = end_or_error(n);
        host_ep_drop(ep);
        return code;
    }
    return cs_canfd_frame_from_linux(raw, (size_t)n, frame); /* 1, or CS_ERR_PROTOCOL for a wrong size */
}

int host_write_frame(host_ep_t *ep, const cs_canfd_frame_t *frame, int timeout_ms) {
    if (ep->out_fd < 0) {
        return CS_ERR_CLOSED;
    }
    uint8_t raw[CS_CANFD_LINUX_BYTES];
    cs_canfd_frame_to_linux(frame, raw);
    const int ready = wait_fd(ep->out_fd, POLLOUT, timeout_ms);
    if (ready <= 0) {
        return ready < 0 ? CS_ERR_IO : CS_ERR_TIMEOUT;
    }
    ssize_t n = send(ep->out_fd, raw, sizeof raw, MSG_NOSIGNAL);
    if (n != (ssize_t)sizeof raw) {
        return n < 0 ? end_or_error(n) : CS_ERR_IO; /* a datagram goes whole or not at all */
    }
    return 1;
}

bool host_load_key(const char *path, uint8_t key[32], host_err_t *err) {
    int fd = open(path, O_RDONLY | O_NOCTTY);
    if (fd < 0) {
        set_err(err, "--key-file %s: %s (create one with: python -m station.link.keygen PATH)", path,
                strerror(errno));
        return false;
    }
    struct stat st;
    bool ok = false;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        set_err(err, "--key-file %s: %s", path, "not a regular file");
    } else if ((st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
        set_err(err, "--key-file %s: group or others can access the key; run chmod 600 %s", path, path);
    } else if (st.st_size != 32) {
        set_err(err, "--key-file %s: %s", path, "a signing key file holds exactly 32 bytes");
    } else {
        ssize_t n = read(fd, key, 32u);
        ok = n == 32;
        if (!ok) {
            set_err(err, "--key-file %s: %s", path, "short read");
        }
    }
    close(fd);
    return ok;
}

uint64_t host_monotonic_us(void) {
    struct timespec ts;
    (void)clock_gettime(CLOCK_MONOTONIC, &ts); /* cannot fail for this clock */
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

uint64_t host_unix_timestamp_10us(void) {
    struct timespec ts;
    (void)clock_gettime(CLOCK_REALTIME, &ts); /* cannot fail for this clock */
    uint64_t s = (uint64_t)ts.tv_sec;
    s = s > MAVLINK_EPOCH_UNIX_S ? s - MAVLINK_EPOCH_UNIX_S : 0u;
    return s * 100000u + (uint64_t)ts.tv_nsec / 10000u;
}

bool host_boot_nonce(uint32_t *nonce, host_err_t *err) {
    for (int attempt = 0; attempt < 8; attempt++) { /* EINTR, or (vanishingly rare) a draw of 0 */
        uint32_t value = 0u;
        const ssize_t n = getrandom(&value, sizeof value, 0);
        if (n == (ssize_t)sizeof value && value != 0u) {
            *nonce = value;
            return true;
        }
        if (n < 0 && errno != EINTR) {
            set_err(err, "boot nonce: %s: %s", "getrandom failed", strerror(errno));
            return false;
        }
    }
    set_err(err, "boot nonce: %s%s", "getrandom gave no usable value in 8 tries", "");
    return false;
}
