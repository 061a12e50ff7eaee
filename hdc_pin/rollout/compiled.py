"""The compiled rollout backend: :mod:`hdc_pin.rollout.rk4` with its inner loop in C++.

Same method, same steps, same checks as :class:`~hdc_pin.rollout.rk4.PathIntegrator`
(adaptive RK4 with the FSAL error estimate, the signed-minor rate of
:func:`hdc_pin.primitives.make_rate_function`, the same singularity tests);
only ``end_state`` and the integration of one primitive (``_advance``, which
the scans and dense samples use) run in ``compiled_rk4.cpp`` on Pinocchio's
header-only C++ templates. A rate evaluation there costs about one bare
``computeCentroidalMap`` call, against about three for the Python floor
(``hdc-pin bench rollout`` measures both).

The C++ side holds its own copy of the multibody model, built joint by joint
from the Python model (revolute, continuous and prismatic joints, aligned or
not, and the free-flyer root); building it is checked against Pinocchio's own
centroidal map at two configurations, and a model with any other joint type
is refused with :class:`~hdc_pin.exceptions.OptionError` naming
``planner.backend``.

The extension is built by the package's build step (``setup.py``, needs a C++17
compiler); :func:`compiled_available` says whether it was.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..exceptions import OptionError, SingularPrimitive
from ..model import FloatingArm
from ..primitives import singular_norm2_bound
from .base import RolloutEnd, Segment
from .rk4 import PathIntegrator

#: Pinocchio joint shortname -> the C++ side's joint type code.
JOINT_TYPES = {
    "JointModelFreeFlyer": 0,
    "JointModelRX": 1,
    "JointModelRY": 2,
    "JointModelRZ": 3,
    "JointModelRevoluteUnaligned": 4,
    "JointModelRUBX": 5,
    "JointModelRUBY": 6,
    "JointModelRUBZ": 7,
    "JointModelRevoluteUnboundedUnaligned": 8,
    "JointModelPX": 9,
    "JointModelPY": 10,
    "JointModelPZ": 11,
    "JointModelPrismaticUnaligned": 12,
}
#: The joint types whose axis is copied too.
_UNALIGNED = {JOINT_TYPES[name] for name in JOINT_TYPES if name.endswith("Unaligned")}
#: Largest relative difference between the C++ and Python centroidal maps accepted at construction.
MODEL_CHECK_TOLERANCE = 1e-12
# Status codes of compiled_rk4.cpp.
_OK, _SINGULAR, _NODES_FULL = 0, 1, 2

_P = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double


@functools.cache
def _library() -> ctypes.CDLL | None:
    """The built extension, or None if the build step did not build it."""
    try:
        from . import _compiled_rk4  # type: ignore[attr-defined]
    except ImportError:
        return None
    lib = ctypes.CDLL(_compiled_rk4.__file__)
    lib.hdc_engine_new.restype = _P
    lib.hdc_engine_new.argtypes = [_I, _P, _P, _P, _P, _P]
    lib.hdc_engine_free.argtypes = [_P]
    lib.hdc_engine_nq.argtypes = lib.hdc_engine_nv.argtypes = [_P]
    lib.hdc_engine_set_arm.argtypes = [_P, _I, _P, _I, _P, _P, _P, _I, _P, _P, _I, _P, _D]
    lib.hdc_centroidal_map.argtypes = [_P, _P, _P]
    lib.hdc_advance.argtypes = [_P, _I, _P, _P, _P, _I, _D, _D, _D, _P, _P, _P, _I, _P, _P, _P]
    lib.hdc_end_state.argtypes = [_P, _I, _P, _P, _P, _P, _P, _D, _D, _P, _P]
    return lib


def compiled_available() -> bool:
    """True if the C++ extension was built and loads."""
    return _library() is not None


def _ptr(array: np.ndarray) -> int:
    return array.ctypes.data


class _Engine:
    """The C++ model, data and primitives of one arm (freed with the object)."""

    def __init__(self, arm: FloatingArm, reference: np.ndarray, primitives, options) -> None:
        lib = _library()
        if lib is None:
            raise OptionError("planner.backend", "the compiled backend was not built (it needs a C++17 compiler at install time); use rk4")
        model = arm.model
        count = model.njoints
        types = np.zeros(count, dtype=np.intc)
        axes = np.zeros((count, 3))
        placements = np.zeros((count, 12))
        inertias = np.zeros((count, 13))
        for j in range(1, count):
            name = model.joints[j].shortname()
            if name not in JOINT_TYPES:
                raise OptionError("planner.backend", f"the compiled backend does not support joint {model.names[j]!r} ({name}); use rk4")
            types[j] = JOINT_TYPES[name]
            if types[j] in _UNALIGNED:
                axes[j] = np.asarray(model.joints[j].extract().axis, dtype=float)
            M = model.jointPlacements[j]
            placements[j, :9] = np.asarray(M.rotation).ravel()
            placements[j, 9:] = M.translation
            inertia = model.inertias[j]
            inertias[j, 0] = inertia.mass
            inertias[j, 1:4] = inertia.lever
            inertias[j, 4:] = np.asarray(inertia.inertia).ravel()
        parents = np.asarray(list(model.parents), dtype=np.intc)
        self._lib = lib
        self.handle = lib.hdc_engine_new(count, _ptr(types), _ptr(parents), _ptr(placements), _ptr(axes), _ptr(inertias))
        if not self.handle or lib.hdc_engine_nq(self.handle) != model.nq or lib.hdc_engine_nv(self.handle) != model.nv:
            raise OptionError("planner.backend", "the compiled backend could not copy this model; use rk4")
        m = arm.m_b
        rows = np.asarray(arm.controlled_rows, dtype=np.intc)
        joints = np.asarray([p.joints for p in primitives], dtype=np.intc).reshape(-1)
        self.q_reference = np.ascontiguousarray(arm.q_reference, dtype=float)
        unit = options.rate_mode == "unit"
        xi = np.asarray(options.xi if not unit else [0.0] * (m + 1), dtype=float)
        bound = singular_norm2_bound(arm, arm.create_data(), reference)
        # Named arrays: a temporary's memory could be freed before the call reads it (the C++ side copies them).
        q_index = np.asarray(arm.q_index, dtype=np.intc)
        v_index = np.asarray(arm.v_index, dtype=np.intc)
        continuous = np.asarray(arm.continuous, dtype=np.intc)
        lib.hdc_engine_set_arm(
            self.handle, m, _ptr(rows), arm.n, _ptr(q_index), _ptr(v_index), _ptr(continuous), len(primitives),
            _ptr(joints), _ptr(self.q_reference), int(unit), _ptr(xi), bound,
        )  # fmt: skip
        self._check(arm, reference)

    def _check(self, arm: FloatingArm, reference: np.ndarray) -> None:
        """Refuse a copy whose centroidal map differs from Pinocchio's (at the reference and one other configuration)."""
        data = arm.create_data()
        rng = np.random.default_rng(0)
        lower = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
        upper = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
        for q in (np.asarray(reference, dtype=float), arm.configuration(rng.uniform(lower, upper))):
            q = np.ascontiguousarray(q)
            expected = pin.computeCentroidalMap(arm.model, data, q)
            got = np.empty((6, arm.model.nv))
            self._lib.hdc_centroidal_map(self.handle, _ptr(q), _ptr(got))
            if not np.max(np.abs(got - expected)) <= MODEL_CHECK_TOLERANCE * max(1.0, float(np.max(np.abs(expected)))):
                raise OptionError("planner.backend", "the compiled backend's copy of this model disagrees with Pinocchio; use rk4")

    def __del__(self) -> None:
        handle = getattr(self, "handle", None)
        if handle:
            self._lib.hdc_engine_free(handle)


