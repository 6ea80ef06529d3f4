/// clusterspace HIL native core: the evasive target (see target_core.h).
#include "target_core.h"

#include <math.h>

#define PI HIL_PI


/* EvasiveTarget.desired_heading: the bisector of the widest gap between the bearings of the robots in range. */
static double desired_heading(const double *state, const double *params, const double *robots, int n) {
    const double x0 = state[0], y0 = state[1], sense = params[2];
    double bearings[HIL_EVASIVE_MAX_ROBOTS];
    int count = 0;
    for (int i = 0; i < n; i++) {
        const double px = robots[2 * i], py = robots[2 * i + 1];
        if (hypot(px - x0, py - y0) <= sense) {
            /* insertion sort: a handful of robots */
            const double b = atan2(py - y0, px - x0);
            int j = count++;
            while (j > 0 && bearings[j - 1] > b) {
                bearings[j] = bearings[j - 1];
                j--;
            }
            bearings[j] = b;
        }
    }
    if (count == 0) {
        return state[2];
    }
    if (count == 1) {
        return hil_wrap_pi(bearings[0] + PI);
    }
    int widest = 0;
    double gap = -1.0;
    for (int k = 0; k < count; k++) {
        const double next = k + 1 < count ? bearings[k + 1] : bearings[0] + 2.0 * PI;
        if (next - bearings[k] > gap) {
            widest = k;
            gap = next - bearings[k];
        }
    }
    return hil_wrap_pi(bearings[widest] + 0.5 * gap);
}

/* EvasiveTarget.advance */
static void advance(double *state, const double *params, double t_s, double dt_s, const double *robots, int n) {
    if (t_s + dt_s <= params[3]) {
        state[3] = 0.0;
        return;
    }
    const double err = hil_wrap_pi(desired_heading(state, params, robots, n) - state[2]);
    const double max_turn = params[1] * dt_s;
    const double low = err >= -max_turn ? err : -max_turn;   /* Python max(err, -max_turn) */
    const double turn = max_turn < low ? max_turn : low;     /* Python min(low, max_turn) */
    state[2] = hil_wrap_pi(state[2] + turn);
    state[3] = params[0];
    state[0] += state[3] * dt_s * cos(state[2]);
    state[1] += state[3] * dt_s * sin(state[2]);
}

int hil_evasive_advance_substeps(double *state, const double *params, double t_start_s, const double *times_s,
                                 int k, const double *robots_before, int n, double *out_xy) {
    if (state == NULL || params == NULL || times_s == NULL || out_xy == NULL || k < 1 || n < 0 ||
        n > HIL_EVASIVE_MAX_ROBOTS || (robots_before == NULL && n > 0)) {
        return CS_ERR_ARGUMENT;
    }
    double t_from = t_start_s;
    for (int j = 0; j < k; j++) {
        advance(state, params, t_from, times_s[j] - t_from, robots_before + (size_t)j * (size_t)n * 2u, n);
        out_xy[2 * j] = state[0];
        out_xy[2 * j + 1] = state[1];
        t_from = times_s[j];
    }
    return CS_OK;
}
