"""Exact cluster space kinematics of the 3-robot planar cluster (paper eq. 1-26, conventions of docs/design.md), and
the entry points for clusters of any size N = 2..64 (station.cluster_n has their N-robot kinematics).

R = (x1, y1, th1, x2, y2, th2, x3, y3, th3) and C = (xc, yc, thc, phi1, phi2, phi3, p, q, beta).

- thc = atan2(2x1 - x2 - x3, 2y1 - y2 - y3): (sin thc, cos thc) points from the centroid to robot 1.
- phi_i = th_i + thc.  p = |r1 r2|, q = |r1 r3|.
- beta, the skew angle at robot 1 from r1->r2 to r1->r3:
  unsigned (the paper, ``signed_beta=False``): beta in (0, pi); the same C describes a formation and its
  mirror image, told apart by ``handedness(R)`` (+1 counter-clockwise, -1 clockwise numbering);
  signed (``signed_beta=True``): beta = atan2(cross, dot) in (-pi, pi]; positive for counter-clockwise numbering,
  negative for the mirror formation. The inverse kinematics are the same formula for both; the signed angle removes
  the beta = 0 and beta = pi singularities (only p, q -> 0 and kappa -> 0 remain).

The functions ``forward``, ``inverse``, ``jacobian`` and ``inverse_jacobian`` take and return numpy float arrays of
3N numbers; the size of R or C says N. For N = 3 they are the functions above, unsigned beta by default. For any other
N they use station.cluster_n: C = (xc, yc, thc, phi1..phiN, p2..pN, beta3..betaN) with signed skew angles, the
convention for every N (``signed_beta=True``, the default there; ``signed_beta=False`` is a ValueError for N >= 4,
and N = 2 has no skew angle), numbered by the signs of the beta_k (``handedness`` must be +1).
The ``*_scalar`` helpers take and return plain floats: they are the hot path of the control cycle and the tests
show they equal the numpy versions.
"""

from __future__ import annotations

import math

import numpy as np

from station import cluster_n
from station.cluster_common import (
    DEFAULT_LIMITS,
    SingularConfigurationError,
    SingularityLimits,
    finite_vector,
    wrap_pi,
)

__all__ = [
    "DEFAULT_LIMITS",
    "SingularConfigurationError",
    "SingularityLimits",
    "check_shape",
    "condition_number",
    "forward",
    "finite_vector",
    "forward_scalar",
    "handedness_scalar",
    "handedness",
    "inverse",
    "inverse_jacobian",
    "jacobian",
    "position_rates_scalar",
]

# Indices into C.
XC, YC, THC, PHI1, PHI2, PHI3, P, Q, BETA = range(9)
# The six regulated cluster variables (phi_i are not regulated: paper Section II-C).
REGULATED = (XC, YC, THC, P, Q, BETA)
REGULATED_NAMES = ("xc", "yc", "thc", "p", "q", "beta")


def _other_size(values: object, name: str, signed_beta: bool | None, hand: int = 1) -> tuple[list[float], int] | None:
    """None for a 3-robot vector (the code below); else its floats and N, after checking the N-robot conventions."""
    n = cluster_n.robot_count_of(values, name)
    if n == 3:
        return None
    if signed_beta is False and n >= 4:
        raise ValueError(f"signed_beta: a cluster of {n} robots has signed skew angles (signed_beta=True); only the "
                         "3-robot cluster has the paper's unsigned beta")
    if hand != 1:
        raise ValueError(f"handedness: a cluster of {n} robots is numbered by the signs of its beta_k; pass "
                         "handedness=+1")
    return finite_vector(values, 3 * n, name), n


