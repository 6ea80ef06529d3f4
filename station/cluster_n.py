"""Exact cluster space kinematics of an N-robot planar cluster, N = 2..MAX_CLUSTER_ROBOTS (the paper's, generalized).

R = (x1, y1, th1, ..., xN, yN, thN) and C = (xc, yc, thc, phi1..phiN, p2..pN, beta3..betaN), both of length 3N:

- (xc, yc) the centroid; thc = atan2(x1 - xc, y1 - yc), so (sin thc, cos thc) points from the centroid to robot 1
  (for 3 robots the paper's eq. 5); phi_i = th_i + thc (not regulated);
- p_k = |r1 rk|, k = 2..N (the paper's p = p2, q = p3);
- beta_k, k = 3..N: the signed angle at robot 1 from r1->r2 to r1->rk, atan2(cross, dot) in (-pi, pi]
  (the paper's beta = beta3, signed). For N = 2, C = (xc, yc, thc, phi1, phi2, p2).
The regulated variables are C without the phi_i: (xc, yc, thc, p2..pN, beta3..betaN), 2N of them.

Inverse position kinematics, derived (checked numerically in tests/station/test_cluster_n.py):
In the global frame (angles counter-clockwise from +x) let alpha be the direction of r1->r2. Then
    d_k = r_k - r1 = p_k (cos(alpha + beta_k), sin(alpha + beta_k)),  k = 2..N, with beta_2 = 0.
Their sum is S = sum_k d_k = Rot(alpha) s, where s = sum_k p_k (cos beta_k, sin beta_k) depends on the shape only.
Write s = m (cos sigma, sin sigma): m = |s|, sigma = atan2(s_y, s_x). The centroid is c = r1 + S / N, so
    r1 - c = -S / N,
and robot 1's offset from the centroid has length m / N: it depends on every p_k and beta_k, through m and sigma.
thc fixes its direction, (sin thc, cos thc) = (r1 - c) / |r1 - c| = -S / m, whose counter-clockwise angle is
-pi/2 - thc; S's angle is alpha + sigma. So alpha = -pi/2 - thc - sigma, and with g_k = thc + sigma - beta_k:
    cos(alpha + beta_k) = -sin(g_k),  sin(alpha + beta_k) = -cos(g_k).
The closed form:
    s_x = sum_k p_k cos beta_k,  s_y = sum_k p_k sin beta_k,  m = |s|,  sigma = atan2(s_y, s_x)
    x1 = xc + (m / N) sin thc,            y1 = yc + (m / N) cos thc,            th1 = phi1 - thc
    xk = x1 - p_k sin(thc + sigma - beta_k),  yk = y1 - p_k cos(thc + sigma - beta_k),  thk = phik - thc
For N = 3, m^2 = p^2 + q^2 + 2 p q cos(beta) = kappa and sigma is station.cluster's a: the 3-robot formula.
Velocities (the inverse Jacobian applied to Cdot, O(N)): with sdot = sum_k (pdot_k e_k + p_k betadot_k e_k'),
e_k = (cos beta_k, sin beta_k), e_k' = (-sin beta_k, cos beta_k):
    mdot = (s . sdot) / m,   sigmadot = (s x sdot) / m^2
    x1dot = xcdot + (m/N) cos(thc) thcdot + (mdot/N) sin(thc)
    y1dot = ycdot - (m/N) sin(thc) thcdot + (mdot/N) cos(thc)
    xkdot = x1dot - pdot_k sin g_k - p_k cos(g_k) (thcdot + sigmadot - betadot_k)
    ykdot = y1dot - pdot_k cos g_k + p_k sin(g_k) (thcdot + sigmadot - betadot_k)
Singularities: p_k -> 0 (beta_k undefined; p_2 -> 0 leaves every beta undefined) and m -> 0 (robot 1 on the
centroid: thc undefined, 1/m^2 in sigma's partials). The signed beta_k have none at 0 or pi. Both are refused by the
limits (SingularityLimits: min_side_m for every p_k, min_median_m for m = N |r1 - c|).

Functions here take plain lists and the robot count; station.cluster's forward, inverse, jacobian and
inverse_jacobian are the public entry points (they validate and dispatch by size). The ``*_values`` helpers are the
control cycle's hot path (plain floats, no checks); the tests show they equal the numpy Jacobians.
"""

