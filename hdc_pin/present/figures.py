"""PNG figures of a plan (matplotlib, Agg canvas; no pyplot, so no global state).

:func:`write_figures` writes four figures into a folder:

1. ``fig1_primitives.png`` (the paper's Fig. 1): from the start configuration,
   the short end-effector path (:data:`PRIMITIVE_PATH_LENGTH` of joint motion)
   of every signed primitive ``+-i``, labelled, with the arm drawn at the
   start; primitives singular there are named as skipped.
2. ``fig2_path.png`` (Fig. 2): the planned end-effector path in the world
   frame, coloured by the primitive of each segment, with the arm (line
   segments through the joint origins) and the base outline at the start, an
   intermediate and the final configuration, the base origin's path and the
   goal. A spatial motion gets x-y and x-z projections; a path small against
   the robot gets zoomed panels as well.
3. ``fig3_joints.png`` (Fig. 3): joint angles [deg] and rates [deg/s] against
   time, one background band per segment coloured by its primitive, each
   labelled with the signed primitive number.
4. ``fig4_attitude.png``: the base attitude deviation ``|log3 R(t)|`` [rad]
   measured by :func:`hdc_pin.verify.replay_plan`, log scale.
5. ``fig5_rates.png``, for a plan timed under limits only (it has
   accelerations: ``hdc-pin retime``): joint velocities [rad/s] and
   accelerations [rad/s^2] against time with their limits (dashed, ``+-``).
6. ``fig6_joint_error.png``, for a plan to a joint goal only (``goal.kind =
   "joints"``): every joint's distance to its goal value ``|phi_j(t) -
   phi_goal,j|`` [rad] against time, log scale, with ``goal.joint_tolerance``
   (also for a manoeuvre: its end configuration).
7. ``fig7_base_attitude.png``, for a manoeuvre only (``goal.kind = "base"``): the
   replayed base rotation ``log3 R(t)`` per world axis [deg] against time, with
   the commanded rotation (dashed). Fig. 4 then shows the deviation from the
   plan's recorded attitude, not from the start's.
8. ``fig8_pose_error.png``, for a pose goal only (``goal.kind = "pose"``): the
   end effector's distance to the goal point [m] and its frame's angle to the
   goal orientation [rad] against time, log scale, with both tolerances.

Every PNG is written atomically (temporary file in the same folder, then
``os.replace``).
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

# The Agg canvas is used directly (no pyplot, no matplotlib.use): the backend
# of anyone else in the process is left alone.
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon

from ..exceptions import OutputError, SingularPrimitive
from ..files import check_output_file, write_output
from ..model import FloatingArm, is_planar_arm, rotation_angle
from ..planfile.format import Plan
from ..planfile.read import (
    as_plan,
    plan_file_inputs,
    recorded_acceleration_limits,
    rollout_options_of_plan,
    segment_spans,
)
from ..primitives import enumerate_primitives, rate_bound
from ..rollout import Segment, make_rollout
from ..timing.limits import urdf_velocity_limits
from ..verify import integrate_base, replay_plan, strict_plan
from .drawing import ArmDrawing, ArmGeometry
from .style import primitive_color, signed_label

#: Fig. 1: joint-space length of each primitive's path from the start [rad].
PRIMITIVE_PATH_LENGTH = 0.6
#: Fig. 4: attitude deviations below this are drawn at it (log scale) [rad].
ATTITUDE_FLOOR = 1e-18
#: Figs. 3-4: segments labelled with their primitive up to this many; switch lines up to the next.
MAX_LABELLED_SEGMENTS = 30
MAX_MARKED_SWITCHES = 120

FIGURE_NAMES = ("fig1_primitives.png", "fig2_path.png", "fig3_joints.png", "fig4_attitude.png")
#: The figure a plan timed under limits gets as well.
TIMED_FIGURE_NAME = "fig5_rates.png"
#: The figure of a plan to a joint goal.
JOINT_GOAL_FIGURE_NAME = "fig6_joint_error.png"
#: Figure 7, of a manoeuvre only.
MANOEUVRE_FIGURE_NAME = "fig7_base_attitude.png"
#: Figure 8, of a pose goal only.
POSE_FIGURE_NAME = "fig8_pose_error.png"
#: Joint errors below this are drawn at it on the log scale [rad].
JOINT_ERROR_FLOOR = 1e-8

def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (Andrew's monotone chain) of (k, 2) points, counter-clockwise."""
    pts = sorted(set(map(tuple, np.round(points, 12))))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _draw_arm(ax: Axes, drawing: ArmDrawing, axes: tuple[int, int], *, color, alpha: float, label: str | None,
              linestyle: str = "-") -> None:
    """Arm as segments through the joint origins, joints as dots, base outline and origin."""
    i, j = axes
    if drawing.base_outline is not None:
        hull = _convex_hull(drawing.base_outline[:, [i, j]])
        if len(hull) >= 3:
            ax.add_patch(Polygon(hull, closed=True, facecolor=color, edgecolor=color, alpha=0.08,
                                 linestyle=linestyle, zorder=1))
            ax.add_patch(Polygon(hull, closed=True, fill=False, edgecolor=color, alpha=alpha, linestyle=linestyle,
                                 linewidth=1.0, zorder=1))
    for k, (a, b) in enumerate(drawing.links):
        ax.plot([a[i], b[i]], [a[j], b[j]], color=color, alpha=alpha, linewidth=2.5, linestyle=linestyle,
                solid_capstyle="round", zorder=3, label=label if k == 0 else None)
    ax.plot(drawing.joints[:, i], drawing.joints[:, j], "o", color=color, alpha=alpha, markersize=4, zorder=4)
    ax.plot(*drawing.base_origin[[i, j]], "+", color=color, alpha=alpha, markersize=9, zorder=4)