def check_shape(
    p_m: float, q_m: float, beta_rad: float, *, signed_beta: bool = False, limits: SingularityLimits = DEFAULT_LIMITS
) -> None:
    """Raise SingularConfigurationError when the shape (p, q, beta) is at or near a singularity.

    Checks p and q against limits.min_side_m, sqrt(kappa) against limits.min_median_m and, for unsigned beta,
    that beta lies in (0, pi) with sin(beta) >= limits.min_sin_beta. Returns None when the shape is usable.
    """
    if p_m < limits.min_side_m:
        raise SingularConfigurationError(f"p = {p_m:.6g} m is below {limits.min_side_m:g} m (robots 1 and 2 coincide)")
    if q_m < limits.min_side_m:
        raise SingularConfigurationError(f"q = {q_m:.6g} m is below {limits.min_side_m:g} m (robots 1 and 3 coincide)")
    if not signed_beta:
        if not 0.0 < beta_rad < math.pi:
            raise SingularConfigurationError(f"beta = {beta_rad:.6g} rad is outside (0, pi) (unsigned skew angle)")
        if math.sin(beta_rad) < limits.min_sin_beta:
            raise SingularConfigurationError(
                f"beta = {beta_rad:.6g} rad: sin(beta) is below {limits.min_sin_beta:g} (robots nearly collinear)"
            )
    kappa = p_m * p_m + q_m * q_m + 2.0 * p_m * q_m * math.cos(beta_rad)
    median = math.sqrt(max(kappa, 0.0))
    if median < limits.min_median_m:
        raise SingularConfigurationError(
            f"sqrt(kappa) = {median:.6g} m is below {limits.min_median_m:g} m "
            "(robot 1 on the centroid, cluster orientation undefined)"
        )


def handedness_scalar(x1: float, y1: float, x2: float, y2: float, x3: float, y3: float) -> int:
    """handedness() on the six robot coordinates (plain floats)."""
    cross = (x2 - x1) * (y3 - y1) - (y2 - y1) * (x3 - x1)
    return 1 if cross >= 0.0 else -1


def handedness(r: np.ndarray) -> int:
    """+1 when robots 1, 2, 3 are numbered counter-clockwise (robot 3 counter-clockwise of robot 2 seen from
    robot 1), -1 when clockwise (the mirror formation). Collinear robots count as +1."""
    rv = finite_vector(r, 9, "R")
    return handedness_scalar(rv[0], rv[1], rv[3], rv[4], rv[6], rv[7])