from __future__ import annotations

import math

import numpy as np

from station.cluster_common import DEFAULT_LIMITS, SingularConfigurationError, SingularityLimits, wrap_pi

__all__ = [
    "MAX_CLUSTER_ROBOTS",
    "MIN_CLUSTER_ROBOTS",
    "ShapeTerms",
    "check_formation",
    "forward",
    "forward_values",
    "frame_values",
    "inverse",
    "inverse_jacobian",
    "inverse_values",
    "jacobian",
    "position_rates_values",
    "regulated_indices",
    "regulated_names",
    "robot_count_of",
    "shape_rates_values",
    "shape_terms",
    "shape_values",
    "split",
]

# The kinematics hold any N in this range; how many robots fly is the link's business.
MAX_CLUSTER_ROBOTS = 64
MIN_CLUSTER_ROBOTS = 2

ShapeTerms = tuple[list[float], list[float], float, float, float, float]
"""(cos beta_k, sin beta_k for k = 2..N (beta_2 = 0), s_x, s_y, m, sigma) of a shape: see shape_terms."""


def robot_count_of(values: object, name: str) -> int:
    """N of a vector of 3N numbers (R or C, any shape): ValueError naming the argument when the size is not 3N
    for N in MIN_CLUSTER_ROBOTS..MAX_CLUSTER_ROBOTS (or the values are no numbers)."""
    try:
        size = values.size if isinstance(values, np.ndarray) else np.size(values)  # type: ignore[attr-defined]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: must be 3N numbers for N robots ({exc})") from None
    n, rest = divmod(int(size), 3)
    if rest or not MIN_CLUSTER_ROBOTS <= n <= MAX_CLUSTER_ROBOTS:
        raise ValueError(f"{name}: must hold 3N numbers for N = {MIN_CLUSTER_ROBOTS}..{MAX_CLUSTER_ROBOTS} robots, "
                         f"got shape {np.shape(values)}")
    return n


def regulated_indices(n: int) -> tuple[int, ...]:
    """Indices into C (3n) of the 2n regulated variables (xc, yc, thc, p2..pN, beta3..betaN)."""
    return (0, 1, 2, *range(3 + n, 3 * n))


def regulated_names(n: int) -> tuple[str, ...]:
    """Names of the regulated variables: ("xc", "yc", "thc", "p", "q", "beta") for 3 robots (the paper's),
    ("xc", "yc", "thc", "p2", ..., "pN", "beta3", ..., "betaN") for other N."""
    if n == 3:
        return ("xc", "yc", "thc", "p", "q", "beta")
    return ("xc", "yc", "thc", *(f"p{k}" for k in range(2, n + 1)), *(f"beta{k}" for k in range(3, n + 1)))


def forward_values(r: list[float], n: int) -> list[float]:
    """Forward position kinematics on plain floats: C (3n) of R (3n). No checks (see station.cluster.forward)."""
    c = frame_values(r, n)
    thc = c[2]
    c += [wrap_pi(r[i] + thc) for i in range(2, 3 * n, 3)]
    c += shape_values(r, n)
    return c


def frame_values(r: list[float], n: int) -> list[float]:
    """The cluster frame part of C, [xc, yc, thc], of R (3n) on plain floats: forward_values' first 3. No checks."""
    x1, y1 = r[0], r[1]
    sum_x, sum_y = x1, y1
    u, v = (n - 1) * x1, (n - 1) * y1  # = N (x1 - xc), N (y1 - yc), without the rounding of xc
    for k in range(3, 3 * n, 3):
        sum_x += r[k]
        sum_y += r[k + 1]
        u -= r[k]
        v -= r[k + 1]
    return [sum_x / n, sum_y / n, math.atan2(u, v)]