_AXIS_NAMES = "xyz"
#: A zoom panel is added when the region of interest spans less than this
#: fraction of the whole drawing (otherwise the full view shows it well).
_ZOOM_WHEN_SMALLER = 0.4


@dataclass(frozen=True)
class _Panel:
    ax: Axes
    view: tuple[int, int]
    zoom: bool


def _padded_limits(points: np.ndarray, view: tuple[int, int], floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Square 2-D (lower, upper) limits around ``points`` in ``view`` with a 20 % margin each side."""
    i, j = view
    lo, hi = points[:, [i, j]].min(axis=0), points[:, [i, j]].max(axis=0)
    span = max(float(np.max(hi - lo)), floor, 1e-6)
    centre, half = 0.5 * (lo + hi), 0.7 * span
    return centre - half, centre + half


def _zoom_limits(points: np.ndarray, view: tuple[int, int], reference: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Zoomed limits around ``points`` in ``view``, or None if they span much of ``reference`` anyway."""
    full = float(np.ptp(reference[:, list(view)], axis=0).max())
    span = float(np.ptp(points[:, list(view)], axis=0).max())
    if span > _ZOOM_WHEN_SMALLER * full:
        return None
    return _padded_limits(points, view, 1e-3 * full)


def _make_panels(fig: Figure, planar: bool, focus: np.ndarray, everything: np.ndarray) -> list[_Panel]:
    """Full views (x-y, or x-y and x-z for spatial motion) and, if useful, zoomed views of ``focus``."""
    views = [(0, 1)] if planar else [(0, 1), (0, 2)]
    zooms = [_zoom_limits(focus, v, everything) for v in views]
    rows = 2 if any(z is not None for z in zooms) else 1
    if planar:  # one row: full view, then the zoom next to it
        axs = fig.subplots(1, rows, squeeze=False)[0]
        grid = [[axs[0]], [axs[1]]] if rows == 2 else [[axs[0]]]
    else:
        axs = fig.subplots(rows, 2, squeeze=False)
        grid = [list(axs[r]) for r in range(rows)]
    panels = [_Panel(ax, v, False) for ax, v in zip(grid[0], views)]
    if rows == 2:
        for ax, v, z in zip(grid[1], views, zooms):
            if z is None:  # this projection needs no zoom: frame the focus points anyway
                z = _padded_limits(focus, v, 1e-3)
            ax.set_xlim(z[0][0], z[1][0])
            ax.set_ylim(z[0][1], z[1][1])
            panels.append(_Panel(ax, v, True))
    for panel in panels:
        i, j = panel.view
        panel.ax.set_xlabel(f"{_AXIS_NAMES[i]} (world) [m]")
        panel.ax.set_ylabel(f"{_AXIS_NAMES[j]} (world) [m]")
        # Full views stretch their data limits to the box; zooms keep their square limits.
        panel.ax.set_aspect("equal", adjustable="box" if panel.zoom else "datalim")
        panel.ax.grid(True, alpha=0.3)
        title = f"{_AXIS_NAMES[i]}-{_AXIS_NAMES[j]}" + (" (zoom)" if panel.zoom else "")
        panel.ax.set_title(title, fontsize=11)
        if panel.zoom:
            panel.ax.set_autoscale_on(False)  # keep the zoom whatever is drawn next
    return panels


def _legend_below(fig: Figure, ax: Axes, extra: Sequence[tuple[object, str]] = (), ncols: int = 3, **kw) -> None:
    handles, labels = ax.get_legend_handles_labels()
    for handle, label in extra:
        handles.append(handle)
        labels.append(label)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(ncols, max(1, len(labels))), fontsize=9, **kw)


