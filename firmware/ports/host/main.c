/* clusterspace host port: main of build/host/robot, one robot's firmware as a host process.
 *
 * Without --hil it runs on the wall clock (100 Hz ticks, no sensors: sensor fault, motors at zero; link and
 * parameters work). With --hil it runs in lockstep (docs/lockstep.md): cs_app_step (app.h) takes each
 * CS_HIL_SENSORS, reads the radio and CAN until the received totals reach the message's, runs one tick, writes the
 * tick's radio bytes and CAN frames, then CS_HIL_ACTUATORS; this file lends it the sockets (cs_app_port_t). Every
 * wait is bounded (--timeout-s: the wait for a step, and the wait for one step's radio bytes and CAN frames); it
 * exits 0 when the HIL disconnects or on SIGTERM / SIGINT, 1 on a lockstep timeout or I/O failure, 2 on bad options,
 * each with one line on stderr. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "host_io.h"
#include "spin_backoff.h"

#define TICK_US CS_CONTROL_PERIOD_US     /* protocol/constants.toml */
#define MAX_SPIN_US CS_FIRMWARE_MAX_SPIN_US
#define IO_CHUNK 512u
#define WRITE_TIMEOUT_MS 2000
#define EXIT_OK 0
#define EXIT_FAIL 1
#define EXIT_USAGE 2

static volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig) {
    (void)sig;
    g_stop = 1;
}

typedef struct {
    host_ep_t radio;
    host_ep_t can;
    host_ep_t hil;
    uint32_t can_rx_bad;      /* wall-clock mode: datagrams of the wrong size */
    cs_hal_t io;              /* the link's radio_write / can_write */
    int timeout_ms;
    uint64_t inputs_deadline_us; /* lockstep: end of the wait for this step's radio and CAN; 0 before its first read */
    uint32_t spin_us;         /* lockstep: how long to poll for the next step before sleeping */
    cs_spin_backoff_t backoff; /* sleeps instead while the CPU is found contended */
} host_t;

typedef struct {
    unsigned id;
    const char *radio;
    const char *can;
    const char *hil;
    const char *key_file;
    bool insecure;
    double timeout_s;
    bool have_sign_base;
    uint64_t sign_base_10us;
    uint64_t spin_us;
    uint64_t boot_nonce; /* 0: draw one */
} options_t;

/* A printf format: the robot id bound and the --spin-us bound come from protocol/constants.toml. */
#define USAGE_FORMAT \
    "usage: robot --id N (--key-file FILE | --insecure-unsigned) [--radio EP] [--can EP] [--hil EP]\n" \
    "             [--timeout-s S] [--sign-base-10us T] [--spin-us N] [--boot-nonce N] [--help]\n" \
    "One clusterspace robot's firmware on the host.\n" \
    "  --id N                robot id 1..%u (MAVLink system id, CAN node id, its slot in the velocity\n" \
    "                        broadcast)\n" \
    "  --radio EP            tcp:HOST:PORT (connect), tcpin:HOST:PORT (listen), pty (prints the slave path),\n" \
    "                        stdio, none (default)\n" \
    "  --can EP              unix:PATH (the HIL's user-space CAN FD bus), socketcan:IFACE, none (default)\n" \
    "  --hil EP              lockstep link: tcp:HOST:PORT, tcpin:HOST:PORT, unix:PATH; without it the robot\n" \
    "                        runs on the wall clock with no sensors (sensor fault, motors at zero)\n" \
    "  --key-file FILE       32-byte MAVLink signing key (mode 0600); required unless --insecure-unsigned\n" \
    "  --insecure-unsigned   accept unsigned commands and send unsigned (testing only)\n" \
    "  --timeout-s S         bound of every lockstep wait, seconds (default 10)\n" \
    "  --sign-base-10us T    signing time at clock 0 until a session opens, 10 us units since 2015-01-01 UTC\n" \
    "                        (default: 0 in lockstep, the host's clock otherwise); the HIL passes its own so that\n" \
    "                        a restarted robot signs above its earlier packets; once the station opens a session\n" \
    "                        the robot signs on the station's time base\n" \
    "  --boot-nonce N        this boot's nonce, 1..4294967295, instead of a random one (getrandom): for\n" \
    "                        reproducible tests only, a fixed nonce lets recordings of earlier boots replay\n" \
    "  --spin-us N           lockstep: poll for the next step for up to N us (yielding the CPU) before sleeping;\n" \
    "                        waking from sleep costs tens of us on a virtual machine (default 0, max %u);\n" \
    "                        it sleeps for the next 200 steps or more instead when yields show the CPU is\n" \
    "                        contended (by other processes' time slices)\n" \
    "Hosts must be loopback (127.0.0.1, ::1, localhost). Radio or CAN is required.\n"

