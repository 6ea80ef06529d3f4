/* clusterspace mps2 port: main of build/arm/bench_cycles.elf (`make bench-fw-cycles`).
 *
 * Under QEMU's -icount shift=0 it prints the cycles per call of each workload, measured with the SysTick cycle
 * meter over many calls, less the cost of the same loop calling an empty function. A calibration line comes first:
 * a loop of two instructions per iteration must measure 2.00 cycles per iteration, or the numbers below mean
 * nothing (wrong -icount setting or clock). Exit status 0, or 1 when the calibration is off by more than 1 %.
 * With firmware/core/robot.h present (mps2.mk then defines MPS2_BENCH_ROBOT_TICK), the robot's full control tick
 * cs_robot_tick() is measured too, on the board HAL with moving sensor data, a live command and three obstacles, and
 * one whole lockstep step, cs_app_step, on an in-memory port (the tick within it timed by the step's hooks). */
#include <stdint.h>
#include <string.h>

#include "board.h"
#include "cs_common.h"
#include "semihost.h"
#include "systick.h"
#if MPS2_BENCH_ROBOT_TICK
#include "app.h"
#include "robot.h"
#endif

#define BENCH_CALLS 20000u
#define CALIBRATION_ITERATIONS 500000u
#define APP_TICKS 2000u

typedef struct {
    float sink;
    uint32_t calls;
    uint32_t ticks_avoiding;  ///< Robot ticks with an obstacle within R.
    uint32_t ticks_inside_r;  ///< Robot ticks in the emergency (within r).
    mps2_board_t *board;
    cs_hal_t hal;
#if MPS2_BENCH_ROBOT_TICK
    cs_robot_t robot;
#endif
} bench_context_t;

typedef struct {
    const char *name;
    void (*run)(bench_context_t *context, uint32_t index);
} bench_workload_t;

/* The board lives in .bss, like the robot image's. */
static mps2_board_t g_board;

static void workload_empty(bench_context_t *context, uint32_t index) {
    (void)index;
    context->calls++;
}

/* Angles from about -3000 rad to +3000 rad in uneven steps, so both correction branches run. */
static void workload_wrap_pi(bench_context_t *context, uint32_t index) {
    float angle_rad = (float)(int32_t)(index * 2654435761u % 600000u) * 0.01f - 3000.0f;
    context->sink += cs_wrap_pi_rad(angle_rad);
    context->calls++;
}

#if MPS2_BENCH_ROBOT_TICK
/* One 100 Hz tick of a robot driving at about 0.3 m/s past three obstacles, with a UWB fix every 10th tick. */
static void workload_robot_tick(bench_context_t *context, uint32_t index) {
    mps2_sensors_t sensors = {
        .left_counts = (int32_t)(index * 94u),
        .right_counts = (int32_t)(index * 96u),
        .gyro_z_radps = 0.02f,
        .compass_rad = 0.001f * (float)(index % 1000u),
        .uwb_x_m = 0.003f * (float)(index % 1000u),
        .uwb_y_m = 0.0005f * (float)(index % 1000u),
        .uwb_fresh = (index % 10u) == 0u,
    };
    /* Valid board, finite values, a robot set up: none of these can fail, and the flags checked below tell. */
    (void)mps2_board_set_sensors(context->board, &sensors);
    (void)cs_robot_set_command(&context->robot, 0.3f, 0.05f, context->hal.time_us(context->hal.user)); /* as above */
    (void)cs_robot_tick(&context->robot, &context->hal); /* as above */
    uint32_t flags = context->robot.status.flags;
    context->ticks_avoiding += ((flags & CS_ROBOT_FLAG_AVOID_ACTIVE) != 0u) ? 1u : 0u;
    context->ticks_inside_r += ((flags & CS_ROBOT_FLAG_INSIDE_R) != 0u) ? 1u : 0u;
    context->sink += context->board->left_duty;
    context->calls++;
}

static int bench_robot_setup(bench_context_t *context) {
    cs_robot_config_t cfg;
    static const cs_obstacle_t obstacles[3] = {
        {1.0f, 1.2f, 1.0f, 1.0f, 0.0f, 0.0f},
        {2.0f, -0.8f, 1.0f, 1.0f, 0.0f, 0.0f},
        {3.0f, 1.3f, 1.5f, 1.0f, 0.0f, 0.0f},
    };
    cs_robot_config_default(&cfg);
    int status = cs_robot_init(&context->robot, &cfg);
    if (status == CS_OK) {
        status = cs_robot_set_obstacles(&context->robot, obstacles, 3u, 0u);
    }
    return status;
}
#endif

