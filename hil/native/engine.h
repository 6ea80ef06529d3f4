/// clusterspace HIL native core: the lockstep engine, one 10 ms tick of a HIL run (docs/lockstep.md) without Python:
/// the sensors sampled, each robot's radio bytes or CAN frames delivered, its CS_HIL_SENSORS step, its answer and
/// the bytes it sent pushed into the radio or CAN model, the world's physics sub-steps, contacts and safety monitor,
/// one record row per tick. hil/run/engine.py drives it; the station (Python) runs between its calls, at its rate.
///
/// Each robot's firmware is one of:
/// - processes (host binaries, QEMU): file descriptors of its HIL link, radio and CAN connection (the HIL's end, as
///   hil/run/firmware.py opens them), stepped with the framing of lockstep.h, every wait bounded by timeout_ms;
/// - in-process (firmware/ports/lib/robot_lib.h): a cs_lib_robot_t in the caller's memory, stepped with
///   cs_lib_robot_step on the same CS_HIL_SENSORS bytes (the same framing, sequence numbers and parser);
/// - down (its firmware was killed): nothing delivered or stepped, its motors unpowered;
/// - none (hil_engine_attach_duties): held duties, nothing delivered (world-only runs).
/// Same inputs, same bytes on every link whichever it is.
///
/// A tick is split where the run's Python acts: hil_engine_begin_tick (sensors, deliveries, the robots' steps sent
/// or run, the last world step's bookkeeping), then the station's cycle in Python, then hil_engine_collect (the
/// answers, the robots' bytes into the medium) and hil_engine_step_world (duties, physics). hil_engine_advance runs
/// the rest of a begun tick and whole ticks up to the next one's begin in one call. Outputs (record rows, UWB fixes,
/// contacts, avoidance-radius entries, failsafe entries) accumulate in tables the caller reads through the pointers
/// of hil_engine_outputs and empties by zeroing their counts (each has room for output_ticks ticks).
///
/// The medium (a radio, hil_radio_*, or a CAN bus, hil_canbus_*), the sensors (hil_sensors_*) and the robots'
/// cs_lib_robot_t live in the caller's memory; the engine keeps pointers to them. Scripted target motion is planned
/// by the caller (hil_engine_plan_target); an evasive target runs in C (target_core.h). Nothing allocates; errors
/// are negative codes with the robot and what failed in hil_engine_error.
#ifndef HIL_ENGINE_H
#define HIL_ENGINE_H

#include "hil_native.h"

#define HIL_ENGINE_ABI 1
#define HIL_ENGINE_TARGET_NONE 0
#define HIL_ENGINE_TARGET_PLANNED 1   ///< positions and end state per world step from hil_engine_plan_target
#define HIL_ENGINE_TARGET_EVASIVE 2   ///< target_core.h, parameters in target_params
#define HIL_ENGINE_LINK_SERIAL 0
#define HIL_ENGINE_LINK_CAN 1
#define HIL_ENGINE_GROUP_ROBOT 0      ///< pair groups of the safety monitor
#define HIL_ENGINE_GROUP_TARGET 1
#define HIL_ENGINE_GROUP_OBSTACLE 2

/// Sizes of the output rows (doubles).
#define HIL_ENGINE_FIX_FIELDS 6        ///< as HIL_SENSORS_FIX_FIELDS
#define HIL_ENGINE_CONTACT_FIELDS 3    ///< t_s, pair, distance_m
#define HIL_ENGINE_VIOLATION_FIELDS 3  ///< t_s, pair, distance_m
#define HIL_ENGINE_FAILSAFE_FIELDS 2   ///< t_s, robot index
/// Indices of hil_engine_outputs_t.counts (rows in each table) and of the timing array (wall seconds).
enum { HIL_OUT_RECORDS, HIL_OUT_FIXES, HIL_OUT_CONTACTS, HIL_OUT_VIOLATIONS, HIL_OUT_FAILSAFES, HIL_OUT_TABLES };
enum { HIL_TIME_SENSORS, HIL_TIME_DELIVER, HIL_TIME_FIRMWARE, HIL_TIME_OUTPUTS, HIL_TIME_WORLD, HIL_TIME_FIELDS };