static int usage_error(const char *message, const char *arg) {
    fprintf(stderr, "robot: %s%s%s (see --help)\n", message, arg != NULL ? " " : "", arg != NULL ? arg : "");
    return EXIT_USAGE;
}

/* Returns 0 (run), or the exit status: EXIT_USAGE, or EXIT_OK with *help set after --help. */
static int parse_options(int argc, char **argv, options_t *o, bool *help) {
    memset(o, 0, sizeof(*o));
    *help = false;
    o->timeout_s = 10.0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            printf(USAGE_FORMAT, (unsigned)CS_LINK_MAX_ROBOT_ID, (unsigned)MAX_SPIN_US);
            *help = true;
            return EXIT_OK;
        }
        if (strcmp(a, "--insecure-unsigned") == 0) {
            o->insecure = true;
            continue;
        }
        static const char *const with_value[] = {"--id", "--radio", "--can", "--hil", "--key-file", "--timeout-s",
                                                    "--sign-base-10us", "--spin-us", "--boot-nonce"};
        bool known = false;
        for (size_t k = 0; k < sizeof with_value / sizeof with_value[0]; k++) {
            known = known || strcmp(a, with_value[k]) == 0;
        }
        if (!known) {
            return usage_error("unknown option", a);
        }
        if (i + 1 >= argc) {
            return usage_error("missing value after", a);
        }
        const char *v = argv[++i];
        if (strcmp(a, "--id") == 0) {
            char *end = NULL;
            long id = strtol(v, &end, 10);
            if (end == NULL || *end != '\0' || id < 1 || id > (long)CS_LINK_MAX_ROBOT_ID) {
                fprintf(stderr, "robot: --id must be 1..%u, got %s (see --help)\n", (unsigned)CS_LINK_MAX_ROBOT_ID, v);
                return EXIT_USAGE;
            }
            o->id = (unsigned)id;
        } else if (strcmp(a, "--timeout-s") == 0) {
            char *end = NULL;
            double s = strtod(v, &end);
            if (end == NULL || *end != '\0' || !(s > 0.0 && s <= 3600.0)) {
                return usage_error("--timeout-s must be a number of seconds in (0, 3600], got", v);
            }
            o->timeout_s = s;
        } else if (strcmp(a, "--sign-base-10us") == 0) {
            if (cs_parse_u64_dec(v, CS_MAV_TIMESTAMP_MAX, &o->sign_base_10us) != CS_OK) {
                return usage_error("--sign-base-10us must be a whole number 0..2^48-1, got", v);
            }
            o->have_sign_base = true;
        } else if (strcmp(a, "--spin-us") == 0) {
            if (cs_parse_u64_dec(v, MAX_SPIN_US, &o->spin_us) != CS_OK) {
                fprintf(stderr, "robot: --spin-us must be a whole number 0..%u, got %s (see --help)\n",
                        (unsigned)MAX_SPIN_US, v);
                return EXIT_USAGE;
            }
        } else if (strcmp(a, "--boot-nonce") == 0) {
            if (cs_parse_u64_dec(v, 0xFFFFFFFFu, &o->boot_nonce) != CS_OK || o->boot_nonce == 0u) {
                return usage_error("--boot-nonce must be a whole number 1..4294967295, got", v);
            }
        } else if (strcmp(a, "--radio") == 0) {
            o->radio = v;
        } else if (strcmp(a, "--can") == 0) {
            o->can = v;
        } else if (strcmp(a, "--hil") == 0) {
            o->hil = v;
        } else {
            o->key_file = v;
        }
    }
    if (o->id == 0u) {
        return usage_error("--id is required", NULL);
    }
    if (o->key_file == NULL && !o->insecure) {
        return usage_error("--key-file FILE is required (or --insecure-unsigned for tests)", NULL);
    }
    if (o->key_file != NULL && o->insecure) {
        return usage_error("--key-file and --insecure-unsigned exclude each other", NULL);
    }
    return 0;
}

