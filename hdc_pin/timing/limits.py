"""Joint velocity and acceleration limits: where they come from, and checking samples against them.

Velocity limits are the URDF's ``<limit velocity="...">`` of each planned
joint [rad/s] (Pinocchio's ``model.velocityLimit``); a URDF that gives none
(no attribute, or ``0``) has no velocity limit for that joint. Acceleration
limits [rad/s^2] have no URDF field: a scenario gives them as
``[robot] max_acceleration`` (one value for every planned joint, or one per
planned joint, default :data:`DEFAULT_MAX_ACCELERATION`), and a plan timed
under them records them as ``robot.acceleration_limits``.

A sample holds its limits when, for every joint ``i``,

    |qdot_i| <= (1 + RATE_LIMIT_TOLERANCE) v_max_i
    |qddot_i| <= (1 + RATE_LIMIT_TOLERANCE) a_max_i

The tolerance covers the floating-point rounding of the time-law solver
(a few ulps of ``x = sdot^2``), not modelling error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..exceptions import ModelError, ScenarioError
from ..model import FloatingArm
from ..options import check_max_acceleration

#: Default of ``[robot] max_acceleration`` [rad/s^2], for every planned joint.
DEFAULT_MAX_ACCELERATION = 1.0
#: Relative slack of a limit check (see the module docstring).
RATE_LIMIT_TOLERANCE = 1e-6


def urdf_velocity_limits(arm: FloatingArm) -> np.ndarray:
    """(n,) velocity limits of the planned joints [rad/s]; ``nan`` where the URDF gives none (0 or missing)."""
    raw = np.array([float(arm.model.velocityLimit[j]) for j in arm.v_index])
    return np.where(np.isfinite(raw) & (raw > 0), raw, np.nan)


def require_velocity_limits(arm: FloatingArm, source: str) -> np.ndarray:
    """The URDF velocity limits (n,) [rad/s], all of them finite and > 0.

    Raises:
        ModelError: A planned joint without a velocity limit (naming it).
    """
    limits = urdf_velocity_limits(arm)
    missing = [name for name, v in zip(arm.joint_names, limits) if not math.isfinite(v)]
    if missing:
        raise ModelError(
            source,
            f"joint {missing[0]!r} has no velocity limit (<limit velocity> missing or 0): timing under limits needs one for every planned joint",
        )
    return limits


def acceleration_limits(value: float | Sequence[float] | None, joint_names: Sequence[str], key: str) -> np.ndarray:
    """(n,) acceleration limits [rad/s^2] from one value, one per joint, or None (the default).

    Raises:
        ScenarioError: ``key``: a bad value, or a list whose length is not the number of planned joints.
    """
    n = len(joint_names)
    if value is None:
        return np.full(n, DEFAULT_MAX_ACCELERATION)
    value = check_max_acceleration(key, value)
    if isinstance(value, tuple):
        if len(value) == 1:
            return np.full(n, value[0])
        if len(value) != n:
            raise ScenarioError(key, f"has {len(value)} values; give one, or one per planned joint ({n}: {', '.join(joint_names)})")
        return np.array(value)
    return np.full(n, value)


def limit_ratio(values: np.ndarray, limits: np.ndarray) -> float | None:
    """Largest ``|value| / limit`` over samples (rows) and joints with a limit; None if no joint has one."""
    values = np.abs(np.asarray(values, dtype=float)).reshape(-1, len(limits))
    has = np.isfinite(limits)
    if not has.any() or values.shape[0] == 0:
        return None
    return float(np.max(values[:, has] / limits[has]))


def within(ratio: float | None) -> bool:
    """A limit ratio that holds (None: no limit, holds)."""
    return ratio is None or ratio <= 1.0 + RATE_LIMIT_TOLERANCE


def sample_accelerations(time: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, int]:
    """Finite-difference accelerations between samples, and the number of velocity jumps.

    ``(v_{k+1} - v_k) / (t_{k+1} - t_k)`` over every interval of positive
    length: the mean acceleration over the interval, so by the mean value
    theorem each entry is the acceleration of the joint at some instant of
    the interval. Intervals of zero length (a doubled boundary sample) are a
    *jump* when the velocity changes there: an infinite acceleration.

    Returns:
        ``(M, n)`` accelerations [rad/s^2] of the M intervals of positive length,
        and the number of zero-length intervals where the velocity jumps.
    """
    dt = np.diff(time)
    dv = np.diff(velocities, axis=0)
    positive = dt > 0
    jumps = int(np.count_nonzero(~positive & np.any(dv != 0, axis=1)))
    return dv[positive] / dt[positive, None], jumps


