/* clusterspace host port: main of build/host/robot, one robot's firmware as a host process.
 *
 * Without --hil it runs on the wall clock (100 Hz ticks, no sensors: sensor fault, motors at zero; link and
 * parameters work). With --hil it runs in lockstep (docs/lockstep.md): for each CS_HIL_SENSORS it reads its radio and
 * CAN until its received totals reach the message's, runs one tick, writes the tick's radio bytes and CAN frames,
 * then CS_HIL_ACTUATORS. Every wait is bounded (--timeout-s); it exits 0 when the HIL disconnects or on SIGTERM /
 * SIGINT, 1 on a lockstep timeout or I/O failure, 2 on bad options, each with one line on stderr. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "host_io.h"
#include "spin_backoff.h"

#define TICK_US 10000u
#define IO_CHUNK 512u
#define WRITE_TIMEOUT_MS 2000
#define EXIT_OK 0
#define EXIT_FAIL 1
#define EXIT_USAGE 2
#define MAX_SPIN_US 100000u

static volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig) {
    (void)sig;
    g_stop = 1;
}

typedef struct {
    host_ep_t radio;
    host_ep_t can;
    host_ep_t hil;
    uint32_t radio_rx_bytes;  /* received so far (the lockstep totals) */
    uint32_t can_rx_frames;
    uint32_t can_rx_bad;
    cs_hal_t io;              /* the link's radio_write / can_write */
    uint8_t hil_buf[IO_CHUNK];
    size_t hil_len;
    size_t hil_off;
    int timeout_ms;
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

static const char *const g_usage =
    "usage: robot --id N (--key-file FILE | --insecure-unsigned) [--radio EP] [--can EP] [--hil EP]\n"
    "             [--timeout-s S] [--sign-base-10us T] [--spin-us N] [--boot-nonce N] [--help]\n"
    "One clusterspace robot's firmware on the host.\n"
    "  --id N                robot id 1..4 (MAVLink system id, CAN node id, velocity element N-1)\n"
    "  --radio EP            tcp:HOST:PORT (connect), tcpin:HOST:PORT (listen), pty (prints the slave path),\n"
    "                        stdio, none (default)\n"
    "  --can EP              unix:PATH (the HIL's user-space CAN FD bus), socketcan:IFACE, none (default)\n"
    "  --hil EP              lockstep link: tcp:HOST:PORT, tcpin:HOST:PORT, unix:PATH; without it the robot\n"
    "                        runs on the wall clock with no sensors (sensor fault, motors at zero)\n"
    "  --key-file FILE       32-byte MAVLink signing key (mode 0600); required unless --insecure-unsigned\n"
    "  --insecure-unsigned   accept unsigned commands and send unsigned (testing only)\n"
    "  --timeout-s S         bound of every lockstep wait, seconds (default 10)\n"
    "  --sign-base-10us T    signing time at clock 0 until a session opens, 10 us units since 2015-01-01 UTC\n"
    "                        (default: 0 in lockstep, the host's clock otherwise); the HIL passes its own so that\n"
    "                        a restarted robot signs above its earlier packets; once the station opens a session\n"
    "                        the robot signs on the station's time base\n"
    "  --boot-nonce N        this boot's nonce, 1..4294967295, instead of a random one (getrandom): for\n"
    "                        reproducible tests only, a fixed nonce lets recordings of earlier boots replay\n"
    "  --spin-us N           lockstep: poll for the next step for up to N us (yielding the CPU) before sleeping;\n"
    "                        waking from sleep costs tens of us on a virtual machine (default 0, max 100000);\n"
    "                        it sleeps for the next 200 steps or more instead when yields show the CPU is\n"
    "                        contended (by other processes' time slices)\n"
    "Hosts must be loopback (127.0.0.1, ::1, localhost). Radio or CAN is required.\n";

