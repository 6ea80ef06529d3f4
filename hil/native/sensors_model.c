/// clusterspace HIL native core: the sensors (see sensors_model.h; the model is hil/model/sensors.py's).
#include "sensors_model.h"

#include <math.h>
#include <string.h>

#include "layout.h"

#define PI HIL_PI
#define AVAIL_EPS_S 1e-9           /* Sensors.poll: a fix is available when t_avail_s <= t + 1e-9 */

typedef struct {
    double t_s;
    double t_avail_s;
    int tag;
    double x_m;
    double y_m;
    bool outlier;
} fix_t;

typedef struct {
    hil_sensors_config_t cfg;
    int tags;
    double *bias;           /* [robots] */
    double gyro_last_t_s;
    /* planned polls: a ring of flags and one ring of draws per kind */
    uint8_t *flags;
    int flags_start, flags_count;
    double *gyro_draws;     /* plan_polls * 2 * robots */
    int gyro_start, gyro_count;     /* in rows */
    double *compass_draws;  /* plan_polls * robots */
    int compass_start, compass_count;
    double *uwb_draws;      /* plan_polls * 4 * tags */
    int uwb_start, uwb_count;
    fix_t pending[HIL_SENSORS_MAX_PENDING];
    int pending_start, pending_count;
    double counters[HIL_SENSORS_COUNTER_FIELDS];
    /* poll_arrays' frame */
    int64_t *enc_l, *enc_r;
    double *gyro, *compass, *fixes;
} sensors_t;

enum { C_FIXES, C_DROPOUTS, C_OUTLIERS };

static bool valid_config(const hil_sensors_config_t *c) {
    return c != NULL && c->robots >= 1 && c->robots <= HIL_SENSORS_MAX_ROBOTS && (c->has_target == 0 ||
           c->has_target == 1) && c->plan_polls >= 1 && c->plan_polls <= (1 << 20) &&
           c->encoder_counts_per_rev > 0 && c->world_counts_per_rev > 0 && c->uwb_latency_us >= 0;
}

static size_t layout(const hil_sensors_config_t *c, uint8_t *base, sensors_t **out) {
    hil_layout_t l;
    hil_layout_begin(&l, base);
    sensors_t *s = hil_layout_take(&l, sizeof(sensors_t));
    const size_t n = (size_t)c->robots;
    const size_t tags = n + (size_t)c->has_target;
    const size_t polls = (size_t)c->plan_polls;
    double *bias = hil_layout_take(&l, n * sizeof(double));
    uint8_t *flags = hil_layout_take(&l, polls);
    double *gyro_draws = hil_layout_take(&l, polls * 2u * n * sizeof(double));
    double *compass_draws = hil_layout_take(&l, polls * n * sizeof(double));
    double *uwb_draws = hil_layout_take(&l, polls * 4u * tags * sizeof(double));
    int64_t *enc = hil_layout_take(&l, 2u * n * sizeof(int64_t));
    double *readings = hil_layout_take(&l, 2u * n * sizeof(double));
    double *fixes = hil_layout_take(&l, (size_t)HIL_SENSORS_MAX_PENDING * HIL_SENSORS_FIX_FIELDS * sizeof(double));
    if (s != NULL) {
        s->bias = bias;
        s->flags = flags;
        s->gyro_draws = gyro_draws;
        s->compass_draws = compass_draws;
        s->uwb_draws = uwb_draws;
        s->enc_l = enc;
        s->enc_r = enc + n;
        s->gyro = readings;
        s->compass = readings + n;
        s->fixes = fixes;
    }
    *out = s;
    return hil_layout_size(&l);
}

size_t hil_sensors_sizeof(const hil_sensors_config_t *cfg) {
    sensors_t *unused = NULL;
    return valid_config(cfg) ? layout(cfg, NULL, &unused) : 0u;
}