#if MPS2_BENCH_ROBOT_TICK
static const uint8_t g_bench_key[CS_MAV_KEY_LEN] = {
    0x40, 0x41, 0x42, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x4b, 0x4c, 0x4d, 0x4e, 0x4f,
    0x50, 0x51, 0x52, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x5b, 0x5c, 0x5d, 0x5e, 0x5f};

/* One robot in HIL lockstep, driven through cs_app_step by an in-memory port: the HIL's end packs each step's
   CS_HIL_SENSORS, the station's a signed command every 5th step; the step reads both from memory, as an in-process
   build of the HIL would hand them over. */
typedef struct {
    cs_app_t app;
    cs_mav_tx_t station;
    cs_mav_tx_t hil;
    uint8_t radio[CS_MAV_MAX_PACKET_LEN];    /* this step's radio bytes */
    size_t radio_length;
    size_t radio_offset;
    uint32_t radio_total;                    /* radio bytes handed to the robot so far (the lockstep total) */
    uint8_t sensors[CS_MAV_MAX_PACKET_LEN];  /* this step's CS_HIL_SENSORS */
    size_t sensors_length;
    size_t sensors_offset;
    uint32_t answers;                        /* CS_HIL_ACTUATORS the step wrote */
    mps2_cycle_meter_t tick_meter;           /* the tick alone, between the step's hooks */
} bench_app_t;

/* What a port's read does: copies the next bytes of from into buffer (as a UART or FIFO read would). */
static size_t copy_out(const uint8_t *from, size_t length, size_t *offset, uint8_t *buffer, size_t capacity) {
    const size_t left = length - *offset;
    const size_t n = left < capacity ? left : capacity;
    memcpy(buffer, from + *offset, n);
    *offset += n;
    return n;
}

static int bench_hil_read(void *user, uint8_t *buffer, size_t capacity) {
    bench_app_t *b = user;
    return (int)copy_out(b->sensors, b->sensors_length, &b->sensors_offset, buffer, capacity);
}

static int bench_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    bench_app_t *b = user;
    return (int)copy_out(b->radio, b->radio_length, &b->radio_offset, buffer, capacity);
}

static int bench_hil_write(void *user, const uint8_t *bytes, size_t length) {
    bench_app_t *b = user;
    b->answers += bytes[0] == 0xFDu ? 1u : 0u; /* a MAVLink 2 frame */
    return (int)length;
}

static void bench_tick_begin(void *user) {
    mps2_cycle_meter_start(&((bench_app_t *)user)->tick_meter);
}

static bool bench_tick_end(void *user, uint32_t *cpu_load_dpct) {
    (void)cpu_load_dpct; /* no CPU load to report: telemetry carries 0 */
    mps2_cycle_meter_stop(&((bench_app_t *)user)->tick_meter);
    return false;
}

/* Cycles of APP_TICKS lockstep steps (cs_app_step: CS_HIL_SENSORS parsed, the radio drained, the tick, the answer
   packed) from a fresh robot, and in *tick_cycles those of the ticks alone when timed (the hooks cost a few cycles
   of their own, so the whole step is measured in a run without them); 0 when setup or a step fails. */
