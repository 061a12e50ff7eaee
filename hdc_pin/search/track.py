"""Realisation by primitives: a reactionless joint path followed by a sequence of single primitives.

A continuous reactionless path ``phi(s)`` (from the trajectory optimiser, or
any path whose rates lie in the null space of the held rows of ``H_bm``)
moves all joints at once. HDC moves one primitive at a time. Between two
knots ``phi_k -> phi_{k+1}`` of the path, at the configuration ``phi`` the
tracking has reached, the wanted displacement ``d = phi_{k+1} - phi`` is
split into primitive motions

    d ~ sum_a t_a f_a(phi),     t_a >= 0,     minimising  sum_a t_a |f_a(phi)|

over every allowed signed primitive ``a`` (``f_a`` its joint rate, unit
speed in ``unit`` rate mode): the primitive arc of the step, whose solution
uses at most ``n - m_b`` primitives (:func:`split_step`). Since ``d`` is not
exactly reactionless (the knots are a discretisation, the tracking
deviates), the split matches the projection of ``d`` on the span of the
fields and the rest is left to the next knot. The primitives are then
rolled out from ``phi`` as a symmetric composition (:func:`symmetric_steps`;
exactly reactionless: each is a primitive's curve). Tracking from the
configuration actually reached, not from the knot, keeps the splitting
error from accumulating: the sequence stays in a tube around the path.

:func:`polish_sequence` then moves the durations of the *whole* sequence to
the goal (Gauss-Newton on the end-effector residual, minimum-norm steps, so
the path moves as little as it must), and spends what is left on the arc:
projected steps along ``-grad(arc)`` in the null space of the end-effector
Jacobian, accepted while the end effector stays at the goal and the path
within the joint limits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..exceptions import SingularPrimitive
from ..problem import Problem
from ..rollout import RolloutEnd, Segment
from .context import past
from .nnls import nnls
from .steer import append_segments, arc_of

#: Weight of the least-squares match against the arc in the step split (:func:`split_step`) [1/rad].
MATCH_WEIGHT = 1e6
#: A split coefficient below this fraction of the step's largest one is dropped [-].
DROP_FRACTION = 1e-6


@dataclass(frozen=True)
class Tracked:
    """A primitive sequence that follows a joint path.

    Attributes:
        segments: The signed segments (durations [s]; unit rate mode: rad).
        end: The rollout's end from the start.
        deviation: Largest joint-space distance between a knot and the configuration
            the tracking reached there [rad].
        singular: A primitive that was singular somewhere (skipped there), else None.
        gave_up: The steps added up to more than ``max_arc`` before the last knot.
    """

    segments: tuple[Segment, ...]
    end: RolloutEnd
    deviation: float
    singular: int | None
    gave_up: bool = False


def primitive_fields(problem: Problem, phi: np.ndarray, codes: Sequence[int]) -> tuple[list[int], np.ndarray]:
    """The signed codes that are not singular at ``phi`` and their joint rates (k, n) (per unit of duration)."""
    kept, fields = [], []
    for code in codes:
        try:
            fields.append(problem.rollout.joint_rate(phi, code))
        except SingularPrimitive:
            continue
        kept.append(code)
    return kept, np.array(fields).reshape(len(kept), problem.arm.n)


def split_step(fields: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Durations ``t >= 0`` (k,) with ``sum t_a f_a ~ step`` and least primitive arc ``sum t_a |f_a|``.

    Solved as one non-negative least-squares problem (:func:`~hdc_pin.search.nnls.nnls`):
    the match ``sqrt(w) (F^T t - step)`` (``w`` = :data:`MATCH_WEIGHT`) stacked
    on the arc row ``sum t_a |f_a|`` (linear in ``t >= 0``, so its square
    ranks the splits by arc). The match wins wherever the step lies in the
    span of the fields (it is then met to about ``arc / w``); among the
    splits the arc row picks the least (a basic solution: at most
    ``n - m_b`` primitives for a reactionless step).

    Args:
        fields: (k, n) joint rates of the candidate signed primitives.
        step: (n,) the wanted joint displacement [rad].
    """
    norms = np.linalg.norm(fields, axis=1)
    root = math.sqrt(MATCH_WEIGHT)
    A = np.vstack([root * fields.T, norms[None, :]])
    b = np.concatenate([root * step, [0.0]])
    t, _ = nnls(A, b)
    t[t < DROP_FRACTION * max(float(t.max(initial=0.0)), 1e-300)] = 0.0
    return t


