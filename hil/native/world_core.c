/// clusterspace HIL native core: the world's physics sub-steps and contact checks (see world_core.h).
#include "world_core.h"

#include <math.h>

#define WORLD_PI 3.14159265358979323846  /* the double nearest pi: Python's math.pi */

/* (theta + pi) % (2 pi) - pi as CPython's float % computes it (the remainder takes the divisor's sign, a zero
 * remainder is +0.0), then -pi becomes pi. */
static double wrap_heading_rad(double theta_rad) {
    const double two_pi = 2.0 * WORLD_PI;
    double mod = fmod(theta_rad + WORLD_PI, two_pi);
    if (mod != 0.0) {
        if (mod < 0.0) {
            mod += two_pi;
        }
    } else {
        mod = 0.0;
    }
    const double wrapped = mod - WORLD_PI;
    return wrapped == -WORLD_PI ? WORLD_PI : wrapped;
}

int hil_world_substeps(int n, int n_sub, int n_bodies, double h_s, const double *weights, double decay_n,
                       double max_wheel_speed_radps, double wheel_radius_m, double track_width_m,
                       const double *duty, const double *wheel_radps, const double *wheel_angle_rad,
                       const double *pose, double *wheel_radps_out, double *wheel_angle_rad_out,
                       double *pose_out, double *x_m, double *y_m) {
    if (weights == NULL || duty == NULL || wheel_radps == NULL || wheel_angle_rad == NULL || pose == NULL ||
        wheel_radps_out == NULL || wheel_angle_rad_out == NULL || pose_out == NULL || x_m == NULL || y_m == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (n < 1 || n > HIL_WORLD_MAX_ROBOTS || n_sub < 1 || n_sub > HIL_WORLD_MAX_SUBSTEPS || n_bodies < n ||
        n_bodies > HIL_WORLD_MAX_BODIES || !(h_s > 0.0) || !(wheel_radius_m > 0.0) || !(track_width_m > 0.0)) {
        return CS_ERR_ARGUMENT;
    }
    const double k_v = 0.5 * wheel_radius_m * h_s;
    const double k_th = wheel_radius_m * h_s / track_width_m;
    const size_t stride = (size_t)n_bodies;
    for (int i = 0; i < n; i++) {
        const size_t w = 2u * (size_t)i;
        const size_t p = 3u * (size_t)i;
        const double ss_l = duty[w] * max_wheel_speed_radps;
        const double ss_r = duty[w + 1u] * max_wheel_speed_radps;
        const double off_l = wheel_radps[w] - ss_l;
        const double off_r = wheel_radps[w + 1u] - ss_r;
        const double x0 = pose[p];
        const double y0 = pose[p + 1u];
        const double th0 = pose[p + 2u];
        double sum_l = 0.0;
        double sum_r = 0.0;
        double th_sum = 0.0;
        double x_sum = 0.0;
        double y_sum = 0.0;
        double th_after = th0;
        double x_after = x0;
        double y_after = y0;
        for (int k = 0; k < n_sub; k++) {
            const double wl = ss_l + off_l * weights[k];  /* exact mean of the lag over the sub-step */
            const double wr = ss_r + off_r * weights[k];
            sum_l += wl;
            sum_r += wr;
            const double dth = (wr - wl) * k_th;
            th_sum += dth;
            th_after = th_sum + th0;
            const double half = 0.5 * dth;
            /* Exact arc: chord v h sin(dth/2) / (dth/2) along the mid-step heading (as np.sinc: 1 at dth = 0). */
            const double y = WORLD_PI * (half / WORLD_PI);
            const double chord = (wl + wr) * k_v * (y != 0.0 ? sin(y) / y : 1.0);
            const double heading = th_after - half;
            x_sum += chord * cos(heading);
            y_sum += chord * sin(heading);
            x_after = x_sum + x0;
            y_after = y_sum + y0;
            x_m[(size_t)k * stride + (size_t)i] = x_after;
            y_m[(size_t)k * stride + (size_t)i] = y_after;
        }
        wheel_radps_out[w] = ss_l + off_l * decay_n;
        wheel_radps_out[w + 1u] = ss_r + off_r * decay_n;
        wheel_angle_rad_out[w] = wheel_angle_rad[w] + sum_l * h_s;
        wheel_angle_rad_out[w + 1u] = wheel_angle_rad[w + 1u] + sum_r * h_s;
        pose_out[p] = x_after;
        pose_out[p + 1u] = y_after;
        pose_out[p + 2u] = wrap_heading_rad(th_after);
    }
    return CS_OK;
}

/* |dx + i dy| as numpy's complex absolute computes it (its SIMD loop on CPUs with FMA, which the Python world used):
 * the larger magnitude times sqrt(1 + ratio^2) with one rounding for the sum, so the distances are the same bits. */
static double centre_distance_m(double dx_m, double dy_m) {
    const double ax = fabs(dx_m);
    const double ay = fabs(dy_m);
    const double larger = ax > ay ? ax : ay;
    const double smaller = ax > ay ? ay : ax;
    const double ratio = (larger == 0.0 || isinf(smaller)) ? 0.0 : smaller / larger;
    return sqrt(fma(ratio, ratio, 1.0)) * larger;
}

/* A pair's body index: a whole number in [0, n_bodies) stored as a double, or CS_ERR_ARGUMENT. */
static int body_index(double value, int n_bodies) {
    if (!(value >= 0.0 && value < (double)n_bodies)) {
        return CS_ERR_ARGUMENT;
    }
    const int index = (int)value;
    return (double)index == value ? index : CS_ERR_ARGUMENT;
}

int hil_world_contacts(int n_sub, int n_bodies, const double *x_m, const double *y_m, int n_pairs,
                       const double *pair_a, const double *pair_b, const double *limit_m,
                       double *min_dist_m, double *touching, double *onsets, int max_onsets) {
    if (x_m == NULL || y_m == NULL || pair_a == NULL || pair_b == NULL || limit_m == NULL || min_dist_m == NULL ||
        touching == NULL || onsets == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (n_sub < 1 || n_sub > HIL_WORLD_MAX_SUBSTEPS || n_bodies < 1 || n_bodies > HIL_WORLD_MAX_BODIES ||
        n_pairs < 0 || n_pairs > HIL_WORLD_MAX_PAIRS || max_onsets < 0) {
        return CS_ERR_ARGUMENT;
    }
    for (int c = 0; c < n_pairs; c++) {
        if (body_index(pair_a[c], n_bodies) < 0 || body_index(pair_b[c], n_bodies) < 0) {
            return CS_ERR_ARGUMENT;
        }
    }
    if ((long long)max_onsets < (long long)n_pairs * (long long)((n_sub + 1) / 2)) {
        return CS_ERR_CAPACITY;
    }
    const size_t stride = (size_t)n_bodies;
    int count = 0;
    for (int k = 0; k < n_sub; k++) {
        const double *xs = &x_m[(size_t)k * stride];
        const double *ys = &y_m[(size_t)k * stride];
        for (int c = 0; c < n_pairs; c++) {
            const size_t a = (size_t)pair_a[c];
            const size_t b = (size_t)pair_b[c];
            const double d = centre_distance_m(xs[a] - xs[b], ys[a] - ys[b]);
            if (k == 0 || d < min_dist_m[c] || isnan(d)) {  /* a NaN stays, as in numpy's min */
                min_dist_m[c] = d;
            }
            const int now = d < limit_m[c];
            if (now && touching[c] == 0.0 && count < max_onsets) {
                double *rec = &onsets[(size_t)count * HIL_WORLD_CONTACT_FIELDS];
                rec[0] = (double)k;
                rec[1] = (double)c;
                rec[2] = d;
                count++;
            }
            touching[c] = now ? 1.0 : 0.0;
        }
    }
    return count;
}
