/* clusterspace mps2 port: main of build/arm/robot.elf, the robot application on the emulated Cortex-M4.
 *
 * UART0 carries the radio (signed MAVLink), UART1 the HIL lockstep link. Options come from the semihosting
 * command line (QEMU -append): --id N (1..32), and --key-file PATH (read through semihosting, 32 bytes) or
 * --insecure-unsigned, optionally --sign-base-10us T (signing time at guest time 0, as the host port's option),
 * optionally --boot-nonce N (a fixed boot nonce for reproducible tests, as the host port's; else boot_nonce()),
 * optionally --hil-fifos IN OUT: the HIL lockstep link over two host FIFOs through semihosting instead of UART1
 * (IN: HIL -> robot, CS_HIL_SENSORS; OUT: robot -> HIL, CS_HIL_ACTUATORS), one SYS_READ or SYS_WRITE per message
 * instead of an interrupt per byte, and optionally --radio-fifos IN OUT: the radio's byte stream the same way
 * instead of UART0 (IN: the bytes the HIL's radio model delivers to this robot; OUT: the bytes it sends), read in
 * lockstep with blocking SYS_READs of exactly the step's missing count and written with one SYS_WRITE per packet
 * (the board's cs_hal_t radio_write is replaced; UART0 then carries nothing).
 * Both OUTs are opened first ("r+b": never blocks, never creates), then the HIL's IN, then the radio's IN ("rb":
 * blocks until the HIL opens its write end, which the HIL does once that IN has a reader, so then every earlier
 * FIFO is open too). A SYS_READ of a FIFO blocks the whole emulator (QEMU holds its big lock meanwhile), so with the
 * radio on UART0 its transmit queue is emptied before each blocking read of the HIL's IN: the HIL waits for those
 * bytes before it sends the next step (QEMU's CMSDK UART hands each byte to its chardev at once; only a full host
 * socket could hold the last one back, and the HIL's step timeout would tell). With the radio on its FIFOs there is
 * no queue: SYS_WRITE is synchronous, so a step's radio bytes are in the OUT FIFO before its CS_HIL_ACTUATORS (which
 * tells the HIL how many to read), and the HIL writes a step's radio bytes into IN before its CS_HIL_SENSORS; a
 * FIFO holds 64 KiB, far more than a step's bytes, so neither side waits for the other. Reads or writes that move
 * nothing FIFO_CALLS_MAX times in a row (the HIL closed its end, or the call failed) end the program: a console
 * message and exit status 1, as a FIFO that cannot be opened does.
 * Lockstep exactly as the host port, by the same step (cs_app_step, app.h; this file lends it the UARTs or FIFOs):
 * for each CS_HIL_SENSORS the radio is read until the received byte total reaches radio_rx_bytes_total, one tick
 * runs (robot + link), its radio bytes are queued (or written) first, then CS_HIL_ACTUATORS; the board has no CAN,
 * so the CAN total is not awaited. Every UART wait sleeps (WFI) until a UART interrupt instead of polling, so QEMU
 * sleeps too. Guest time stands still while the core sleeps (mps2_sleep_masked()), so a wait is bounded by a count of
 * wake-ups (the step's CS_APP_STEP_MAX_READS reads, then a console message and exit status 1), and a HIL that stops
 * sending is left to end QEMU (hil/run/firmware.py does, by its PID after its own step timeout; QEMU also dies with
 * the HIL). The CPU load in telemetry is the SysTick cycle meter's count over the previous tick (robot + link, between
 * the step's tick hooks), per 10 ms period. Needs QEMU's semihosting (-semihosting-config enable=on,target=native). */
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "board.h"
#include "cs_common.h"
#include "semihost.h"
#include "systick.h"
#include "uart.h"

#define CMDLINE_BYTES 1024u /* the kernel path, the key file and four FIFO paths */
#define LOCKSTEP_WAKEUPS_MAX 1000000u /* interrupts while a UART drains for one message; it needs a few hundred */
#define FIFO_CALLS_MAX 4u /* SYS_READ / SYS_WRITE calls in a row that move nothing before giving up */
#define TICK_CYCLES (MPS2_SYSCLK_HZ / CS_RATE_CONTROL_HZ)
#define EXIT_FAIL 1
#define EXIT_USAGE 2