static uint64_t measure_app_steps(bench_app_t *b, const cs_hal_t *io, bool time_ticks, uint32_t *failsafe_ticks,
                                  uint64_t *tick_cycles) {
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.key = g_bench_key;
    cfg.link.boot_nonce = 0x5EED1234u; /* a benchmark: the session opening below quotes it */
    const cs_mav_tx_cfg_t st = {CS_SYSTEM_ID_STATION, MAV_COMP_ID_MISSIONPLANNER, 0u, 0u, g_bench_key};
    const cs_mav_tx_cfg_t ht = {CS_SYSTEM_ID_POSITIONING, CS_COMPONENT_ID_POSITIONING, 0u, 0u, NULL};
    if (cs_app_init(&b->app, &cfg, io) != CS_OK || cs_mav_tx_init(&b->station, &st) != CS_OK ||
        cs_mav_tx_init(&b->hil, &ht) != CS_OK) {
        return 0u;
    }
    mavlink_cs_session_open_t open = {.station_time_us = 0u, .boot_nonce = cfg.link.boot_nonce,
                                      .target_system = 1u, .arm = 1u};
    int n = cs_mav_tx_pack(&b->station, MAVLINK_MSG_ID_CS_SESSION_OPEN, &open, sizeof open, 1u, b->radio,
                           sizeof b->radio);
    if (n <= 0 || cs_app_radio_input(&b->app, b->radio, (size_t)n) != 1) { /* opened before the measured steps */
        return 0u;
    }
    const cs_app_port_t port = {.user = b, .hil_read = bench_hil_read, .hil_write = bench_hil_write,
                                .radio_read = bench_radio_read, .can_read = NULL,
                                .tick_begin = time_ticks ? bench_tick_begin : NULL,
                                .tick_end = time_ticks ? bench_tick_end : NULL};
    b->radio_total = 0u;
    b->answers = 0u;
    mps2_cycle_meter_t meter;
    mps2_cycle_meter_reset(&meter);
    mps2_cycle_meter_reset(&b->tick_meter);
    *failsafe_ticks = 0u;
    for (uint32_t i = 0u; i < APP_TICKS; i++) {
        const uint64_t t_us = (uint64_t)i * CS_CONTROL_PERIOD_US;
        b->radio_length = 0u;
        b->radio_offset = 0u;
        if (i % 5u == 0u) {
            mavlink_cs_velocity_broadcast_t cmd = {.station_time_us = t_us, .robot_mask = 0x7u, .seq = (uint16_t)i,
                                                   .velocity_mmps = {300, 50}}; /* robots 1..3; robot 1 (0.3, 0.05) */
            n = cs_mav_tx_pack(&b->station, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd, 10u + i,
                               b->radio, sizeof b->radio);
            b->radio_length = n > 0 ? (size_t)n : 0u;
        }
        b->radio_total += (uint32_t)b->radio_length;
        mavlink_cs_hil_sensors_t s = {
            .sim_time_us = t_us,
            .encoder_left_counts = (int32_t)(i * 94u),
            .encoder_right_counts = (int32_t)(i * 96u),
            .gyro_z_radps = 0.02f,
            .compass_heading_rad = 0.001f * (float)(i % 1000u),
            .uwb_x_m = 0.003f * (float)(i % 1000u),
            .uwb_y_m = 0.0005f * (float)(i % 1000u),
            .uwb_valid = (i % 10u) == 0u ? 1u : 0u,
            .radio_rx_bytes_total = b->radio_total,
            .can_rx_frames_total = 0u,
        };
        n = cs_mav_tx_pack(&b->hil, MAVLINK_MSG_ID_CS_HIL_SENSORS, &s, sizeof s, 0u, b->sensors, sizeof b->sensors);
        b->sensors_length = n > 0 ? (size_t)n : 0u;
        b->sensors_offset = 0u;
        mps2_cycle_meter_start(&meter);
        const int stepped = cs_app_step(&b->app, &port);
        mps2_cycle_meter_stop(&meter);
        if (stepped != 1) {
            return 0u;
        }
        *failsafe_ticks += (b->app.robot.status.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u ? 1u : 0u;
        (void)mps2_board_poll(&g_board); /* UART overrun counts; it cannot fail for the board */
    }
    if (time_ticks) {
        *tick_cycles = mps2_cycle_meter_cycles(&b->tick_meter);
    }
    return mps2_cycle_meter_cycles(&meter);
}
#endif

static const bench_workload_t g_workloads[] = {
    {"cs_wrap_pi_rad", workload_wrap_pi},
#if MPS2_BENCH_ROBOT_TICK
    {"cs_robot_tick", workload_robot_tick},
#endif
};

static uint64_t measure_cycles(void (*run)(bench_context_t *, uint32_t), bench_context_t *context) {
    mps2_cycle_meter_t meter;
    mps2_cycle_meter_reset(&meter);
    /* A volatile function pointer keeps every workload behind the same indirect call as the empty baseline. */
    void (*volatile call)(bench_context_t *, uint32_t) = run;
    mps2_cycle_meter_start(&meter);
    for (uint32_t index = 0u; index < BENCH_CALLS; index++) {
        call(context, index);
    }
    mps2_cycle_meter_stop(&meter);
    return mps2_cycle_meter_cycles(&meter);
}

static uint64_t calibration_cycles(void) {
    mps2_cycle_meter_t meter;
    uint32_t remaining = CALIBRATION_ITERATIONS;
    mps2_cycle_meter_reset(&meter);
    mps2_cycle_meter_start(&meter);
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(remaining) : : "cc");
    mps2_cycle_meter_stop(&meter);
    return mps2_cycle_meter_cycles(&meter);
}

