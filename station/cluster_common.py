"""What every cluster size shares: the singularity limits and their error, angle wrapping, input vectors.

station.cluster (3 robots, and the entry points for any size) and station.cluster_n (N robots) both build on these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_LIMITS", "SingularConfigurationError", "SingularityLimits", "finite_vector", "wrap_pi"]

_TWO_PI = 2.0 * math.pi


class SingularConfigurationError(ValueError):
    """The configuration is at or near a singularity of the cluster kinematics; the message says which one."""


@dataclass(frozen=True)
class SingularityLimits:
    """How close to a singularity the kinematics still answer.

    min_side_m: p and q (robot 1 to robots 2 and 3; for N robots every p_k) must be at least this long
    (|det dR/dC| = p q for 3 robots; beta_k is undefined at p_k = 0).
    min_median_m: sqrt(kappa) = 3 |robot 1 - centroid| (for N robots N |robot 1 - centroid|) must be at least
    this long (thc is undefined at 0).
    min_sin_beta: with unsigned beta (3 robots only), sin(beta) must be at least this (1/sin(beta) in the forward
    Jacobian); ignored with signed beta.
    """

    min_side_m: float = 0.05
    min_median_m: float = 0.05
    min_sin_beta: float = 0.05

    def __post_init__(self) -> None:
        for name in ("min_side_m", "min_median_m", "min_sin_beta"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"SingularityLimits.{name}: must be a finite number > 0, got {value!r}")
        if self.min_sin_beta >= 1.0:
            raise ValueError(f"SingularityLimits.min_sin_beta: must be < 1, got {self.min_sin_beta!r}")


DEFAULT_LIMITS = SingularityLimits()


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.fmod(angle_rad + math.pi, _TWO_PI)
    if wrapped <= 0.0:
        wrapped += _TWO_PI
    return wrapped - math.pi


_PLAIN_NUMBERS = frozenset((float, int))  # exact types: bool and numpy scalars take the general path


def finite_vector(values: object, size: int, name: str) -> list[float]:
    """Flatten values (any shape holding `size` numbers, e.g. R as 9 or 3x3) to a list of finite floats.

    Raises ValueError naming the argument when the values are not numbers, not `size` of them, or not finite.
    """
    kind = type(values)
    if kind is np.ndarray and values.dtype == np.float64 and values.size == size:  # type: ignore[attr-defined]
        out = values.ravel().tolist()  # type: ignore[attr-defined]
    elif (kind is list or kind is tuple) and len(values) == size and _PLAIN_NUMBERS.issuperset(  # type: ignore[arg-type]
            map(type, values)):  # type: ignore[arg-type]
        out = [float(x) for x in values]  # type: ignore[attr-defined]  # what numpy would make of them
    else:
        try:
            arr = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: must be {size} numbers ({exc})") from None
        if arr.size != size:
            raise ValueError(f"{name}: must hold {size} numbers, got shape {np.shape(values)}")
        out = arr.tolist()
    # A finite sum has no NaN or infinity among its terms; only a non-finite sum (or an overflow) needs the look.
    if not math.isfinite(sum(out)) and not all(math.isfinite(x) for x in out):
        raise ValueError(f"{name}: must be finite, got {out}")
    return out