# -- output -----------------------------------------------------------------------


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    write_output(path, buffer.getvalue(), "the figure")
    return path


# -- the figures ------------------------------------------------------------------


def _joint_key(names: Sequence[str], per_line: int = 3) -> str:
    """``"1 = a, 2 = b, 3 = c\n4 = d"``: the joint numbers used in legends."""
    items = [f"{k + 1} = {name}" for k, name in enumerate(names)]
    return "\n".join(", ".join(items[k : k + per_line]) for k in range(0, len(items), per_line))


def primitive_paths(
    plan: Plan, arm: FloatingArm, length: float = PRIMITIVE_PATH_LENGTH
) -> tuple[dict[int, np.ndarray], list[int], float]:
    """End-effector paths (world frame) of every signed primitive from the plan's start.

    Args:
        plan: The plan (start, rollout options).
        arm: Its floating arm.
        length: Joint motion of each path [rad] (unit rate mode: its joint arc).

    Returns:
        ``{+-i: (k, 3) path [m]}``, the signed primitives skipped because they are
        singular along the way, and the duration used [s].
    """
    options = rollout_options_of_plan(plan)
    rollout = make_rollout(arm, plan.start, options)
    duration = length / rate_bound(options.rate_mode, options.xi)  # |qdot| <= rate_bound: joint motion <= length
    paths: dict[int, np.ndarray] = {}
    skipped: list[int] = []
    for primitive in rollout.primitives:
        for sign in (1, -1):
            p = sign * primitive.number
            try:
                paths[p] = rollout.trajectory([Segment(p, duration)]).end_effector
            except SingularPrimitive:
                skipped.append(p)
    return paths, skipped, duration