static int port_radio_write(void *user, const uint8_t *bytes, size_t length) {
    host_t *h = user;
    if (h->radio.kind == HOST_EP_TCPIN) {
        (void)host_ep_accept(&h->radio, 0); /* no station yet: the write below fails and the link counts it */
    }
    const int written = host_write_bytes(&h->radio, bytes, length, WRITE_TIMEOUT_MS);
    return written < 0 ? written : (int)length;
}

static int port_can_write(void *user, const cs_canfd_frame_t *frame) {
    host_t *h = user;
    return host_write_frame(&h->can, frame, WRITE_TIMEOUT_MS);
}

/* Takes whatever the radio and CAN hold now (wall-clock mode). */
static void drain_inputs(host_t *h, cs_app_t *app, int wait_ms) {
    uint8_t buf[IO_CHUNK];
    if (h->radio.kind == HOST_EP_TCPIN) {
        (void)host_ep_accept(&h->radio, 0); /* a station may connect any time; none yet reads as no bytes */
    }
    int n = host_read_bytes(&h->radio, buf, sizeof buf, wait_ms);
    for (int round = 0; n > 0 && round < 16; round++) {
        (void)cs_app_radio_input(app, buf, (size_t)n); /* a count of messages; the link counts every drop */
        n = host_read_bytes(&h->radio, buf, sizeof buf, 0);
    }
    cs_canfd_frame_t frame;
    for (int round = 0; round < 64; round++) {
        int r = host_read_frame(&h->can, &frame, 0);
        if (r == CS_ERR_PROTOCOL) {
            h->can_rx_bad++;
            continue;
        }
        if (r != 1) {
            break;
        }
        (void)cs_app_can_input(app, &frame); /* a count of messages; the link counts every drop */
    }
}

static int run_wall_clock(host_t *h, cs_app_t *app) {
    const uint64_t start_us = host_monotonic_us();
    uint64_t next_us = start_us;
    while (!g_stop) {
        uint64_t now = host_monotonic_us();
        if (now < next_us) {
            int wait_ms = (int)((next_us - now) / 1000u);
            drain_inputs(h, app, wait_ms > 0 ? wait_ms : 0);
            continue;
        }
        uint64_t began = host_monotonic_us();
        cs_app_set_time(app, now - start_us);
        (void)cs_app_tick(app); /* fails only for NULL */
        uint64_t spent = host_monotonic_us() - began;
        cs_app_set_cpu_load(app, (uint32_t)(spent * 1000u / TICK_US));
        next_us += TICK_US;
        if (now > next_us + 10u * TICK_US) {
            next_us = now; /* stalled (suspended?): skip the missed ticks rather than racing through them */
        }
    }
    return EXIT_OK;
}

/* ---------- lockstep: the sockets lent to cs_app_step ---------- */

/* Spins for the next step (--spin-us) unless the CPU was found contended (spin_backoff.h says why and how). */
static void wait_for_step(host_t *h) {
    if (h->spin_us > 0u && cs_spin_backoff_may_spin(&h->backoff)) {
        const int spin = host_spin_until_readable(&h->hil, h->spin_us);
        cs_spin_backoff_report(&h->backoff, spin == HOST_SPIN_CONTENDED);
    }
}

static int port_hil_read(void *user, uint8_t *buffer, size_t capacity) {
    host_t *h = user;
    wait_for_step(h);
    const int n = host_read_bytes(&h->hil, buffer, capacity, h->timeout_ms);
    return n == 0 && !g_stop ? CS_ERR_TIMEOUT : n; /* 0 after a signal: the loop ends */
}

/* Milliseconds left of this step's wait for its radio bytes and CAN frames, which starts at its first read and
   lasts --timeout-s; 0 when it has run out. */
static int inputs_wait_ms(host_t *h) {
    const uint64_t now = host_monotonic_us();
    if (h->inputs_deadline_us == 0u) {
        h->inputs_deadline_us = now + (uint64_t)h->timeout_ms * 1000u;
    }
    return now >= h->inputs_deadline_us ? 0 : (int)((h->inputs_deadline_us - now) / 1000u) + 1;
}

static int port_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    host_t *h = user;
    const int wait_ms = inputs_wait_ms(h);
    if (wait_ms == 0) {
        return CS_ERR_TIMEOUT;
    }
    if (h->radio.kind == HOST_EP_TCPIN && !host_ep_accept(&h->radio, wait_ms - 1)) {
        return 0; /* no station connected yet: asked again until the deadline */
    }
    return host_read_bytes(&h->radio, buffer, capacity, wait_ms);
}