/// Error kinds (hil_engine_error): what failed, for the caller's message.
enum {
    HIL_FAIL_NONE = 0,
    HIL_FAIL_RADIO_WRITE,     ///< writing delivered radio bytes to the robot
    HIL_FAIL_CAN_WRITE,       ///< writing a delivered CAN datagram
    HIL_FAIL_HIL_SEND,        ///< writing CS_HIL_SENSORS (code: the lockstep's)
    HIL_FAIL_COLLECT,         ///< waiting for CS_HIL_ACTUATORS (code: TIMEOUT, CLOSED, IO, PROTOCOL)
    HIL_FAIL_RADIO_READ,      ///< the step's radio bytes (detail: bytes missing; code CLOSED: connection closed)
    HIL_FAIL_CAN_READ,        ///< the step's CAN frames (detail: frames missing)
    HIL_FAIL_LIB_STEP,        ///< cs_lib_robot_step (code: its)
    HIL_FAIL_MEDIUM,          ///< the radio or CAN model refused (capacity)
    HIL_FAIL_SENSORS,         ///< the sensors (nothing planned, fixes table full)
    HIL_FAIL_TARGET,          ///< no target motion planned
    HIL_FAIL_WORLD,           ///< the physics refused its arguments
};

typedef struct {
    int abi;                       ///< HIL_ENGINE_ABI
    int robots;                    ///< 1..HIL_MAX_ROBOTS (lockstep.h)
    int64_t tick_us;               ///< the control period
    int n_sub;                     ///< physics sub-steps per tick
    double h_s;                    ///< their length
    double decay_n;                ///< the wheel lag's decay over a tick
    const double *weights;         ///< [n_sub], copied
    const double *sub_offsets_us;  ///< [n_sub], copied: sub-step j ends at tick start + sub_offsets_us[j]
    double max_wheel_speed_radps;
    double wheel_radius_m;
    double track_width_m;
    const double *initial_poses;   ///< [robots][3], copied
    int target_kind;               ///< HIL_ENGINE_TARGET_*
    double target_xy[2];           ///< the target's position at time 0
    double target_state[4];        ///< evasive: x, y, heading, speed at time 0
    double target_params[4];       ///< evasive: speed_mps, turn_rate_radps, sense_radius_m, start_s
    int target_plan_steps;         ///< planned: world steps hil_engine_plan_target may queue ahead
    int obstacles;
    const double *obstacle_xy;     ///< [obstacles][2], copied
    int pairs;                     ///< body pairs (robots 0..n-1, then the target, then the obstacles)
    const double *pair_a;          ///< [pairs] body columns as whole doubles, copied
    const double *pair_b;
    const double *pair_limit_m;    ///< touching below this
    const double *pair_avoid_m;    ///< avoidance radius (NaN: none, robot-robot)
    const int *pair_group;         ///< HIL_ENGINE_GROUP_*
    int link;                      ///< HIL_ENGINE_LINK_*
    void *radio;                   ///< hil_radio_* memory (serial)
    void *canbus;                  ///< hil_canbus_* memory (CAN)
    int radio_inbox_bytes;         ///< the radio's inbox_bytes (the most one receive returns)
    int can_inbox_frames;          ///< the bus's inbox_frames
    const int *endpoint;           ///< [robots] each robot's radio endpoint / CAN node
    void *sensors;                 ///< hil_sensors_* memory
    int output_ticks;              ///< ticks one call may run before the outputs must be emptied, >= 1
    int max_fixes_per_tick;        ///< UWB fixes one tick may make available (room in the fixes table)
    int timeout_ms;                ///< bound of every wait on a firmware process
} hil_engine_config_t;

typedef struct {
    int64_t *counts;               ///< [HIL_OUT_TABLES]: rows in each table; the caller zeroes them when read
    double *records;               ///< [output_ticks + 1][1 + 3 * robots + 2]: t_s, poses, target x, y
    double *fixes;                 ///< [..][HIL_ENGINE_FIX_FIELDS]
    double *contacts;              ///< [..][HIL_ENGINE_CONTACT_FIELDS]
    double *violations;            ///< [..][HIL_ENGINE_VIOLATION_FIELDS]
    double *failsafes;             ///< [..][HIL_ENGINE_FAILSAFE_FIELDS]
    int64_t capacity[HIL_OUT_TABLES];  ///< rows each table holds
    double *monitor;               ///< [3]: smallest robot-robot, robot-target, robot-obstacle distance so far
    double *robot_outputs;         ///< [robots][4]: left duty, right duty, status, down (1.0 / 0.0)
    double *timing;                ///< [HIL_TIME_FIELDS] wall seconds spent in each part
    double *state;                 ///< [2]: t_us of the world, ticks begun
} hil_engine_outputs_t;

/// Returns sizeof(hil_engine_config_t) (the caller's struct must match).
HIL_API size_t hil_engine_config_sizeof(void);

/// Bytes of caller memory an engine of cfg needs (0 for an invalid cfg).
HIL_API size_t hil_engine_sizeof(const hil_engine_config_t *cfg);