def symmetric_steps(codes: Sequence[int], durations: np.ndarray) -> list[Segment]:
    """The step's primitives as a symmetric (Strang) composition: ``a_1/2 ... a_{m-1}/2  a_m  a_{m-1}/2 ... a_1/2``.

    Composing the flows of ``t_a f_a`` one after the other matches the flow of
    their sum to first order in the step (the error is their brackets, of the
    order of the step squared); the symmetric composition cancels that term,
    leaving an error of the order of the step cubed.
    """
    chosen = [(c, float(t)) for c, t in zip(codes, durations) if t > 0.0]
    chosen.sort(key=lambda ct: -ct[1])  # the longest in the middle, whole
    if not chosen:
        return []
    *outer, middle = chosen[::-1]
    first = [Segment(c, t / 2) for c, t in outer]
    return first + [Segment(*middle)] + first[::-1]


#: Largest splitting error of one step [rad] before it is halved (:func:`track_path`).
TUBE = 0.01
#: Most halvings of one step of the path.
MAX_HALVINGS = 6
#: Durations (the last ones) the polish moves first (:func:`polish_sequence`).
POLISH_WINDOW = 64
#: Most damped steps of the polish where Gauss-Newton stalls, and the steps between fresh Jacobians.
LM_ITERATIONS, LM_REFRESH = 120, 10


def _step(
    problem: Problem, phi: np.ndarray, target: np.ndarray, codes: Sequence[int]
) -> tuple[list[Segment], np.ndarray, float, int | None]:
    """One step from ``phi`` towards ``target``: its segments, where they end, their splitting error
    (distance from the first-order prediction ``phi + sum t_a f_a`` [rad]) and a primitive met singular."""
    mid = phi + 0.5 * (target - phi)  # the fields at the step's middle: the symmetric split's second order
    kept, fields = primitive_fields(problem, mid, codes)
    durations = split_step(fields, target - phi)
    predicted = phi + durations @ fields
    steps = symmetric_steps(kept, durations)
    for seg in steps:
        end = problem.rollout.end_state([seg], start=phi)
        if end.singular is not None:
            return steps, phi, math.inf, end.singular
        phi = end.joints
    return steps, phi, float(np.linalg.norm(phi - predicted)), None


def in_span(problem: Problem, phi: np.ndarray, codes: Sequence[int], offset: np.ndarray) -> np.ndarray:
    """The least-squares part of ``offset`` (n,) [rad] that the primitives' fields at ``phi`` span
    (the reactionless directions there); zero if ``offset`` is."""
    if not np.any(offset):
        return offset
    _, fields = primitive_fields(problem, phi, codes)
    if not len(fields):
        return np.zeros_like(offset)
    t, *_ = np.linalg.lstsq(fields.T, offset, rcond=1e-9)
    return fields.T @ t


def track_path(
    problem: Problem,
    knots: np.ndarray,
    codes: Sequence[int] | None = None,
    tube: float = TUBE,
    max_arc: float = math.inf,
    start: np.ndarray | None = None,
) -> Tracked:
    """Follow the joint path through ``knots`` (K+1, n) from the problem's start (or from the joints
    ``start``, ``knots[0]``) with single primitives.

    Each step towards the next knot is a symmetric composition of the
    primitives of its least-arc split (:func:`split_step`,
    :func:`symmetric_steps`), rolled out from where the tracking is, and
    appended with :func:`~hdc_pin.search.steer.append_segments` (a repeated
    primitive merges, an opposite one cancels). A step whose splitting error
    (the distance between where it ends and the first-order prediction
    ``phi + sum t_a f_a``) exceeds ``tube`` [rad] is halved (the straight
    line to the knot gives the half-way target), at most :data:`MAX_HALVINGS`
    times.

    Args:
        problem: The planning problem (its rollout at the task's fidelity).
        knots: The path's knots [rad]; ``knots[0]`` is the start.
        codes: The signed primitives allowed (default: every one of the problem's, both signs).
        tube: Largest splitting error of one step [rad] before it is halved.
        max_arc: Give up once the steps taken add up to more arc than this [rad]
            (a path the primitives cannot follow costs far more arc than its own).
        start: Joints to start from (default: the problem's start); ``end`` is then rolled
            out from there.

    Returns:
        The sequence, its end and how far the tracking strayed from the knots.
    """
    codes = [c for c in (codes if codes is not None else problem.allowed_primitives) if c != 0]
    phi = np.array(problem.start if start is None else start, dtype=float)
    anchor = phi.copy()  # the path's point the tracking stands for
    sequence: list[Segment] = []
    deviation = spent = 0.0
    singular = None
    gave_up = False
    pending = [np.asarray(k, dtype=float) for k in knots[:0:-1]]  # a stack: the next knot last
    depth = [0] * len(pending)
    while pending:
        target, level = pending.pop(), depth.pop()
        wanted = phi + (target - anchor) + in_span(problem, phi, codes, anchor - phi)
        steps, reached, error, hit = _step(problem, phi, wanted, codes)
        if error > tube and level < MAX_HALVINGS:
            pending += [target, anchor + 0.5 * (target - anchor)]
            depth += [level + 1, level + 1]
            continue
        anchor = target
        if hit is not None:
            singular = hit
            continue  # skip a step that meets a singular configuration
        append_segments(sequence, steps)
        phi = reached
        deviation = max(deviation, float(np.linalg.norm(reached - target)))
        spent += arc_of(steps)
        if spent > max_arc:
            gave_up = True
            break
    end = problem.rollout.end_state(sequence or [Segment(0, 0.0)], start=start)
    return Tracked(tuple(sequence), end, deviation, singular, gave_up)