int hil_sensors_init(void *mem, size_t size, const hil_sensors_config_t *cfg, const double *gyro_bias_radps) {
    if (mem == NULL || gyro_bias_radps == NULL || !valid_config(cfg)) {
        return CS_ERR_ARGUMENT;
    }
    const size_t need = hil_sensors_sizeof(cfg);
    if (size < need) {
        return CS_ERR_CAPACITY;
    }
    memset(mem, 0, need);
    sensors_t *s = NULL;
    (void)layout(cfg, mem, &s); /* the size was checked above */
    s->cfg = *cfg;
    s->tags = cfg->robots + cfg->has_target;
    memcpy(s->bias, gyro_bias_radps, (size_t)cfg->robots * sizeof(double));
    return CS_OK;
}

static sensors_t *sensors_of(void *mem) {
    return mem == NULL ? NULL : hil_layout_first(mem);
}

/* Appends rows of width doubles to a ring of capacity rows. */
static void ring_put(double *ring, int capacity, int width, int start, int count, const double *rows, int n) {
    for (int i = 0; i < n; i++) {
        const int slot = (start + count + i) % capacity;
        memcpy(ring + (size_t)slot * (size_t)width, rows + (size_t)i * (size_t)width, (size_t)width * sizeof(double));
    }
}

int hil_sensors_plan(void *mem, int count, const uint8_t *flags, const double *gyro, const double *compass,
                     const double *uwb) {
    sensors_t *s = sensors_of(mem);
    if (s == NULL || count < 0 || (flags == NULL && count > 0)) {
        return CS_ERR_ARGUMENT;
    }
    const int cap = s->cfg.plan_polls;
    if (count > cap - s->flags_count) {
        return CS_ERR_CAPACITY;
    }
    int n_gyro = 0, n_compass = 0, n_uwb = 0;
    for (int i = 0; i < count; i++) {
        n_gyro += (flags[i] & HIL_SENSORS_DUE_GYRO) != 0u ? 1 : 0;
        n_compass += (flags[i] & HIL_SENSORS_DUE_COMPASS) != 0u && s->cfg.compass_noise_std_rad > 0.0 ? 1 : 0;
        n_uwb += (flags[i] & HIL_SENSORS_DUE_UWB) != 0u ? 1 : 0;
    }
    if ((gyro == NULL && n_gyro > 0) || (compass == NULL && n_compass > 0) || (uwb == NULL && n_uwb > 0)) {
        return CS_ERR_ARGUMENT;
    }
    const int n = s->cfg.robots;
    for (int i = 0; i < count; i++) {
        s->flags[(s->flags_start + s->flags_count + i) % cap] = flags[i];
    }
    s->flags_count += count;
    ring_put(s->gyro_draws, cap, 2 * n, s->gyro_start, s->gyro_count, gyro, n_gyro);
    s->gyro_count += n_gyro;
    ring_put(s->compass_draws, cap, n, s->compass_start, s->compass_count, compass, n_compass);
    s->compass_count += n_compass;
    ring_put(s->uwb_draws, cap, 4 * s->tags, s->uwb_start, s->uwb_count, uwb, n_uwb);
    s->uwb_count += n_uwb;
    return CS_OK;
}

int hil_sensors_planned(const void *mem) {
    const sensors_t *s = mem == NULL ? NULL : hil_layout_first_const(mem);
    return s == NULL ? CS_ERR_ARGUMENT : s->flags_count;
}

/* Takes the oldest row of a ring. */
static const double *ring_take(double *ring, int capacity, int width, int *start, int *count) {
    const double *row = ring + (size_t)*start * (size_t)width;
    *start = (*start + 1) % capacity;
    (*count)--;
    return row;
}


static int64_t wrap_int32(int64_t value) {
    /* (value + 2^31) % 2^32 - 2^31 with Python's non-negative remainder */
    const int64_t m = 4294967296LL;
    int64_t r = (value + 2147483648LL) % m;
    r = r < 0 ? r + m : r;
    return r - 2147483648LL;
}