def figure_primitives(plan: Plan, arm: FloatingArm, path: Path, dpi: int, length: float = PRIMITIVE_PATH_LENGTH) -> Path:
    """Fig. 1: the end-effector path of every signed primitive from the start."""
    options = rollout_options_of_plan(plan)
    paths, skipped_numbers, duration = primitive_paths(plan, arm, length)
    skipped = [signed_label(p) for p in skipped_numbers]
    geometry = ArmGeometry(arm)
    start = geometry.draw(plan.start, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    arm_points = np.vstack([start.links.reshape(-1, 3), *paths.values()])
    everything = arm_points if start.base_outline is None else np.vstack([arm_points, start.base_outline])
    focus = np.vstack([start.end_effector[None, :], *paths.values()])
    planar = is_planar_arm(arm, plan.start)
    fig = _new_figure(13.0, 7.5 if planar else 12.0)
    panels = _make_panels(fig, planar, focus, everything)
    short = sum(len(n) for n in arm.joint_names) <= 24  # names fit in a legend entry
    arm_primitives = enumerate_primitives(arm)
    for panel in panels:
        ax, (i, j) = panel.ax, panel.view
        _draw_arm(ax, start, panel.view, color="0.25", alpha=0.9, label="arm at the start")
        for p, ee in paths.items():
            color = primitive_color(p)
            joints = arm_primitives[abs(p) - 1].joints
            names = ", ".join(arm.joint_names[k] for k in joints) if short else ", ".join(str(k + 1) for k in joints)
            ax.plot(ee[:, i], ee[:, j], color=color, linewidth=2, linestyle="-" if p > 0 else "--", zorder=5,
                    label=f"{signed_label(p)} (joints {names})")
            tangent = ee[-1, [i, j]] - ee[-2, [i, j]]
            norm = float(np.linalg.norm(tangent))
            if norm > 0:
                ax.annotate("", xy=ee[-1, [i, j]], xytext=ee[-1, [i, j]] - 1e-3 * tangent / norm,
                            arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.5}, zorder=6)
            if panel.zoom or len(panels) == 1:
                offset = 11 * tangent / norm if norm > 0 else np.array([4.0, 4.0])
                ax.annotate(signed_label(p), ee[-1, [i, j]], textcoords="offset points", xytext=tuple(offset),
                            fontsize=9, color=color, fontweight="bold", ha="center", va="center", zorder=7)
        ax.plot(*start.end_effector[[i, j]], "ko", markersize=6, zorder=8, label="end effector at the start")
    extra = []
    if skipped:
        extra.append((Line2D([], [], linestyle="none"), f"singular at the start, skipped: {', '.join(skipped)}"))
    title = "signed primitive: solid +i, dashed -i" + ("" if short else "\njoints: " + _joint_key(arm.joint_names))
    _legend_below(fig, panels[0].ax, extra, ncols=4 if len(paths) > 8 else 3, title=title, title_fontsize=9)
    if options.rate_mode == "unit":
        what = f"{duration:.3g} rad of joint arc"
    else:
        what = f"{duration:.3g} s (joint motion <= {length:g} rad)"
    fig.suptitle(
        f"Primitive directions at the start (paper Fig. 1): end-effector path of each signed primitive over {what}",
        fontsize=12,
    )
    return _save(fig, path, dpi)