@dataclass(frozen=True)
class Polished:
    """The result of :func:`polish_sequence`.

    Attributes:
        segments: The polished segments.
        end: Their rollout's end from the start.
        rollouts: Rollouts spent (single segments count one each).
        damped_steps: Damped steps accepted (``polish_sequence(damped=True)``).
    """

    segments: tuple[Segment, ...]
    end: RolloutEnd
    rollouts: int
    damped_steps: int = 0


def _sequence(codes: Sequence[int], x: np.ndarray) -> list[Segment]:
    """Segments of signed durations ``x``: a negative one runs its primitive the other way."""
    return [Segment(-c if v < 0 else c, abs(float(v))) for c, v in zip(codes, x)]


@dataclass(frozen=True)
class PolishGoal:
    """What :func:`polish_sequence` moves a sequence's end to: the end effector at the problem's point
    (residual ``p_ee - p_goal`` (3,) [m], error its norm), or, for a joint goal, the joints at
    ``goal_joints`` (residual ``phi_M - phi_goal`` (n,) [rad], error its largest entry)."""

    point: np.ndarray
    joints: np.ndarray | None = None

    @classmethod
    def of(cls, problem: Problem) -> PolishGoal:
        """The problem's goal (its joints for a joint goal)."""
        return cls(np.asarray(problem.goal, dtype=float), None if problem.goal_joints is None else np.asarray(problem.goal_joints, dtype=float))

    def residual(self, end: RolloutEnd) -> np.ndarray:
        """The end's residual (3,) [m] or (n,) [rad]."""
        return end.ee_world - self.point if self.joints is None else end.joints - self.joints

    def error(self, end: RolloutEnd) -> float:
        """The end's distance to the goal: [m], or the largest joint error [rad]."""
        r = self.residual(end)
        return float(np.linalg.norm(r)) if self.joints is None else float(np.max(np.abs(r)))

    def distance(self, end: RolloutEnd) -> float:
        """The residual's norm, which the steps lower (the error of a point goal) [m or rad]."""
        return float(np.linalg.norm(self.residual(end)))

    def terminal(self, problem: Problem, phi: np.ndarray) -> np.ndarray:
        """``d residual / d phi_M`` at the end joints ``phi``: ``J*`` (3, n), or the identity (n, n)."""
        return problem.rollout.ee_jacobian(phi) if self.joints is None else np.eye(len(phi))