/* One link over two host FIFOs (semihosting handles), or on its UART (both handles -1). */
typedef struct {
    int in;
    int out;
    const char *name; /* "HIL" or "radio", for the console messages */
    const char *option; /* "--hil-fifos" or "--radio-fifos" */
} fifo_pair_t;

/* Port state in .bss, so `make size` counts it against the RAM budget. The radio pair is here and not in main():
 * the cs_hal_t radio_write that writes to it has only the board as its user pointer. The step's I/O functions below
 * reach the board and the radio pair here too; their user pointer is the HIL link's pair (lockstep_io_t). */
static mps2_board_t g_board;
static cs_app_t g_app;
static char g_cmdline[CMDLINE_BYTES];
static fifo_pair_t g_radio_fifos = {-1, -1, "radio", "--radio-fifos"};

typedef struct {
    unsigned id;
    const char *key_file;
    int insecure;
    uint64_t sign_base_10us;
    uint64_t boot_nonce; /* --boot-nonce N (reproducible tests); 0: drawn (boot_nonce()) */
    const char *hil_in; /* --hil-fifos IN OUT; NULL: the HIL link is UART1 */
    const char *hil_out;
    const char *radio_in; /* --radio-fifos IN OUT; NULL: the radio is UART0 */
    const char *radio_out;
} options_t;

__attribute__((noreturn)) static void fail(const char *message, int status) {
    mps2_console_puts("robot.elf: ");
    mps2_console_puts(message);
    mps2_console_putc('\n');
    mps2_exit(status);
}

/* Splits the command line in place. It starts with the kernel path, which may hold spaces (a checkout under
   "My Projects"): the options start at the first word that begins with "--". */
static void parse_options(char *line, options_t *o) {
    char *words[16];
    size_t count = 0;
    char *p = strstr(line, " --");
    p = p != NULL ? p : line + strlen(line);
    while (*p != '\0' && count < 16u) { /* bounded by the line and the word table */
        while (*p == ' ') {
            *p++ = '\0';
        }
        if (*p == '\0') {
            break;
        }
        words[count++] = p;
        while (*p != '\0' && *p != ' ') {
            p++;
        }
    }
    for (size_t i = 0; i < count; i++) {
        if (strcmp(words[i], "--insecure-unsigned") == 0) {
            o->insecure = 1;
        } else if (strcmp(words[i], "--id") == 0 && i + 1u < count) {
            uint64_t id = 0u;
            if (cs_parse_u64_dec(words[++i], CS_LINK_MAX_ROBOT_ID, &id) != CS_OK || id == 0u) {
                mps2_console_puts("robot.elf: --id must be 1..");
                mps2_console_put_u64(CS_LINK_MAX_ROBOT_ID);
                mps2_console_putc('\n');
                mps2_exit(EXIT_USAGE);
            }
            o->id = (unsigned)id;
        } else if (strcmp(words[i], "--hil-fifos") == 0 && i + 2u < count) {
            o->hil_in = words[++i];
            o->hil_out = words[++i];
        } else if (strcmp(words[i], "--radio-fifos") == 0 && i + 2u < count) {
            o->radio_in = words[++i];
            o->radio_out = words[++i];
        } else if (strcmp(words[i], "--key-file") == 0 && i + 1u < count) {
            o->key_file = words[++i];
        } else if (strcmp(words[i], "--boot-nonce") == 0 && i + 1u < count) {
            if (cs_parse_u64_dec(words[++i], 0xFFFFFFFFu, &o->boot_nonce) != CS_OK || o->boot_nonce == 0u) {
                fail("--boot-nonce must be a whole number 1..4294967295", EXIT_USAGE);
            }
        } else if (strcmp(words[i], "--sign-base-10us") == 0 && i + 1u < count) {
            if (cs_parse_u64_dec(words[++i], CS_MAV_TIMESTAMP_MAX, &o->sign_base_10us) != CS_OK) {
                fail("--sign-base-10us must be a whole number 0..2^48-1", EXIT_USAGE);
            }
        } else {
            mps2_console_puts("robot.elf: unknown option ");
            mps2_console_puts(words[i]);
            fail("(options: --id N, --key-file PATH or --insecure-unsigned, --sign-base-10us T, --boot-nonce N, "
                 "--hil-fifos IN OUT, --radio-fifos IN OUT)",
                 EXIT_USAGE);
        }
    }
    if (o->id == 0u) {
        fail("--id N is required (QEMU -append \"--id N --key-file PATH\")", EXIT_USAGE);
    }
    if ((o->key_file == NULL) == (o->insecure == 0)) {
        fail("exactly one of --key-file PATH and --insecure-unsigned is required", EXIT_USAGE);
    }
}