def figure_path(plan: Plan, arm: FloatingArm, path: Path, dpi: int) -> Path:
    """Fig. 2: the end-effector path with the arm at the start, an intermediate and the final configuration."""
    geometry = ArmGeometry(arm)
    N = plan.time.size
    t_mid = 0.5 * (plan.time[0] + plan.time[-1])
    picks = [0, int(min(N - 1, np.searchsorted(plan.time, t_mid))), N - 1]
    drawings = [geometry.draw(plan.joints_path[k], plan.base_position[k], plan.base_orientation_xyzw[k]) for k in picks]
    arm_points = np.vstack(
        [plan.end_effector_path, plan.base_position, plan.goal[None, :]] + [d.links.reshape(-1, 3) for d in drawings]
    )
    everything = np.vstack([arm_points] + [d.base_outline for d in drawings if d.base_outline is not None])
    focus = np.vstack([plan.end_effector_path, plan.goal[None, :]])
    planar = is_planar_arm(arm, plan.start)
    fig = _new_figure(13.0, 7.5 if planar else 12.0)
    panels = _make_panels(fig, planar, focus, everything)
    styles = [("0.65", 0.8, "--"), ("0.45", 0.8, "-"), ("0.05", 0.9, "-")]
    names = ["start", "intermediate", "final"]
    base_travel = float(np.max(np.linalg.norm(plan.base_position - plan.base_position[0], axis=1)))
    for panel in panels:
        ax, (i, j) = panel.ax, panel.view
        for k, drawing, (color, alpha, ls), name in zip(picks, drawings, styles, names):
            _draw_arm(ax, drawing, panel.view, color=color, alpha=alpha, linestyle=ls,
                      label=f"arm and base, {name} (t = {plan.time[k]:.3g} s)")
        seen: set[int] = set()
        for s in np.unique(plan.segment_index):
            idx = np.flatnonzero(plan.segment_index == s)
            lo, hi = idx[0], min(idx[-1] + 1, N - 1)  # join to the next segment's first sample
            p = plan.segments[s].primitive if s < len(plan.segments) else 0
            ee = plan.end_effector_path[lo : hi + 1]
            what = "continuous path, every joint moving" if plan.kind == "continuous" else f"primitive {signed_label(p)}"
            colour = "tab:blue" if plan.kind == "continuous" else primitive_color(p)
            ax.plot(ee[:, i], ee[:, j], color=colour, linewidth=2.5, zorder=5,
                    label=f"end effector, {what}" if p not in seen else None)
            seen.add(p)
        ax.plot(plan.base_position[:, i], plan.base_position[:, j], color="tab:brown", linewidth=1.2, zorder=4,
                label=f"base origin path (largest displacement {1e3 * base_travel:.3g} mm)")
        ax.plot(*plan.end_effector_path[0, [i, j]], "o", color="k", markersize=6, zorder=8, label="end effector, start")
        ax.plot(*plan.end_effector_path[-1, [i, j]], "s", color="k", markersize=6, zorder=8, label="end effector, end")
        ax.plot(*plan.goal[[i, j]], "*", color="red", markersize=15, markeredgecolor="k", zorder=9,
                label=f"goal (tolerance {1e3 * plan.tolerance:.3g} mm)")
    _legend_below(fig, panels[0].ax)
    error = float(np.linalg.norm(plan.end_effector_path[-1] - plan.goal))
    status = plan.result.get("status", "")
    made_of = "a continuous path" if plan.kind == "continuous" else f"{len(plan.segments)} segments"
    fig.suptitle(f"End-effector path in the world frame (paper Fig. 2): {made_of}, "
                 f"{plan.time[-1] - plan.time[0]:.3g} s, error to goal {error:.3g} m"
                 + (f" ({status})" if status else ""), fontsize=12)
    return _save(fig, path, dpi)


def draw_segment_bands(ax: Axes, spans: Sequence[tuple[float, float, int]], *, labels: bool) -> None:
    """Background band per segment coloured by its primitive; label with the signed number.

    A long plan gets its bands only: labels up to :data:`MAX_LABELLED_SEGMENTS`
    segments, dotted switch lines up to :data:`MAX_MARKED_SWITCHES`.
    """
    labels = labels and len(spans) <= MAX_LABELLED_SEGMENTS
    lines = len(spans) <= MAX_MARKED_SWITCHES
    for k, (t0, t1, p) in enumerate(spans):
        ax.axvspan(t0, t1, color=primitive_color(p), alpha=0.15, linewidth=0, zorder=0)
        if k > 0 and lines:
            ax.axvline(t0, color="0.4", linewidth=0.8, linestyle=":", zorder=1)
        if labels:
            ax.text(0.5 * (t0 + t1), 1.01, signed_label(p), transform=ax.get_xaxis_transform(), ha="center",
                    va="bottom", fontsize=9, fontweight="bold", color=primitive_color(p))


def _banded_panels(plan: Plan) -> tuple[Figure, Axes, Axes, list[tuple[float, float, int]]]:
    """A figure with two time panels (shared x), the segments drawn as bands, labelled above the top one."""
    fig = _new_figure(11.0, 7.5)
    top, bottom = fig.subplots(2, 1, sharex=True)
    spans = segment_spans(plan)
    draw_segment_bands(top, spans, labels=True)
    draw_segment_bands(bottom, spans, labels=False)
    return fig, top, bottom, spans