class _Sensitivity:
    """The residual's Jacobian in every signed duration of a sequence, by transition matrices.

    With ``phi_a`` the joints after segment ``a`` and ``Phi_a = d phi_a / d phi_{a-1}``
    (``n`` perturbed rollouts of that one segment), the sensitivity of the
    final residual to ``phi_a`` is ``S_a = S_{a+1} Phi_{a+1}``, ``S_M = d r / d phi_M``
    (``J*(phi_M)`` for the end effector, :meth:`PolishGoal.terminal`),
    and the column of duration ``a`` is ``S_a f_{c_a}(phi_a)`` (running code
    ``c_a`` for the signed time ``x_a``). ``M n`` single-segment rollouts,
    against ``M^2 / 2`` segments for finite differences of the whole tail.
    """

    def __init__(self, problem: Problem, eps: float, goal: PolishGoal | None = None) -> None:
        self.problem, self.eps, self.rollouts = problem, eps, 0
        self.goal = goal if goal is not None else PolishGoal.of(problem)

    def __call__(self, codes: Sequence[int], x: np.ndarray, first: int = 0) -> np.ndarray | None:
        """(m, M) columns ``first`` .. ``M - 1`` (the earlier ones zero; ``m`` the residual's size),
        or None at a singular primitive."""
        rollout, eps = self.problem.rollout, self.eps
        seq = _sequence(codes, x)
        states = [np.array(self.problem.start, dtype=float)]
        for seg in seq:
            end = rollout.end_state([seg], start=states[-1])
            self.rollouts += 1
            if end.singular is not None:
                return None
            states.append(end.joints)
        n = len(states[0])
        S = self.goal.terminal(self.problem, states[-1])
        J = np.zeros((len(S), len(seq)))
        try:
            for a in range(len(seq) - 1, -1, -1):
                J[:, a] = S @ rollout.joint_rate(states[a + 1], codes[a])
                if a <= first:
                    break
                Phi = np.empty((n, n))
                for i in range(n):
                    moved = states[a].copy()
                    moved[i] += eps
                    Phi[:, i] = (rollout.end_state([seq[a]], start=moved).joints - states[a + 1]) / eps
                self.rollouts += n
                S = S @ Phi
        except SingularPrimitive:
            return None
        return J


def _damped_polish(x: np.ndarray, end: RolloutEnd, jacobian, roll, better, goal: PolishGoal, target: float,
                   iterations: int = LM_ITERATIONS, refresh: int = LM_REFRESH,
                   deadline: float | None = None) -> tuple[np.ndarray, RolloutEnd, int]:  # fmt: skip
    """Levenberg-Marquardt steps ``dx = -J^T (J J^T + mu s I)^-1 r`` in every duration (``s`` the mean
    eigenvalue of ``J J^T``; ``mu`` raised tenfold on a refused step, lowered threefold on an accepted
    one), ``J`` updated by Broyden's rank-one rule after every trial step and recomputed every
    ``refresh`` steps (or when no damping helps); a step is taken where ``better(trial_end, end)``
    (:func:`polish_sequence`'s test of its own steps). Where the Gauss-Newton step of :func:`polish_sequence` overshoots (the
    Jacobian's smallest singular value 0.005-0.15 on a 617-segment UR5 realisation 4.7 mm short, where
    no halving lowered the error) these steps close it slowly but surely (that one: 0.49 mm, 4.0 s).
    None starts past ``deadline``. Returns the durations, their rollout's end and the steps accepted."""
    mu, J, age, taken = 1e-3, None, 0, 0
    for _ in range(iterations):
        r = goal.residual(end)
        if goal.error(end) <= target or past(deadline):
            break
        if J is None or age >= refresh:
            J, age = jacobian(x), 0
            if J is None:
                break
        JJ = J @ J.T
        scale = float(np.trace(JJ)) / len(r)
        accepted = False
        for _ in range(6):
            step = -J.T @ np.linalg.solve(JJ + mu * scale * np.eye(len(r)), r)
            trial = roll(x + step)
            J = J + np.outer(goal.residual(trial) - r - J @ step, step) / float(step @ step)  # Broyden
            if better(trial, end):
                x, end, accepted, mu = x + step, trial, True, max(mu / 3.0, 1e-9)
                taken += 1
                break
            mu *= 10.0
        age += 1
        if not accepted:
            if age == 1:  # refused on a fresh Jacobian: nothing more to gain
                break
            J = None
    return x, end, taken


