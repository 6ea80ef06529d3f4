/// clusterspace HIL native core: the lockstep engine (see engine.h; the loop it runs is hil/run/sim.py's).
#include "engine.h"

#include <errno.h>
#include <math.h>
#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "canbus_model.h"
#include "fd_io.h"
#include "layout.h"
#include "lockstep.h"
#include "radio_model.h"
#include "robot_lib.h"
#include "sensors_model.h"
#include "target_core.h"
#include "world_core.h"

#define ROBOT_DOWN 0
#define ROBOT_FD 1
#define ROBOT_LIB 2
#define ROBOT_SCRIPTED 3    /* no firmware: duties set by the caller (world-only runs, reference tests) */
#define PHASE_IDLE 0
#define PHASE_BEGUN 1
#define PHASE_COLLECTED 2
#define TX_RADIO_BYTES 65536u      /* one step's radio bytes from a robot, at most */
#define TX_CAN_FRAMES 1024u        /* one step's CAN frames from a robot, at most */
#define PENDING_BYTES 65536u       /* radio bytes read beyond a step's total (the next step's) */
#define MAX_WAIT_PASSES 100000     /* every wait loop: each pass makes progress or sleeps in poll() */
#define RECORD_HEAD 1              /* t_s, then the poses, then the target */

typedef struct {
    int transport;
    int endpoint;
    int radio_read_fd;
    int radio_write_fd;
    int can_fd;
    cs_lib_robot_t *lib;
    uint32_t radio_rx_total;
    uint32_t radio_tx_total;
    uint32_t can_rx_total;
    uint32_t can_tx_total;
    double gyro_radps;
    double compass_rad;
    int64_t enc_left;
    int64_t enc_right;
    double duty[2];
    uint32_t status;
    bool failsafe_seen_clear;
    bool has_fix;
    double fix_xy[2];
    uint8_t *rx;             /* this tick's deliveries: radio bytes, or CAN datagrams at 72-byte strides */
    uint8_t *rx_lengths;     /* CAN: each datagram's length */
    size_t rx_count;         /* radio: bytes; CAN: datagrams */
    uint8_t *tx;             /* this tick's sending, the same way */
    uint8_t *tx_lengths;
    size_t tx_count;
    uint8_t *pending;        /* fd radio: bytes read beyond the step's total */
    size_t pending_length;
} robot_t;

typedef struct {
    hil_engine_config_t cfg;
    int n;
    int n_sub;
    int n_bodies;
    int pairs;
    /* the world (the reference: hil/model/world.py World) */
    double *bank[2][3];      /* (wheel_radps, wheel_angle_rad, pose) of the present state and the spare */
    int now_bank;
    double *duty;
    double *weights;
    double *sub_offsets_us;
    double *x_m, *y_m;       /* [n_sub][n_bodies] sub-step positions, obstacle columns filled in */
    double *pair_a, *pair_b, *limit, *avoid;
    int *group;
    double *min_dist, *touching, *onsets;
    int max_onsets;
    bool *inside;
    bool monitor_started;
    double monitor_min[3];
    int64_t t_us;
    int64_t ticks_begun;
    int phase;
    /* the target */
    double target_xy[2];
    double target_state[4];
    double *plan_positions;  /* [target_plan_steps][n_sub][2] */
    double *plan_end;        /* [target_plan_steps][2] */
    int plan_start, plan_count;
    double *before;          /* evasive: [n_sub][n][2] */
    double *times;           /* [n_sub] */
    double *target_out;      /* [n_sub][2] */
    /* the sensors' frame */
    int64_t *enc_l, *enc_r;
    double *gyro, *compass, *frame_fixes;
    uint64_t block_mask;
    bool block_target;
    /* the lockstep */
    void *ls;
    double samples[HIL_MAX_ROBOTS * HIL_SAMPLE_FIELDS];
    double answers[HIL_MAX_ROBOTS * HIL_ACTUATOR_FIELDS];
    robot_t robot[HIL_MAX_ROBOTS];
    uint8_t frame[CS_MAV_MAX_PACKET_LEN];
    /* outputs */
    int64_t counts[HIL_OUT_TABLES];
    int64_t capacity[HIL_OUT_TABLES];
    double *records, *fixes, *contacts, *violations, *failsafes;
    int record_width;
    double *robot_outputs;
    double timing[HIL_TIME_FIELDS];
    double state[2];
    int err_code, err_robot, err_kind;
    int64_t err_detail;
} engine_t;