static int port_can_read(void *user, cs_canfd_frame_t *frame) {
    host_t *h = user;
    const int wait_ms = inputs_wait_ms(h);
    return wait_ms == 0 ? CS_ERR_TIMEOUT : host_read_frame(&h->can, frame, wait_ms);
}

static int port_hil_write(void *user, const uint8_t *bytes, size_t length) {
    host_t *h = user;
    h->inputs_deadline_us = 0u; /* the step is over: the next one's wait starts at its own first read */
    return host_write_bytes(&h->hil, bytes, length, h->timeout_ms);
}

/* The one line and the exit status of a failed step. */
static int lockstep_failure(const host_t *h, const cs_app_t *app, int code) {
    const cs_app_lockstep_t *ls = &app->lockstep;
    const bool timeout = code == CS_ERR_TIMEOUT;
    switch (ls->failed_io) {
    case CS_APP_IO_HIL_READ:
        if (timeout) {
            fprintf(stderr, "robot: lockstep timeout: no HIL message for %d ms\n", h->timeout_ms);
            return EXIT_FAIL;
        }
        fprintf(stderr, "robot: HIL disconnected after %u steps\n", (unsigned)app->counters.steps);
        return EXIT_OK;
    case CS_APP_IO_RADIO_READ:
        if (timeout) {
            fprintf(stderr, "robot: lockstep timeout: radio has %u of %u bytes after %d ms\n",
                    (unsigned)ls->radio_rx_bytes, (unsigned)ls->radio_rx_target, h->timeout_ms);
        } else {
            fprintf(stderr, "robot: lockstep: radio closed with %u of %u bytes received\n",
                    (unsigned)ls->radio_rx_bytes, (unsigned)ls->radio_rx_target);
        }
        return EXIT_FAIL;
    case CS_APP_IO_CAN_READ:
        if (timeout) {
            fprintf(stderr, "robot: lockstep timeout: CAN has %u of %u frames after %d ms\n",
                    (unsigned)ls->can_rx_frames, (unsigned)ls->can_rx_target, h->timeout_ms);
        } else {
            fprintf(stderr, "robot: lockstep: CAN bus closed with %u of %u frames received\n",
                    (unsigned)ls->can_rx_frames, (unsigned)ls->can_rx_target);
        }
        return EXIT_FAIL;
    case CS_APP_IO_HIL_WRITE:
        fprintf(stderr, "robot: HIL disconnected while sending actuators after %u steps\n",
                (unsigned)app->counters.steps);
        return EXIT_OK;
    default:
        fprintf(stderr, "robot: lockstep step failed with error %d\n", code);
        return EXIT_FAIL;
    }
}

static int run_lockstep(host_t *h, cs_app_t *app) {
    const cs_app_port_t port = {.user = h, .hil_read = port_hil_read, .hil_write = port_hil_write,
                                .radio_read = port_radio_read, .can_read = port_can_read,
                                .tick_begin = NULL, .tick_end = NULL};
    while (!g_stop) { /* one step a pass, for as long as the HIL runs: each wait in it is bounded */
        const int r = cs_app_step(app, &port);
        if (r < 0) {
            return lockstep_failure(h, app, r);
        }
    }
    return EXIT_OK;
}