def shape_values(r: list[float], n: int) -> list[float]:
    """The shape part of C, (p2..pN, beta3..betaN), of R (3n) on plain floats: forward_values' last 2n - 3. No
    checks."""
    x1, y1 = r[0], r[1]
    dx2, dy2 = r[3] - x1, r[4] - y1
    deltas = [(r[k] - x1, r[k + 1] - y1) for k in range(6, 3 * n, 3)]
    out = [math.hypot(dx2, dy2)]
    out += [math.hypot(dx, dy) for dx, dy in deltas]
    out += [math.atan2(dx2 * dy - dy2 * dx, dx2 * dx + dy2 * dy) for dx, dy in deltas]
    return out


def shape_terms(sides: list[float], betas: list[float]) -> ShapeTerms:
    """(cos beta_k, sin beta_k, s_x, s_y, m, sigma) of the shape p2..pN (sides), beta3..betaN (betas); the lists of
    cosines and sines start with beta_2 = 0. See the module docstring for s, m and sigma."""
    cosines, sines = [1.0], [0.0]
    sx, sy = sides[0], 0.0
    for p, b in zip(sides[1:], betas, strict=True):
        cb, sb = math.cos(b), math.sin(b)
        cosines.append(cb)
        sines.append(sb)
        sx += p * cb
        sy += p * sb
    return cosines, sines, sx, sy, math.hypot(sx, sy), math.atan2(sy, sx)


def check_formation(sides: list[float], betas: list[float], limits: SingularityLimits = DEFAULT_LIMITS) -> ShapeTerms:
    """Raise SingularConfigurationError when the shape (p2..pN, beta3..betaN) is at or near a singularity:
    some p_k below limits.min_side_m, or m = N |robot 1 - centroid| below limits.min_median_m. Returns the
    shape_terms of a usable shape."""
    for k, p in enumerate(sides, start=2):
        if not p >= limits.min_side_m:
            raise SingularConfigurationError(
                f"p{k} = {p:.6g} m is below {limits.min_side_m:g} m (robots 1 and {k} coincide)")
    terms = shape_terms(sides, betas)
    if terms[4] < limits.min_median_m:
        n = len(sides) + 1
        raise SingularConfigurationError(
            f"{n} |robot 1 - centroid| = {terms[4]:.6g} m is below {limits.min_median_m:g} m "
            "(robot 1 on the centroid, cluster orientation undefined)")
    return terms


def split(c: list[float], n: int) -> tuple[list[float], list[float]]:
    """(sides p2..pN, betas beta3..betaN) of C (3n)."""
    return c[3 + n:2 * n + 2], c[2 * n + 2:]


def inverse_values(c: list[float], n: int, terms: ShapeTerms) -> list[float]:
    """Inverse position kinematics on plain floats: R (3n) of C (3n) with the shape's terms. No checks."""
    m, sigma = terms[4], terms[5]
    xc, yc, thc = c[0], c[1], c[2]
    x1 = xc + m / n * math.sin(thc)
    y1 = yc + m / n * math.cos(thc)
    r = [x1, y1, wrap_pi(c[3] - thc)]
    sides, betas = split(c, n)
    for k in range(n - 1):
        g = thc - ((betas[k - 1] if k else 0.0) - sigma)  # thc + sigma - beta_k, rounded as the 3-robot formula
        r += [x1 - sides[k] * math.sin(g), y1 - sides[k] * math.cos(g), wrap_pi(c[4 + k] - thc)]
    return r