static double now_s(void) {
    struct timespec ts;
    (void)clock_gettime(CLOCK_MONOTONIC, &ts); /* cannot fail for this clock */
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int64_t now_ms(void) {
    return (int64_t)hil_monotonic_ms();
}

static bool valid_config(const hil_engine_config_t *c) {
    if (c == NULL || c->abi != HIL_ENGINE_ABI || c->robots < 1 || c->robots > (int)HIL_MAX_ROBOTS ||
        c->tick_us <= 0 || c->n_sub < 1 || c->n_sub > HIL_WORLD_MAX_SUBSTEPS || !(c->h_s > 0.0) ||
        c->weights == NULL || c->sub_offsets_us == NULL || c->initial_poses == NULL || c->obstacles < 0 ||
        (c->obstacles > 0 && c->obstacle_xy == NULL) || c->pairs < 0 || c->pairs > HIL_WORLD_MAX_PAIRS ||
        (c->pairs > 0 && (c->pair_a == NULL || c->pair_b == NULL || c->pair_limit_m == NULL ||
                          c->pair_avoid_m == NULL || c->pair_group == NULL)) ||
        c->target_kind < HIL_ENGINE_TARGET_NONE || c->target_kind > HIL_ENGINE_TARGET_EVASIVE ||
        (c->target_kind == HIL_ENGINE_TARGET_PLANNED && c->target_plan_steps < 1) || c->endpoint == NULL ||
        c->sensors == NULL || c->output_ticks < 1 || c->max_fixes_per_tick < 0 || c->timeout_ms < 0 ||
        !(c->max_wheel_speed_radps > 0.0) || !(c->wheel_radius_m > 0.0) || !(c->track_width_m > 0.0)) {
        return false;
    }
    const int bodies = c->robots + (c->target_kind != HIL_ENGINE_TARGET_NONE ? 1 : 0) + c->obstacles;
    if (bodies > HIL_WORLD_MAX_BODIES) {
        return false;
    }
    if (c->link == HIL_ENGINE_LINK_SERIAL) {
        return c->radio != NULL && c->radio_inbox_bytes >= 1;
    }
    return c->link == HIL_ENGINE_LINK_CAN && c->canbus != NULL && c->can_inbox_frames >= 1;
}

static size_t rx_bytes(const hil_engine_config_t *c) {
    return c->link == HIL_ENGINE_LINK_SERIAL ? (size_t)c->radio_inbox_bytes
                                             : (size_t)c->can_inbox_frames * HIL_CANBUS_DATAGRAM_BYTES;
}

static size_t layout(const hil_engine_config_t *c, uint8_t *base, engine_t **out) {
    hil_layout_t l;
    hil_layout_begin(&l, base);
    engine_t *e = hil_layout_take(&l, sizeof(engine_t));
    const size_t n = (size_t)c->robots;
    const size_t sub = (size_t)c->n_sub;
    const size_t bodies = n + (c->target_kind != HIL_ENGINE_TARGET_NONE ? 1u : 0u) + (size_t)c->obstacles;
    const size_t pairs = (size_t)c->pairs;
    const size_t max_onsets = pairs * ((sub + 1u) / 2u);
    const size_t plan = c->target_kind == HIL_ENGINE_TARGET_PLANNED ? (size_t)c->target_plan_steps : 0u;
    const size_t ticks = (size_t)c->output_ticks + 1u;
    const size_t record_width = RECORD_HEAD + 3u * n + 2u;
    double *banks[2][3];
    for (int b = 0; b < 2; b++) {
        banks[b][0] = hil_layout_take(&l, 2u * n * sizeof(double));
        banks[b][1] = hil_layout_take(&l, 2u * n * sizeof(double));
        banks[b][2] = hil_layout_take(&l, 3u * n * sizeof(double));
    }
    double *duty = hil_layout_take(&l, 2u * n * sizeof(double));
    double *weights = hil_layout_take(&l, sub * sizeof(double));
    double *offsets = hil_layout_take(&l, sub * sizeof(double));
    double *x_m = hil_layout_take(&l, sub * bodies * sizeof(double));
    double *y_m = hil_layout_take(&l, sub * bodies * sizeof(double));
    double *pair_arrays = hil_layout_take(&l, 6u * (pairs + 1u) * sizeof(double));
    int *group = hil_layout_take(&l, (pairs + 1u) * sizeof(int));
    double *onsets = hil_layout_take(&l, (max_onsets + 1u) * HIL_WORLD_CONTACT_FIELDS * sizeof(double));
    bool *inside = hil_layout_take(&l, (pairs + 1u) * sizeof(bool));
    double *plan_positions = hil_layout_take(&l, plan * sub * 2u * sizeof(double));
    double *plan_end = hil_layout_take(&l, plan * 2u * sizeof(double));
    double *before = hil_layout_take(&l, sub * n * 2u * sizeof(double));
    double *times = hil_layout_take(&l, sub * sizeof(double));
    double *target_out = hil_layout_take(&l, sub * 2u * sizeof(double));
    int64_t *enc = hil_layout_take(&l, 2u * n * sizeof(int64_t));
    double *readings = hil_layout_take(&l, 2u * n * sizeof(double));
    double *frame_fixes = hil_layout_take(&l, (size_t)HIL_SENSORS_MAX_PENDING * HIL_SENSORS_FIX_FIELDS *
                                                  sizeof(double));
    void *ls = hil_layout_take(&l, hil_lockstep_sizeof());
    const int64_t caps[HIL_OUT_TABLES] = {
        (int64_t)ticks, (int64_t)(ticks * (size_t)c->max_fixes_per_tick), (int64_t)(ticks * max_onsets),
        (int64_t)(ticks * pairs), (int64_t)(ticks * n)};
    double *records = hil_layout_take(&l, ticks * record_width * sizeof(double));
    double *fixes = hil_layout_take(&l, ((size_t)caps[HIL_OUT_FIXES] + 1u) * HIL_ENGINE_FIX_FIELDS * sizeof(double));
    double *contacts = hil_layout_take(&l, ((size_t)caps[HIL_OUT_CONTACTS] + 1u) * HIL_ENGINE_CONTACT_FIELDS *
                                               sizeof(double));
    double *violations = hil_layout_take(&l, ((size_t)caps[HIL_OUT_VIOLATIONS] + 1u) * HIL_ENGINE_VIOLATION_FIELDS *
                                                 sizeof(double));
    double *failsafes = hil_layout_take(&l, ((size_t)caps[HIL_OUT_FAILSAFES] + 1u) * HIL_ENGINE_FAILSAFE_FIELDS *
                                                sizeof(double));
    double *robot_outputs = hil_layout_take(&l, 4u * n * sizeof(double));
    uint8_t *robot_buffers[HIL_MAX_ROBOTS][5];
    for (size_t i = 0; i < n; i++) {
        robot_buffers[i][0] = hil_layout_take(&l, rx_bytes(c));
        robot_buffers[i][1] = hil_layout_take(&l, (size_t)(c->can_inbox_frames > 0 ? c->can_inbox_frames : 1));
        robot_buffers[i][2] = hil_layout_take(&l, TX_RADIO_BYTES > TX_CAN_FRAMES * HIL_CANBUS_DATAGRAM_BYTES
                                                      ? TX_RADIO_BYTES : TX_CAN_FRAMES * HIL_CANBUS_DATAGRAM_BYTES);
        robot_buffers[i][3] = hil_layout_take(&l, TX_CAN_FRAMES);
        robot_buffers[i][4] = hil_layout_take(&l, PENDING_BYTES);
    }
    if (e != NULL) {
        memcpy(e->bank, banks, sizeof banks);
        e->duty = duty;
        e->weights = weights;
        e->sub_offsets_us = offsets;
        e->x_m = x_m;
        e->y_m = y_m;
        e->pair_a = pair_arrays;
        e->pair_b = pair_arrays + (pairs + 1u);
        e->limit = pair_arrays + 2u * (pairs + 1u);
        e->avoid = pair_arrays + 3u * (pairs + 1u);
        e->min_dist = pair_arrays + 4u * (pairs + 1u);
        e->touching = pair_arrays + 5u * (pairs + 1u);
        e->group = group;
        e->onsets = onsets;
        e->max_onsets = (int)max_onsets;
        e->inside = inside;
        e->plan_positions = plan_positions;
        e->plan_end = plan_end;
        e->before = before;
        e->times = times;
        e->target_out = target_out;
        e->enc_l = enc;
        e->enc_r = enc + n;
        e->gyro = readings;
        e->compass = readings + n;
        e->frame_fixes = frame_fixes;
        e->ls = ls;
        memcpy(e->capacity, caps, sizeof caps);
        e->records = records;
        e->fixes = fixes;
        e->contacts = contacts;
        e->violations = violations;
        e->failsafes = failsafes;
        e->record_width = (int)record_width;
        e->robot_outputs = robot_outputs;
        for (size_t i = 0; i < n; i++) {
            e->robot[i].rx = robot_buffers[i][0];
            e->robot[i].rx_lengths = robot_buffers[i][1];
            e->robot[i].tx = robot_buffers[i][2];
            e->robot[i].tx_lengths = robot_buffers[i][3];
            e->robot[i].pending = robot_buffers[i][4];
        }
    }
    *out = e;
    return hil_layout_size(&l);
}

size_t hil_engine_config_sizeof(void) {
    return sizeof(hil_engine_config_t);
}

size_t hil_engine_sizeof(const hil_engine_config_t *cfg) {
    engine_t *unused = NULL;
    return valid_config(cfg) ? layout(cfg, NULL, &unused) : 0u;
}

static engine_t *engine_of(void *mem) {
    return mem == NULL ? NULL : hil_layout_first(mem);
}

static const engine_t *engine_of_const(const void *mem) {
    return mem == NULL ? NULL : hil_layout_first_const(mem);
}

static double *pose_now(engine_t *e) {
    return e->bank[e->now_bank][2];
}

static int fail(engine_t *e, int robot, int kind, int code, int64_t detail) {
    e->err_robot = robot;
    e->err_kind = kind;
    e->err_code = code;
    e->err_detail = detail;
    return code;
}

/* hil/model/world.py SafetyMonitor.update on the last step's smallest pair distances. */
static int monitor_update(engine_t *e) {
    const double t_s = (double)e->t_us / 1e6;
    for (int g = 0; g < 3; g++) {
        bool any = false;
        double m = 0.0;
        for (int c = 0; c < e->pairs; c++) {
            if (e->group[c] == g && (!any || e->min_dist[c] < m)) {
                m = e->min_dist[c];
                any = true;
            }
        }
        if (any && m < e->monitor_min[g]) {
            e->monitor_min[g] = m;
        }
    }
    for (int c = 0; c < e->pairs; c++) {
        const bool now = e->min_dist[c] < e->avoid[c];  /* a NaN radius (robot-robot) compares false */
        if (now && (!e->monitor_started || !e->inside[c])) {
            if (e->counts[HIL_OUT_VIOLATIONS] >= e->capacity[HIL_OUT_VIOLATIONS]) {
                return fail(e, -1, HIL_FAIL_WORLD, CS_ERR_CAPACITY, 0);
            }
            double *row = e->violations + e->counts[HIL_OUT_VIOLATIONS]++ * HIL_ENGINE_VIOLATION_FIELDS;
            row[0] = t_s;
            row[1] = (double)c;
            row[2] = e->min_dist[c];
        }
        e->inside[c] = now;
    }
    e->monitor_started = true;
    return CS_OK;
}

static int record_row(engine_t *e) {
    if (e->counts[HIL_OUT_RECORDS] >= e->capacity[HIL_OUT_RECORDS]) {
        return fail(e, -1, HIL_FAIL_WORLD, CS_ERR_CAPACITY, 0);
    }
    double *row = e->records + e->counts[HIL_OUT_RECORDS]++ * e->record_width;
    row[0] = (double)e->t_us / 1e6;
    memcpy(row + RECORD_HEAD, pose_now(e), 3u * (size_t)e->n * sizeof(double));
    const bool target = e->cfg.target_kind != HIL_ENGINE_TARGET_NONE;
    row[RECORD_HEAD + 3 * e->n] = target ? e->target_xy[0] : (double)NAN;
    row[RECORD_HEAD + 3 * e->n + 1] = target ? e->target_xy[1] : (double)NAN;
    return CS_OK;
}

/* Contacts of n_rows sub-steps of x_m / y_m whose sub-step j ends at times[j] (World._record_contacts). */
static int check_contacts(engine_t *e, int n_rows) {
    const int count = hil_world_contacts(n_rows, e->n_bodies, e->x_m, e->y_m, e->pairs, e->pair_a, e->pair_b,
                                         e->limit, e->min_dist, e->touching, e->onsets, e->max_onsets);
    if (count < 0) {
        return fail(e, -1, HIL_FAIL_WORLD, count, 0);
    }
    for (int i = 0; i < count; i++) {
        if (e->counts[HIL_OUT_CONTACTS] >= e->capacity[HIL_OUT_CONTACTS]) {
            return fail(e, -1, HIL_FAIL_WORLD, CS_ERR_CAPACITY, 0);
        }
        const double *onset = e->onsets + (size_t)i * HIL_WORLD_CONTACT_FIELDS;
        double *row = e->contacts + e->counts[HIL_OUT_CONTACTS]++ * HIL_ENGINE_CONTACT_FIELDS;
        row[0] = e->times[(int)onset[0]];
        row[1] = onset[1];
        row[2] = onset[2];
    }
    return CS_OK;
}

int hil_engine_init(void *mem, size_t size, const hil_engine_config_t *cfg) {
    if (mem == NULL || !valid_config(cfg)) {
        return CS_ERR_ARGUMENT;
    }
    const size_t need = hil_engine_sizeof(cfg);
    if (size < need) {
        return CS_ERR_CAPACITY;
    }
    memset(mem, 0, need);
    engine_t *e = NULL;
    (void)layout(cfg, mem, &e); /* the size was checked above */
    e->cfg = *cfg;
    e->n = cfg->robots;
    e->n_sub = cfg->n_sub;
    e->pairs = cfg->pairs;
    const bool target = cfg->target_kind != HIL_ENGINE_TARGET_NONE;
    const int first_obstacle = e->n + (target ? 1 : 0);
    e->n_bodies = first_obstacle + cfg->obstacles;
    memcpy(e->bank[0][2], cfg->initial_poses, 3u * (size_t)e->n * sizeof(double));
    memcpy(e->weights, cfg->weights, (size_t)e->n_sub * sizeof(double));
    memcpy(e->sub_offsets_us, cfg->sub_offsets_us, (size_t)e->n_sub * sizeof(double));
    for (int c = 0; c < e->pairs; c++) {
        e->pair_a[c] = cfg->pair_a[c];
        e->pair_b[c] = cfg->pair_b[c];
        e->limit[c] = cfg->pair_limit_m[c];
        e->avoid[c] = cfg->pair_avoid_m[c];
        e->group[c] = cfg->pair_group[c];
    }
    for (int k = 0; k < e->n_sub; k++) {
        for (int o = 0; o < cfg->obstacles; o++) {
            e->x_m[k * e->n_bodies + first_obstacle + o] = cfg->obstacle_xy[2 * o];
            e->y_m[k * e->n_bodies + first_obstacle + o] = cfg->obstacle_xy[2 * o + 1];
        }
    }
    e->target_xy[0] = cfg->target_xy[0];
    e->target_xy[1] = cfg->target_xy[1];
    memcpy(e->target_state, cfg->target_state, sizeof e->target_state);
    for (int g = 0; g < 3; g++) {
        e->monitor_min[g] = (double)INFINITY;
    }
    if (hil_lockstep_init(e->ls) != CS_OK) {
        return CS_ERR_STATE;
    }
    for (int i = 0; i < e->n; i++) {
        e->robot[i].transport = ROBOT_DOWN;
        e->robot[i].endpoint = cfg->endpoint[i];
        e->robot_outputs[4 * i + 3] = 1.0;
    }
    /* The world at time 0 (World.__init__): its contact check over one sub-step, then the monitor's first update
       (Simulation._setup). Row 0 of the sub-step buffers holds it. */
    const double *pose = pose_now(e);
    for (int i = 0; i < e->n; i++) {
        e->x_m[i] = pose[3 * i];
        e->y_m[i] = pose[3 * i + 1];
    }
    if (target) {
        e->x_m[e->n] = e->target_xy[0];
        e->y_m[e->n] = e->target_xy[1];
    }
    e->times[0] = 0.0;
    const int status = check_contacts(e, 1);
    return status == CS_OK ? monitor_update(e) : status;
}

int hil_engine_outputs(void *mem, hil_engine_outputs_t *out) {
    engine_t *e = engine_of(mem);
    if (e == NULL || out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    out->counts = e->counts;
    out->records = e->records;
    out->fixes = e->fixes;
    out->contacts = e->contacts;
    out->violations = e->violations;
    out->failsafes = e->failsafes;
    memcpy(out->capacity, e->capacity, sizeof e->capacity);
    out->monitor = e->monitor_min;
    out->robot_outputs = e->robot_outputs;
    out->timing = e->timing;
    out->state = e->state;
    return CS_OK;
}

/* A new boot of robot index on transport (Simulation.restart_robot: a fresh _Robot). */
static void reset_robot(engine_t *e, int index, int transport) {
    robot_t *r = &e->robot[index];
    r->transport = transport;
    r->radio_read_fd = r->radio_write_fd = r->can_fd = -1;
    r->lib = NULL;
    r->radio_rx_total = r->radio_tx_total = r->can_rx_total = r->can_tx_total = 0u;
    r->gyro_radps = r->compass_rad = 0.0;
    r->enc_left = r->enc_right = 0;
    r->duty[0] = r->duty[1] = 0.0;
    r->status = 0u;
    r->failsafe_seen_clear = false;
    r->has_fix = false;
    r->rx_count = r->tx_count = 0u;
    r->pending_length = 0u;
    double *o = e->robot_outputs + 4 * index;
    o[0] = o[1] = o[2] = 0.0;
    o[3] = transport == ROBOT_DOWN ? 1.0 : 0.0;
}

int hil_engine_attach_fds(void *mem, int index, int hil_read_fd, int hil_write_fd, int radio_read_fd,
                          int radio_write_fd, int can_fd) {
    engine_t *e = engine_of(mem);
    if (e == NULL || index < 0 || index >= e->n || e->phase != PHASE_IDLE) {
        return CS_ERR_ARGUMENT;
    }
    const bool serial = e->cfg.link == HIL_ENGINE_LINK_SERIAL;
    if ((serial && (radio_read_fd < 0 || radio_write_fd < 0)) || (!serial && can_fd < 0) ||
        hil_lockstep_attach(e->ls, index, hil_read_fd, hil_write_fd) != CS_OK) {
        return CS_ERR_ARGUMENT;
    }
    reset_robot(e, index, ROBOT_FD);
    robot_t *r = &e->robot[index];
    r->radio_read_fd = radio_read_fd;
    r->radio_write_fd = radio_write_fd;
    r->can_fd = can_fd;
    return CS_OK;
}

int hil_engine_attach_lib(void *mem, int index, void *robot) {
    engine_t *e = engine_of(mem);
    if (e == NULL || robot == NULL || index < 0 || index >= e->n || e->phase != PHASE_IDLE) {
        return CS_ERR_ARGUMENT;
    }
    (void)hil_lockstep_detach(e->ls, index); /* a valid index: a fresh sender and parser, no descriptors */
    reset_robot(e, index, ROBOT_LIB);
    e->robot[index].lib = robot;
    return CS_OK;
}

int hil_engine_attach_duties(void *mem, int index, double left_duty, double right_duty) {
    engine_t *e = engine_of(mem);
    if (e == NULL || index < 0 || index >= e->n || e->phase != PHASE_IDLE || !(left_duty >= -1.0 &&
        left_duty <= 1.0) || !(right_duty >= -1.0 && right_duty <= 1.0)) {
        return CS_ERR_ARGUMENT;
    }
    (void)hil_lockstep_detach(e->ls, index); /* a valid index */
    reset_robot(e, index, ROBOT_SCRIPTED);
    e->robot[index].duty[0] = left_duty;
    e->robot[index].duty[1] = right_duty;
    e->robot_outputs[4 * index] = left_duty;
    e->robot_outputs[4 * index + 1] = right_duty;
    return CS_OK;
}

int hil_engine_detach(void *mem, int index) {
    engine_t *e = engine_of(mem);
    /* Mid-tick only after a failed call: the run is ending, and its firmware's descriptors are about to close. */
    if (e == NULL || index < 0 || index >= e->n || (e->phase != PHASE_IDLE && e->err_code == CS_OK)) {
        return CS_ERR_ARGUMENT;
    }
    (void)hil_lockstep_detach(e->ls, index); /* a valid index */
    robot_t *r = &e->robot[index];
    r->transport = ROBOT_DOWN;
    r->duty[0] = r->duty[1] = 0.0;  /* its status stays the last one reported (Simulation.kill_robot) */
    r->radio_read_fd = r->radio_write_fd = r->can_fd = -1;
    r->lib = NULL;
    e->robot_outputs[4 * index] = e->robot_outputs[4 * index + 1] = 0.0;
    e->robot_outputs[4 * index + 3] = 1.0;
    return CS_OK;
}

int hil_engine_block_fixes(void *mem, uint64_t robot_mask, int target) {
    engine_t *e = engine_of(mem);
    if (e == NULL) {
        return CS_ERR_ARGUMENT;
    }
    e->block_mask = robot_mask;
    e->block_target = target != 0;
    return CS_OK;
}

int hil_engine_plan_target(void *mem, int count, const double *positions, const double *end_xy) {
    engine_t *e = engine_of(mem);
    if (e == NULL || count < 0 || (count > 0 && (positions == NULL || end_xy == NULL))) {
        return CS_ERR_ARGUMENT;
    }
    if (e->cfg.target_kind != HIL_ENGINE_TARGET_PLANNED) {
        return CS_ERR_STATE;
    }
    const int cap = e->cfg.target_plan_steps;
    if (count > cap - e->plan_count) {
        return CS_ERR_CAPACITY;
    }
    const size_t step = 2u * (size_t)e->n_sub;
    for (int i = 0; i < count; i++) {
        const int slot = (e->plan_start + e->plan_count + i) % cap;
        memcpy(e->plan_positions + (size_t)slot * step, positions + (size_t)i * step, step * sizeof(double));
        e->plan_end[2 * slot] = end_xy[2 * i];
        e->plan_end[2 * slot + 1] = end_xy[2 * i + 1];
    }
    e->plan_count += count;
    return CS_OK;
}

int hil_engine_target_planned(const void *mem) {
    const engine_t *e = engine_of_const(mem);
    return e == NULL ? CS_ERR_ARGUMENT : e->plan_count;
}

/* ---------- a robot's process: bounded writes and reads on its non-blocking descriptors ---------- */

static int wait_fd(int fd, short events, int64_t deadline_ms) {
    const int64_t left = deadline_ms - now_ms();
    if (left <= 0) {
        return CS_ERR_TIMEOUT;
    }
    struct pollfd p = {fd, events, 0};
    const int r = poll(&p, 1, left > 0x7FFFFFFF ? 0x7FFFFFFF : (int)left);
    return r > 0 ? CS_OK : (r == 0 ? CS_ERR_TIMEOUT : (errno == EINTR ? CS_OK : CS_ERR_IO));
}

/* The robot's next want radio bytes into r->tx (bytes read beyond them wait in r->pending). */
static int read_radio(engine_t *e, int index, uint32_t want, int64_t deadline_ms) {
    robot_t *r = &e->robot[index];
    if (want > TX_RADIO_BYTES) {
        return fail(e, index, HIL_FAIL_RADIO_READ, CS_ERR_CAPACITY, (int64_t)want);
    }
    for (int pass = 0; pass < MAX_WAIT_PASSES && r->pending_length < want; pass++) {
        const ssize_t n = read(r->radio_read_fd, r->pending + r->pending_length, PENDING_BYTES - r->pending_length);
        if (n > 0) {
            r->pending_length += (size_t)n;
            continue;
        }
        if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
            return fail(e, index, HIL_FAIL_RADIO_READ, CS_ERR_CLOSED, (int64_t)(want - r->pending_length));
        }
        if (wait_fd(r->radio_read_fd, POLLIN, deadline_ms) == CS_ERR_TIMEOUT) {
            return fail(e, index, HIL_FAIL_RADIO_READ, CS_ERR_TIMEOUT, (int64_t)(want - r->pending_length));
        }
    }
    if (r->pending_length < want) {
        return fail(e, index, HIL_FAIL_RADIO_READ, CS_ERR_TIMEOUT, (int64_t)(want - r->pending_length));
    }
    memcpy(r->tx, r->pending, want);
    memmove(r->pending, r->pending + want, r->pending_length - want);
    r->pending_length -= want;
    r->tx_count = want;
    return CS_OK;
}

static int read_frames(engine_t *e, int index, uint32_t want, int64_t deadline_ms) {
    robot_t *r = &e->robot[index];
    if (want > TX_CAN_FRAMES) {
        return fail(e, index, HIL_FAIL_CAN_READ, CS_ERR_CAPACITY, (int64_t)want);
    }
    r->tx_count = 0u;
    uint8_t raw[128];
    for (int pass = 0; pass < MAX_WAIT_PASSES && r->tx_count < want; pass++) {
        const ssize_t n = recv(r->can_fd, raw, sizeof raw, 0);
        if (n > 0) {
            const size_t length = (size_t)n < HIL_CANBUS_DATAGRAM_BYTES ? (size_t)n : HIL_CANBUS_DATAGRAM_BYTES;
            memcpy(r->tx + r->tx_count * HIL_CANBUS_DATAGRAM_BYTES, raw, length);
            /* a longer datagram is malformed whatever its first 72 bytes: 0 marks it for the bus to count */
            r->tx_lengths[r->tx_count] = (size_t)n <= HIL_CANBUS_DATAGRAM_BYTES ? (uint8_t)n : 0u;
            r->tx_count++;
            continue;
        }
        if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
            return fail(e, index, HIL_FAIL_CAN_READ, CS_ERR_CLOSED, (int64_t)(want - r->tx_count));
        }
        if (wait_fd(r->can_fd, POLLIN, deadline_ms) == CS_ERR_TIMEOUT) {
            return fail(e, index, HIL_FAIL_CAN_READ, CS_ERR_TIMEOUT, (int64_t)(want - r->tx_count));
        }
    }
    return r->tx_count == want ? CS_OK : fail(e, index, HIL_FAIL_CAN_READ, CS_ERR_TIMEOUT,
                                              (int64_t)(want - r->tx_count));
}

