"""The planner: mixed-variable MADS over primitive sequences (the paper's section IV).

Variables: ``P`` (h categorical codes in ``-z..z``, 0 = stay, sign = direction)
and ``T`` (h durations in ``[0, max_duration]``). Objective: the end-effector
distance to the goal [m]. Constraint: the joint limits along the whole path,
``g = limit_margin - margin(P, T) <= 0`` with ``margin`` the smallest distance
to a limit over every RK4 node [rad] (a small required margin keeps the dense
plan, sampled between the nodes, inside the limits too). Second constraint:
no collision along the path (:meth:`~hdc_pin.problem.Problem.first_collision`,
coal at every dense sample, ``planner.collision_margin`` apart); a colliding
path is rejected outright (extreme barrier). It is checked only for points
that would improve the best feasible one (of all evaluations, or of those
MADS has seen) and for the answer, so it costs tens of dense passes per
plan, not one per evaluation.

MADS (:mod:`hdc_pin.mads`) supplies the globalisation: OrthoMADS polls of
``T``, a categorical poll over neighbouring sequences, the extended poll and
the progressive barrier. What makes it fast is a search step that uses the
structure of the problem: every primitive's path is a curve, cheap to scan.

1. *Greedy construction* (first iteration, and to fill empty slots later):
   slot by slot, scan every allowed signed primitive's curve from the current
   configuration (:meth:`~hdc_pin.rollout.PathIntegrator.scan`, within the
   joint limits and free of collisions) and keep the node closest to the
   goal; stop when no curve gets closer.
2. *Polish* (every iteration, once per incumbent): Levenberg-Marquardt on the
   *signed* durations of the active slots (a duration pushed below zero
   reverses its primitive, which retraces the curve: the end point is smooth
   through zero), finite-difference Jacobian of the end point, steps kept
   only if they improve while staying feasible, up to 20 steps, stopping
   after three that gain under 10 % each. With three or more active slots it
   converges quadratically where the Jacobian has rank 3; with one it is the
   closest point along the curve.
3. *Finishing*: in the slots the greedy construction leaves free (three),
   the primitives whose end-effector tangents ``J* qdot^a`` reach the goal
   by non-negative least squares (a first-order step with well-spread
   directions, where greedy choices all point the same way), then polished.
4. *Restarts*: when none of these helps, from the start again, each polished
   and finished: the greedy construction with its first slot forced to each
   signed primitive in turn, alternated with random sequences of 1-3
   primitives (durations 0.1-2 s) so that each kind gets half of the
   restarts' evaluations. A search step runs restarts until one beats the
   incumbent or the restarts have used ``restart_share`` (half) of all
   evaluations so far, a budget share like NOMAD's VNS search trigger.

The search step tries these ideas in turn within one MADS iteration; MADS
stops at the first candidate that improves its incumbent. MADS's extended
poll is limited to the 8 best triggered neighbours per iteration
(``extended_poll_limit``): on a stalled incumbent nearly every neighbour
triggers it (``f(y) < f(x) + xi``) and, unlimited, it took 3910 of a 5000
evaluation budget in 3 iterations, leaving the restarts nothing.

Evaluations are counted honestly: every rollout of a sequence counts one,
and so does every curve scan (it costs about as much as one rollout).
Collision passes are not evaluations; ``counts["collision_checks"]`` has
their number (each costs a dense pass of the path, up to tenths of a second
when bodies pass within millimetres of the margin).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from .exceptions import SingularPrimitive
from .mads import MadsOptions, MadsProgress, MadsResult, SearchState, minimize
from .model import reach_bound
from .problem import Evaluation, Problem


@dataclass(frozen=True)
class PlannerOptions:
    """Planner settings (the scenario's ``[planner]`` table gives seed and budget).

    Attributes:
        seed: Seed of MADS's random generator.
        max_evaluations: Budget: rollouts plus curve scans.
        target_fraction: Stop when the error is below this fraction of the
            goal tolerance (margin for the dense re-rollout of the plan).
        limit_margin: Required distance to the joint limits at the RK4 nodes [rad].
        greedy: Use the greedy construction and the restarts in the search step.
        polish: Use the Levenberg-Marquardt polish in the search step.
        polish_iterations: Largest number of LM steps per polish.
        finite_difference: Step of the finite-difference Jacobian [s].
        extended_poll_trigger: MV-MADS's xi [m].
        extended_poll_limit: MADS's extended polls per iteration (None: all).
        restart_share: Largest fraction of all evaluations so far that the
            search step's restarts may have used when it starts another one
            (at least one restart runs per search step).
    """

    seed: int = 0
    max_evaluations: int = 20000
    target_fraction: float = 0.5
    limit_margin: float = 0.005
    greedy: bool = True
    polish: bool = True
    polish_iterations: int = 20
    finite_difference: float = 1e-6
    extended_poll_trigger: float = 0.05
    extended_poll_limit: int | None = 8
    restart_share: float = 0.5

    def __post_init__(self) -> None:
        if self.max_evaluations < 1:
            raise ValueError("max_evaluations must be >= 1")
        if not 0 < self.target_fraction <= 1:
            raise ValueError("target_fraction must be in (0, 1]")
        if self.limit_margin < 0:
            raise ValueError("limit_margin must be >= 0")
        if not 0 <= self.restart_share <= 1:
            raise ValueError("restart_share must be in [0, 1]")


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Outcome of :func:`plan`.

    Attributes:
        reached: The goal was reached within tolerance, within the limits.
        status: ``"reached"`` or ``"not_reached"``.
        stop: Why the search stopped: MADS's status (``"target_reached"``,
            ``"max_evaluations"``, ``"min_frame_size"``, ...) or ``"unreachable"`` when the
            goal is farther from the fixed CoM than :func:`~hdc_pin.model.reach_bound`.
        error: End-effector distance to the goal of the best plan [m].
        violation: Joint-limit violation of the best plan [rad].
        margin: Smallest distance to a joint limit along the best plan [rad].
        primitives: The best ``P``.
        durations: The best ``T`` [s].
        evaluations: Rollouts plus curve scans.
        wall_time: Seconds.
        seed: The seed used.
        history: ``(evaluations, best error)`` whenever the best feasible error improved.
        counts: Evaluations by origin (``scan``, ``polish``, ``mads``) and MADS's own counts.
    """

    reached: bool
    status: str
    stop: str
    error: float
    violation: float
    margin: float
    primitives: tuple[int, ...]
    durations: tuple[float, ...]
    evaluations: int
    wall_time: float
    seed: int
    history: tuple[tuple[int, float], ...]
    counts: dict


class _Budget(Exception):
    """Raised inside the search when the evaluation budget is spent."""


@dataclass(eq=False)
class _Planner:
    """State shared by the blackbox, the search step and the neighbourhood."""

    problem: Problem
    options: PlannerOptions
    progress: Callable[[int, float, float], None] | None = None
    memo: dict = field(default_factory=dict)
    rollouts: int = 0
    scans: int = 0
    polish_rollouts: int = 0
    collision_checks: int = 0
    greedy_restart_evaluations: int = 0
    random_restart_evaluations: int = 0
    random_restarts: int = 0
    polished: set = field(default_factory=set)
    extended: set = field(default_factory=set)
    best_error: float = math.inf
    mads_best_error: float = math.inf  # best feasible error among the points MADS has seen
    collision_checked: set = field(default_factory=set)
    history: list = field(default_factory=list)
    start_time: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        p = self.problem
        self.h = p.segments
        self.codes = p.allowed_primitives
        self.lower = np.zeros(self.h)
        self.upper = np.full(self.h, p.max_duration)
        self.target = self.options.target_fraction * p.tolerance
        self.restarts = [code for code in self.codes if code != 0]  # greedy restarts, one per code
        # Slots the greedy construction leaves to the finishing step: one per task dimension.
        self.reserve = min(3, max(0, self.h - 1))
        self.finish_trust = 1.0  # [rad] largest first-order step of one slot

    # -- evaluations ------------------------------------------------------------------

    @property
    def evaluations(self) -> int:
        return self.rollouts + self.scans

    @property
    def restart_evaluations(self) -> int:
        """Evaluations spent by both kinds of restarts."""
        return self.greedy_restart_evaluations + self.random_restart_evaluations

    def _spend(self, count: int = 1) -> None:
        if self.evaluations + count > self.options.max_evaluations:
            raise _Budget

    @staticmethod
    def _key(c: Sequence[int], x: np.ndarray) -> tuple:
        return tuple(c), tuple(np.round(np.asarray(x, dtype=float), 12))

    def evaluate(self, c: Sequence[int], x: np.ndarray) -> Evaluation:
        """One rollout (memoised: MADS re-evaluating a search point costs nothing)."""
        key = self._key(c, x)
        found = self.memo.get(key)
        if found is not None:
            return found
        self._spend()
        found = self.problem.evaluate(key[0], key[1])
        self.rollouts += 1
        self.memo[key] = found
        if self.feasible(found) and found.error < self.best_error:
            # Collisions are checked lazily (a dense pass costs tens of rollouts): here on the
            # points that would improve the best one, in blackbox() on those that would
            # improve MADS's incumbent, and on the final answer.
            found = self.check_collision(key)
            if self.feasible(found):
                self.best_error = found.error
                self.history.append((self.evaluations, found.error))
                if self.progress is not None:
                    self.progress(self.evaluations, found.error, time.perf_counter() - self.start_time)
        return found

    def check_collision(self, key: tuple) -> Evaluation:
        """The memoised evaluation of ``key`` with its path checked for collisions (once)."""
        found = self.memo[key]
        if key not in self.collision_checked:
            self.collision_checked.add(key)
            self.collision_checks += 1
            hit = self.problem.first_collision(*key)
            if hit is not None:
                found = self.memo[key] = dataclasses.replace(found, collision=hit)
        return found

    def constraint(self, e: Evaluation) -> float:
        """``g = limit_margin - margin`` [rad]; feasible when <= 0 (inf if singular or colliding)."""
        if e.singular is not None or e.collision is not None:
            return math.inf
        return self.options.limit_margin - e.margin

    def feasible(self, e: Evaluation) -> bool:
        return self.constraint(e) <= 0.0

    def blackbox(self, c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        try:
            e = self.evaluate(c, x)
        except _Budget:  # spent by the search's scans: reject, and the callback stops MADS
            return math.inf, [math.inf]
        if self.feasible(e) and e.error < self.mads_best_error:
            # It may become MADS's incumbent: check it too (the best overall may be a search
            # probe MADS never sees).
            e = self.check_collision(self._key(c, x))
            if self.feasible(e):
                self.mads_best_error = e.error
        return e.error, [self.constraint(e)]

    def mads_callback(self, progress: MadsProgress) -> bool:
        if self.progress is not None:  # a heartbeat; the printer throttles itself
            self.progress(self.evaluations, self.best_error, time.perf_counter() - self.start_time)
        return self.evaluations >= self.options.max_evaluations

    # -- neighbourhood ------------------------------------------------------------------

    def neighbours(self, c: tuple) -> list[tuple]:
        """Sequences one edit away: flip or change a slot, delete it, swap two, extend."""
        out: list[tuple] = []
        seen = {c}

        def add(candidate: list[int]) -> None:
            t = tuple(candidate)
            if t not in seen:
                seen.add(t)
                out.append(t)

        active = [i for i, code in enumerate(c) if code != 0]
        for i in active:  # sign flips first: the cheapest idea
            if -c[i] in self.codes:
                add([*c[:i], -c[i], *c[i + 1 :]])
        for i in active:  # another primitive in this slot
            for code in self.codes:
                if code not in (0, c[i], -c[i]):
                    add([*c[:i], code, *c[i + 1 :]])
        for i in active:  # delete a slot (its duration goes with it)
            add([*c[:i], *c[i + 1 :], 0])
        for a, b in zip(active, active[1:]):  # swap neighbouring active slots
            swapped = list(c)
            swapped[a], swapped[b] = swapped[b], swapped[a]
            add(swapped)
        empty = [i for i, code in enumerate(c) if code == 0]
        if empty:  # extend: the first empty slot takes any primitive
            i = empty[0]
            for code in self.codes:
                if code != 0:
                    add([*c[:i], code, *c[i + 1 :]])
        return out

    # -- search: greedy construction ------------------------------------------------------

    def state_after(self, c: Sequence[int], x: np.ndarray, slots: int) -> np.ndarray:
        """Joint values after the first ``slots`` slots of ``(c, x)``."""
        segments = self.problem.to_segments(c[:slots], x[:slots])
        return self.problem.integrator.end_state(segments).joints

    def greedy(
        self, c: Sequence[int], x: np.ndarray, first_slot: int, forced: int | None = None
    ) -> tuple[tuple, np.ndarray] | None:
        """Fill slots ``first_slot..h-1`` greedily from the configuration reached before them.

        ``forced`` restricts the first filled slot to one signed primitive (a restart).
        Returns the new point, or None if no curve gets closer to the goal.
        """
        integrator = self.problem.integrator
        goal = self.problem.goal
        c, x = list(c), np.array(x, dtype=float)
        phi = self.state_after(c, x, first_slot) if first_slot else self.problem.start.copy()
        if first_slot:
            self.rollouts += 1  # the prefix rollout
        current = float(np.linalg.norm(integrator.ee_and_base_in_world(phi)[0] - goal))
        margin_needed = self.options.limit_margin
        changed = False
        for slot in range(first_slot, max(first_slot, self.h - self.reserve)):
            scans = {}
            for code in self.codes:
                if code == 0 or (forced is not None and slot == first_slot and code != forced):
                    continue
                self._spend()
                scan = integrator.scan(phi, code, self.problem.max_duration)
                self.scans += 1
                inside = np.min(self.problem.arm.limit_margin(scan.joints), axis=1) >= margin_needed
                distance = np.where(inside, np.linalg.norm(scan.ee_world - goal, axis=1), np.inf)
                distance[0] = np.inf  # the start of the curve is no move
                scans[code] = (scan, distance)
            bound = math.inf if forced is not None and slot == first_slot else current
            best = self._closest_clear_node(scans, bound)
            if best is None:
                break
            current, c[slot], x[slot], phi = best
            changed = True
            if current <= self.target:
                break
        for slot in range(self.h):  # a stop code keeps the incumbent's duration, harmless
            if c[slot] == 0 and slot >= first_slot:
                x[slot] = 0.0
        return (tuple(c), x) if changed else None

    def _closest_clear_node(self, scans: dict, bound: float) -> tuple[float, int, float, np.ndarray] | None:
        """The scanned node closest to the goal (closer than ``bound``) reached without collision.

        Only the winner's curve is checked, node by node up to the winner (the
        scan's spacing; the full evaluation checks densely later). A collision
        cuts that curve there and the next best node is tried.
        """
        checked = {code: 0 for code in scans}  # nodes known clear on each curve
        while scans:
            nearest = {code: int(np.argmin(distance)) for code, (_, distance) in scans.items()}
            code = min(nearest, key=lambda c: scans[c][1][nearest[c]])
            scan, distance = scans[code]
            k = nearest[code]
            if not distance[k] < bound:
                return None
            hit = next((i for i in range(checked[code] + 1, k + 1) if self.problem.collides(scan.joints[i])), None)
            if hit is None:
                return float(distance[k]), code, float(scan.tau[k]), scan.joints[k]
            distance[hit:] = np.inf  # the curve is cut at its first collision
            checked[code] = hit - 1
        return None

    # -- search: the finishing step (tangent basis, non-negative least squares) ---------------

    def finish(self, c: tuple, x: np.ndarray) -> tuple[tuple, np.ndarray] | None:
        """Append up to three primitives whose end-effector tangents reach the goal.

        At the end configuration of ``(c, x)`` every signed primitive moves the
        end effector along a tangent ``a = J* qdot^a``. The non-negative least
        squares problem ``min |A t - (p_goal - p_ee)|, t >= 0`` over all signed
        tangents (scipy's NNLS) picks at most three of them with durations
        ``t``: a first-order step to the goal that uses well-spread directions,
        which the polish then makes exact. Returns the polished point, or None.
        """
        last_active = max((i for i, code in enumerate(c) if code != 0), default=-1)
        free = self.h - 1 - last_active
        if free < 1:
            return None
        integrator = self.problem.integrator
        phi = self.state_after(c, x, last_active + 1) if last_active >= 0 else self.problem.start.copy()
        self._spend()
        self.rollouts += 1  # the prefix rollout
        ee, _ = integrator.ee_and_base_in_world(phi)
        J = integrator.ee_jacobian(phi)
        codes, columns = [], []
        for code in self.codes:
            if code == 0:
                continue
            try:
                rate = integrator.rate_function(code)
                joints = list(integrator.primitive(code).joints)
                y = [phi[j] for j in joints]
                columns.append(J[:, joints] @ np.asarray(rate(y, y, 0.0)))
                codes.append(code)
            except SingularPrimitive:
                continue
        if not codes:
            return None
        t, _ = scipy.optimize.nnls(np.array(columns).T, self.problem.goal - ee)
        chosen = [k for k in np.argsort(-t) if t[k] > 0][:free]
        if not chosen:
            return None
        # A first-order step is trusted up to 1 rad per slot; the polish goes on from there.
        scale = min(1.0, self.finish_trust / max(float(t[k]) for k in chosen))
        c2, x2 = list(c), np.array(x, dtype=float)
        for slot, k in enumerate(chosen, start=last_active + 1):
            c2[slot], x2[slot] = codes[k], min(scale * float(t[k]), self.problem.max_duration)
        candidate = (tuple(c2), x2)
        polished = self.polish(*candidate, only=range(last_active + 1, self.h))
        return polished or candidate

    # -- search: Levenberg-Marquardt polish of the durations --------------------------------

    def polish(self, c: tuple, x: np.ndarray, only: Sequence[int] | None = None) -> tuple[tuple, np.ndarray] | None:
        """LM on the active durations of ``(c, x)`` (or those in ``only``); the best feasible point found, or None."""
        active = [i for i, code in enumerate(c) if code != 0 and (only is None or i in only)]
        if not active:
            return None
        goal = self.problem.goal
        x = np.array(x, dtype=float)
        current = self.evaluate(c, x)
        if not self.feasible(current) and only is None:
            return None
        improved = False
        slow = 0  # consecutive steps that gained under 10 %
        damping = 1e-6
        eps = self.options.finite_difference
        for _ in range(self.options.polish_iterations):
            if current.error <= self.target:
                break
            r = current.end_effector - goal
            J = np.empty((3, len(active)))
            for col, i in enumerate(active):
                step = eps if x[i] + eps <= self.upper[i] else -eps
                probe = x.copy()
                probe[i] += step
                before = self.rollouts
                J[:, col] = (self.evaluate(c, probe).end_effector - current.end_effector) / step
                self.polish_rollouts += self.rollouts - before
            accepted = False
            for _ in range(4):  # raise the damping until a step improves
                JtJ = J.T @ J
                delta = np.linalg.solve(JtJ + damping * (np.trace(JtJ) / len(active) + 1e-12) * np.eye(len(active)), -J.T @ r)
                trial_c, trial = self._signed_step(c, x, active, delta)
                before = self.rollouts
                candidate = self.evaluate(trial_c, trial)
                self.polish_rollouts += self.rollouts - before
                if self.feasible(candidate) and candidate.error < current.error:
                    slow = slow + 1 if candidate.error > 0.9 * current.error else 0
                    c, x, current, accepted, improved = trial_c, trial, candidate, True, True
                    damping = max(damping / 10, 1e-9)
                    break
                damping *= 100
            if not accepted or slow >= 3:
                break  # no step, or three under 10 %: a bound or a local minimum, not worth more
        self.polished.add(self._key(c, x))  # polishing it again would give the same answer
        return (c, x) if improved else None

    def _signed_step(self, c: tuple, x: np.ndarray, active: Sequence[int], delta: np.ndarray) -> tuple[tuple, np.ndarray]:
        """Durations ``x + delta`` on the active slots, a duration driven below 0 reversing its primitive.

        Running ``-i`` for ``t`` retraces ``+i`` for ``t`` backwards (its rate is
        the exact opposite at every point), so the end point is a smooth function
        of the *signed* duration through 0: the LM step continues there instead
        of stopping at the bound. Without the opposite code (``directions =
        "positive"``) the duration stops at 0.
        """
        c2, x2 = list(c), np.array(x, dtype=float)
        for i, d in zip(active, delta):
            value = x2[i] + d
            if value < 0.0 and -c2[i] in self.codes:
                c2[i], value = -c2[i], -value
            x2[i] = min(max(value, self.lower[i]), self.upper[i])
        return tuple(c2), x2

    def _merit(self, c: tuple, x: np.ndarray) -> tuple[bool, float]:
        """Sort key of a point: feasible first, then by error."""
        e = self.evaluate(c, x)
        return (not self.feasible(e), e.error)

    def _improve(self, c: tuple, x: np.ndarray) -> tuple[tuple, np.ndarray]:
        """Polish a constructed point, then finish it in the reserved slots if still short."""
        if not self.options.polish:
            return c, x
        c, x = self.polish(c, x) or (c, x)
        if self.evaluate(c, x).error > self.target:
            finished = self.finish(c, x)
            if finished is not None and self.evaluate(*finished).error < self.evaluate(c, x).error:
                return finished
        return c, x

    # -- the search step MADS calls once per iteration --------------------------------------

    def search(self, state: SearchState) -> Iterator[tuple[tuple, np.ndarray]]:
        """The candidates of one search step, cheapest idea first.

        MADS evaluates them in order and stops at the first that improves its
        incumbent (the generator is not resumed), so each later idea runs only
        if the earlier ones did not succeed.
        """
        c, x = state.categorical, state.continuous
        try:
            if state.iteration == 0:
                # From the start: first the finishing step alone (enough for a nearby goal),
                # then the greedy construction if that does not reach the goal.
                candidates = []
                finished = self.finish(c, x) if self.options.polish else None
                if finished is not None:
                    candidates.append(finished)
                if finished is None or self.evaluate(*finished).error > self.target:
                    built = self.greedy(c, x, first_slot=0) if self.options.greedy else None
                    if built is not None:
                        candidates.append(self._improve(*built))
                # The better first: MADS stops at the first improvement.
                yield from sorted(candidates, key=lambda p: self._merit(*p))
            key = self._key(c, x)
            if self.options.polish and key not in self.polished:
                self.polished.add(key)
                polished = self.polish(c, x)
                if polished is not None:
                    yield polished
            if self.options.greedy and state.objective > self.target:
                last_active = max((i for i, code in enumerate(c) if code != 0), default=-1)
                if last_active + 1 < self.h and key not in self.extended:
                    self.extended.add(key)
                    finished = self.finish(c, x) if self.options.polish else None
                    if finished is not None:
                        yield finished
                    built = self.greedy(c, x, first_slot=last_active + 1)
                    if built is not None:
                        yield self._improve(*built)
                yield from self._restarts(state)
        except _Budget:
            return

    # -- search: restarts -----------------------------------------------------------------

    def _restarts(self, state: SearchState) -> Iterator[tuple[tuple, np.ndarray]]:
        """Restarts until one beats the incumbent or they have used ``restart_share`` of the evaluations.

        At least one runs per search step. Yields the improving point, else the
        best restart of this step (MADS evaluates it; it costs nothing more).
        """
        best, best_merit = None, (True, math.inf)
        while True:
            before = self.evaluations
            point = self._restart(state.continuous, state.rng)
            if point is not None:
                e = self.evaluate(*point)
                if self.feasible(e) and (state.violation > 0 or e.error < state.objective):
                    yield point
                    return
                merit = (not self.feasible(e), e.error)  # as _merit
                if merit < best_merit:
                    best, best_merit = point, merit
            spent_nothing = self.evaluations == before  # nothing left to try
            if spent_nothing or self.restart_evaluations >= self.options.restart_share * self.evaluations:
                break
        if best is not None:
            yield best

    def _restart(self, x: np.ndarray, rng: np.random.Generator) -> tuple[tuple, np.ndarray] | None:
        """One restart from the start, improved (polish, finish); None if it gives nothing feasible.

        Two kinds, alternated so that each gets half of the restarts' evaluations:
        the greedy construction with its first slot forced to each signed
        primitive in turn (a few hundred evaluations each on a 6-DOF arm), and
        random sequences of 1-3 primitives with durations in [0.1, 2] s (tens
        of evaluations each; seeded by MADS's generator). ``x`` is the
        incumbent's ``T``, the template the greedy construction overwrites.
        """
        greedy = bool(self.restarts) and self.greedy_restart_evaluations <= self.random_restart_evaluations
        before = self.evaluations
        try:
            if not greedy:
                return self._random_restart(rng)
            built = self.greedy(self.problem.initial_primitives, x, first_slot=0, forced=self.restarts.pop(0))
            return None if built is None else self._improve(*built)
        finally:  # counted even when the budget runs out inside
            if greedy:
                self.greedy_restart_evaluations += self.evaluations - before
            else:
                self.random_restart_evaluations += self.evaluations - before

    def _random_restart(self, rng: np.random.Generator) -> tuple[tuple, np.ndarray] | None:
        """A random sequence of 1-3 primitives from the start, improved; None if infeasible."""
        moving = [code for code in self.codes if code != 0]
        if not moving:
            return None
        self.random_restarts += 1
        k = int(rng.integers(1, min(3, self.h) + 1))
        c = [int(code) for code in rng.choice(moving, size=k)] + [0] * (self.h - k)
        durations = np.zeros(self.h)
        durations[:k] = rng.uniform(0.1, min(2.0, self.problem.max_duration), size=k)
        if not self.feasible(self.evaluate(c, durations)):
            return None
        return self._improve(tuple(c), durations)


def plan(
    problem: Problem,
    seed: int | None = None,
    max_evaluations: int | None = None,
    *,
    options: PlannerOptions | None = None,
    progress: Callable[[int, float, float], None] | None = None,
) -> PlanResult:
    """Plan a reactionless path to the problem's goal.

    Args:
        problem: The problem (scenario, model, goal).
        seed: Seed (default: the scenario's ``planner.seed``).
        max_evaluations: Budget (default: the scenario's ``planner.max_evaluations``).
        options: Further planner settings.
        progress: Called as ``progress(evaluations, best_error, elapsed)`` when the
            best feasible error improves.

    Returns:
        The best plan found; it stops as soon as the goal is within tolerance.
    """
    settings = problem.scenario.planner
    base = options or PlannerOptions()
    options = PlannerOptions(
        **{
            **base.__dict__,
            "seed": settings.seed if seed is None else seed,
            "max_evaluations": settings.max_evaluations if max_evaluations is None else max_evaluations,
        }
    )
    planner = _Planner(problem, options, progress)
    x0 = np.clip(np.asarray(problem.initial_durations, dtype=float), 0.0, problem.max_duration)
    distance = float(np.linalg.norm(problem.goal - problem.integrator.com_world))
    if distance > reach_bound(problem.arm):
        # Provably out of reach from the fixed CoM: report the initial guess at once.
        c0 = tuple(problem.initial_primitives)
        planner.evaluate(c0, x0)
        return _result(planner, None, c0, x0, stop="unreachable")
    x0 = np.clip(np.asarray(problem.initial_durations, dtype=float), 0.0, problem.max_duration)
    mads = minimize(
        planner.blackbox,
        tuple(problem.initial_primitives),
        x0,
        planner.lower,
        planner.upper,
        planner.neighbours,
        search=planner.search,
        options=MadsOptions(
            max_evaluations=options.max_evaluations,
            target_objective=planner.target,
            extended_poll_trigger=options.extended_poll_trigger,
            extended_poll_limit=options.extended_poll_limit,
            seed=options.seed,
            min_frame_size=1e-9,
        ),
        callback=planner.mads_callback,
    )
    stop = "max_evaluations" if mads.status == "stopped" else mads.status
    return _result(planner, mads, tuple(int(v) for v in mads.categorical), np.asarray(mads.continuous), stop)


def _result(planner: _Planner, mads: MadsResult | None, c: tuple, x: np.ndarray, stop: str) -> PlanResult:
    x = np.asarray(x, dtype=float)
    # MADS's best point is the best feasible one if any (search points pass through MADS too).
    key = planner._key(c, x)
    if key not in planner.memo:
        planner.memo[key] = planner.problem.evaluate(*key)
    best = planner.check_collision(key) if planner.feasible(planner.memo[key]) else planner.memo[key]
    reached = planner.feasible(best) and best.error <= planner.problem.tolerance
    return PlanResult(
        reached=reached,
        status="reached" if reached else "not_reached",
        stop=stop,
        error=best.error,
        violation=best.violation,
        margin=best.margin,
        primitives=c,
        durations=tuple(float(v) for v in x),
        evaluations=planner.evaluations,
        wall_time=time.perf_counter() - planner.start_time,
        seed=planner.options.seed,
        history=tuple(planner.history),
        counts={
            "rollouts": planner.rollouts,
            "scans": planner.scans,
            "polish_rollouts": planner.polish_rollouts,
            "collision_checks": planner.collision_checks,
            "restart_evaluations": planner.restart_evaluations,
            "random_restarts": planner.random_restarts,
            "mads_evaluations": 0 if mads is None else mads.evaluations,
            "mads_iterations": 0 if mads is None else mads.iterations,
            **({} if mads is None else {f"mads_{k}": v for k, v in mads.counts.items()}),
        },
    )


def terminal_progress(stream=None, interval: float = 0.5) -> Callable[[int, float, float], None]:
    """A progress printer for a terminal: best error, evaluations, elapsed, at most every ``interval`` s."""
    stream = stream or sys.stderr
    last = [-math.inf]

    def report(evaluations: int, error: float, elapsed: float) -> None:
        if elapsed - last[0] >= interval:
            last[0] = elapsed
            print(f"  best error {error:.3e} m   evaluations {evaluations:6d}   elapsed {elapsed:6.2f} s", file=stream, flush=True)

    return report
