"""Rollouts of primitive sequences, behind one backend protocol.

:class:`~hdc_pin.rollout.base.RolloutBackend` is what the planner, the plan
writer and the figures use; :data:`BACKENDS` maps a name to a backend class,
and :func:`make_rollout` builds the one ``RolloutOptions.backend`` names.
Only this package integrates the arm motion.

A new backend is one file in this folder with a class that takes
``(arm, start, options, fidelity="fine")`` and implements the protocol, and one entry in
:data:`BACKENDS`; the equivalence tests run over every entry.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import OptionError
from ..model import FloatingArm
from ..options import RolloutOptions
from .base import CurveScan, RolloutBackend, RolloutEnd, Segment, Trajectory, smooth_profile
from .rk4 import PathIntegrator

#: Backend name -> class taking ``(arm, start, options, fidelity=...)``.
BACKENDS: dict[str, type] = {"rk4": PathIntegrator}


def available_backends() -> tuple[str, ...]:
    """The names ``RolloutOptions.backend`` accepts."""
    return tuple(BACKENDS)


def make_rollout(
    arm: FloatingArm, start: np.ndarray, options: RolloutOptions | None = None, fidelity: str = "fine"
) -> RolloutBackend:
    """The rollout backend ``options.backend`` of ``arm`` from joints ``start`` [rad].

    ``fidelity`` (:data:`~hdc_pin.rollout.base.FIDELITIES`): ``"fast"`` lets
    the backend interpolate dense samples between its integration nodes.

    Raises:
        OptionError: An unknown backend name (the message lists the known ones).
    """
    options = options or RolloutOptions()
    backend = BACKENDS.get(options.backend)
    if backend is None:
        raise OptionError("planner.backend", f"unknown rollout backend {options.backend!r}; known: {', '.join(BACKENDS)}")
    return backend(arm, start, options, fidelity=fidelity)


__all__ = [
    "BACKENDS",
    "CurveScan",
    "PathIntegrator",
    "RolloutBackend",
    "RolloutEnd",
    "RolloutOptions",
    "Segment",
    "Trajectory",
    "available_backends",
    "make_rollout",
    "smooth_profile",
]