/* ---------- the tick ---------- */

static int sample_sensors(engine_t *e) {
    hil_sensor_frame_t frame = {0u, e->enc_l, e->enc_r, e->gyro, e->compass, e->frame_fixes, 0};
    const int status = hil_sensors_poll(e->cfg.sensors, e->t_us, pose_now(e), e->bank[e->now_bank][1],
                                        e->bank[e->now_bank][0], e->cfg.wheel_radius_m, e->cfg.track_width_m,
                                        e->target_xy[0], e->target_xy[1], &frame);
    if (status != CS_OK) {
        return fail(e, -1, HIL_FAIL_SENSORS, status, 0);
    }
    for (int i = 0; i < e->n; i++) {
        robot_t *r = &e->robot[i];
        if ((frame.due & HIL_SENSORS_DUE_ENCODER) != 0u) {
            r->enc_left = e->enc_l[i];
            r->enc_right = e->enc_r[i];
        }
        if ((frame.due & HIL_SENSORS_DUE_GYRO) != 0u) {
            r->gyro_radps = e->gyro[i];
        }
        if ((frame.due & HIL_SENSORS_DUE_COMPASS) != 0u) {
            r->compass_rad = e->compass[i];
        }
        r->has_fix = false;
    }
    for (int f = 0; f < frame.fix_count; f++) {
        const double *fix = e->frame_fixes + (size_t)f * HIL_SENSORS_FIX_FIELDS;
        const int tag = (int)fix[2];
        const bool blocked = tag < 0 ? e->block_target : (tag < 64 && ((e->block_mask >> tag) & 1u) != 0u);
        if (blocked) {
            continue; /* a fault's outage: not measured for anyone, as if it never came */
        }
        if (e->counts[HIL_OUT_FIXES] >= e->capacity[HIL_OUT_FIXES]) {
            return fail(e, -1, HIL_FAIL_SENSORS, CS_ERR_CAPACITY, 0);
        }
        memcpy(e->fixes + e->counts[HIL_OUT_FIXES]++ * HIL_ENGINE_FIX_FIELDS, fix,
               HIL_ENGINE_FIX_FIELDS * sizeof(double));
        if (tag >= 0 && tag < e->n) {
            e->robot[tag].has_fix = true;  /* the last fix of the tick goes into the step */
            e->robot[tag].fix_xy[0] = fix[3];
            e->robot[tag].fix_xy[1] = fix[4];
        }
    }
    return CS_OK;
}