def figure_joints(plan: Plan, path: Path, dpi: int) -> Path:
    """Fig. 3: joint angles [deg] and rates [deg/s] with the primitive switches."""
    fig, ax_q, ax_v, spans = _banded_panels(plan)
    t = plan.time
    for k, name in enumerate(plan.joints):
        ax_q.plot(t, np.degrees(plan.joints_path[:, k]), linewidth=1.8, label=name, zorder=3)
        ax_v.plot(t, np.degrees(plan.joint_velocities[:, k]), linewidth=1.5, label=name, zorder=3)
    ax_q.set_ylabel("joint angle [deg]")
    ax_v.set_ylabel("joint rate [deg/s]")
    ax_v.set_xlabel("time [s]")
    for ax in (ax_q, ax_v):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    ax_q.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, title="joint", title_fontsize=9)
    if plan.kind == "continuous":
        ax_q.set_title("continuous path: every joint moves at once (the rates step where its pieces join)", fontsize=9, color="0.3")
    elif len(spans) <= MAX_LABELLED_SEGMENTS:
        ax_q.set_title("signed primitive per segment", fontsize=9, pad=18, color="0.3")
    else:
        arc = sum(t1 - t0 for t0, t1, _ in spans)
        ax_q.set_title(f"{len(spans)} segments, {arc:.1f} s: bands coloured by primitive as in Fig. 2", fontsize=9, color="0.3")
    fig.suptitle("Joint angles and rates with the primitive switches (paper Fig. 3)", fontsize=12)
    return _save(fig, path, dpi)


def figure_attitude(plan: Plan, path: Path, dpi: int) -> Path:
    """Base attitude deviation measured by the independent replay, log scale."""
    replay = replay_plan(plan)
    fig = _new_figure(10.0, 5.5)
    ax = fig.subplots()
    draw_segment_bands(ax, segment_spans(plan), labels=True)
    t = replay.time
    for k, axis in enumerate(_AXIS_NAMES):
        ax.semilogy(t, np.maximum(np.abs(replay.attitude_log[:, k]), ATTITUDE_FLOOR), linewidth=1.0, alpha=0.8,
                    label=f"|about {axis}|", zorder=3)
    ax.semilogy(t, np.maximum(replay.attitude_deviation, ATTITUDE_FLOOR), color="k", linewidth=2.0,
                label="|log3 R| (total)", zorder=4)
    ax.set_xlabel("time [s]")
    what = "from the plan's attitude" if plan.base_rpy is not None else ""
    ax.set_ylabel(f"base attitude deviation {what}[rad]\n(values below {ATTITUDE_FLOOR:g} drawn at {ATTITUDE_FLOOR:g})")
    ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    peak = replay.report["attitude_deviation_max"]
    fig.suptitle(f"Base attitude deviation, replayed through all six momentum equations (max {peak:.3g} rad, "
                 f"{math.degrees(peak):.3g} deg)", fontsize=12)
    return _save(fig, path, dpi)


def figure_rates(plan: Plan, arm: FloatingArm, path: Path, dpi: int) -> Path:
    """Joint velocities and accelerations of a timed plan with their limits (dashed)."""
    fig, ax_v, ax_a, _ = _banded_panels(plan)
    t = plan.time
    limits = (urdf_velocity_limits(arm), recorded_acceleration_limits(plan))
    values = (plan.joint_velocities, plan.joint_accelerations)
    for ax, value, limit in zip((ax_v, ax_a), values, limits):
        for k, name in enumerate(plan.joints):
            (line,) = ax.plot(t, value[:, k], linewidth=1.5, label=name, zorder=3, drawstyle="steps-post" if ax is ax_a else "default")
            if limit is not None and math.isfinite(limit[k]):
                for sign in (1, -1):
                    ax.axhline(sign * limit[k], color=line.get_color(), linestyle="--", linewidth=1.0, zorder=2)
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    ax_v.set_ylabel("joint velocity [rad/s]")
    ax_a.set_ylabel("joint acceleration [rad/s^2]")
    ax_a.set_xlabel("time [s]")
    ax_v.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, title="joint (dashed: +-limit)", title_fontsize=9)
    timing = plan.data.get("timing", {}) if isinstance(plan.data.get("timing"), dict) else {}
    unit = f" (unit rate: {timing['unit_duration']:.3g} s)" if isinstance(timing.get("unit_duration"), (int, float)) else ""
    fig.suptitle(f"Joint velocities and accelerations against their limits: {t[-1] - t[0]:.3g} s{unit}, rest at every switch",
                 fontsize=12)
    return _save(fig, path, dpi)