/* Sleeps until the transmit queue has room for length bytes (its interrupt drains it). Guest time stands still
 * while the core sleeps, so the bound is a count of wake-ups. */
static void wait_until_free(mps2_uart_t *uart, size_t length) {
    for (uint32_t wakeups = 0u; mps2_uart_tx_free(uart) < length; wakeups++) {
        if (wakeups >= LOCKSTEP_WAKEUPS_MAX) {
            fail("lockstep timeout: a UART does not drain", EXIT_FAIL);
        }
        mps2_uart_wait_tx_free(uart, length);
    }
}

/* "robot.elf: <name> FIFO <what>", exit status 1. */
__attribute__((noreturn)) static void fail_fifo(const fifo_pair_t *pair, const char *what) {
    mps2_console_puts("robot.elf: ");
    mps2_console_puts(pair->name);
    mps2_console_puts(" FIFO ");
    mps2_console_puts(what);
    mps2_console_putc('\n');
    mps2_exit(EXIT_FAIL);
}

__attribute__((noreturn)) static void fail_open(const fifo_pair_t *pair, const char *path, const char *which) {
    mps2_console_puts("robot.elf: ");
    mps2_console_puts(pair->option);
    mps2_console_puts(" ");
    mps2_console_puts(which);
    mps2_console_puts(": cannot open ");
    mps2_console_puts(path);
    mps2_console_puts(" through semihosting\n");
    mps2_exit(EXIT_FAIL);
}

/* Opens the pair's OUT ("r+b") or IN ("rb"); without the option (path NULL) the handle stays -1. */
static void fifo_open_out(fifo_pair_t *pair, const char *path) {
    if (path != NULL) {
        pair->out = mps2_semihost_open(path, MPS2_SEMIHOST_MODE_RPLUSB);
        if (pair->out < 0) {
            fail_open(pair, path, "OUT");
        }
    }
}

static void fifo_open_in(fifo_pair_t *pair, const char *path) {
    if (path != NULL) {
        pair->in = mps2_semihost_open(path, MPS2_SEMIHOST_MODE_RB);
        if (pair->in < 0) {
            fail_open(pair, path, "IN");
        }
    }
}

/* One blocking read of up to capacity bytes from the pair's IN: returns their count (> 0); FIFO_CALLS_MAX empty
 * reads in a row end the program. */
static size_t fifo_read(const fifo_pair_t *pair, uint8_t *buffer, size_t capacity) {
    for (uint32_t call = 0u; call < FIFO_CALLS_MAX; call++) {
        int n = mps2_semihost_read(pair->in, buffer, capacity);
        if (n > 0) {
            return (size_t)n;
        }
    }
    fail_fifo(pair, "IN: end of file or read error (the HIL closed it)");
}

/* Writes all bytes to the pair's OUT (up to FIFO_CALLS_MAX calls; fewer than all bytes by then end the program). */
static void fifo_write(const fifo_pair_t *pair, const uint8_t *bytes, size_t length) {
    size_t done = 0u;
    for (uint32_t call = 0u; call < FIFO_CALLS_MAX && done < length; call++) {
        int n = mps2_semihost_write(pair->out, bytes + done, length - done);
        done += n > 0 ? (size_t)n : 0u;
    }
    if (done < length) {
        fail_fifo(pair, "OUT: write error (the HIL closed it)");
    }
}

/* The cs_hal_t radio_write with --radio-fifos: the whole packet to the radio's OUT FIFO at once (SYS_WRITE returns
 * when the bytes are in the FIFO), so all bytes are always accepted; a failed write ends the program. */