/* What the medium delivered to each robot by t, written to its firmware (dropped while it is down). */
static int deliver(engine_t *e, double t_s, int64_t deadline_ms) {
    const bool serial = e->cfg.link == HIL_ENGINE_LINK_SERIAL;
    for (int i = 0; i < e->n; i++) {
        robot_t *r = &e->robot[i];
        r->rx_count = 0u;
        int got;
        if (serial) {
            got = hil_radio_receive(e->cfg.radio, r->endpoint, t_s, r->rx, (size_t)e->cfg.radio_inbox_bytes);
        } else {
            got = hil_canbus_receive(e->cfg.canbus, r->endpoint, t_s, r->rx, r->rx_lengths,
                                     (size_t)e->cfg.can_inbox_frames);
        }
        if (got < 0) {
            return fail(e, i, HIL_FAIL_MEDIUM, got, 0);
        }
        if (r->transport == ROBOT_DOWN || r->transport == ROBOT_SCRIPTED || got == 0) {
            continue; /* nobody listens: dropped */
        }
        r->rx_count = (size_t)got;
        if (serial) {
            if (r->transport == ROBOT_FD) {
                const int w = hil_write_all(r->radio_write_fd, r->rx, r->rx_count, (uint64_t)deadline_ms);
                if (w != CS_OK) {
                    return fail(e, i, HIL_FAIL_RADIO_WRITE, w, 0);
                }
            }
            r->radio_rx_total += (uint32_t)r->rx_count;
        } else {
            for (size_t k = 0; k < r->rx_count; k++) {
                if (r->transport == ROBOT_FD) {
                    const int w = hil_write_all(r->can_fd, r->rx + k * HIL_CANBUS_DATAGRAM_BYTES, r->rx_lengths[k],
                                                (uint64_t)deadline_ms);
                    if (w != CS_OK) {
                        return fail(e, i, HIL_FAIL_CAN_WRITE, w, 0);
                    }
                }
                r->can_rx_total++;
            }
        }
    }
    return CS_OK;
}