def figure_joint_error(plan: Plan, path: Path, dpi: int) -> Path:
    """A joint goal: each joint's distance to its goal value against time, log scale, and the tolerance."""
    fig = _new_figure(10.0, 5.5)
    ax = fig.subplots()
    draw_segment_bands(ax, segment_spans(plan), labels=True)
    t, error = plan.time, np.abs(plan.joints_path - plan.goal_joints)
    for k, name in enumerate(plan.joints):
        ax.semilogy(t, np.maximum(error[:, k], JOINT_ERROR_FLOOR), linewidth=1.5, label=name, zorder=3)
    ax.axhline(plan.joint_tolerance, color="k", linestyle="--", linewidth=1.2, label=f"goal.joint_tolerance ({plan.joint_tolerance:g})", zorder=4)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"|joint - goal| [rad]\n(values below {JOINT_ERROR_FLOOR:g} drawn at {JOINT_ERROR_FLOOR:g})")
    ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, title="joint", title_fontsize=9)
    fig.suptitle(f"Distance of every joint to the joint goal (largest at the end: {float(error[-1].max()):.3g} rad)", fontsize=12)
    return _save(fig, path, dpi)


def figure_base_attitude(plan: Plan, arm: FloatingArm, path: Path, dpi: int) -> Path:
    """A manoeuvre: the replayed base rotation per world axis against time, with the commanded one."""
    motion = integrate_base(arm, plan.time, plan.joints_path, plan.joint_velocities)
    turned, commanded = np.degrees(motion.attitude_log()), np.degrees(pin.log3(plan.base_rotation))
    fig = _new_figure(10.0, 5.5)
    ax = fig.subplots()
    for k, axis in enumerate(_AXIS_NAMES):
        line = ax.plot(plan.time, turned[:, k], linewidth=1.8, label=f"about {axis} (replay)", zorder=3)[0]
        ax.axhline(commanded[k], color=line.get_color(), linestyle="--", linewidth=1.0, label=f"commanded about {axis}", zorder=2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("base rotation log3 R [deg], world axes")
    ax.set_xlim(plan.time[0], plan.time[-1] if plan.time[-1] > plan.time[0] else plan.time[0] + 1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    error = rotation_angle(plan.base_rotation, pin.exp3(np.radians(turned[-1])))
    fig.suptitle(f"Base attitude turned by the arm's motion (final error {error:.3g} rad)", fontsize=12)
    return _save(fig, path, dpi)


def figure_pose_error(plan: Plan, arm: FloatingArm, path: Path, dpi: int) -> Path:
    """A pose goal: the end effector's distance to the goal point and its frame's angle to the goal orientation against time."""
    data = arm.create_data()
    R_goal = pin.Quaternion(np.asarray(plan.goal_orientation_xyzw, dtype=float)).matrix()
    angle = np.empty(plan.time.size)
    for i, phi in enumerate(plan.joints_path):  # the attitude is held: the frame's orientation in the base frame is the world's
        pin.framesForwardKinematics(arm.model, data, arm.configuration(phi))
        angle[i] = rotation_angle(R_goal, data.oMf[arm.ee_frame_id].rotation)
    distance = np.linalg.norm(plan.end_effector_path - plan.goal, axis=1)
    fig = _new_figure(10.0, 5.5)
    ax = fig.subplots()
    draw_segment_bands(ax, segment_spans(plan), labels=False)
    ax.semilogy(plan.time, np.maximum(distance, JOINT_ERROR_FLOOR), linewidth=1.8, label="end-effector distance to the goal point [m]", zorder=3)
    ax.semilogy(plan.time, np.maximum(angle, JOINT_ERROR_FLOOR), linewidth=1.8, label="frame angle to the goal orientation [rad]", zorder=3)
    ax.axhline(plan.tolerance, color="C0", linestyle="--", linewidth=1.0, label=f"goal.tolerance ({plan.tolerance:g} m)")
    ax.axhline(plan.orientation_tolerance, color="C1", linestyle="--", linewidth=1.0,
               label=f"goal.orientation_tolerance ({plan.orientation_tolerance:g} rad)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"pose error (values below {JOINT_ERROR_FLOOR:g} drawn at it)")
    ax.set_xlim(plan.time[0], plan.time[-1] if plan.time[-1] > plan.time[0] else plan.time[0] + 1.0)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    fig.suptitle(f"Pose error (at the end: {distance[-1]:.3g} m, {angle[-1]:.3g} rad)", fontsize=12)
    return _save(fig, path, dpi)


def write_figures(plan: Plan | str | os.PathLike[str], out_dir: str | os.PathLike[str], *, dpi: int = 150) -> list[Path]:
    """Write the PNG figures of a plan (four; and five for a plan timed under limits, six for a joint goal; see the module docstring).

    Args:
        plan: A loaded plan or the path of a plan file.
        out_dir: Folder to write into (created if needed).
        dpi: Resolution; at the default 150 every figure is at least 1500 px wide.

    Returns:
        The paths written, in the order of :data:`FIGURE_NAMES`, then :data:`TIMED_FIGURE_NAME`, then
        :data:`JOINT_GOAL_FIGURE_NAME`, then :data:`MANOEUVRE_FIGURE_NAME` or :data:`POSE_FIGURE_NAME`.

    Raises:
        PlanFileError: Missing, corrupt or foreign plan file, or its URDF is gone.
        ModelError: The URDF cannot be loaded.
        OutputError: ``out_dir`` is not a folder, cannot be created or written,
            or a figure's name in it is a folder or an input (checked before drawing).
    """
    plan = as_plan(plan)
    rollout_options_of_plan(plan)  # bad input fails before anything is written
    plan, arm = strict_plan(plan)  # records that disagree with the samples (primitive 999): refused
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(out, "is not a folder")
    inputs = plan_file_inputs(plan)
    timed = plan.joint_accelerations is not None
    joint_goal = plan.goal_joints is not None
    manoeuvre = plan.base_rpy is not None
    names = FIGURE_NAMES + ((TIMED_FIGURE_NAME,) if timed else ()) + ((JOINT_GOAL_FIGURE_NAME,) if joint_goal else ())
    pose = plan.goal_orientation_xyzw is not None
    names += ((MANOEUVRE_FIGURE_NAME,) if manoeuvre else ()) + ((POSE_FIGURE_NAME,) if pose else ())
    paths = [check_output_file(out / name, inputs) for name in names]  # before any figure is drawn
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(out, f"cannot create the output folder ({e.strerror or e})") from e
    return [
        figure_primitives(plan, arm, paths[0], dpi),
        figure_path(plan, arm, paths[1], dpi),
        figure_joints(plan, paths[2], dpi),
        figure_attitude(plan, paths[3], dpi),
    ] + ([figure_rates(plan, arm, paths[4], dpi)] if timed else []) + (
        [figure_joint_error(plan, paths[4 + timed], dpi)] if joint_goal else []
    ) + ([figure_base_attitude(plan, arm, paths[-1], dpi)] if manoeuvre else []) + ([figure_pose_error(plan, arm, paths[-1], dpi)] if pose else [])