int main(void) {
    int status = 0;
    uint64_t calibration = calibration_cycles();
    uint64_t expected = 2u * CALIBRATION_ITERATIONS;
    uint64_t error = calibration > expected ? calibration - expected : expected - calibration;
    mps2_console_puts("bench-fw-cycles: calibration: 2-instruction loop measures ");
    mps2_console_put_ratio(calibration, CALIBRATION_ITERATIONS);
    mps2_console_puts(" cycles/iteration (expect 2.00)\n");
    if (error * 100u > expected) {
        mps2_console_puts("bench-fw-cycles: calibration off by more than 1 %: run QEMU with -icount shift=0\n");
        status = 1;
    }

    static bench_context_t context;
    context.board = &g_board;
    if (mps2_board_init(&g_board) != CS_OK || mps2_board_fill_hal(&g_board, &context.hal) != CS_OK) {
        mps2_console_puts("bench-fw-cycles: board setup failed\n");
        return 1;
    }
#if MPS2_BENCH_ROBOT_TICK
    if (bench_robot_setup(&context) != CS_OK) {
        mps2_console_puts("bench-fw-cycles: robot setup failed\n");
        return 1;
    }
#endif
    uint64_t baseline = measure_cycles(workload_empty, &context);
    for (size_t w = 0u; w < sizeof g_workloads / sizeof g_workloads[0]; w++) {
        uint64_t total = measure_cycles(g_workloads[w].run, &context);
        uint64_t net = total > baseline ? total - baseline : 0u;
        mps2_console_puts("bench-fw-cycles: ");
        mps2_console_puts(g_workloads[w].name);
        mps2_console_puts(": ");
        mps2_console_put_ratio(net, BENCH_CALLS);
        mps2_console_puts(" cycles/call over ");
        mps2_console_put_u64(BENCH_CALLS);
        mps2_console_puts(" calls (loop and call overhead ");
        mps2_console_put_ratio(baseline, BENCH_CALLS);
        mps2_console_puts(" subtracted)\n");
    }
#if MPS2_BENCH_ROBOT_TICK
    cs_robot_status_t robot_status;
    cs_robot_status(&context.robot, &robot_status);
    mps2_console_puts("bench-fw-cycles: cs_robot_tick: ticks avoiding ");
    mps2_console_put_u64(context.ticks_avoiding);
    mps2_console_puts(", inside r ");
    mps2_console_put_u64(context.ticks_inside_r);
    mps2_console_puts(", flags after the run ");
    mps2_console_put_hex32(robot_status.flags);
    mps2_console_puts(" (failsafe 0x01 or sensor fault 0x10 would void the number)\n");
    if ((robot_status.flags & (CS_ROBOT_FLAG_FAILSAFE | CS_ROBOT_FLAG_SENSOR_FAULT)) != 0u) {
        status = 1;
    }
    static bench_app_t bench_app;
    uint32_t failsafe_ticks = 0u;
    uint64_t tick_cycles = 0u;
    const bool ticks_ok = measure_app_steps(&bench_app, &context.hal, true, &failsafe_ticks, &tick_cycles) != 0u;
    const uint64_t step_cycles =
        ticks_ok ? measure_app_steps(&bench_app, &context.hal, false, &failsafe_ticks, &tick_cycles) : 0u;
    const uint64_t period_cycles = (uint64_t)APP_TICKS * (MPS2_SYSCLK_HZ / CS_CONTROL_RATE_HZ);
    mps2_console_puts("bench-fw-cycles: cs_app_step (one lockstep step: CS_HIL_SENSORS in, signed rx at 20 Hz, tick "
                      "with signed telemetry, CS_HIL_ACTUATORS out): ");
    mps2_console_put_ratio(step_cycles, APP_TICKS);
    mps2_console_puts(" cycles/step over ");
    mps2_console_put_u64(APP_TICKS);
    mps2_console_puts(" steps (");
    mps2_console_put_ratio(step_cycles * 100u, period_cycles);
    mps2_console_puts(" % of a 10 ms period at 25 MHz)\n");
    mps2_console_puts("bench-fw-cycles: cs_app_tick in those steps (robot + link output, timed by the step's hooks): ");
    mps2_console_put_ratio(tick_cycles, APP_TICKS);
    mps2_console_puts(" cycles/tick (target <= 10000; ");
    mps2_console_put_ratio(tick_cycles * 100u, period_cycles);
    mps2_console_puts(" %)\n");
    if (step_cycles == 0u || failsafe_ticks > 1u || bench_app.app.link.counters.commands_accepted == 0u ||
        bench_app.answers != APP_TICKS || bench_app.app.counters.sensors_rejected != 0u) {
        mps2_console_puts("bench-fw-cycles: cs_app_step: steps failed or commands were not accepted; the number "
                          "means nothing\n");
        status = 1;
    }
#endif
    if (!cs_is_finite_f(context.sink) || context.calls != BENCH_CALLS * (1u + sizeof g_workloads / sizeof g_workloads[0])) {
        mps2_console_puts("bench-fw-cycles: workload results lost\n");
        status = 1;
    }
    return status;
}