static int usage_error(const char *message, const char *arg) {
    fprintf(stderr, "robot: %s%s%s (see --help)\n", message, arg != NULL ? " " : "", arg != NULL ? arg : "");
    return EXIT_USAGE;
}

static int parse_options(int argc, char **argv, options_t *o) {
    memset(o, 0, sizeof(*o));
    o->timeout_s = 10.0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            fputs(g_usage, stdout);
            return -1;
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
                return usage_error("--id must be 1..4, got", v);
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
                return usage_error("--spin-us must be a whole number 0..100000, got", v);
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
        (void)host_ep_accept(&h->radio, 0);
    }
    return host_write_bytes(&h->radio, bytes, length, WRITE_TIMEOUT_MS) < 0 ? CS_ERR_STATE : (int)length;
}

static int port_can_write(void *user, const cs_canfd_frame_t *frame) {
    host_t *h = user;
    return host_write_frame(&h->can, frame, WRITE_TIMEOUT_MS) == 1 ? 1 : CS_ERR_STATE;
}

/* Takes whatever the radio and CAN hold now (wall-clock mode). */
static void drain_inputs(host_t *h, cs_app_t *app, int wait_ms) {
    uint8_t buf[IO_CHUNK];
    if (h->radio.kind == HOST_EP_TCPIN) {
        (void)host_ep_accept(&h->radio, 0);
    }
    int n = host_read_bytes(&h->radio, buf, sizeof buf, wait_ms);
    for (int round = 0; n > 0 && round < 16; round++) {
        h->radio_rx_bytes += (uint32_t)n;
        (void)cs_app_radio_input(app, buf, (size_t)n);
        n = host_read_bytes(&h->radio, buf, sizeof buf, 0);
    }
    cs_canfd_frame_t frame;
    for (int round = 0; round < 64; round++) {
        int r = host_read_frame(&h->can, &frame, 0);
        if (r == -2) {
            h->can_rx_bad++;
            continue;
        }
        if (r != 1) {
            break;
        }
        h->can_rx_frames++;
        (void)cs_app_can_input(app, &frame);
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
        (void)cs_app_tick(app);
        uint64_t spent = host_monotonic_us() - began;
        cs_app_set_cpu_load(app, (uint32_t)(spent * 1000u / TICK_US));
        next_us += TICK_US;
        if (now > next_us + 10u * TICK_US) {
            next_us = now; /* stalled (suspended?): skip the missed ticks rather than racing through them */
        }
    }
    return EXIT_OK;
}

/* Reads radio and CAN until the received totals reach the step's (never beyond: later bytes belong to later
   steps). Returns true, or false on timeout or disconnect (message printed). */
static bool lockstep_inputs(host_t *h, cs_app_t *app, uint32_t radio_total, uint32_t can_total) {
    const uint64_t deadline = host_monotonic_us() + (uint64_t)h->timeout_ms * 1000u;
    uint8_t buf[IO_CHUNK];
    while ((int32_t)(radio_total - h->radio_rx_bytes) > 0) { /* bounded by the deadline */
        uint64_t now = host_monotonic_us();
        if (now >= deadline) {
            fprintf(stderr, "robot: lockstep timeout: radio has %u of %u bytes after %d ms\n",
                    (unsigned)h->radio_rx_bytes, (unsigned)radio_total, h->timeout_ms);
            return false;
        }
        if (h->radio.kind == HOST_EP_TCPIN && !host_ep_accept(&h->radio, (int)((deadline - now) / 1000u))) {
            continue;
        }
        size_t want = radio_total - h->radio_rx_bytes;
        int n = host_read_bytes(&h->radio, buf, want < sizeof buf ? want : sizeof buf,
                                (int)((deadline - now) / 1000u) + 1);
        if (n < 0) {
            fprintf(stderr, "robot: lockstep: radio closed with %u of %u bytes received\n",
                    (unsigned)h->radio_rx_bytes, (unsigned)radio_total);
            return false;
        }
        h->radio_rx_bytes += (uint32_t)n;
        (void)cs_app_radio_input(app, buf, (size_t)n);
    }
    while ((int32_t)(can_total - h->can_rx_frames) > 0) { /* bounded by the deadline */
        uint64_t now = host_monotonic_us();
        if (now >= deadline) {
            fprintf(stderr, "robot: lockstep timeout: CAN has %u of %u frames after %d ms\n",
                    (unsigned)h->can_rx_frames, (unsigned)can_total, h->timeout_ms);
            return false;
        }
        cs_canfd_frame_t frame;
        int r = host_read_frame(&h->can, &frame, (int)((deadline - now) / 1000u) + 1);
        if (r == -1) {
            fprintf(stderr, "robot: lockstep: CAN bus closed with %u of %u frames received\n",
                    (unsigned)h->can_rx_frames, (unsigned)can_total);
            return false;
        }
        if (r == 1 || r == -2) {
            h->can_rx_frames++; /* a malformed datagram still counts: the bus delivered it */
        }
        if (r == 1) {
            (void)cs_app_can_input(app, &frame);
        } else if (r == -2) {
            h->can_rx_bad++;
        }
    }
    return true;
}

