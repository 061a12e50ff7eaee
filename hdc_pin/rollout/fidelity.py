"""The search's rollout fidelity: looser integration where only the end point matters.

The planner's search only ranks candidate sequences: it needs each end point
to a small fraction of the goal tolerance, not to the 1e-9 rad per step of
the plan file's rollout. The ``fast`` fidelity integrates with

    step           = max(options.step, FAST_STEP)                        [rad]
    step_tolerance = clip(FAST_ERROR_FRACTION * tolerance / lever,
                          options.step_tolerance, FAST_MAX_STEP_TOLERANCE) [rad]

where ``tolerance`` is the goal tolerance [m] and ``lever`` [m] bounds the
end-effector motion per radian of joint error (the kinematic tree's length,
half of :func:`~hdc_pin.model.reach_bound`), and
interpolates dense samples (the search's collision checks) between the
integration nodes. The planner rolls its answer out again at the ``fine``
fidelity (the task's own options) and decides with that rollout.
"""

from __future__ import annotations

from ..model import FloatingArm, reach_bound
from ..options import RolloutOptions

#: Largest step of the fast fidelity [rad of joint motion].
FAST_STEP = 0.3
#: Fraction of the goal tolerance that the fast fidelity's per-step error may reach.
FAST_ERROR_FRACTION = 0.01
#: Loosest per-step tolerance of the fast fidelity [rad].
FAST_MAX_STEP_TOLERANCE = 1e-5


def fast_options(options: RolloutOptions, tolerance: float, arm: FloatingArm) -> RolloutOptions:
    """The rollout options of the fast fidelity of ``arm`` for a goal tolerance [m]."""
    lever = 0.5 * reach_bound(arm)  # the kinematic tree's length: |d p_ee| <= lever |d phi|
    step_tolerance = FAST_ERROR_FRACTION * tolerance / max(lever, 1e-9)
    step_tolerance = min(max(step_tolerance, options.step_tolerance), FAST_MAX_STEP_TOLERANCE)
    return options.replace(step=max(options.step, FAST_STEP), step_tolerance=step_tolerance)