static int radio_fifo_write(void *user, const uint8_t *bytes, size_t length) {
    (void)user;
    if (bytes == NULL || length > (size_t)INT32_MAX) {
        return CS_ERR_ARGUMENT;
    }
    if (length > 0u) {
        fifo_write(&g_radio_fifos, bytes, length);
    }
    return (int)length;
}

/* The step's I/O on this board (cs_app_port_t): the HIL link on its FIFOs or UART1, the radio on its FIFOs or
 * UART0, the cycle meter around the tick. */
typedef struct {
    fifo_pair_t hil;
    mps2_cycle_meter_t tick_meter;
} lockstep_io_t;

/* Takes the next HIL bytes into buffer: returns their count, or 0 after sleeping until an interrupt (UART1, no
 * bytes yet; the step is asked for again). A FIFO read blocks until bytes are there (see fifo_read). */
static int port_hil_read(void *user, uint8_t *buffer, size_t capacity) {
    const fifo_pair_t *link = &((lockstep_io_t *)user)->hil;
    if (link->in < 0) {
        int n = mps2_uart_read(&g_board.hil, buffer, capacity);
        if (n <= 0) {
            mps2_uart_wait_rx(&g_board.hil);
            return 0;
        }
        return n;
    }
    if (g_radio_fifos.out < 0) {
        wait_until_free(&g_board.radio, MPS2_UART_TX_QUEUE_BYTES); /* nothing may stay queued while QEMU blocks */
    }
    return (int)fifo_read(link, buffer, capacity);
}

/* Sends the whole answer: UART1 once the transmit queue has room, or to the OUT FIFO (see fifo_write); either
 * takes it all or ends the program. */
static int port_hil_write(void *user, const uint8_t *bytes, size_t length) {
    const fifo_pair_t *link = &((lockstep_io_t *)user)->hil;
    if (link->out < 0) {
        wait_until_free(&g_board.hil, length);
        return mps2_uart_write(&g_board.hil, bytes, length);
    }
    fifo_write(link, bytes, length);
    return (int)length;
}

/* The radio's next bytes of the step (never more than capacity, the step's missing count at most). UART0: what has
 * arrived, or 0 after sleeping until an interrupt; the FIFO: one blocking read (the HIL wrote the step's bytes before
 * its CS_HIL_SENSORS) that moves at least one byte or ends the program. */
static int port_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    (void)user; /* the radio is the board's (and g_radio_fifos), not the HIL pair's */
    if (g_radio_fifos.in >= 0) {
        return (int)fifo_read(&g_radio_fifos, buffer, capacity);
    }
    int n = mps2_uart_read(&g_board.radio, buffer, capacity);
    if (n <= 0) {
        mps2_uart_wait_rx(&g_board.radio);
        return 0;
    }
    return n;
}

static void port_tick_begin(void *user) {
    mps2_cycle_meter_t *meter = &((lockstep_io_t *)user)->tick_meter;
    mps2_cycle_meter_reset(meter);
    mps2_cycle_meter_start(meter);
}

/* The CPU load of the tick just run: its cycles per 10 ms period, decipercent (at most 1000). */
static bool port_tick_end(void *user, uint32_t *cpu_load_dpct) {
    mps2_cycle_meter_t *meter = &((lockstep_io_t *)user)->tick_meter;
    mps2_cycle_meter_stop(meter);
    const uint64_t load_dpct = mps2_cycle_meter_cycles(meter) * 1000u / TICK_CYCLES;
    *cpu_load_dpct = load_dpct > 1000u ? 1000u : (uint32_t)load_dpct;
    return true;
}

/* This boot's nonce (session.h). The emulated mps2-an386 has no random number generator and, under QEMU's -icount,
 * no timing jitter either: its best entropy is the host kernel's, reached through semihosting (4 bytes of the host's
 * /dev/urandom), mixed with the host's clock (SYS_TIME). Without it the nonce is the host's clock alone: unique per
 * second of boot, which still keeps recordings of earlier boots out, and the console says so. A real board would
 * draw it from its TRNG. */
