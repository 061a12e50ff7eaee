"""Long-horizon steering: sequences of any length from first-order moves and commutators.

The planner's ``long`` mode. From the end of the sequence built so far, at
configuration ``phi`` with end-effector residual ``r = p_goal - p_ee``, every
iteration

1. predicts the end-effector displacement of every *move* from the fields
   and brackets at ``phi`` (:mod:`hdc_pin.search.lie`):

   - a first-order move ``c:a`` (one signed primitive, ``a`` rad):
     ``a J* f_c``, sized by projecting ``r`` on it, ``a <= first_order_step``;
   - a commutator ``i:e, j:e, -i:e, -j:e``: ``e^2 J* [f_i, f_j]``, sized the
     same way, ``e <= commutator_step`` (its cyclic rotation is chosen so that
     its first segment cancels the sequence's last one where it can);

   both steps scaled by a trust factor that halves when no move is accepted
   and grows again after a success;
2. rolls the ``candidates`` best predictions out for real from ``phi``,
   keeps those that lower the *merit*

       M = |p_ee - p_goal| + w_l sum_j max(0, z_l - m_j)^2 + w_c max(0, z_c - d)^2

   (``m_j`` the distance of joint ``j`` to its nearer limit [rad], ``d`` the
   smallest distance between checked collision bodies [m]: idle joints are
   kept away from their limits and bodies from each other), within the joint
   limits (``limit_margin`` at every integration node) and not singular;
3. takes them in order of merit decrease per radian of joint arc added,
   polishes the durations of the last ``window`` segments with
   Levenberg-Marquardt (signed durations, so a segment may reverse), checks
   the changed part of the path for collisions (the collision margin, coarse
   then dense samples) and appends the first that passes.

When no move is accepted at the smallest trust factor, or the residual
fell by less than 5 % over the last 20 accepted moves, the descent on the
end-effector error has stalled (a joint limit, a collision or a local
minimum of the merit in the way). The steering then takes a joint-space
waypoint ``phi*`` whose end effector is at the goal (:mod:`hdc_pin.search.ik`;
the brackets span every joint direction, so any configuration within the
limits can be steered to) and descends on ``|phi - phi*|`` with the same
moves (joint displacements ``a f_c`` and ``e^2 [f_i, f_j]``) until it is
within :data:`WAYPOINT_REACHED` or stalls, then on the end-effector error
again; up to ``long_waypoints`` waypoints, nearest first. A joint goal
(``joint_goal``) is itself the one waypoint: the steering descends on it
until the largest joint error is within ``target_fraction *
goal.joint_tolerance``, and stops where that stalls. It stops at the
target, when the budget or the time is spent, or when the waypoints are
used up; :class:`SteerResult` then says what blocked the last iterations.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..exceptions import BudgetSpent, SingularPrimitive
from ..model import joint_error
from ..problem import MAX_TRAJECTORY_SAMPLES
from ..rollout import RolloutEnd, Segment
from .context import SearchContext
from .dls import damped_step
from .ik import solve_ik
from .lie import local_fields

#: The steering keeps this much more than the collision margin [m]: a distance right at the margin
#: can test either way between two queries (coal's GJK starts from its last guess), and the
#: whole path is checked again at the margin itself.
COLLISION_SAFETY = 1e-4
#: Largest change of one duration in one window-polish step [rad].
WINDOW_STEP_LIMIT = 0.3
#: Smallest trust factor before the steering gives up.
MIN_TRUST = 1e-3
#: Iterations over which blocked candidates are tallied for the diagnosis.
DIAGNOSIS_ITERATIONS = 20
#: A joint-space waypoint counts as reached this close (2-norm over the joints) [rad].
WAYPOINT_REACHED = 0.05
#: The steering stops when its plan would need more than this share of the plan file's largest sample count.
LENGTH_SHARE = 0.9
#: The diagnosis key when no configuration with the end effector at the goal was found.
NO_WAYPOINT = "no_inverse_kinematics"
#: Progress is too slow when the residual fell by less than SLOW_GAIN over SLOW_ITERATIONS accepted moves.
SLOW_ITERATIONS = 20
SLOW_GAIN = 0.05


@dataclass(frozen=True, eq=False)
class SteerResult:
    """Outcome of :meth:`Steering.run`.

    Attributes:
        segments: The whole sequence (the prefix included); when the goal was not reached, the
            one that came closest to it.
        error: End-effector distance to the goal at its end [m] (a rollout of the whole sequence).
        stop: ``"target_reached"``, ``"max_evaluations"``, ``"max_time"``, ``"max_length"`` (the plan
            would exceed the plan file's sample bound) or ``"stalled"``.
        iterations: Steering iterations run.
        blocked: What rejected candidates in the last iterations: ``{"limit joint_3": 12,
            "collision forearm_link_0-satellite_0": 4, "singular 7": 1, "no_improvement": 30}``.
    """

    segments: tuple[Segment, ...]
    error: float
    stop: str
    iterations: int
    blocked: dict[str, int]


def append_segments(sequence: list[Segment], added: Sequence[Segment]) -> None:
    """Append ``added`` to ``sequence``, merging a repeated primitive and cancelling an opposite one.

    ``c:a`` then ``c:b`` is ``c:(a+b)``; ``c:a`` then ``-c:b`` retraces the
    curve: ``c:(a-b)`` or ``-c:(b-a)`` (exact: the fields of ``c`` and ``-c``
    are opposite at every point). Zero durations are dropped.
    """
    for seg in added:
        if seg.duration <= 0.0 or seg.primitive == 0:
            continue
        last = sequence[-1] if sequence else None
        if last is not None and last.primitive == seg.primitive:
            sequence[-1] = Segment(seg.primitive, last.duration + seg.duration)
        elif last is not None and last.primitive == -seg.primitive:
            sequence.pop()
            left = last.duration - seg.duration
            if left > 0.0:
                append_segments(sequence, [Segment(last.primitive, left)])
            elif left < 0.0:
                append_segments(sequence, [Segment(seg.primitive, -left)])
        else:
            sequence.append(seg)


def arc_of(segments: Sequence[Segment]) -> float:
    """Joint arc of a sequence: the sum of its durations (unit rate mode: rad)."""
    return float(sum(s.duration for s in segments if s.primitive != 0))


@dataclass(eq=False)
class _Candidate:
    segments: list[Segment]
    end: RolloutEnd
    merit: float
    arc: float


@dataclass(eq=False)
class Steering:
    """The long-horizon steering loop on one problem (see the module docstring).

    Args:
        ctx: The search context (problem, options, ledger).
        deadline: ``time.perf_counter()`` value at which to stop, or None.
    """

    ctx: SearchContext
    deadline: float | None = None
    waypoint: np.ndarray | None = None
    joint_goal: bool = False

    def __post_init__(self) -> None:
        p = self.ctx.problem
        if self.joint_goal:  # a joint goal: its joints are the one waypoint, the goal itself
            self.waypoint = np.asarray(p.goal_joints, dtype=float)
        # The task's own rollout, not the search's fast one: a path of hundreds of segments
        # is sensitive to its start, and the steering builds it one checked piece at a time.
        self.problem, self.rollout, self.arm = p, p.rollout, p.arm
        self.options = self.ctx.options
        self.codes = [c for c in self.ctx.codes if c != 0]
        self.positive = sorted({abs(c) for c in self.codes})
        self._recent: list[Counter] = []

    # -- merit ------------------------------------------------------------------------

    def limit_penalty(self, phi: np.ndarray) -> float:
        """``w_l sum max(0, z_l - m_j)^2`` over the bounded joints [m]."""
        margin = self.arm.limit_margin(phi)
        margin = margin[np.isfinite(margin)]
        zone = self.options.long_limit_zone
        return self.options.long_limit_weight * float(np.sum(np.maximum(0.0, zone - margin) ** 2))

    def clearance_penalty(self, phi: np.ndarray) -> float:
        """``w_c max(0, z_c - d)^2`` with ``d`` the smallest distance of the checked pairs closer than ``z_c`` [m]."""
        zone, weight = self.options.long_clearance_zone, self.options.long_clearance_weight
        if not self.problem.avoids_collisions or weight == 0.0 or zone == 0.0:
            return 0.0
        near = self.problem.collision_checker.clearance(self.arm.configuration(phi), below=zone)
        return 0.0 if near is None else weight * max(0.0, zone - near.distance) ** 2

    def residual(self, end: RolloutEnd) -> np.ndarray:
        """What the steering drives to zero: ``p_ee - p_goal`` (3,) [m], or ``phi - phi*`` (n,) [rad] towards a waypoint."""
        if self.waypoint is None:
            return end.ee_world - self.problem.goal
        return end.joints - self.waypoint

    def merit(self, end: RolloutEnd) -> float:
        """The merit of a rollout's end; inf if it left the limits' margin or met a singular primitive."""
        if end.singular is not None or end.margin < self.options.limit_margin:
            return math.inf
        return float(np.linalg.norm(self.residual(end))) + self.limit_penalty(end.joints) + self.clearance_penalty(end.joints)

    # -- rollouts ---------------------------------------------------------------------

    def roll(self, segments: Sequence[Segment], start: np.ndarray) -> RolloutEnd:
        """One counted rollout of ``segments`` from joints ``start``."""
        self.ctx.ledger.spend("rollouts")
        return self.rollout.end_state(segments, start=start)

    def _note_rejection(self, tally: Counter, end: RolloutEnd) -> None:
        if end.singular is not None:
            tally[f"singular {abs(end.singular)}"] += 1
        elif end.margin < self.options.limit_margin:
            j = int(np.argmin(self.arm.limit_margin(end.joints)))
            tally[f"limit {self.arm.joint_names[j]}"] += 1

    def path_fault(self, segments: Sequence[Segment], start: np.ndarray) -> str | None:
        """What is wrong with the dense path of ``segments`` from ``start``, or None.

        ``"collision a-b"``: two checked bodies closer than the collision margin
        plus :data:`COLLISION_SAFETY` (coarse samples first: most collisions show there); ``"singular i"``:
        primitive ``i`` meets a singular configuration at the dense steps, which
        the planning steps can pass over.
        """
        margin = self.problem.task.collision.collision_margin + COLLISION_SAFETY
        checker = self.problem.collision_checker if self.problem.avoids_collisions else None
        try:
            _, joints = self.problem.rollout.joint_path(segments, start=start)
        except SingularPrimitive as e:
            return f"singular {e.primitive}"
        if checker is None:
            return None
        self.ctx.ledger.note("collision_checks")
        k = checker.first_colliding_sample(joints, margin)
        if k is None:
            return None
        hit = checker.clearance(self.arm.configuration(joints[k]), below=margin)
        return "collision " + ("-".join(hit.pair) if hit is not None else "unknown pair")

    # -- moves ------------------------------------------------------------------------

    def moves(self, end: RolloutEnd, last: int | None, trust: float) -> list[tuple[float, list[Segment]]]:
        """Candidate moves at the end ``end`` of the sequence with their predicted merit, best first."""
        opts = self.options
        phi = end.joints
        r = -self.residual(end)
        local = local_fields(self.rollout, phi, self.positive)
        J = local.ee_jacobian if self.waypoint is None else np.eye(phi.size)
        a_max = opts.long_first_order_step * trust
        e2_max = (opts.long_commutator_step**2) * trust
        out: list[tuple[float, list[Segment]]] = []
        for i, f in local.fields.items():
            d = J @ f
            dd = float(d @ d)
            for s in (1, -1):
                if s * i not in self.codes or dd <= 0.0:
                    continue
                a = min(s * float(r @ d) / dd, a_max)
                if a > 1e-9:
                    pred = float(np.linalg.norm(r - s * a * d)) + self.limit_penalty(phi + s * a * f)
                    out.append((pred, [Segment(s * i, a)]))
        for (i, j), b in local.brackets.items():
            if not all(c in self.codes for c in (i, j, -i, -j)):
                continue
            d = J @ b
            dd = float(d @ d)
            if dd <= 0.0:
                continue
            for s in (1, -1):
                e2 = min(s * float(r @ d) / dd, e2_max)
                if e2 <= 1e-12:
                    continue
                e = math.sqrt(e2)
                first, second = (i, j) if s > 0 else (j, i)  # [f_j, f_i] = -[f_i, f_j]
                loop = [Segment(first, e), Segment(second, e), Segment(-first, e), Segment(-second, e)]
                pred = float(np.linalg.norm(r - s * e2 * d)) + self.limit_penalty(phi + s * e2 * b)
                out.append((pred, _rotated(loop, last)))
        out.sort(key=lambda item: item[0])
        return out

    # -- the window polish ------------------------------------------------------------

    def polish_window(self, base: np.ndarray, segments: list[Segment], merit: float, end: RolloutEnd) -> tuple[list[Segment], float, RolloutEnd]:
        """Levenberg-Marquardt on the signed durations of ``segments`` (rolled from ``base``) towards the goal.

        The Jacobian column of duration ``s`` is a forward difference: the
        state after segment ``s`` moved by ``eps f_s`` there (first-order
        exact), rolled through the segments after it only. Steps are accepted
        when they lower the merit; each duration moves at most
        :data:`WINDOW_STEP_LIMIT` per step.
        """
        codes = [s.primitive for s in segments]
        x = np.array([s.duration for s in segments])
        k = len(x)
        if k == 0:
            return list(segments), merit, end
        eps = self.options.finite_difference
        damping = 1e-4
        for _ in range(self.options.long_window_iterations):
            residual = self.residual(end)
            if self.waypoint is None and float(np.linalg.norm(residual)) <= self.ctx.target:
                break
            if self.joint_goal and joint_error(end.joints, self.waypoint) <= self.ctx.joint_target:
                break
            states = self.states_along(_segments(codes, x), base)
            J = np.empty((residual.size, k))
            try:
                for col in range(k):
                    moved = states[col + 1] + eps * self.rollout.joint_rate(states[col + 1], codes[col])
                    rest = _segments(codes[col + 1 :], x[col + 1 :])
                    J[:, col] = (self.residual(self.roll(rest, moved)) - residual) / eps
            except SingularPrimitive:  # a segment ends at a singular configuration: no derivative there
                break
            def accept(delta: np.ndarray, codes=codes, x=x, merit=merit):
                delta = delta / max(1.0, float(np.abs(delta).max()) / WINDOW_STEP_LIMIT)
                trial = x + delta
                trial_codes = [-c if v < 0.0 else c for c, v in zip(codes, trial)]
                trial_end = self.roll(_segments(trial_codes, np.abs(trial)), base)
                trial_merit = self.merit(trial_end)
                return (trial_codes, np.abs(trial), trial_merit, trial_end) if trial_merit < merit else None

            step, damping = damped_step(J, residual, damping, accept)
            accepted = step is not None
            if accepted:
                codes, x, merit, end = step
            if not accepted:
                break
        return _segments(codes, x), merit, end

    def states_along(self, segments: Sequence[Segment], start: np.ndarray) -> list[np.ndarray]:
        """The joints at ``start`` and after each segment (one counted rollout, segment by segment)."""
        self.ctx.ledger.spend("rollouts")
        states = [np.asarray(start, dtype=float)]
        for seg in segments:
            states.append(self.rollout.end_state([seg], start=states[-1]).joints)
        return states

    # -- the loop ---------------------------------------------------------------------

    def run(self, prefix: Sequence[Segment] = ()) -> SteerResult:
        """Steer from the end of ``prefix`` (a sequence from the start) to the goal."""
        ctx = self.ctx
        sequence: list[Segment] = []
        append_segments(sequence, prefix)
        states = [self.problem.start.copy()]
        stop, iterations, escapes = "stalled", 0, 0
        log: list[float] = []  # |residual| after each accepted move since the last switch
        best = (math.inf, tuple(sequence))  # (end-effector error, sequence) closest to the goal so far
        try:
            states = self.states_along(sequence, states[0])
            end = self.roll([], states[-1])
            trust = 1.0
            while True:
                if self.joint_goal:  # the largest joint error decides [rad]
                    error, target = joint_error(end.joints, self.waypoint), ctx.joint_target
                else:
                    error, target = float(np.linalg.norm(end.ee_world - self.problem.goal)), ctx.target
                if error < best[0]:
                    best = (error, tuple(sequence))
                if error <= target:
                    stop = "target_reached"
                    break
                if self.deadline is not None and time.perf_counter() >= self.deadline:
                    stop = "max_time"
                    break
                if self.problem.dense_samples_bound([s.duration for s in sequence]) > LENGTH_SHARE * MAX_TRAJECTORY_SAMPLES:
                    stop = "max_length"  # a longer plan could not be sampled into a plan file
                    break
                if not self.joint_goal and self.waypoint is not None and float(np.linalg.norm(end.joints - self.waypoint)) <= WAYPOINT_REACHED:
                    self.waypoint, trust, log = None, 1.0, []  # at the waypoint: descend on the end-effector error again
                iterations += 1
                tally: Counter = Counter()
                accepted = self._step(sequence, states, end, trust, tally)
                self._recent = (self._recent + [tally])[-DIAGNOSIS_ITERATIONS:]
                if accepted is not None:
                    end, trust = accepted, min(1.0, 1.5 * trust)
                    if ctx.progress is not None:
                        ctx.progress(ctx.ledger.evaluations, float(np.linalg.norm(end.ee_world - self.problem.goal)), ctx.elapsed)
                    log.append(float(np.linalg.norm(self.residual(end))))
                    if len(log) <= SLOW_ITERATIONS or log[-1] < (1.0 - SLOW_GAIN) * log[-1 - SLOW_ITERATIONS]:
                        continue
                else:
                    trust *= 0.5
                    if trust >= MIN_TRUST:
                        continue
                # Stalled, or too slow. On the end-effector error: go by a joint-space waypoint whose
                # end effector is at the goal (the next one if the last did not help); towards a
                # waypoint: back to the end-effector error.
                log = []
                if self.joint_goal:  # no other way to a joint goal than descending on it
                    break
                if self.waypoint is not None:
                    self.waypoint, trust = None, 1.0
                    continue
                if escapes >= self.options.long_waypoints:
                    break
                escapes += 1
                waypoints = solve_ik(self.problem, end.joints, 0.5 * ctx.target, 2 * self.options.limit_margin, ctx.rng)
                if len(waypoints) < escapes:
                    if not waypoints:  # evidence: nothing within the limits and clear puts the end effector there
                        self._recent.append(Counter({NO_WAYPOINT: 1}))
                    break
                self.waypoint, trust = waypoints[escapes - 1], 1.0
                log = []
        except BudgetSpent:
            stop = "max_evaluations"
        blocked: Counter = Counter()
        for tally in self._recent:
            blocked.update(tally)
        if stop != "target_reached" and best[1] != tuple(sequence):
            sequence = list(best[1])  # short of the goal: the closest the steering came (towards a waypoint it may move away)
        final = self.rollout.end_state(sequence) if sequence else None
        error = float(np.linalg.norm((final.ee_world if final else self.rollout.ee_start_world) - self.problem.goal))
        return SteerResult(tuple(sequence), error, stop, iterations, dict(blocked.most_common()))

    def _step(self, sequence: list[Segment], states: list[np.ndarray], current: RolloutEnd, trust: float, tally: Counter):
        """One iteration: append the best accepted move. Returns the new end, or None if no move was accepted."""
        opts = self.options
        phi = states[-1]
        merit = self.merit(current)
        last = sequence[-1].primitive if sequence else None
        good: list[_Candidate] = []
        for _, segments in self.moves(current, last, trust)[: opts.long_candidates]:
            end = self.roll(segments, phi)
            m = self.merit(end)
            if not math.isfinite(m):
                self._note_rejection(tally, end)
                continue
            if m >= merit:
                tally["no_improvement"] += 1
                continue
            arc = arc_of(segments)
            if last is not None and segments[0].primitive == -last:  # it cancels into the last segment
                arc -= 2.0 * min(segments[0].duration, sequence[-1].duration)
            good.append(_Candidate(segments, end, m, max(arc, 1e-9)))
        good.sort(key=lambda c: -(merit - c.merit) / c.arc)
        for candidate in good[: opts.long_polish_candidates]:
            w = min(len(sequence), max(0, opts.long_window - len(candidate.segments)))
            base = states[len(sequence) - w]
            window = sequence[len(sequence) - w :] + candidate.segments
            window_end = self.roll(window, base) if w else candidate.end
            polished, m, end = self.polish_window(base, window, self.merit(window_end), window_end)
            if not m < merit:
                polished, m, end, base, w = candidate.segments, candidate.merit, candidate.end, phi, 0
            fault = self.path_fault(polished, base)
            if fault is not None and w:  # the polished window fails: try the move as it was
                polished, m, end, base, w = candidate.segments, candidate.merit, candidate.end, phi, 0
                fault = self.path_fault(polished, base)
            if fault is not None:
                tally[fault] += 1
                continue
            del sequence[len(sequence) - w :]
            kept = list(sequence)
            append_segments(sequence, polished)
            # Merging may reach back into the kept sequence: states from the first changed segment on.
            same = next((k for k, (a, b) in enumerate(zip(kept, sequence)) if a != b), min(len(kept), len(sequence)))
            del states[same + 1 :]
            states.extend(self.states_along(sequence[same:], states[-1])[1:])
            return end
        return None


def _segments(codes: Sequence[int], durations: Sequence[float]) -> list[Segment]:
    return [Segment(int(c), float(t)) for c, t in zip(codes, durations)]


def _rotated(loop: list[Segment], last: int | None) -> list[Segment]:
    """The cyclic rotation of a commutator loop whose first segment cancels the code ``last``, if any.

    Rotations are conjugates of the loop by one of its own segments: the
    same second-order displacement, up to ``O(e^3)``.
    """
    if last is not None:
        for k in range(4):
            if loop[k].primitive == -last:
                return loop[k:] + loop[:k]
    return loop