def position_rates_values(thc: float, n: int, sides: list[float], betas: list[float], terms: ShapeTerms,
                          rate: list[float]) -> list[float]:
    """Robot position rates (xdot1, ydot1, ..., xdotN, ydotN): the position rows of J^-1(C) Cdot, O(N).

    rate: the 2n regulated rates (xcdot, ycdot, thcdot, pdot2..pdotN, betadot3..betadotN); the phi_i do not
    enter robot positions. No checks: the caller has run check_formation on the shape.
    """
    cosines, sines, sx, sy, m, sigma = terms
    xc_dot, yc_dot, thc_dot = rate[0], rate[1], rate[2]
    p_dots = rate[3:n + 2]
    b_dots = [0.0, *rate[n + 2:]]
    sdx, sdy = p_dots[0], 0.0
    for k in range(1, n - 1):
        p, pd, bd, cb, sb = sides[k], p_dots[k], b_dots[k], cosines[k], sines[k]
        sdx += pd * cb - p * bd * sb
        sdy += pd * sb + p * bd * cb
    m2 = m * m
    m_dot_n = (sx * sdx + sy * sdy) / (m * n)
    turn = thc_dot + (sx * sdy - sy * sdx) / m2  # thcdot + sigmadot
    st, ct = math.sin(thc), math.cos(thc)
    m_thd_n = m / n * thc_dot
    x1 = xc_dot + m_thd_n * ct + m_dot_n * st
    y1 = yc_dot - m_thd_n * st + m_dot_n * ct
    out = [x1, y1]
    for k in range(n - 1):
        g = thc - ((betas[k - 1] if k else 0.0) - sigma)
        sg, cg = math.sin(g), math.cos(g)
        w = sides[k] * (turn - b_dots[k])
        out += [x1 - p_dots[k] * sg - w * cg, y1 - p_dots[k] * cg + w * sg]
    return out


def shape_rates_values(r: list[float], n: int, v: list[float]) -> list[float]:
    """The shape rows of J(R) Rdot: (pdot2..pdotN, betadot3..betadotN) of robots at R (3n) moving at the position
    rates v (xdot1, ydot1, ..., 2n). No checks: the caller has checked R's shape (p_k > 0)."""
    x1, y1, vx1, vy1 = r[0], r[1], v[0], v[1]
    p_dots, turns = [], []  # rate of p_k, and rate of the direction of r1->rk
    for k in range(1, n):
        dx, dy = r[3 * k] - x1, r[3 * k + 1] - y1
        wx, wy = v[2 * k] - vx1, v[2 * k + 1] - vy1
        d2 = dx * dx + dy * dy
        p_dots.append((dx * wx + dy * wy) / math.sqrt(d2))
        turns.append((dx * wy - dy * wx) / d2)
    return p_dots + [t - turns[0] for t in turns[1:]]


def forward(rv: list[float], n: int, limits: SingularityLimits) -> np.ndarray:
    """C of R (checked lists of 3n floats); SingularConfigurationError as check_formation."""
    c = forward_values(rv, n)
    check_formation(*split(c, n), limits)
    return np.array(c)


def inverse(cv: list[float], n: int, limits: SingularityLimits) -> np.ndarray:
    """R of C (checked list of 3n floats); SingularConfigurationError as check_formation."""
    terms = check_formation(*split(cv, n), limits)
    return np.array(inverse_values(cv, n, terms))


def jacobian(rv: list[float], n: int, limits: SingularityLimits) -> np.ndarray:
    """dC/dR (3n x 3n) at R, analytic; row i is C[i], column j is R[j]."""
    c = forward_values(rv, n)
    sides, betas = split(c, n)
    check_formation(sides, betas, limits)
    x1, y1 = rv[0], rv[1]
    u, v = (n - 1) * x1, (n - 1) * y1
    for k in range(3, 3 * n, 3):
        u -= rv[k]
        v -= rv[k + 1]
    s = u * u + v * v
    jac = np.zeros((3 * n, 3 * n))
    jac[0, 0::3] = 1.0 / n
    jac[1, 1::3] = 1.0 / n
    thc_row = np.zeros(3 * n)
    thc_row[0], thc_row[1] = (n - 1) * v / s, -(n - 1) * u / s
    thc_row[3::3], thc_row[4::3] = -v / s, u / s
    jac[2] = thc_row
    for i in range(n):
        jac[3 + i] = thc_row
        jac[3 + i, 3 * i + 2] = 1.0
    # d(direction of d)/d(dx, dy) = (-dy, dx) / |d|^2; beta_k = direction(d_k) - direction(d_2).
    dx2, dy2 = rv[3] - x1, rv[4] - y1
    p2 = sides[0]
    b_dx2, b_dy2 = dy2 / (p2 * p2), -dx2 / (p2 * p2)
    for k in range(2, n + 1):
        col = 3 * (k - 1)
        dx, dy, p = rv[col] - x1, rv[col + 1] - y1, sides[k - 2]
        row = 3 + n + k - 2
        jac[row, 0], jac[row, 1], jac[row, col], jac[row, col + 1] = -dx / p, -dy / p, dx / p, dy / p
        if k >= 3:
            b_dx, b_dy = -dy / (p * p), dx / (p * p)
            row = 2 * n - 1 + k
            jac[row, 0], jac[row, 1] = -(b_dx2 + b_dx), -(b_dy2 + b_dy)
            jac[row, 3], jac[row, 4], jac[row, col], jac[row, col + 1] = b_dx2, b_dy2, b_dx, b_dy
    return jac


