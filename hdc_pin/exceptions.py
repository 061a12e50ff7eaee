"""Errors raised by hdc-pin.

Every error a user can cause derives from :class:`HdcPinError`; the command
line turns it into exit code 2 and one line on stderr. Each subclass carries
the evidence (the key, the name, the file) so the message names the problem.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np


class HdcPinError(Exception):
    """Base class of all errors caused by bad input or an impossible request."""


class ModelError(HdcPinError):
    """The URDF cannot be used: missing, malformed, no usable joint, ..."""

    def __init__(self, source: str, reason: str) -> None:
        self.source = source
        self.reason = reason
        super().__init__(f"{source}: {reason}")


class FrameNotFound(HdcPinError):
    """A frame name that the model does not have."""

    def __init__(self, name: str, available: Iterable[str]) -> None:
        self.name = name
        self.available = tuple(available)
        shown = ", ".join(self.available[:30])
        more = "" if len(self.available) <= 30 else f", ... ({len(self.available)} in all)"
        super().__init__(f"unknown frame {name!r}; the model has: {shown}{more}")


class JointNotFound(HdcPinError):
    """A joint name that the model does not have (or that cannot move)."""

    def __init__(self, name: str, available: Iterable[str], reason: str = "unknown joint") -> None:
        self.name = name
        self.available = tuple(available)
        super().__init__(f"{reason} {name!r}; movable joints: {', '.join(self.available)}")


class ScenarioError(HdcPinError):
    """A scenario file (or command-line value) with a bad key or value."""

    def __init__(self, key: str, reason: str) -> None:
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}")


class OptionError(ScenarioError, ValueError):
    """A bad option value (from a scenario file, the command line or Python).

    ``key`` is the option's scenario key (``planner.step``), the one name the
    option has from the TOML file to the plan file. Also a ``ValueError``, as
    for any bad argument.
    """


class SingularPrimitive(HdcPinError):
    """A primitive whose coupling block ``H_bm^a`` lost rank at ``q``.

    Its null direction is then not unique (or zero), so the primitive has no
    reactionless curve through this configuration.
    """

    def __init__(self, primitive: int, joints: np.ndarray) -> None:
        self.primitive = primitive
        self.joints = np.asarray(joints, dtype=float).copy()
        shown = ", ".join(f"{x:.4f}" for x in self.joints)
        super().__init__(f"primitive {primitive} is singular at joints [{shown}] rad")


class PlanFileError(HdcPinError):
    """A plan file that is missing, truncated, foreign or inconsistent."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class OutputError(HdcPinError):
    """An output file (plan, figure, HTML) that cannot be written."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class BudgetSpent(Exception):
    """Raised inside the planner's search when the evaluation budget is spent (caught by the planner)."""


class ViewerError(HdcPinError):
    """The live meshcat viewer could not be started or stopped answering."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(f"meshcat viewer: {reason}")


class RetimeError(HdcPinError):
    """The time-law solver found no rest-to-rest law for a segment (it should always exist)."""

    def __init__(self, segment: int, reason: str) -> None:
        self.segment = segment
        super().__init__(f"segment {segment + 1}: {reason}")


class MapMismatch(OutputError):
    """The folder holds another map (another task, planner options or goal set) than the one asked for."""


class WorkersLost(HdcPinError):
    """Worker processes keep dying before any goal finishes."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class ClusterError(HdcPinError):
    """A local Dask scheduler or worker did not start."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(f"dask cluster: {reason}")