static int step_robots(engine_t *e) {
    bool any_fd = false;
    for (int i = 0; i < e->n; i++) {
        const robot_t *r = &e->robot[i];
        double *s = e->samples + (size_t)i * HIL_SAMPLE_FIELDS;
        s[0] = (double)e->t_us;
        s[1] = (double)r->enc_left;
        s[2] = (double)r->enc_right;
        s[3] = r->gyro_radps;
        s[4] = r->compass_rad;
        s[5] = r->has_fix ? r->fix_xy[0] : 0.0;
        s[6] = r->has_fix ? r->fix_xy[1] : 0.0;
        s[7] = r->has_fix ? 1.0 : 0.0;
        s[8] = (double)r->radio_rx_total;
        s[9] = (double)r->can_rx_total;
        any_fd = any_fd || r->transport == ROBOT_FD;
    }
    if (any_fd) {
        int failed = -1;
        const int status = hil_lockstep_send(e->ls, e->samples, e->cfg.timeout_ms, &failed);
        if (status != CS_OK) {
            return fail(e, failed, HIL_FAIL_HIL_SEND, status, 0);
        }
    }
    for (int i = 0; i < e->n; i++) {
        robot_t *r = &e->robot[i];
        if (r->transport != ROBOT_LIB) {
            continue;
        }
        const int length = hil_lockstep_encode(e->ls, i, e->samples + (size_t)i * HIL_SAMPLE_FIELDS, e->frame,
                                               sizeof e->frame);
        if (length <= 0) {
            return fail(e, i, HIL_FAIL_HIL_SEND, length < 0 ? length : CS_ERR_IO, 0);
        }
        const bool serial = e->cfg.link == HIL_ENGINE_LINK_SERIAL;
        const int stepped = cs_lib_robot_step(r->lib, e->frame, (size_t)length, r->rx, serial ? r->rx_count : 0u,
                                              r->rx, r->rx_lengths, serial ? 0u : r->rx_count);
        if (stepped != 1) {
            return fail(e, i, HIL_FAIL_LIB_STEP, stepped < 0 ? stepped : CS_ERR_PROTOCOL, 0);
        }
        double *row = e->answers + (size_t)i * HIL_ACTUATOR_FIELDS;
        const int answers = hil_lockstep_feed(e->ls, i, r->lib->answer, r->lib->answer_length, row, 1u);
        if (answers != 1) {
            return fail(e, i, HIL_FAIL_COLLECT, CS_ERR_PROTOCOL, -1);
        }
        if (row[0] != (double)e->t_us) {
            return fail(e, i, HIL_FAIL_COLLECT, CS_ERR_PROTOCOL, (int64_t)row[0]);
        }
    }
    return CS_OK;
}