static void read_encoders(const sensors_t *s, const double *wheel_angle_rad, hil_sensor_frame_t *out) {
    const double per_rad = (double)s->cfg.world_counts_per_rev / (2.0 * PI);
    const bool rescale = s->cfg.encoder_counts_per_rev != s->cfg.world_counts_per_rev;
    const double scale = (double)s->cfg.encoder_counts_per_rev / (double)s->cfg.world_counts_per_rev;
    for (int i = 0; i < s->cfg.robots; i++) {
        double left = floor(wheel_angle_rad[2 * i] * per_rad);
        double right = floor(wheel_angle_rad[2 * i + 1] * per_rad);
        if (rescale) {
            left = floor(left * scale);
            right = floor(right * scale);
        }
        out->encoder_left[i] = wrap_int32((int64_t)left);
        out->encoder_right[i] = wrap_int32((int64_t)right);
    }
}

static void read_gyros(sensors_t *s, double t_s, const double *wheel_radps, double radius_m, double track_m,
                       hil_sensor_frame_t *out) {
    const int n = s->cfg.robots;
    const double gap = t_s - s->gyro_last_t_s;
    const double dt = gap >= 0.0 ? gap : 0.0;
    s->gyro_last_t_s = t_s;
    const double *row = ring_take(s->gyro_draws, s->cfg.plan_polls, 2 * n, &s->gyro_start, &s->gyro_count);
    if (dt > 0.0) {
        const double step = s->cfg.gyro_walk_radps_per_sqrt_s * sqrt(dt);
        for (int i = 0; i < n; i++) {
            s->bias[i] = s->bias[i] + step * row[i];
        }
    }
    for (int i = 0; i < n; i++) {
        const double yaw = radius_m * (wheel_radps[2 * i + 1] - wheel_radps[2 * i]) / track_m;
        out->gyro_radps[i] = yaw + s->bias[i] + s->cfg.gyro_noise_std_radps * row[n + i];
    }
}

static void read_compasses(sensors_t *s, const double *poses, hil_sensor_frame_t *out) {
    const int n = s->cfg.robots;
    const double *noise = NULL;
    if (s->cfg.compass_noise_std_rad > 0.0) {
        noise = ring_take(s->compass_draws, s->cfg.plan_polls, n, &s->compass_start, &s->compass_count);
    }
    for (int i = 0; i < n; i++) {
        const double z = noise != NULL ? noise[i] : 0.0;
        out->compass_rad[i] = hil_wrap_pi(poses[3 * i + 2] + s->cfg.compass_offset_rad + z);
    }
}

static int measure_uwb(sensors_t *s, int64_t t_us, const double *poses, double target_x_m, double target_y_m) {
    const hil_sensors_config_t *c = &s->cfg;
    const double t_s = (double)t_us / 1e6;
    const double t_avail_s = (double)(t_us + c->uwb_latency_us) / 1e6;
    const double *draws = ring_take(s->uwb_draws, c->plan_polls, 4 * s->tags, &s->uwb_start, &s->uwb_count);
    const double *uniforms = draws;                       /* (tags, 2): dropout, outlier */
    const double *normals = draws + 2 * s->tags;          /* (tags, 2): x, y */
    for (int tag = 0; tag < s->tags; tag++) {
        const bool target = tag == c->robots;
        const double x = target ? target_x_m : poses[3 * tag];
        const double y = target ? target_y_m : poses[3 * tag + 1];
        if (uniforms[2 * tag] < c->uwb_dropout_prob) {
            s->counters[C_DROPOUTS] += 1.0;
            continue;
        }
        const bool outlier = uniforms[2 * tag + 1] < c->uwb_outlier_prob;
        const double sigma = outlier ? c->uwb_outlier_sigma_m : c->uwb_sigma_m;
        if (s->pending_count >= HIL_SENSORS_MAX_PENDING) {
            return CS_ERR_CAPACITY;
        }
        s->counters[C_FIXES] += 1.0;
        s->counters[C_OUTLIERS] += outlier ? 1.0 : 0.0;
        fix_t *f = &s->pending[(s->pending_start + s->pending_count) % HIL_SENSORS_MAX_PENDING];
        f->t_s = t_s;
        f->t_avail_s = t_avail_s;
        f->tag = target ? -1 : tag;
        f->x_m = x + sigma * normals[2 * tag];
        f->y_m = y + sigma * normals[2 * tag + 1];
        f->outlier = outlier;
        s->pending_count++;
    }
    return CS_OK;
}