class CompiledIntegrator(PathIntegrator):
    """:class:`~hdc_pin.rollout.rk4.PathIntegrator` with ``end_state`` and ``_advance`` compiled.

    Raises:
        OptionError: ``planner.backend``: the extension is not built, or the model has a joint
            type it does not copy.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        self._engine = _Engine(self.arm, self._q_start, self.primitives, self.options)
        self._evaluations = np.zeros(1, dtype=np.int64)
        self._singular = np.zeros(1, dtype=np.intc)
        self._count = np.zeros(1, dtype=np.intc)
        self._where = np.zeros(4)

    def _advance(
        self,
        signed_primitive: int,
        y: list[float],
        k1: tuple[float, ...] | None,
        length: float,
        h_max: float,
        track=None,
        nodes: list | None = None,
    ) -> tuple[list[float], tuple[float, ...], int]:
        """As :meth:`PathIntegrator._advance` (``q_work`` holds the locked joints)."""
        self.primitive(signed_primitive)  # range check, as the Python backend's rate_function does
        dim = len(y)
        y_arr = np.array(y, dtype=float)
        k_arr = np.zeros(dim) if k1 is None else np.array(k1, dtype=float)
        lo = hi = None
        if track is not None:
            lo, hi = np.array(track[0], dtype=float), np.array(track[1], dtype=float)
        capacity = 0
        buffer = None
        if nodes is not None:
            capacity = int(min(1e6, 4 * (length / max(h_max, 1e-12)) + 64))
            buffer = np.empty((capacity, 1 + 2 * dim))
        self._evaluations[0] = 0
        self._count[0] = 0
        status = self._engine._lib.hdc_advance(
            self._engine.handle, int(signed_primitive), _ptr(self.q_work), _ptr(y_arr), _ptr(k_arr), int(k1 is not None),
            float(length), float(h_max), float(self.options.step_tolerance),
            None if lo is None else _ptr(lo), None if hi is None else _ptr(hi),
            None if buffer is None else _ptr(buffer), capacity, _ptr(self._count), _ptr(self._evaluations), _ptr(self._where),
        )  # fmt: skip
        if status == _NODES_FULL:  # steps far below h_max (a sharp bend): the Python loop has no bound
            return super()._advance(signed_primitive, y, k1, length, h_max, track, nodes)
        if track is not None:
            track[0], track[1] = lo.tolist(), hi.tolist()
        if nodes is not None:
            for row in buffer[: int(self._count[0])].tolist():
                nodes.append((row[0], row[1 : 1 + dim], tuple(row[1 + dim :])))
        if status == _SINGULAR:
            raise SingularPrimitive(abs(int(signed_primitive)), self._where[:dim].copy())
        if status != _OK:
            raise ValueError(f"compiled rollout failed with status {status}")
        return y_arr.tolist(), tuple(k_arr.tolist()), int(self._evaluations[0])

    def end_state(self, segments: Sequence[Segment], start: np.ndarray | None = None) -> RolloutEnd:
        """As :meth:`PathIntegrator.end_state`, integrated in C++."""
        self._check(segments)
        phi = np.array(self.start if start is None else start, dtype=float)
        lo, hi = phi.copy(), phi.copy()
        codes = np.asarray([s.primitive for s in segments], dtype=np.intc)
        durations = np.asarray([s.duration for s in segments], dtype=float)
        self._evaluations[0] = 0
        status = self._engine._lib.hdc_end_state(
            self._engine.handle, len(segments), _ptr(codes), _ptr(durations), _ptr(phi), _ptr(lo), _ptr(hi),
            float(self.options.step / self._speed), float(self.options.step_tolerance), _ptr(self._singular),
            _ptr(self._evaluations),
        )  # fmt: skip
        if status != _OK:
            raise ValueError(f"compiled rollout failed with status {status}")
        singular = int(self._singular[0])
        return self._rollout_end(phi, lo.tolist(), hi.tolist(), singular if singular != 0 else None, int(self._evaluations[0]))