def polish_sequence(
    problem: Problem,
    segments: Sequence[Segment],
    *,
    target: float,
    limit_margin: float,
    iterations: int = 20,
    arc_iterations: int = 10,
    eps: float = 1e-7,
    damped: bool = False,
    deadline: float | None = None,
) -> Polished:
    """Polish every duration of ``segments`` to the goal, then shorten the arc at the goal.

    Gauss-Newton steps on the end-effector residual ``r(x)`` (3,) in the
    signed durations ``x`` (for a joint goal, the joints' residual (n,),
    :class:`PolishGoal`): ``dx = -J^T (J J^T)^-1 r`` (the minimum-norm step:
    the path moves as little as it must), halved until the residual falls;
    a step may not bring the path closer to the joint limits than
    ``limit_margin`` (or than it already is, if it is closer). The step moves
    only the last :data:`POLISH_WINDOW` durations at first, and a window 4
    times longer (up to all) when no halving of it lowers the residual: on
    long sequences the end effector is far from linear in the early
    durations (measured on a 647-segment UR5 realisation 1.2 mm short: the
    full step made the error 22 mm, 1/16 of it still 1.15 mm; the last 60
    durations closed it in 2 steps). Once
    ``|r| <= target``, ``arc_iterations`` steps ``dx = -alpha P sign(x) - J^T (J J^T)^-1 r``
    (``P`` the projection on the null space of ``J``) shorten the joint arc
    ``sum |x_a|`` while holding the goal; one is kept only if it lowers the
    arc and stays within ``target`` and the limits' margin. Jacobians:
    :class:`_Sensitivity`.

    Args:
        problem: The problem.
        segments: The sequence to polish.
        target: Goal error to reach [m] (a joint goal: the largest joint error [rad]).
        limit_margin: Distance to keep from the joint limits at every node [rad].
        iterations: Gauss-Newton steps towards the goal.
        arc_iterations: Steps that shorten the arc at the goal.
        eps: Finite-difference step of the transition matrices [rad].
        damped: Where the Gauss-Newton steps stop short of ``target``, go on with damped steps in
            every duration (:func:`_damped_polish`).
        deadline: ``time.perf_counter()`` after which no step starts (the sequence so far is returned).
    """
    rollout = problem.rollout
    codes = [s.primitive for s in segments]
    x = np.array([s.duration for s in segments], dtype=float)
    goal = PolishGoal.of(problem)
    jacobian = _Sensitivity(problem, eps, goal)
    count = [0]
    error = goal.error

    def roll(xs: np.ndarray) -> RolloutEnd:
        count[0] += 1
        return rollout.end_state(_sequence(codes, xs))

    def better(trial: RolloutEnd, end: RolloutEnd) -> bool:
        """Nearer the goal, not singular, no closer to the limits than ``limit_margin`` (or than ``end`` is)."""
        return trial.singular is None and trial.margin >= min(limit_margin, end.margin) and goal.distance(trial) < goal.distance(end)

    end = roll(x)
    window = min(len(x), POLISH_WINDOW)
    for _ in range(iterations):
        r = goal.residual(end)
        if error(end) <= target or past(deadline):
            break
        J = jacobian(codes, x, first=len(x) - window)
        if J is None:
            break
        step = -J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(len(r)), r)  # zero outside the window
        for scale in (1.0, 0.5, 0.25, 0.125, 0.0625):
            trial = x + scale * step
            trial_end = roll(trial)
            if better(trial_end, end):
                x, end = trial, trial_end
                break
        else:
            if window == len(x):
                break
            window = min(len(x), 4 * window)
    damped_steps = 0
    if damped and error(end) > target:  # Gauss-Newton stopped short: damped steps on a Broyden-updated Jacobian
        x, end, damped_steps = _damped_polish(x, end, lambda xs: jacobian(codes, xs), roll, better, goal, target, deadline=deadline)
    if error(end) <= target and end.margin >= limit_margin:
        alpha = 0.05 * float(np.sum(np.abs(x))) / max(len(x), 1)
        for _ in range(arc_iterations):
            J = None if past(deadline) else jacobian(codes, x)
            if J is None:
                break
            JJ = J @ J.T + 1e-12 * np.eye(len(J))
            g = np.sign(x)
            descent = -(g - J.T @ np.linalg.solve(JJ, J @ g))
            trial = x + alpha * descent - J.T @ np.linalg.solve(JJ, goal.residual(end))
            trial_end = roll(trial)
            ok = trial_end.singular is None and trial_end.margin >= limit_margin and error(trial_end) <= target
            if ok and np.sum(np.abs(trial)) < np.sum(np.abs(x)):
                x, end = trial, trial_end
                alpha *= 1.5
            else:
                alpha *= 0.3
    return Polished(tuple(_sequence(codes, x)), end, count[0] + jacobian.rollouts, damped_steps)
