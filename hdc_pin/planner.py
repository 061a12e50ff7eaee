"""The planner: mixed-variable MADS over primitive sequences (the paper's section IV).

Variables: ``P`` (h categorical codes in ``-z..z``, 0 = stay, sign = direction)
and ``T`` (h durations in ``[0, max_duration]``). Objective: the end-effector
distance to the goal [m]. Constraints: the joint limits along the whole path
(``g = limit_margin - margin(P, T) <= 0``, progressive barrier) and no
collision along it (extreme barrier; checked only for points that would
improve the best feasible one, see :mod:`hdc_pin.search.context`).

MADS (:mod:`hdc_pin.mads`) supplies the globalisation: OrthoMADS polls of
``T``, a categorical poll over neighbouring sequences
(:mod:`hdc_pin.search.neighbourhood`), the extended poll and the progressive
barrier. What makes it fast is a search step that uses the structure of the
problem (every primitive's path is a curve, cheap to scan): the ideas of
:mod:`hdc_pin.search`, asked in turn every iteration. MADS's extended poll is
limited to ``extended_poll_limit`` triggered neighbours per iteration: on a
stalled incumbent nearly every neighbour triggers it and, unlimited, it can
take the whole budget in a few iterations, leaving the restarts nothing.

Evaluations are counted by one :class:`~hdc_pin.search.ledger.Ledger`: every
rollout of a sequence counts one, and so does every curve scan (it costs
about as much as one rollout). Collision passes are counted apart.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Iterator

import numpy as np

from .exceptions import BudgetSpent, OptionError, SingularPrimitive
from .mads import MadsOptions, MadsProgress, MadsResult, SearchState, minimize
from .model import joint_error, reach_bound
from .options import PlannerOptions
from .plan_result import PlanResult, explain  # noqa: F401  (explain: re-exported, hdc_pin.planner.explain)
from .problem import Problem
from .rollout import Segment
from .search import Ledger, SearchContext, SearchIdea, build_ideas
from .search.compress import compress
from .search.context import Point, past, point_key
from .search.continuous import ContinuousOutcome, plan_continuous
from .search.manoeuvre import ManoeuvreOutcome, plan_manoeuvre
from .search.neighbourhood import neighbours
from .search.optimal import OptimalOutcome, plan_optimal
from .search.polish import polish
from .search.pose import pose_joint_problem
from .search.steer import Steering, arc_of
from .task import PlanningTask


class _MadsBlackbox:
    """MADS's view of the problem: the memoised evaluation, the constraint, the stop test."""

    def __init__(self, ctx: SearchContext, ideas: list[SearchIdea], deadline: float | None, stall: bool) -> None:
        self.ctx = ctx
        self.ideas = ideas
        self.deadline = deadline
        self.stall = stall  # stop when the best error has not fallen by 10 % over stall_evaluations
        self.best_error = math.inf  # best feasible error among the points MADS has seen
        self.reference = (0, math.inf)  # (evaluations, error) of the last 10 % improvement
        self.stop: str | None = None

    def __call__(self, c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        ctx = self.ctx
        try:
            e = ctx.evaluate(c, x)
        except BudgetSpent:  # spent by the search's scans: reject, and the callback stops MADS
            return math.inf, [math.inf]
        if ctx.feasible(e) and e.error < self.best_error:
            # It may become MADS's incumbent: check it too (the best overall may be a search
            # probe MADS never sees).
            e = ctx.check_collision(point_key(c, x))
            if ctx.feasible(e):
                self.best_error = e.error
        return e.error, [ctx.constraint(e)]

    def neighbours(self, c: tuple) -> list[tuple]:
        return neighbours(self.ctx.codes, c)

    def search(self, state: SearchState) -> Iterator[Point]:
        """The candidates of one search step: each idea's in turn, until the budget is spent."""
        try:
            for idea in self.ideas:
                yield from idea.propose(state, self.ctx)
        except BudgetSpent:
            return

    def callback(self, progress: MadsProgress) -> bool:
        ctx = self.ctx
        ctx.heartbeat()  # the printer throttles itself
        if ctx.best_error < 0.9 * self.reference[1]:
            self.reference = (ctx.ledger.evaluations, ctx.best_error)
        if ctx.ledger.exhausted:
            self.stop = "max_evaluations"
        elif self.deadline is not None and time.perf_counter() >= self.deadline:
            self.stop = "max_time"
        elif self.stall and ctx.ledger.evaluations - self.reference[0] > ctx.options.stall_evaluations:
            self.stop = "stalled"
        return self.stop is not None


def plan(
    problem: Problem,
    seed: int | None = None,
    max_evaluations: int | None = None,
    *,
    options: PlannerOptions | None = None,
    progress: Callable[[int, float, float], None] | None = None,
) -> PlanResult:
    """Plan a reactionless path to the problem's goal.

    ``options.mode`` chooses the planner: ``"slots"`` (MADS over ``h`` slots),
    ``"long"`` (long-horizon steering, :mod:`hdc_pin.search.steer`) or
    ``"auto"`` (slots; when they stall short of the goal, steering on from
    the best slot plan). A long plan that reaches the goal is then shortened
    (:mod:`hdc_pin.search.compress`).

    Args:
        problem: The problem (task, model, goal).
        seed: Replaces the options' seed.
        max_evaluations: Replaces the options' budget.
        options: The planner options, used whole (default: the task's,
            ``problem.task.planner``, i.e. the scenario's ``[planner]`` table).
            To change one field of the task's, pass
            ``problem.task.planner.replace(field=value)``.
        progress: Called as ``progress(evaluations, best_error, elapsed)`` when the
            best feasible error improves, and as a heartbeat.

    Returns:
        The best plan found; it stops as soon as the goal is within tolerance.
    """
    options = options if options is not None else problem.task.planner
    if seed is not None:
        options = options.replace(seed=seed)
    if max_evaluations is not None:
        options = options.replace(max_evaluations=max_evaluations)
    manoeuvre = problem.base_rotation is not None
    if (options.kind == "continuous" or manoeuvre) and problem.task.rollout.time_scaling == "limits":
        raise OptionError("planner.kind", 'a continuous plan cannot be timed under limits (planner.time_scaling = "limits" times primitive segments)')
    ctx = SearchContext(problem, options, Ledger(options.max_evaluations), progress)
    deadline = None if options.max_time is None else ctx.start_time + options.max_time
    c0 = tuple(problem.initial_primitives)
    x0 = np.clip(np.asarray(problem.initial_durations, dtype=float), 0.0, problem.max_duration)
    if manoeuvre:  # the base is to turn: one continuous loop, whatever planner.kind says (no primitive turns it)
        return _continuous_result(ctx, plan_manoeuvre(ctx, deadline), mode="manoeuvre")
    if problem.goal_rotation is not None:  # a pose: the joint goal of the nearest configuration at it (search/pose.py)
        joints, why, record = pose_joint_problem(problem, options.seed)
        if joints is None:
            ctx.evaluate(c0, x0)
            missed = _result(ctx, None, c0, x0, stop="pose_unreachable", mode="continuous" if options.kind == "continuous" else "long")
            return dataclasses.replace(missed, optimal_reason=why)
        result = plan(joints, options=options.replace(max_time=None if deadline is None else max(deadline - time.perf_counter(), 1.0)),
                      progress=progress)
        return dataclasses.replace(result, closure={**result.closure, **record}, wall_time=ctx.elapsed)
    distance = float(np.linalg.norm(problem.goal - problem.rollout.com_world))
    if distance > reach_bound(problem.arm):
        # Provably out of reach from the fixed CoM: report the initial guess at once.
        ctx.evaluate(c0, x0)  # the result names the planner asked for (auto would have started with slots)
        named = "continuous" if options.kind == "continuous" else options.mode if options.mode in ("long", "optimal") else "slots"
        return _result(ctx, None, c0, x0, stop="unreachable", mode=named)
    if options.kind == "continuous":
        return _continuous_result(ctx, plan_continuous(ctx, deadline))
    if problem.joint_goal and options.mode != "optimal":  # no slot stage: the steering descends on the joints
        return _plan_joint_goal(ctx, deadline)
    prefix: tuple[Segment, ...] = ()
    slots = None
    stages: dict[str, float] = {}
    if options.mode in ("auto", "slots"):
        slots = _plan_slots(ctx, c0, x0, deadline, stall=options.mode == "auto")
        stages["slots"] = ctx.elapsed
        if slots.reached and options.mode == "auto" and options.optimal and slots.evaluations > options.optimal_after_evaluations:
            return _shorter(ctx, slots, plan_optimal(ctx, deadline), stages)
        if slots.reached or options.mode == "slots" or slots.stop in ("max_evaluations", "max_time"):
            return dataclasses.replace(slots, stages=stages)
        if options.long_from_slots and math.isfinite(slots.error) and slots.violation == 0.0 and slots.colliding_pair is None:
            prefix = tuple(Segment(p, t) for p, t in zip(slots.primitives, slots.durations) if p != 0 and t > 0.0)
    optimal = None
    if options.mode == "optimal" or (options.mode == "auto" and options.optimal):
        optimal = plan_optimal(ctx, deadline if options.mode == "optimal" else _share(deadline, OPTIMAL_SHARE))
        stages.update(optimal.stages)
        if optimal.reached or options.mode == "optimal":
            return _optimal_result(ctx, optimal, stages)
    # the realisation ended feasible but short, nearer than the slot plan: the steering goes on from there too
    nearest = slots.error if prefix else float(np.linalg.norm(problem.rollout.ee_start_world - problem.goal))
    handed = optimal is not None and bool(optimal.closest) and optimal.closest_error < nearest
    t0 = ctx.elapsed
    steered = _plan_long(ctx, tuple(optimal.closest) if handed else prefix, deadline, slots)
    if handed and (deadline is None or time.perf_counter() < deadline):
        other = _plan_long(ctx, prefix, deadline, slots)  # from the slot plan as before: the better plan is kept

        def rank(r: PlanResult) -> tuple[bool, float]:  # reached first, then the shorter; else the nearer
            return (not r.reached, r.arc if r.reached else r.error)

        steered = min((steered, other), key=rank)
    stages["steering"] = ctx.elapsed - t0
    extras = {"stages": stages}
    if optimal is not None:
        extras.update(continuous_arc=optimal.continuous_arc, optimal_reason=optimal.reason or None)
    return dataclasses.replace(steered, **extras)


def _shorter(ctx: SearchContext, slots: PlanResult, optimal: OptimalOutcome, stages: dict) -> PlanResult:
    """The shorter (joint arc) of a reached slot plan and the optimal stage's plan, if that one reached too."""
    stages.update(optimal.stages)
    extras = {"stages": stages, "continuous_arc": optimal.continuous_arc, "optimal_reason": optimal.reason or None}
    if optimal.reached:
        candidate = _optimal_result(ctx, optimal, stages)
        if candidate.reached and candidate.arc < slots.arc:
            return candidate
    return dataclasses.replace(slots, wall_time=ctx.elapsed, **extras)


def _plan_joint_goal(ctx: SearchContext, deadline: float | None) -> PlanResult:
    """A joint goal in ``long`` or ``auto``: the steering from the start, which reaches the easy goals
    quickly and stops where its descent stalls; in ``auto`` (``planner.optimal``) the optimal stage then
    gets the time left, and its plan is kept where it reaches the goal shorter or the steering missed.

    The steering goes first because the optimal stage's time goes mostly to collisions it cannot
    always clear (measured, 60 s per goal, optimal stage first with half: the Panda reached 1 of 4
    random goals, the steering alone 4 of 4)."""
    steered = _plan_long(ctx, (), deadline, None)
    stages = {"steering": ctx.elapsed}
    options = ctx.options
    if options.mode != "auto" or not options.optimal or steered.stop in ("max_evaluations", "max_time") or past(deadline):
        return dataclasses.replace(steered, stages=stages)
    optimal = plan_optimal(ctx, deadline)
    stages.update(optimal.stages)
    candidate = _optimal_result(ctx, optimal, stages) if optimal.reached else None
    best = candidate if candidate is not None and (not steered.reached or candidate.arc < steered.arc) else steered
    extras = {"continuous_arc": optimal.continuous_arc, "optimal_reason": optimal.reason}
    return dataclasses.replace(best, stages=stages, wall_time=ctx.elapsed, **extras)


def _optimal_result(ctx: SearchContext, optimal: OptimalOutcome, stages: dict) -> PlanResult:
    """The plan of the optimal stage (its reason kept when it missed)."""
    c = tuple(s.primitive for s in optimal.segments) or (0,)
    x = np.array([s.duration for s in optimal.segments] or [0.0])
    stop = "target_reached" if optimal.reached else "optimal_missed"
    extras = {"continuous_arc": optimal.continuous_arc, "stages": stages, "optimal_reason": optimal.reason or None}
    return _result(ctx, None, c, x, stop, mode="optimal", extras=extras)


def _continuous_result(ctx: SearchContext, outcome: ContinuousOutcome | ManoeuvreOutcome, mode: str = "continuous") -> PlanResult:
    """The plan of the continuous (or manoeuvre) stage: its path, or a stay where it has none."""
    counts = ctx.ledger.counts()
    return PlanResult(
        reached=outcome.reached,
        status="reached" if outcome.reached else "not_reached",
        stop="target_reached" if outcome.reached else f"{mode}_missed",
        error=outcome.error,
        violation=max(0.0, -outcome.margin),
        margin=outcome.margin,
        primitives=(0,),
        durations=(0.0,),
        evaluations=counts.evaluations,
        wall_time=ctx.elapsed,
        seed=ctx.options.seed,
        history=(),
        counts=counts.as_dict(),
        ledger=counts,
        mode=mode,
        arc=outcome.arc,
        continuous_arc=outcome.continuous_arc,
        stages=outcome.stages,
        optimal_reason=outcome.reason or None,
        continuous=outcome.path,
        closure=outcome.closure,
        joint_error=outcome.joint_error,
        rotation_error=getattr(outcome, "rotation_error", None),
    )


def _plan_slots(ctx: SearchContext, c0: tuple, x0: np.ndarray, deadline: float | None, stall: bool) -> PlanResult:
    """MADS over the slots with the search ideas; stops at the target, the budget, the deadline or a stall."""
    options = ctx.options
    box = _MadsBlackbox(ctx, build_ideas(), deadline, stall)
    mads = minimize(
        box,
        c0,
        x0,
        ctx.lower,
        ctx.upper,
        box.neighbours,
        search=box.search,
        options=MadsOptions(
            max_evaluations=options.max_evaluations,
            target_objective=ctx.target,
            extended_poll_trigger=options.extended_poll_trigger,
            extended_poll_limit=options.extended_poll_limit,
            seed=options.seed,
            min_frame_size=1e-9,
        ),
        callback=box.callback,
    )
    stop = (box.stop or "max_evaluations") if mads.status == "stopped" else mads.status
    return _result(ctx, mads, tuple(int(v) for v in mads.categorical), np.asarray(mads.continuous), stop)


def plan_task(task: PlanningTask, **kwargs) -> PlanResult:
    """Build the problem of ``task`` and plan it (``kwargs`` as for :func:`plan`); picklable, for worker processes."""
    return plan(Problem(task), **kwargs)


def _result(
    ctx: SearchContext,
    mads: MadsResult | None,
    c: tuple,
    x: np.ndarray,
    stop: str,
    mode: str = "slots",
    extras: dict | None = None,
) -> PlanResult:
    """The result of the point ``(c, x)`` (evaluated from the start, collision-checked if feasible)."""
    x = np.asarray(x, dtype=float)
    c, x = _fine_answer(ctx, c, x)
    key = point_key(c, x)
    best = ctx.answer(key)
    if ctx.feasible(best) and not ctx.problem.avoids_collisions:
        try:  # the plan file samples the path densely; a singular primitive met only there is no plan
            ctx.problem.trajectory(*key)
        except SingularPrimitive as e:
            best = ctx.fine().memo[key] = dataclasses.replace(best, singular=e.primitive)
    reached = ctx.feasible(best) and best.error <= ctx.problem.tolerance
    end_joint_error = None
    if ctx.problem.joint_goal:
        end_joint_error = joint_error(best.joints, ctx.problem.goal_joints)
        reached = reached and end_joint_error <= ctx.problem.task.goal.joint_tolerance
    gap = None
    if ctx.fidelity == "fast":  # how far the search's rollout of the answer was from the plan's
        fast = ctx.memo.get(key) or ctx.problem.evaluate(*key, fidelity="fast")
        gap = float(np.linalg.norm(fast.end_effector - best.end_effector))
        gap = gap if math.isfinite(gap) else None
    counts = ctx.ledger.counts()
    arc = float(sum(t for p, t in zip(c, x) if p != 0))
    return PlanResult(
        reached=reached,
        status="reached" if reached else "not_reached",
        stop=stop,
        error=best.error,
        violation=best.violation,
        margin=best.margin,
        primitives=c,
        durations=tuple(float(v) for v in x),
        evaluations=counts.evaluations,
        wall_time=ctx.elapsed,
        seed=ctx.options.seed,
        history=tuple(ctx.history),
        counts={
            **counts.as_dict(),
            "mads_evaluations": 0 if mads is None else mads.evaluations,
            "mads_iterations": 0 if mads is None else mads.iterations,
            **({} if mads is None else {f"mads_{k}": v for k, v in mads.counts.items()}),
        },
        ledger=counts,
        mode=mode,
        arc=arc,
        segment_count=sum(1 for p, t in zip(c, x) if p != 0 and t > 0),
        colliding_pair=None if best.first_collision is None else best.first_collision[1].pair,
        fidelity_gap=gap,
        joint_error=end_joint_error,
        **(extras or {}),
    )


def _fine_answer(ctx: SearchContext, c: tuple, x: np.ndarray) -> tuple[tuple, np.ndarray]:
    """The point to answer with: ``(c, x)``, or, if the search (at the fast fidelity) found it within
    the goal tolerance but the task's own rollout does not, its polish at that rollout."""
    key = point_key(c, x)
    if ctx.fidelity == "fine" or not ctx.options.polish:
        return c, x
    fine = ctx.answer(key)
    fast = ctx.memo.get(key)
    if fast is None or not ctx.feasible(fast) or fast.error > ctx.problem.tolerance:
        return c, x  # the search did not claim the goal: nothing to make good
    if ctx.feasible(fine) and fine.error <= ctx.target:
        return c, x
    twin = ctx.fine()
    spent = twin.ledger.evaluations
    try:
        polished = polish(twin, c, x)
    except BudgetSpent:
        polished = None
    ctx.ledger.note("fine_polishes")
    ctx.ledger.note("fine_rollouts", twin.ledger.evaluations - spent)
    if polished is None:
        return c, x
    better = ctx.answer(point_key(*polished))
    worse = not ctx.feasible(better) or (ctx.feasible(fine) and better.error >= fine.error)
    return (c, x) if worse else polished


#: In ``auto``, the optimal stage before the steering has this fraction of the time left (under
#: ``planner.max_time``): the steering may reach where the optimiser's paths lead nowhere.
OPTIMAL_SHARE = 0.5


def _share(deadline: float | None, fraction: float) -> float | None:
    """The ``time.perf_counter()`` at ``fraction`` of the time left before ``deadline`` (None: none)."""
    return None if deadline is None else (now := time.perf_counter()) + fraction * max(deadline - now, 0.0)


#: Times a long plan whose full path fails its final check is cut there and steered on.
LONG_REPAIRS = 3


def _plan_long(ctx: SearchContext, prefix: tuple[Segment, ...], deadline: float | None, slots: PlanResult | None) -> PlanResult:
    """Steer from ``prefix`` (shortening a plan that reaches the goal); check the whole path, repair it.

    The steering checks each change of the path from where it starts; the
    whole path, rolled out from the start, is checked again at the end. Near
    a singular configuration of a primitive its curve depends sharply on
    where it starts, so the two can differ: the plan is then cut before the
    first segment that fails and steered on from there (up to
    :data:`LONG_REPAIRS` times).
    """
    compression = None
    for _ in range(LONG_REPAIRS + 1):
        with ctx.ledger.charge("steer"):
            steered = Steering(ctx, deadline, joint_goal=ctx.problem.joint_goal).run(prefix)
        segments = list(steered.segments)
        if ctx.options.compress and steered.stop == "target_reached" and not ctx.problem.joint_goal:  # it shortens to a point
            before = (len(segments), arc_of(segments))
            with ctx.ledger.charge("compress"):
                segments = compress(ctx, segments)
            compression = {
                "segments_before": before[0],
                "arc_before": before[1],
                "segments_after": len(segments),
                "arc_after": arc_of(segments),
            }
        cut = _first_fault(ctx, segments) if steered.stop == "target_reached" else None
        if cut is None:
            break
        prefix = tuple(segments[:cut])
    c = tuple(s.primitive for s in segments)
    x = np.array([s.duration for s in segments])
    extras = {
        "blocked": dict(steered.blocked),
        "steer_iterations": steered.iterations,
        "compression": compression,
        "slot_error": None if slots is None else slots.error,
    }
    return _result(ctx, None, c, x, steered.stop, mode="long", extras=extras)


def _first_fault(ctx: SearchContext, segments: list[Segment]) -> int | None:
    """Index of the first segment where the whole path, from the start, fails (collision, singular
    primitive, limits, or misses the goal at the end), or None if it passes."""
    key = point_key([s.primitive for s in segments], [s.duration for s in segments])
    e = ctx.answer(key)  # the task's own rollout, from the start
    if e.first_collision is not None:
        ends = np.cumsum([s.duration for s in segments])
        return int(np.searchsorted(ends, e.first_collision[0]))
    if e.singular is not None or not ctx.feasible(e):
        phi = ctx.problem.start
        for k, seg in enumerate(segments):  # the first segment whose dense rollout fails, one after the other
            try:
                path = ctx.problem.rollout.trajectory([seg], start=phi)
            except SingularPrimitive:
                return k
            if path.margin < ctx.options.limit_margin:
                return k
            phi = path.joints[-1]
        return len(segments) - 1
    if e.error > ctx.target:
        return len(segments)  # it ends elsewhere than the steering's rollouts said: steer on from there
    return None


def terminal_progress(stream=None, interval: float = 0.5) -> Callable[[int, float, float], None]:
    """A progress printer for a terminal: best error, evaluations, elapsed, at most every ``interval`` s."""
    stream = stream or sys.stderr
    last = [-math.inf]

    def report(evaluations: int, error: float, elapsed: float) -> None:
        if elapsed - last[0] >= interval:
            last[0] = elapsed
            best = f"{error:.3e} m" if math.isfinite(error) else "-"  # none yet: an optimiser stage's heartbeat
            print(f"  best error {best}   evaluations {evaluations:6d}   elapsed {elapsed:6.2f} s", file=stream, flush=True)

    return report