/* Spins for the next step (--spin-us) unless the CPU was found contended (spin_backoff.h says why and how). */
static void wait_for_step(host_t *h) {
    if (h->spin_us > 0u && cs_spin_backoff_may_spin(&h->backoff)) {
        const int spin = host_spin_until_readable(&h->hil, h->spin_us);
        cs_spin_backoff_report(&h->backoff, spin == HOST_SPIN_CONTENDED);
    }
}

static int run_lockstep(host_t *h, cs_app_t *app) {
    while (!g_stop) {
        if (h->hil_off >= h->hil_len) {
            wait_for_step(h);
            int n = host_read_bytes(&h->hil, h->hil_buf, sizeof h->hil_buf, h->timeout_ms);
            if (n < 0) {
                fprintf(stderr, "robot: HIL disconnected after %u steps\n", (unsigned)app->counters.steps);
                return EXIT_OK;
            }
            if (n == 0) {
                if (g_stop) {
                    break;
                }
                fprintf(stderr, "robot: lockstep timeout: no HIL message for %d ms\n", h->timeout_ms);
                return EXIT_FAIL;
            }
            h->hil_len = (size_t)n;
            h->hil_off = 0;
        }
        size_t used = 0;
        int r = cs_app_hil_input(app, h->hil_buf + h->hil_off, h->hil_len - h->hil_off, &used);
        h->hil_off += used;
        if (r != 1) {
            continue;
        }
        uint32_t radio_total = 0;
        uint32_t can_total = 0;
        (void)cs_app_step_totals(app, &radio_total, &can_total);
        if (!lockstep_inputs(h, app, radio_total, can_total)) {
            return EXIT_FAIL;
        }
        (void)cs_app_tick(app);
        uint8_t out[CS_MAV_MAX_PACKET_LEN];
        int len = cs_app_hil_actuators(app, out, sizeof out);
        if (len <= 0 || host_write_bytes(&h->hil, out, (size_t)len, h->timeout_ms) != len) {
            fprintf(stderr, "robot: HIL disconnected while sending actuators after %u steps\n",
                    (unsigned)app->counters.steps);
            return EXIT_OK;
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
        (void)host_ep_parse(&h->hil, "none", 1u << HOST_EP_NONE, "--hil", &err);
    }
    if (h->radio.kind == HOST_EP_NONE && h->can.kind == HOST_EP_NONE) {
        (void)usage_error("--radio or --can is required: the robot needs a link to the station", NULL);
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
    int rc = parse_options(argc, argv, &o);
    if (rc != 0) {
        return rc < 0 ? EXIT_OK : rc;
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
    (void)cs_spin_backoff_init(&h->backoff);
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