static bool open_endpoints(host_t *h, const options_t *o, int *status) {
    host_err_t err;
    memset(&err, 0, sizeof err);
    const uint32_t radio_kinds = 1u << HOST_EP_NONE | 1u << HOST_EP_TCP | 1u << HOST_EP_TCPIN | 1u << HOST_EP_PTY |
                                 1u << HOST_EP_STDIO;
    const uint32_t can_kinds = 1u << HOST_EP_NONE | 1u << HOST_EP_UNIX | 1u << HOST_EP_SOCKETCAN;
    const uint32_t hil_kinds = 1u << HOST_EP_TCP | 1u << HOST_EP_TCPIN | 1u << HOST_EP_UNIX;
    *status = EXIT_USAGE;
    if (!host_ep_parse(&h->radio, o->radio != NULL ? o->radio : "none", radio_kinds, "--radio", &err) ||
        !host_ep_parse(&h->can, o->can != NULL ? o->can : "none", can_kinds, "--can", &err) ||
        (o->hil != NULL && !host_ep_parse(&h->hil, o->hil, hil_kinds, "--hil", &err))) {
        fprintf(stderr, "robot: %s\n", err.text);
        return false;
    }
    if (o->hil == NULL) {
        (void)host_ep_parse(&h->hil, "none", 1u << HOST_EP_NONE, "--hil", &err); /* "none" always parses */
    }
    if (h->radio.kind == HOST_EP_NONE && h->can.kind == HOST_EP_NONE) {
        (void)usage_error("--radio or --can is required: the robot needs a link to the station", NULL); /* *status */
        return false;
    }
    *status = EXIT_FAIL;
    char pty_path[128] = {0};
    if (!host_ep_open(&h->radio, false, h->timeout_ms, pty_path, sizeof pty_path, &err) ||
        !host_ep_open(&h->can, true, h->timeout_ms, NULL, 0u, &err) ||
        !host_ep_open(&h->hil, false, h->timeout_ms, NULL, 0u, &err)) {
        fprintf(stderr, "robot: %s\n", err.text);
        return false;
    }
    if (h->radio.kind == HOST_EP_PTY) {
        printf("%s\n", pty_path);
        fflush(stdout);
    }
    if (h->hil.kind == HOST_EP_TCPIN && !host_ep_accept(&h->hil, h->timeout_ms)) {
        fprintf(stderr, "robot: --hil %s: no HIL connected within %d ms\n", o->hil, h->timeout_ms);
        return false;
    }
    return true;
}

/* The host state lives in .bss (one robot per process); main passes it by pointer. */
static host_t g_host;
static cs_app_t g_app;

int main(int argc, char **argv) {
    options_t o;
    bool help = false;
    int rc = parse_options(argc, argv, &o, &help);
    if (rc != 0 || help) {
        return rc;
    }
    uint8_t key[32];
    host_err_t err = {{0}};
    if (o.key_file != NULL && !host_load_key(o.key_file, key, &err)) {
        fprintf(stderr, "robot: %s\n", err.text);
        return EXIT_USAGE;
    }
    host_t *h = &g_host;
    h->timeout_ms = (int)(o.timeout_s * 1000.0);
    h->spin_us = (uint32_t)o.spin_us;
    (void)cs_spin_backoff_init(&h->backoff); /* fails only for NULL */
    int status = EXIT_OK;
    signal(SIGPIPE, SIG_IGN);
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    if (!open_endpoints(h, &o, &status)) {
        host_ep_close(&h->radio);
        host_ep_close(&h->can);
        host_ep_close(&h->hil);
        return status;
    }
    h->io.user = h;
    h->io.radio_write = port_radio_write;
    h->io.can_write = port_can_write;
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.system_id = (uint8_t)o.id;
    cfg.link.key = o.key_file != NULL ? key : NULL;
    cfg.link.use_radio = h->radio.kind != HOST_EP_NONE;
    cfg.link.use_can = h->can.kind != HOST_EP_NONE;
    /* Lockstep signs with simulated time (deterministic); the wall-clock mode with real time. */
    cfg.link.timestamp_base_10us = h->hil.kind == HOST_EP_NONE ? host_unix_timestamp_10us() : 0u;
    if (o.have_sign_base) {
        cfg.link.timestamp_base_10us = o.sign_base_10us;
    }
    cfg.link.boot_nonce = (uint32_t)o.boot_nonce;
    if (cfg.link.boot_nonce == 0u && !host_boot_nonce(&cfg.link.boot_nonce, &err)) {
        fprintf(stderr, "robot: %s\n", err.text);
        status = EXIT_FAIL;
    } else if (cs_app_init(&g_app, &cfg, &h->io) != CS_OK) {
        fprintf(stderr, "robot: application setup failed\n");
        status = EXIT_FAIL;
    } else {
        fprintf(stderr, "robot %u: %s, radio %s, CAN %s, %s\n", o.id,
                h->hil.kind == HOST_EP_NONE ? "wall clock (no HIL)" : "HIL lockstep",
                o.radio != NULL ? o.radio : "none", o.can != NULL ? o.can : "none",
                o.key_file != NULL ? "signed" : "INSECURE unsigned");
        status = h->hil.kind == HOST_EP_NONE ? run_wall_clock(h, &g_app) : run_lockstep(h, &g_app);
    }
    memset(key, 0, sizeof key);
    host_ep_close(&h->radio);
    host_ep_close(&h->can);
    host_ep_close(&h->hil);
    return status;
}