def inverse_jacobian(cv: list[float], n: int, limits: SingularityLimits) -> np.ndarray:
    """dR/dC (3n x 3n) at C, analytic (the partials of the module docstring's closed form); Rdot = J^-1 Cdot."""
    sides, betas = split(cv, n)
    cosines, sines, sx, sy, m, sigma = check_formation(sides, betas, limits)
    thc = cv[2]
    st, ct = math.sin(thc), math.cos(thc)
    m2 = m * m
    # Partials of m and sigma by p_k (k = 2..N) and by beta_k (k = 3..N, index k - 2 in the lists).
    m_p = [(sx * cb + sy * sb) / m for cb, sb in zip(cosines, sines, strict=True)]
    s_p = [(sx * sb - sy * cb) / m2 for cb, sb in zip(cosines, sines, strict=True)]
    m_b = [p * (sy * cb - sx * sb) / m for p, cb, sb in zip(sides, cosines, sines, strict=True)]
    s_b = [p * (sx * cb + sy * sb) / m2 for p, cb, sb in zip(sides, cosines, sines, strict=True)]
    sides_col = np.arange(3 + n, 2 * n + 2)
    betas_col = np.arange(2 * n + 2, 3 * n)
    jinv = np.zeros((3 * n, 3 * n))
    # Robot 1: x1 = xc + (m/N) sin thc, y1 = yc + (m/N) cos thc.
    x1_row = np.zeros(3 * n)
    y1_row = np.zeros(3 * n)
    x1_row[0], y1_row[1] = 1.0, 1.0
    x1_row[2], y1_row[2] = m / n * ct, -m / n * st
    x1_row[sides_col] = np.array(m_p) * (st / n)
    y1_row[sides_col] = np.array(m_p) * (ct / n)
    x1_row[betas_col] = np.array(m_b[1:]) * (st / n)
    y1_row[betas_col] = np.array(m_b[1:]) * (ct / n)
    jinv[0], jinv[1] = x1_row, y1_row
    sig_row = np.zeros(3 * n)  # d sigma / dC
    sig_row[sides_col] = s_p
    sig_row[betas_col] = s_b[1:]
    for k in range(n - 1):  # robot k + 2: xk = x1 - p sin g, yk = y1 - p cos g, g = thc + sigma - beta_k
        p = sides[k]
        g = thc + sigma - (betas[k - 1] if k else 0.0)
        sg, cg = math.sin(g), math.cos(g)
        g_row = sig_row.copy()
        g_row[2] += 1.0
        if k:
            g_row[betas_col[k - 1]] -= 1.0
        rx, ry = 3 * (k + 1), 3 * (k + 1) + 1
        jinv[rx] = x1_row - p * cg * g_row
        jinv[ry] = y1_row + p * sg * g_row
        jinv[rx, sides_col[k]] -= sg
        jinv[ry, sides_col[k]] -= cg
    for i in range(n):  # th_i = phi_i - thc
        jinv[3 * i + 2, 2] = -1.0
        jinv[3 * i + 2, 3 + i] = 1.0
    return jinv