int hil_engine_begin_tick(void *mem) {
    engine_t *e = engine_of(mem);
    if (e == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (e->phase != PHASE_IDLE) {
        return CS_ERR_STATE;
    }
    const double t_s = (double)e->t_us / 1e6;
    const double c0 = now_s();
    int status = sample_sensors(e);
    const double c1 = now_s();
    if (status == CS_OK) {
        status = deliver(e, t_s, now_ms() + e->cfg.timeout_ms);
    }
    const double c2 = now_s();
    if (status == CS_OK) {
        status = step_robots(e);
    }
    const double c3 = now_s();
    /* While the robots' processes compute: the book-keeping of the last world step. */
    if (status == CS_OK && e->ticks_begun > 0) {
        status = monitor_update(e);
        status = status == CS_OK ? record_row(e) : status;
    }
    e->timing[HIL_TIME_SENSORS] += c1 - c0;
    e->timing[HIL_TIME_DELIVER] += c2 - c1;
    e->timing[HIL_TIME_FIRMWARE] += c3 - c2;
    e->timing[HIL_TIME_WORLD] += now_s() - c3;
    if (status != CS_OK) {
        return status;
    }
    e->phase = PHASE_BEGUN;
    e->ticks_begun++;
    e->state[1] = (double)e->ticks_begun;
    return CS_OK;
}

/* Simulation._note_status: a failsafe entered after the robot had left it once. */
static int note_status(engine_t *e, int index, uint32_t status) {
    robot_t *r = &e->robot[index];
    const bool failsafe = (status & CS_ROBOT_STATUS_FAILSAFE) != 0u;
    if (!failsafe) {
        r->failsafe_seen_clear = true;
    } else if (r->failsafe_seen_clear && (r->status & CS_ROBOT_STATUS_FAILSAFE) == 0u) {
        if (e->counts[HIL_OUT_FAILSAFES] >= e->capacity[HIL_OUT_FAILSAFES]) {
            return fail(e, index, HIL_FAIL_WORLD, CS_ERR_CAPACITY, 0);
        }
        double *row = e->failsafes + e->counts[HIL_OUT_FAILSAFES]++ * HIL_ENGINE_FAILSAFE_FIELDS;
        row[0] = (double)e->t_us / 1e6;
        row[1] = (double)index;
    }
    r->status = status;
    return CS_OK;
}

static double duty_of(double value) {
    return isfinite(value) ? (value < -1.0 ? -1.0 : (value > 1.0 ? 1.0 : value)) : 0.0;
}

/* Simulation._take_outputs: the duties, the status, and what the robot sent, into the medium at t. */
static int take_outputs(engine_t *e, int index, double t_s, int64_t deadline_ms) {
    robot_t *r = &e->robot[index];
    const double *row = e->answers + (size_t)index * HIL_ACTUATOR_FIELDS;
    r->duty[0] = duty_of(row[1]);
    r->duty[1] = duty_of(row[2]);
    int status = note_status(e, index, (uint32_t)row[3]);
    if (status != CS_OK) {
        return status;
    }
    r->tx_count = 0u;
    if (e->cfg.link == HIL_ENGINE_LINK_SERIAL) {
        const uint32_t want = (uint32_t)row[4] - r->radio_tx_total;
        if (r->transport == ROBOT_FD) {
            status = read_radio(e, index, want, deadline_ms);
        } else if (r->lib->radio_out_length != want) {
            const int64_t missing = (int64_t)want - (int64_t)r->lib->radio_out_length;
            status = fail(e, index, HIL_FAIL_RADIO_READ, CS_ERR_PROTOCOL, missing);
        } else {
            memcpy(r->tx, r->lib->radio_out, want);
            r->tx_count = want;
        }
        if (status != CS_OK) {
            return status;
        }
        r->radio_tx_total += want;
        if (want > 0u) {
            const int pushed = hil_radio_push(e->cfg.radio, r->endpoint, r->tx, want, t_s);
            if (pushed < 0) {
                return fail(e, index, HIL_FAIL_MEDIUM, pushed, 0);
            }
        }
    } else {
        const uint32_t want = (uint32_t)row[5] - r->can_tx_total;
        if (r->transport == ROBOT_FD) {
            status = read_frames(e, index, want, deadline_ms);
        } else if (r->lib->can_out_count != want) {
            const int64_t missing = (int64_t)want - (int64_t)r->lib->can_out_count;
            status = fail(e, index, HIL_FAIL_CAN_READ, CS_ERR_PROTOCOL, missing);
        } else {
            memcpy(r->tx, r->lib->can_out, (size_t)want * HIL_CANBUS_DATAGRAM_BYTES);
            memset(r->tx_lengths, (int)HIL_CANBUS_DATAGRAM_BYTES, want);
            r->tx_count = want;
        }
        if (status != CS_OK) {
            return status;
        }
        for (size_t k = 0; k < r->tx_count; k++) {
            const int pushed = hil_canbus_push(e->cfg.canbus, r->endpoint, r->tx + k * HIL_CANBUS_DATAGRAM_BYTES,
                                               r->tx_lengths[k] == 0u ? HIL_CANBUS_DATAGRAM_BYTES + 1u
                                                                      : r->tx_lengths[k], t_s);
            if (pushed < 0) {
                return fail(e, index, HIL_FAIL_MEDIUM, pushed, 0);
            }
            r->can_tx_total++;
        }
    }
    double *o = e->robot_outputs + 4 * index;
    o[0] = r->duty[0];
    o[1] = r->duty[1];
    o[2] = (double)r->status;
    return CS_OK;
}

int hil_engine_collect(void *mem) {
    engine_t *e = engine_of(mem);
    if (e == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (e->phase != PHASE_BEGUN) {
        return CS_ERR_STATE;
    }
    const double t_s = (double)e->t_us / 1e6;
    const double c0 = now_s();
    int failed = -1;
    int status = hil_lockstep_collect(e->ls, (uint64_t)e->t_us, e->cfg.timeout_ms, e->answers, &failed);
    if (status != CS_OK) {
        const int64_t answered = failed >= 0 ? (int64_t)e->answers[(size_t)failed * HIL_ACTUATOR_FIELDS] : 0;
        e->timing[HIL_TIME_FIRMWARE] += now_s() - c0;
        return fail(e, failed, HIL_FAIL_COLLECT, status, answered);
    }
    const double c1 = now_s();
    const int64_t deadline_ms = now_ms() + e->cfg.timeout_ms;
    for (int i = 0; i < e->n && status == CS_OK; i++) {
        if (e->robot[i].transport == ROBOT_FD || e->robot[i].transport == ROBOT_LIB) {
            status = take_outputs(e, i, t_s, deadline_ms);
        } else {
            e->robot[i].tx_count = 0u;
        }
    }
    e->timing[HIL_TIME_FIRMWARE] += c1 - c0;
    e->timing[HIL_TIME_OUTPUTS] += now_s() - c1;
    if (status == CS_OK) {
        e->phase = PHASE_COLLECTED;
    }
    return status;
}

int hil_engine_step_world(void *mem) {
    engine_t *e = engine_of(mem);
    if (e == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (e->phase != PHASE_COLLECTED) {
        return CS_ERR_STATE;
    }
    const double c0 = now_s();
    const int n = e->n;
    const hil_engine_config_t *c = &e->cfg;
    for (int i = 0; i < n; i++) {
        e->duty[2 * i] = e->robot[i].duty[0];     /* zero for a robot that is down */
        e->duty[2 * i + 1] = e->robot[i].duty[1];
    }
    const int64_t t0_us = e->t_us;
    double *const *now = e->bank[e->now_bank];
    double *const *after = e->bank[1 - e->now_bank];
    if (c->target_kind == HIL_ENGINE_TARGET_EVASIVE) {
        for (int i = 0; i < n; i++) {  /* the robots at the start of sub-step 0 */
            e->before[2 * i] = now[2][3 * i];
            e->before[2 * i + 1] = now[2][3 * i + 1];
        }
    }
    if (c->target_kind == HIL_ENGINE_TARGET_PLANNED && e->plan_count == 0) {
        return fail(e, -1, HIL_FAIL_TARGET, CS_ERR_STATE, 0);
    }
    const int status = hil_world_substeps(n, e->n_sub, e->n_bodies, c->h_s, e->weights, c->decay_n,
                                          c->max_wheel_speed_radps, c->wheel_radius_m, c->track_width_m, e->duty,
                                          now[0], now[1], now[2], after[0], after[1], after[2], e->x_m, e->y_m);
    if (status != CS_OK) {
        return fail(e, -1, HIL_FAIL_WORLD, status, 0);
    }
    for (int k = 0; k < e->n_sub; k++) {  /* World.step: from the integer clock */
        e->times[k] = ((double)t0_us + e->sub_offsets_us[k]) / 1e6;
    }
    const int col = n;  /* the target's body column */
    if (c->target_kind == HIL_ENGINE_TARGET_PLANNED) {
        const double *pos = e->plan_positions + (size_t)e->plan_start * 2u * (size_t)e->n_sub;
        for (int k = 0; k < e->n_sub; k++) {
            e->x_m[k * e->n_bodies + col] = pos[2 * k];
            e->y_m[k * e->n_bodies + col] = pos[2 * k + 1];
        }
        e->target_xy[0] = e->plan_end[2 * e->plan_start];
        e->target_xy[1] = e->plan_end[2 * e->plan_start + 1];
        e->plan_start = (e->plan_start + 1) % c->target_plan_steps;
        e->plan_count--;
    } else if (c->target_kind == HIL_ENGINE_TARGET_EVASIVE) {
        for (int k = 1; k < e->n_sub; k++) {  /* sub-step k starts where sub-step k - 1 ended */
            for (int i = 0; i < n; i++) {
                e->before[((size_t)k * (size_t)n + (size_t)i) * 2u] = e->x_m[(k - 1) * e->n_bodies + i];
                e->before[((size_t)k * (size_t)n + (size_t)i) * 2u + 1u] = e->y_m[(k - 1) * e->n_bodies + i];
            }
        }
        (void)hil_evasive_advance_substeps(e->target_state, c->target_params, (double)t0_us / 1e6, e->times,
                                           e->n_sub, e->before, n, e->target_out); /* valid arguments */
        for (int k = 0; k < e->n_sub; k++) {
            e->x_m[k * e->n_bodies + col] = e->target_out[2 * k];
            e->y_m[k * e->n_bodies + col] = e->target_out[2 * k + 1];
        }
        e->target_xy[0] = e->target_state[0];
        e->target_xy[1] = e->target_state[1];
    }
    e->now_bank = 1 - e->now_bank;
    e->t_us = t0_us + c->tick_us;
    e->state[0] = (double)e->t_us;
    const int contacts = check_contacts(e, e->n_sub);
    e->timing[HIL_TIME_WORLD] += now_s() - c0;
    if (contacts != CS_OK) {
        return contacts;
    }
    e->phase = PHASE_IDLE;
    return CS_OK;
}

int hil_engine_advance(void *mem, int ticks) {
    engine_t *e = engine_of(mem);
    if (e == NULL || ticks < 0 || ticks > e->cfg.output_ticks) {
        return CS_ERR_ARGUMENT;
    }
    for (int k = 0; k < ticks; k++) {
        if (k > 0) {
            const int begun = hil_engine_begin_tick(mem);
            if (begun != CS_OK) {
                return begun;
            }
        }
        int status = e->phase == PHASE_BEGUN ? hil_engine_collect(mem) : CS_OK;
        status = status == CS_OK ? hil_engine_step_world(mem) : status;
        if (status != CS_OK) {
            return status;
        }
    }
    const int begun = ticks > 0 ? hil_engine_begin_tick(mem) : CS_OK;
    return begun == CS_OK ? ticks : begun;
}

int hil_engine_finish(void *mem) {
    engine_t *e = engine_of(mem);
    if (e == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const int status = monitor_update(e);
    return status == CS_OK ? record_row(e) : status;
}

int hil_engine_error(const void *mem, int *robot, int *kind, int64_t *detail) {
    const engine_t *e = engine_of_const(mem);
    if (e == NULL || robot == NULL || kind == NULL || detail == NULL) {
        return CS_ERR_ARGUMENT;
    }
    *robot = e->err_kind == HIL_FAIL_NONE ? -1 : e->err_robot;
    *kind = e->err_kind;
    *detail = e->err_detail;
    return e->err_code;
}

static int tick_bytes(const void *mem, int index, bool sent, const uint8_t **data, const uint8_t **lengths,
                      size_t *count) {
    const engine_t *e = engine_of_const(mem);
    if (e == NULL || index < 0 || index >= e->n || data == NULL || lengths == NULL || count == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const robot_t *r = &e->robot[index];
    *data = sent ? r->tx : r->rx;
    *lengths = sent ? r->tx_lengths : r->rx_lengths;
    *count = sent ? r->tx_count : r->rx_count;
    return CS_OK;
}

int hil_engine_delivered(const void *mem, int index, const uint8_t **data, const uint8_t **lengths,
                         size_t *count) {
    return tick_bytes(mem, index, false, data, lengths, count);
}

int hil_engine_sent(const void *mem, int index, const uint8_t **data, const uint8_t **lengths, size_t *count) {
    return tick_bytes(mem, index, true, data, lengths, count);
}

int hil_engine_world(const void *mem, double *poses, double *wheel_radps, double *target) {
    const engine_t *e = engine_of_const(mem);
    if (e == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (poses != NULL) {
        memcpy(poses, e->bank[e->now_bank][2], 3u * (size_t)e->n * sizeof(double));
    }
    if (wheel_radps != NULL) {
        memcpy(wheel_radps, e->bank[e->now_bank][0], 2u * (size_t)e->n * sizeof(double));
    }
    if (target != NULL) {
        target[0] = e->target_xy[0];
        target[1] = e->target_xy[1];
        target[2] = e->target_state[2];
        target[3] = e->target_state[3];
    }
    return CS_OK;
}