def forward_scalar(
    x1: float, y1: float, th1: float, x2: float, y2: float, th2: float, x3: float, y3: float, th3: float,
    signed_beta: bool = False,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Forward position kinematics on plain floats: returns C as a 9-tuple. No checks (see forward)."""
    u = 2.0 * x1 - x2 - x3
    v = 2.0 * y1 - y2 - y3
    thc = math.atan2(u, v)
    dx2, dy2 = x2 - x1, y2 - y1
    dx3, dy3 = x3 - x1, y3 - y1
    cross = dx2 * dy3 - dy2 * dx3
    dot = dx2 * dx3 + dy2 * dy3
    beta = math.atan2(cross, dot) if signed_beta else math.atan2(abs(cross), dot)
    return (
        (x1 + x2 + x3) / 3.0,
        (y1 + y2 + y3) / 3.0,
        thc,
        wrap_pi(th1 + thc),
        wrap_pi(th2 + thc),
        wrap_pi(th3 + thc),
        math.hypot(dx2, dy2),
        math.hypot(dx3, dy3),
        beta,
    )


def forward(
    r: np.ndarray, *, signed_beta: bool | None = None, limits: SingularityLimits = DEFAULT_LIMITS
) -> np.ndarray:
    """Forward position kinematics C = f(R) (eq. 3-11, beta from atan2 of cross and dot products).

    R: 9 finite numbers (m, rad), or 3N for N robots. Returns C (as many floats; angles wrapped to (-pi, pi]).
    signed_beta: None means unsigned for 3 robots, signed for any other N.
    Raises ValueError for a malformed R and SingularConfigurationError when p, q or sqrt(kappa) (for N robots any
    p_k or N |r1 - c|) are below the limits (there thc or beta are undefined); a nearly collinear formation is
    answered (beta near 0 or pi).
    """
    other = _other_size(r, "R", signed_beta)
    if other is not None:
        return cluster_n.forward(*other, limits)
    rv = finite_vector(r, 9, "R")
    c = forward_scalar(*rv, signed_beta=bool(signed_beta))
    check_shape(c[P], c[Q], c[BETA], signed_beta=True, limits=limits)
    return np.array(c)


def _inverse_terms(thc: float, p: float, q: float, beta: float) -> tuple[float, float, float, float]:
    """(m, a, thc + a, thc - (beta - a)) of the exact inverse kinematics."""
    cb, sb = math.cos(beta), math.sin(beta)
    kappa = p * p + q * q + 2.0 * p * q * cb
    m = math.sqrt(kappa)
    a = math.atan2(q * sb, p + q * cb)
    return m, a, thc + a, thc - (beta - a)


def _checked_cluster(
    c_in: np.ndarray, signed_beta: bool, hand: int, limits: SingularityLimits
) -> tuple[list[float], float]:
    """Validate C and handedness; return C as floats and the beta the inverse formula uses."""
    c = finite_vector(c_in, 9, "C")
    if hand not in (1, -1):
        raise ValueError(f"handedness: must be +1 or -1, got {hand!r}")
    if signed_beta and hand != 1:
        raise ValueError("handedness: with signed beta the sign of beta is the handedness; pass handedness=+1")
    check_shape(c[P], c[Q], c[BETA], signed_beta=signed_beta, limits=limits)
    return c, (c[BETA] if hand == 1 else -c[BETA])


def inverse(
    c: np.ndarray, *, signed_beta: bool | None = None, handedness: int = 1, limits: SingularityLimits = DEFAULT_LIMITS
) -> np.ndarray:
    """Exact inverse position kinematics R = f^-1(C) (docs/design.md; the paper's eq. 15 and 22 are misprinted).

    C: 9 finite numbers. Unsigned beta must lie in (0, pi); the result is numbered counter-clockwise, or
    clockwise (the mirror image) with handedness=-1. Signed beta in (-pi, pi]: its sign gives the numbering.
    Returns R (9 floats; headings wrapped to (-pi, pi]). Raises ValueError for a malformed C and
    SingularConfigurationError for a shape at or near a singularity (check_shape).
    C of 3N numbers: the N-robot closed form (station.cluster_n, derived there), signed beta_k.
    """
    other = _other_size(c, "C", signed_beta, handedness)
    if other is not None:
        return cluster_n.inverse(*other, limits)
    c, beta = _checked_cluster(c, bool(signed_beta), handedness, limits)
    xc, yc, thc = c[XC], c[YC], c[THC]
    m, _, g2, g3 = _inverse_terms(thc, c[P], c[Q], beta)
    x1 = xc + m / 3.0 * math.sin(thc)
    y1 = yc + m / 3.0 * math.cos(thc)
    return np.array(
        [
            x1, y1, wrap_pi(c[PHI1] - thc),
            x1 - c[P] * math.sin(g2), y1 - c[P] * math.cos(g2), wrap_pi(c[PHI2] - thc),
            x1 - c[Q] * math.sin(g3), y1 - c[Q] * math.cos(g3), wrap_pi(c[PHI3] - thc),
        ]
    )


def jacobian(
    r: np.ndarray, *, signed_beta: bool | None = None, limits: SingularityLimits = DEFAULT_LIMITS
) -> np.ndarray:
    """Forward velocity Jacobian J(R) = dC/dR (9x9, eq. 23-24; 3N x 3N for N robots), analytic.

    Raises ValueError for a malformed R and SingularConfigurationError near a singularity: p, q or sqrt(kappa)
    below the limits, and with unsigned beta also sin(beta) below limits.min_sin_beta (there the unsigned angle
    is not differentiable). Row i is C[i], column j is R[j].
    """
    other = _other_size(r, "R", signed_beta)
    if other is not None:
        return cluster_n.jacobian(*other, limits)
    signed_beta = bool(signed_beta)
    rv = finite_vector(r, 9, "R")
    x1, y1, _, x2, y2, _, x3, y3, _ = rv
    c = forward_scalar(*rv, signed_beta=signed_beta)
    check_shape(c[P], c[Q], c[BETA], signed_beta=signed_beta, limits=limits)
    u = 2.0 * x1 - x2 - x3
    v = 2.0 * y1 - y2 - y3
    s = u * u + v * v  # = kappa
    dx2, dy2, dx3, dy3 = x2 - x1, y2 - y1, x3 - x1, y3 - y1
    p, q = c[P], c[Q]
    sign = 1.0 if signed_beta else float(handedness_scalar(x1, y1, x2, y2, x3, y3))
    # d(angle of d)/d(dx, dy) = (-dy, dx) / |d|^2; beta = angle(d3) - angle(d2).
    b_dx2, b_dy2 = sign * dy2 / (p * p), -sign * dx2 / (p * p)
    b_dx3, b_dy3 = -sign * dy3 / (q * q), sign * dx3 / (q * q)
    jac = np.zeros((9, 9))
    third = 1.0 / 3.0
    jac[XC, 0] = jac[XC, 3] = jac[XC, 6] = third
    jac[YC, 1] = jac[YC, 4] = jac[YC, 7] = third
    thc_row = np.array([2.0 * v / s, -2.0 * u / s, 0.0, -v / s, u / s, 0.0, -v / s, u / s, 0.0])
    jac[THC] = thc_row
    for i in range(3):
        jac[PHI1 + i] = thc_row
        jac[PHI1 + i, 3 * i + 2] = 1.0
    jac[P, 0], jac[P, 1], jac[P, 3], jac[P, 4] = -dx2 / p, -dy2 / p, dx2 / p, dy2 / p
    jac[Q, 0], jac[Q, 1], jac[Q, 6], jac[Q, 7] = -dx3 / q, -dy3 / q, dx3 / q, dy3 / q
    jac[BETA, 0], jac[BETA, 1] = -(b_dx2 + b_dx3), -(b_dy2 + b_dy3)
    jac[BETA, 3], jac[BETA, 4], jac[BETA, 6], jac[BETA, 7] = b_dx2, b_dy2, b_dx3, b_dy3
    return jac


def _position_partials(
    thc: float, p: float, q: float, beta: float
) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...],
           tuple[float, ...]]:
    """Partials of (x1, y1, x2, y2, x3, y3) with respect to (thc, p, q, beta); xc, yc enter with 1."""
    cb, sb = math.cos(beta), math.sin(beta)
    m, _, g2, g3 = _inverse_terms(thc, p, q, beta)
    kappa = m * m
    st, ct = math.sin(thc), math.cos(thc)
    s2, c2, s3, c3 = math.sin(g2), math.cos(g2), math.sin(g3), math.cos(g3)
    m_p, m_q, m_b = (p + q * cb) / m, (q + p * cb) / m, -p * q * sb / m
    a_p, a_q, a_b = -q * sb / kappa, p * sb / kappa, q * (q + p * cb) / kappa
    x1 = (m / 3.0 * ct, m_p / 3.0 * st, m_q / 3.0 * st, m_b / 3.0 * st)
    y1 = (-m / 3.0 * st, m_p / 3.0 * ct, m_q / 3.0 * ct, m_b / 3.0 * ct)
    # x2 = x1 - p sin(g2), y2 = y1 - p cos(g2), g2 = thc + a.
    x2 = (x1[0] - p * c2, x1[1] - s2 - p * c2 * a_p, x1[2] - p * c2 * a_q, x1[3] - p * c2 * a_b)
    y2 = (y1[0] + p * s2, y1[1] - c2 + p * s2 * a_p, y1[2] + p * s2 * a_q, y1[3] + p * s2 * a_b)
    # x3 = x1 - q sin(g3), y3 = y1 - q cos(g3), g3 = thc - beta + a.
    x3 = (x1[0] - q * c3, x1[1] - q * c3 * a_p, x1[2] - s3 - q * c3 * a_q, x1[3] - q * c3 * (a_b - 1.0))
    y3 = (y1[0] + q * s3, y1[1] + q * s3 * a_p, y1[2] - c3 + q * s3 * a_q, y1[3] + q * s3 * (a_b - 1.0))
    return x1, y1, x2, y2, x3, y3


def inverse_jacobian(
    c: np.ndarray, *, signed_beta: bool | None = None, handedness: int = 1, limits: SingularityLimits = DEFAULT_LIMITS
) -> np.ndarray:
    """Inverse velocity Jacobian J^-1(C) = dR/dC (9x9, eq. 25-26; 3N x 3N for N robots), analytic;
    Rdot = J^-1(C) Cdot.

    Same arguments, numbering and errors as inverse(). With handedness=-1 (unsigned beta, mirror formation) the
    result is dR/dC of the clockwise-numbered formation. J(R) @ inverse_jacobian(forward(R)) = I.
    """
    other = _other_size(c, "C", signed_beta, handedness)
    if other is not None:
        return cluster_n.inverse_jacobian(*other, limits)
    c, beta = _checked_cluster(c, bool(signed_beta), handedness, limits)
    parts = _position_partials(c[THC], c[P], c[Q], beta)
    jinv = np.zeros((9, 9))
    for i in range(3):
        px, py = parts[2 * i], parts[2 * i + 1]
        rx, ry, rt = 3 * i, 3 * i + 1, 3 * i + 2
        jinv[rx, XC] = 1.0
        jinv[ry, YC] = 1.0
        jinv[rx, THC], jinv[rx, P], jinv[rx, Q], jinv[rx, BETA] = px
        jinv[ry, THC], jinv[ry, P], jinv[ry, Q], jinv[ry, BETA] = py
        jinv[rt, THC] = -1.0
        jinv[rt, PHI1 + i] = 1.0
    if handedness == -1:
        jinv[:, BETA] = -jinv[:, BETA]
    return jinv


def position_rates_scalar(
    thc: float, p: float, q: float, beta: float,
    xc_dot: float, yc_dot: float, thc_dot: float, p_dot: float, q_dot: float, beta_dot: float,
    hand: int = 1,
) -> tuple[float, float, float, float, float, float]:
    """Robot position rates (xdot1, ydot1, xdot2, ydot2, xdot3, ydot3) = position rows of J^-1(C) Cdot.

    Hot-path form of inverse_jacobian on plain floats (phi_i do not enter robot positions). No checks: the caller
    has run check_shape on (p, q, beta). hand=-1 selects the mirror formation for unsigned beta.
    """
    # The rows of _position_partials contracted with Cdot by hand: the angle a of the formation changes at
    # a_dot = a_p p_dot + a_q q_dot + a_b beta_dot, which robots 2 and 3 share (about a third of the work).
    if hand != 1:
        beta, beta_dot = -beta, -beta_dot
    cb, sb = math.cos(beta), math.sin(beta)
    kappa = p * p + q * q + 2.0 * p * q * cb  # as _inverse_terms, sharing cos and sin of beta
    m = math.sqrt(kappa)
    a = math.atan2(q * sb, p + q * cb)
    g2, g3 = thc + a, thc - (beta - a)
    st, ct = math.sin(thc), math.cos(thc)
    m_dot3 = ((p + q * cb) * p_dot + (q + p * cb) * q_dot - p * q * sb * beta_dot) / (3.0 * m)
    a_dot = (-q * sb * p_dot + p * sb * q_dot + q * (q + p * cb) * beta_dot) / kappa
    m3_thd = m / 3.0 * thc_dot
    x1 = xc_dot + m3_thd * ct + m_dot3 * st
    y1 = yc_dot - m3_thd * st + m_dot3 * ct
    w2 = p * (thc_dot + a_dot)
    w3 = q * (thc_dot + a_dot - beta_dot)
    s2, c2, s3, c3 = math.sin(g2), math.cos(g2), math.sin(g3), math.cos(g3)
    return (x1, y1, x1 - w2 * c2 - s2 * p_dot, y1 + w2 * s2 - c2 * p_dot,
            x1 - w3 * c3 - s3 * q_dot, y1 + w3 * s3 - c3 * q_dot)


def condition_number(c_in: np.ndarray, *, signed_beta: bool | None = None, handedness: int = 1) -> float:
    """2-norm condition number of J^-1(C), for diagnostics: it grows without bound as p, q or kappa -> 0.

    It stays moderate at unsigned beta -> 0 or pi, where the unsigned angle folds (the mirror formation) rather
    than blows up, so the guards of check_shape, not this number, decide what is refused.
    Returns inf where the shape is degenerate (p, q or kappa zero, unsigned beta outside (0, pi)).
    """
    tiny = SingularityLimits(min_side_m=1e-300, min_median_m=1e-300, min_sin_beta=1e-300)
    other = _other_size(c_in, "C", signed_beta, handedness)
    if other is not None:
        try:
            return float(np.linalg.cond(cluster_n.inverse_jacobian(*other, tiny)))
        except SingularConfigurationError:
            return math.inf
    c = finite_vector(c_in, 9, "C")
    try:
        jinv = inverse_jacobian(c, signed_beta=True, handedness=1, limits=tiny) if signed_beta else inverse_jacobian(
            c, signed_beta=False, handedness=handedness, limits=tiny
        )
    except SingularConfigurationError:
        return math.inf
    return float(np.linalg.cond(jinv))
