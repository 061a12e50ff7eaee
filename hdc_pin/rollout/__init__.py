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
from .compiled import CompiledIntegrator, compiled_available
from .rk4 import PathIntegrator

#: Backend name -> class taking ``(arm, start, options, fidelity=...)``.
BACKENDS: dict[str, type] = {"rk4": PathIntegrator, "compiled": CompiledIntegrator}


def available_backends() -> tuple[str, ...]:
    """The names ``RolloutOptions.backend`` accepts here: ``auto`` and the backends that work
    (``compiled`` only if its extension was built)."""
    return ("auto", *(name for name in BACKENDS if name != "compiled" or compiled_available()))


def resolve_backend(name: str) -> str:
    """The backend a name stands for: ``auto`` is ``compiled`` where it was built, else ``rk4``
    (the two give the same numbers: tests/test_backends.py); other names stand for themselves."""
    if name == "auto":
        return "compiled" if compiled_available() else "rk4"
    return name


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
    backend = BACKENDS.get(resolve_backend(options.backend))
    if backend is None:
        raise OptionError("planner.backend", f"unknown rollout backend {options.backend!r}; known: {', '.join(('auto', *BACKENDS))}")
    return backend(arm, start, options, fidelity=fidelity)


__all__ = [
    "BACKENDS",
    "CompiledIntegrator",
    "CurveScan",
    "PathIntegrator",
    "RolloutBackend",
    "RolloutEnd",
    "RolloutOptions",
    "Segment",
    "Trajectory",
    "available_backends",
    "compiled_available",
    "make_rollout",
    "resolve_backend",
    "smooth_profile",
]