int hil_sensors_poll(void *mem, int64_t t_us, const double *poses, const double *wheel_angle_rad,
                     const double *wheel_radps, double wheel_radius_m, double track_width_m, double target_x_m,
                     double target_y_m, hil_sensor_frame_t *out) {
    sensors_t *s = sensors_of(mem);
    if (s == NULL || poses == NULL || wheel_angle_rad == NULL || wheel_radps == NULL || out == NULL ||
        out->encoder_left == NULL || out->encoder_right == NULL || out->gyro_radps == NULL ||
        out->compass_rad == NULL || out->fixes == NULL || t_us < 0) {
        return CS_ERR_ARGUMENT;
    }
    if (s->flags_count == 0) {
        return CS_ERR_STATE;
    }
    const uint8_t due = s->flags[s->flags_start];
    s->flags_start = (s->flags_start + 1) % s->cfg.plan_polls;
    s->flags_count--;
    const double t_s = (double)t_us / 1e6;
    out->due = due;
    out->fix_count = 0;
    if ((due & HIL_SENSORS_DUE_ENCODER) != 0u) {
        read_encoders(s, wheel_angle_rad, out);
    }
    if ((due & HIL_SENSORS_DUE_GYRO) != 0u) {
        read_gyros(s, t_s, wheel_radps, wheel_radius_m, track_width_m, out);
    }
    if ((due & HIL_SENSORS_DUE_COMPASS) != 0u) {
        read_compasses(s, poses, out);
    }
    if ((due & HIL_SENSORS_DUE_UWB) != 0u) {
        const int status = measure_uwb(s, t_us, poses, target_x_m, target_y_m);
        if (status != CS_OK) {
            return status;
        }
    }
    while (s->pending_count > 0 && s->pending[s->pending_start].t_avail_s <= t_s + AVAIL_EPS_S) { /* bounded */
        const fix_t *f = &s->pending[s->pending_start];
        double *row = out->fixes + (size_t)out->fix_count * HIL_SENSORS_FIX_FIELDS;
        row[0] = f->t_s;
        row[1] = f->t_avail_s;
        row[2] = (double)f->tag;
        row[3] = f->x_m;
        row[4] = f->y_m;
        row[5] = f->outlier ? 1.0 : 0.0;
        out->fix_count++;
        s->pending_start = (s->pending_start + 1) % HIL_SENSORS_MAX_PENDING;
        s->pending_count--;
    }
    return CS_OK;
}

int hil_sensors_poll_arrays(void *mem, int64_t t_us, const double *poses, const double *wheel_angle_rad,
                            const double *wheel_radps, double wheel_radius_m, double track_width_m,
                            double target_x_m, double target_y_m, int64_t *encoders, double *gyro, double *compass,
                            double *fixes, uint32_t *due) {
    sensors_t *s = sensors_of(mem);
    if (s == NULL || encoders == NULL || gyro == NULL || compass == NULL || fixes == NULL || due == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const int n = s->cfg.robots;
    hil_sensor_frame_t frame = {0u, s->enc_l, s->enc_r, s->gyro, s->compass, fixes, 0};
    const int status = hil_sensors_poll(mem, t_us, poses, wheel_angle_rad, wheel_radps, wheel_radius_m,
                                        track_width_m, target_x_m, target_y_m, &frame);
    if (status != CS_OK) {
        return status;
    }
    for (int i = 0; i < n; i++) {
        encoders[2 * i] = s->enc_l[i];
        encoders[2 * i + 1] = s->enc_r[i];
    }
    memcpy(gyro, s->gyro, (size_t)n * sizeof(double));
    memcpy(compass, s->compass, (size_t)n * sizeof(double));
    *due = frame.due;
    return frame.fix_count;
}

int hil_sensors_counters(const void *mem, double *out, double *bias) {
    const sensors_t *s = mem == NULL ? NULL : hil_layout_first_const(mem);
    if (s == NULL || out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memcpy(out, s->counters, sizeof s->counters);
    if (bias != NULL) {
        memcpy(bias, s->bias, (size_t)s->cfg.robots * sizeof(double));
    }
    return CS_OK;
}
