/* clusterspace mps2 port: main of build/arm/robot.elf, the robot application on the emulated Cortex-M4.
 *
 * UART0 carries the radio (signed MAVLink), UART1 the HIL lockstep link. Options come from the semihosting
 * command line (QEMU -append): --id N (1..4), and --key-file PATH (read through semihosting, 32 bytes) or
 * --insecure-unsigned, optionally --sign-base-10us T (signing time at guest time 0, as the host port's option).
 * Lockstep exactly as the host port: for each CS_HIL_SENSORS the radio is read until the received byte total
 * reaches radio_rx_bytes_total, one tick runs (robot + link), its radio bytes are queued first, then
 * CS_HIL_ACTUATORS. Every wait sleeps (WFI) until a UART interrupt instead of polling, so QEMU sleeps too. Guest
 * time stands still while the core sleeps (mps2_sleep_masked()), so a wait is bounded by a count of wake-ups
 * (LOCKSTEP_WAKEUPS_MAX, then a console message and exit status 1), and a HIL that stops sending is left to end
 * QEMU (hil/firmware.py does, by its PID after its own step timeout; QEMU also dies with the HIL). The CPU load in
 * telemetry is the SysTick cycle meter's count over the previous tick (robot +
 * link), per 10 ms period. Needs QEMU's semihosting (-semihosting-config enable=on,target=native). */
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "board.h"
#include "cs_common.h"
#include "semihost.h"
#include "systick.h"
#include "uart.h"

#define CMDLINE_BYTES 256u
#define CHUNK_BYTES 64u
#define LOCKSTEP_WAKEUPS_MAX 1000000u /* interrupts while one step waits; a step needs a few hundred */
#define TICK_CYCLES (MPS2_SYSCLK_HZ / CS_RATE_CONTROL_HZ)
#define EXIT_FAIL 1
#define EXIT_USAGE 2

/* Port state in .bss, so `make size` counts it against the RAM budget. */
static mps2_board_t g_board;
static cs_app_t g_app;
static char g_cmdline[CMDLINE_BYTES];

typedef struct {
    unsigned id;
    const char *key_file;
    int insecure;
    uint64_t sign_base_10us;
} options_t;

static void fail(const char *message, int status) {
    mps2_console_puts("robot.elf: ");
    mps2_console_puts(message);
    mps2_console_putc('\n');
    mps2_exit(status);
}

/* Splits the command line in place; the first word is the kernel path. */
static void parse_options(char *line, options_t *o) {
    char *words[16];
    size_t count = 0;
    char *p = line;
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
    for (size_t i = 1; i < count; i++) {
        if (strcmp(words[i], "--insecure-unsigned") == 0) {
            o->insecure = 1;
        } else if (strcmp(words[i], "--id") == 0 && i + 1u < count) {
            const char *v = words[++i];
            o->id = (v[0] >= '1' && v[0] <= '4' && v[1] == '\0') ? (unsigned)(v[0] - '0') : 0u;
            if (o->id == 0u) {
                fail("--id must be 1..4", EXIT_USAGE);
            }
        } else if (strcmp(words[i], "--key-file") == 0 && i + 1u < count) {
            o->key_file = words[++i];
        } else if (strcmp(words[i], "--sign-base-10us") == 0 && i + 1u < count) {
            if (cs_parse_u64_dec(words[++i], CS_MAV_TIMESTAMP_MAX, &o->sign_base_10us) != CS_OK) {
                fail("--sign-base-10us must be a whole number 0..2^48-1", EXIT_USAGE);
            }
        } else {
            mps2_console_puts("robot.elf: unknown option ");
            mps2_console_puts(words[i]);
            fail("(options: --id N, --key-file PATH or --insecure-unsigned, --sign-base-10us T)", EXIT_USAGE);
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

/* Reads the radio until rx_total reaches target (never beyond: later bytes belong to later steps), sleeping
 * between bytes; bounded by a count of wake-ups. */
static void radio_until(cs_app_t *app, uint32_t *rx_total, uint32_t target) {
    uint8_t chunk[CHUNK_BYTES];
    for (uint32_t wakeups = 0u; (int32_t)(target - *rx_total) > 0; wakeups++) {
        if (wakeups >= LOCKSTEP_WAKEUPS_MAX) {
            fail("lockstep timeout: radio bytes of the step did not arrive", EXIT_FAIL);
        }
        uint32_t need = target - *rx_total;
        int n = mps2_uart_read(&g_board.radio, chunk, need < CHUNK_BYTES ? need : CHUNK_BYTES);
        if (n > 0) {
            *rx_total += (uint32_t)n;
            (void)cs_app_radio_input(app, chunk, (size_t)n);
        } else {
            mps2_uart_wait_rx(&g_board.radio);
        }
    }
}

int main(void) {
    options_t o = {0u, NULL, 0, 0u};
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
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.system_id = (uint8_t)o.id;
    cfg.link.key = o.key_file != NULL ? key : NULL;
    cfg.link.use_radio = true;
    cfg.link.timestamp_base_10us = o.sign_base_10us;
    if (cs_app_init(&g_app, &cfg, &io) != CS_OK) {
        fail("application setup failed", EXIT_FAIL);
    }
    memset(key, 0, sizeof key);
    mps2_console_puts("robot.elf: robot ");
    mps2_console_put_u64(o.id);
    mps2_console_puts(o.key_file != NULL ? ": HIL lockstep on UART1, signed radio on UART0\n"
                                         : ": HIL lockstep on UART1, INSECURE unsigned radio on UART0\n");
    mps2_console_flush();

    uint32_t radio_rx_total = 0u;
    uint8_t hil[CHUNK_BYTES];
    size_t hil_len = 0u;
    size_t hil_off = 0u;
    mps2_cycle_meter_t meter;
    for (;;) { /* runs until QEMU is ended */
        if (hil_off >= hil_len) {
            int n = mps2_uart_read(&g_board.hil, hil, sizeof hil);
            hil_len = n > 0 ? (size_t)n : 0u;
            hil_off = 0u;
            if (n <= 0) {
                mps2_uart_wait_rx(&g_board.hil);
            }
            continue;
        }
        size_t used = 0u;
        int r = cs_app_hil_input(&g_app, hil + hil_off, hil_len - hil_off, &used);
        hil_off += used;
        if (r != 1) {
            continue;
        }
        uint32_t radio_total = 0u;
        uint32_t can_total = 0u;
        (void)cs_app_step_totals(&g_app, &radio_total, &can_total);
        radio_until(&g_app, &radio_rx_total, radio_total);
        mps2_cycle_meter_reset(&meter);
        mps2_cycle_meter_start(&meter);
        (void)cs_app_tick(&g_app);
        mps2_cycle_meter_stop(&meter);
        cs_app_set_cpu_load(&g_app, (uint32_t)(mps2_cycle_meter_cycles(&meter) * 1000u / TICK_CYCLES));
        uint8_t out[CS_MAV_MAX_PACKET_LEN];
        int len = cs_app_hil_actuators(&g_app, out, sizeof out);
        if (len > 0) {
            wait_until_free(&g_board.hil, (size_t)len);
            (void)mps2_uart_write(&g_board.hil, out, (size_t)len);
        }
        (void)mps2_board_poll(&g_board); /* overrun counts, once per tick */
    }
}