static uint32_t boot_nonce(void) {
    uint32_t random = 0u;
    const int handle = mps2_semihost_open("/dev/urandom", MPS2_SEMIHOST_MODE_RB);
    int got = 0;
    if (handle >= 0) {
        got = mps2_semihost_read(handle, (uint8_t *)&random, sizeof random);
        (void)mps2_semihost_close(handle); /* the nonce was read; a failed close leaks one host handle */
    }
    const uint32_t clock = mps2_semihost_time_s() * 2654435761u; /* Knuth's multiplicative hash: spread the bits */
    if (got != (int)sizeof random) {
        mps2_console_puts("robot.elf: no host entropy through semihosting: boot nonce from the host clock only\n");
    }
    const uint32_t nonce = random ^ clock;
    return nonce != 0u ? nonce : 1u;
}

int main(void) {
    options_t o = {0u, NULL, 0, 0u, 0u, NULL, NULL, NULL, NULL};
    if (mps2_semihost_cmdline(g_cmdline, sizeof g_cmdline) < 0) {
        fail("cannot read the semihosting command line", EXIT_USAGE);
    }
    parse_options(g_cmdline, &o);
    uint8_t key[CS_MAV_KEY_LEN];
    if (o.key_file != NULL && mps2_semihost_read_file(o.key_file, key, sizeof key) != (int)sizeof key) {
        fail("--key-file: cannot read exactly 32 bytes through semihosting", EXIT_USAGE);
    }
    cs_hal_t io;
    if (mps2_board_init(&g_board) != CS_OK || mps2_board_fill_hal(&g_board, &io) != CS_OK) {
        fail("board setup failed", EXIT_FAIL);
    }
    if (o.radio_in != NULL) {
        io.radio_write = radio_fifo_write; /* radio_read stays UART0's: the lockstep reads the FIFO itself */
    }
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.system_id = (uint8_t)o.id;
    cfg.link.key = o.key_file != NULL ? key : NULL;
    cfg.link.use_radio = true;
    cfg.link.timestamp_base_10us = o.sign_base_10us;
    cfg.link.boot_nonce = o.boot_nonce != 0u ? (uint32_t)o.boot_nonce : boot_nonce();
    if (cs_app_init(&g_app, &cfg, &io) != CS_OK) {
        fail("application setup failed", EXIT_FAIL);
    }
    memset(key, 0, sizeof key);
    lockstep_io_t io_ctx = {{-1, -1, "HIL", "--hil-fifos"}, {0u, 0u, 0u, 0u}};
    fifo_open_out(&io_ctx.hil, o.hil_out); /* the open order of the top of this file */
    fifo_open_out(&g_radio_fifos, o.radio_out);
    fifo_open_in(&io_ctx.hil, o.hil_in);
    fifo_open_in(&g_radio_fifos, o.radio_in);
    mps2_console_puts("robot.elf: robot ");
    mps2_console_put_u64(o.id);
    mps2_console_puts(io_ctx.hil.in >= 0 ? ": HIL lockstep on semihosting FIFOs" : ": HIL lockstep on UART1");
    mps2_console_puts(o.key_file != NULL ? ", signed radio on " : ", INSECURE unsigned radio on ");
    mps2_console_puts(g_radio_fifos.in >= 0 ? "semihosting FIFOs\n" : "UART0\n");
    mps2_console_flush();

    const cs_app_port_t port = {.user = &io_ctx, .hil_read = port_hil_read, .hil_write = port_hil_write,
                                .radio_read = port_radio_read, .can_read = NULL,
                                .tick_begin = port_tick_begin, .tick_end = port_tick_end};
    for (;;) { /* runs until QEMU is ended */
        const int r = cs_app_step(&g_app, &port);
        if (r == CS_ERR_TIMEOUT && g_app.lockstep.failed_io == CS_APP_IO_RADIO_READ) {
            fail("lockstep timeout: radio bytes of the step did not arrive", EXIT_FAIL);
        }
        if (r < 0) {
            fail("lockstep step failed (HIL link I/O)", EXIT_FAIL);
        }
        if (r == 1) {
            (void)mps2_board_poll(&g_board); /* overrun counts, once per tick; it cannot fail for the board */
        }
    }
}