/// Lays out an engine in mem[0..size), the world at time 0 with its initial contact check and safety monitor update
/// done, every robot down. Returns CS_OK, CS_ERR_ARGUMENT (NULL, a setting out of range) or CS_ERR_CAPACITY.
HIL_API int hil_engine_init(void *mem, size_t size, const hil_engine_config_t *cfg);

/// The pointers to the engine's outputs (valid while mem is). Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_outputs(void *mem, hil_engine_outputs_t *out);

/// Robot index's firmware is a process: its HIL link on hil_read_fd / hil_write_fd, its radio on radio_read_fd /
/// radio_write_fd (-1 without), its CAN socket can_fd (-1 without); all non-blocking, owned by the caller. Its
/// lockstep state starts afresh (a new boot: sequence numbers, totals, last readings, status). Returns CS_OK or
/// CS_ERR_ARGUMENT.
HIL_API int hil_engine_attach_fds(void *mem, int index, int hil_read_fd, int hil_write_fd, int radio_read_fd,
                                  int radio_write_fd, int can_fd);

/// Robot index's firmware is the cs_lib_robot_t at robot (initialised by the caller, which owns it). Starts afresh
/// as hil_engine_attach_fds. Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_attach_lib(void *mem, int index, void *robot);

/// Robot index has no firmware: its duties are held at left_duty, right_duty (in [-1, 1]) and nothing reaches it (a
/// world-only run: benchmarks, reference tests). Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_attach_duties(void *mem, int index, double left_duty, double right_duty);

/// Robot index's firmware stopped (killed): nothing reaches it, it is not stepped, its duties are zero. Between ticks,
/// or in any phase once a call has failed (the run ends: its descriptors may be closed). Returns CS_OK or
/// CS_ERR_ARGUMENT.
HIL_API int hil_engine_detach(void *mem, int index);

/// Blocks UWB fixes of the next ticks: bit i of robot_mask for robot i, target for the target (a fault schedule's
/// outages). Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_block_fixes(void *mem, uint64_t robot_mask, int target);

/// Queues the planned target's motion for count world steps: positions [count][n_sub][2] at the sub-step ends and
/// the position at each step's end [count][2]. Returns CS_OK, CS_ERR_ARGUMENT, CS_ERR_CAPACITY (more than
/// target_plan_steps queued; nothing is) or CS_ERR_STATE (the target is not planned).
HIL_API int hil_engine_plan_target(void *mem, int count, const double *positions, const double *end_xy);

/// Target steps planned and not taken yet.
HIL_API int hil_engine_target_planned(const void *mem);

/// Begins the next tick (see above). Returns CS_OK, CS_ERR_STATE (a tick is begun already) or a failure's code.
HIL_API int hil_engine_begin_tick(void *mem);

/// Collects every stepped robot's answer and pushes the bytes or frames it sent into the medium. Returns CS_OK,
/// CS_ERR_STATE (no tick begun, or collected already) or a failure's code.
HIL_API int hil_engine_collect(void *mem);

/// Applies the duties and steps the world one tick; the tick ends. Returns CS_OK, CS_ERR_STATE (not collected) or a
/// failure's code.
HIL_API int hil_engine_step_world(void *mem);

/// Ends the begun tick (collect, step the world), then runs ticks - 1 whole ticks and begins the next: ticks ticks
/// end. Returns the ticks ended (>= 0) or a failure's code. ticks must not exceed output_ticks (CS_ERR_ARGUMENT).
HIL_API int hil_engine_advance(void *mem, int ticks);

/// The run's end: the safety monitor's last update and the last record row (the world after the last tick).
/// Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_finish(void *mem);

/// The last failure: *robot the robot index (-1: none), *kind HIL_FAIL_*, *detail a count (bytes or frames
/// missing) or the answer's sim_time_us for a protocol error. Returns the failure's code (CS_OK: none).
HIL_API int hil_engine_error(const void *mem, int *robot, int *kind, int64_t *detail);

/// This tick's deliveries to robot index (radio bytes, or CAN datagrams at HIL_CANBUS_DATAGRAM_BYTES strides with
/// their lengths), for the fault schedule's taps: *data, *lengths (CAN) and *count. Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_delivered(const void *mem, int index, const uint8_t **data, const uint8_t **lengths,
                                 size_t *count);

/// What robot index sent in this tick's step, as hil_engine_delivered. Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_sent(const void *mem, int index, const uint8_t **data, const uint8_t **lengths,
                            size_t *count);

/// The world's state now into poses [robots][3], wheel_radps [robots][2] and target [4] (x, y, heading, speed;
/// heading and speed only for an evasive target), each may be NULL. Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_engine_world(const void *mem, double *poses, double *wheel_radps, double *target);

#endif
