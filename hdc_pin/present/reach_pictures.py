"""Pictures of a reachability map: a PNG figure (matplotlib, Agg) and the offline meshcat view.

:func:`figure_map` draws the goals by class (column ``class``,
:func:`goal_classes`): reached ones as filled dots coloured by the plan's
joint arc [rad] (or the planner's wall time [s]), goals the planner did not
reach though they are in the kinematic workspace as grey rings, goals
outside it (``kinematically_unreachable``) as small black squares, goals
that failed (raised) as red crosses, and the start end effector as a black star. A planar arm gets one x-y panel; a
spatial arm gets three slices through the start end effector (x-y at its z,
x-z at its y, y-z at its x; the goals within ``slice_half_width`` of each
plane), or, for goals that are not a grid, the three projections.

:func:`write_map_pictures` writes ``map.png`` and ``map.html`` (the arm at its
start with the goals as a point cloud, :func:`reach_map_html`)
into the map folder, each atomically.
"""

from __future__ import annotations

import html
import io
import os
import warnings
from pathlib import Path

import numpy as np

with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop, deprecated in pyzmq 17
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg

from ..files import check_output_file, write_atomically, write_output
from ..planfile.format import Plan
from ..planfile.read import as_plan, plan_file_inputs
from .scene import ROOT_NODE, build_scene, recorded_html, recording_visualizer

FIGURE = "map.png"
VIEW = "map.html"
#: Colours of the goals not reached, kinematically unreachable and failed (RGB in [0, 1]).
NOT_REACHED_COLOUR = (0.62, 0.62, 0.62)
UNREACHABLE_COLOUR = (0.08, 0.08, 0.08)
FAILED_COLOUR = (0.85, 0.1, 0.1)
#: The classes of goals drawn, with their labels in the legends.
CLASS_LABELS = {
    "reached": "reached",
    "not_reached": "not reached (in the kinematic workspace)",
    "kinematically_unreachable": "kinematically unreachable",
    "failed": "failed",
}
#: Colour map of the reached goals.
COLOUR_MAP = "viridis"


def _values(table, colour_by: str) -> np.ndarray:
    if colour_by not in ("arc", "wall_time"):
        raise ValueError(f"colour_by must be 'arc' or 'wall_time', got {colour_by!r}")
    return np.array([np.nan if v is None else float(v) for v in table.column(colour_by)])


def goal_classes(table) -> np.ndarray:
    """(k,) class of each goal: its ``class``, or for a row without one (an older map) ``reached``,
    ``failed`` (``stop = "failed"``) or ``not_reached``."""
    out = []
    for row in table.rows:
        cls = row.get("class")
        if cls is None:
            cls = "reached" if row.get("reached") else "failed" if row.get("stop") == "failed" else "not_reached"
        out.append(cls)
    return np.array(out, dtype=object)


def goal_colours(table, colour_by: str = "arc") -> np.ndarray:
    """(k, 3) RGB colour of each goal: the colour map over ``colour_by`` if reached, grey if not reached,
    near-black if kinematically unreachable, red if failed."""
    from matplotlib import colormaps

    values = _values(table, colour_by)
    classes = goal_classes(table)
    reached = classes == "reached"
    colours = np.tile(NOT_REACHED_COLOUR, (len(table), 1))
    colours[classes == "failed"] = FAILED_COLOUR
    colours[classes == "kinematically_unreachable"] = UNREACHABLE_COLOUR
    if reached.any():
        lo, hi = np.nanmin(values[reached]), np.nanmax(values[reached])
        scaled = (values[reached] - lo) / (hi - lo) if hi > lo else np.full(reached.sum(), 0.5)
        colours[reached] = colormaps[COLOUR_MAP](scaled)[:, :3]
    return colours


def figure_map(table, path: str | Path, *, colour_by: str = "arc", slice_half_width: float | None = None, dpi: int = 130) -> Path:
    """Draw the map of ``table`` (:class:`~hdc_pin.reachability.map.ReachTable`) into the PNG ``path`` (atomically).

    Args:
        table: The map's table.
        path: The PNG file.
        colour_by: ``"arc"`` (joint arc of the plan [rad]) or ``"wall_time"`` (planner time [s]).
        slice_half_width: Spatial arm: show the goals within this of each plane
            through the start end effector [m] (half the grid spacing); None: projections.
        dpi: Resolution.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    points = table.goals
    start = np.asarray(table.start)
    values = _values(table, colour_by)
    classes = goal_classes(table)
    reached, failed = classes == "reached", classes == "failed"
    unreachable = classes == "kinematically_unreachable"
    views = [(0, 1)] if table.planar else [(0, 1), (0, 2), (1, 2)]
    fig = Figure(figsize=(5.6 * len(views) + 0.8, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    norm = Normalize(*(np.nanmin(values[reached]), np.nanmax(values[reached])) if reached.any() else (0.0, 1.0))
    names = "xyz"
    for k, view in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1)
        other = 3 - sum(view)  # the axis across the panel
        if table.planar or slice_half_width is None:
            shown = np.ones(len(points), dtype=bool)
            title = "goals" if table.planar else f"projection along {names[other]}"
        else:
            shown = np.abs(points[:, other] - start[other]) <= slice_half_width
            title = f"slice {names[other]} = {start[other]:.3f} m"
        a, b = view
        sel = shown & (classes == "not_reached")
        ax.scatter(points[sel, a], points[sel, b], s=28, facecolors="none", edgecolors=[NOT_REACHED_COLOUR], label=CLASS_LABELS["not_reached"])
        sel = shown & unreachable
        ax.scatter(points[sel, a], points[sel, b], s=16, marker="s", color=[UNREACHABLE_COLOUR], label=CLASS_LABELS["kinematically_unreachable"])
        sel = shown & failed
        ax.scatter(points[sel, a], points[sel, b], s=30, marker="x", color=[FAILED_COLOUR], label="failed")
        sel = shown & reached
        ax.scatter(points[sel, a], points[sel, b], s=30, c=values[sel], cmap=COLOUR_MAP, norm=norm, label="reached")
        ax.plot(start[a], start[b], marker="*", markerfacecolor="none", markeredgecolor="k", markersize=16, linestyle="none", label="start end effector")
        ax.set_xlabel(f"{names[a]} [m]")
        ax.set_ylabel(f"{names[b]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{title}: {int((shown & reached).sum())}/{int(shown.sum())} reached")
        ax.grid(True, alpha=0.3)
        if k == 0:  # below the panels: over them it would hide goals
            fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=3, fontsize=8)
    label = "joint arc of the plan [rad]" if colour_by == "arc" else "planner wall time [s]"
    fig.colorbar(ScalarMappable(norm=norm, cmap=COLOUR_MAP), ax=fig.axes, label=label, shrink=0.85)
    fig.suptitle(
        f"reactionless reachability: {int(reached.sum())} of {len(table)} goals reached\n"
        f"{int((classes == 'not_reached').sum())} not reached, {int(unreachable.sum())} kinematically unreachable"
        + (f", {int(failed.sum())} failed" if failed.any() else "")
    )
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    path = Path(path)
    write_atomically(path, buffer.getvalue())
    return path


def map_legend_html(table, colour_by: str = "arc") -> str:
    """The legend of the HTML view: a swatch and the count of every class, what the colours mean."""
    from matplotlib import colormaps

    classes = goal_classes(table)
    what = "joint arc" if colour_by == "arc" else "planner wall time"
    ramp = ", ".join(f"rgb({r},{g},{b})" for r, g, b in (np.array(colormaps[COLOUR_MAP]([0.0, 0.5, 1.0]))[:, :3] * 255).astype(int))
    colour = {"not_reached": NOT_REACHED_COLOUR, "kinematically_unreachable": UNREACHABLE_COLOUR, "failed": FAILED_COLOUR}
    items = []
    for cls, label in CLASS_LABELS.items():
        if cls == "reached":
            style = f"background: linear-gradient(to right, {ramp}); width: 28px"
            label = f"{label} without disturbing the attitude (by {what}: low dark, high yellow)"
        else:
            r, g, b = (int(255 * c) for c in colour[cls])
            style = f"background: rgb({r},{g},{b})"
        count = int((classes == cls).sum())
        items.append(f'<span class="swatch" style="{style}; height: 8px"></span>{html.escape(label)}: {count}')
    return f"<b>{len(table)} goals</b>, the arm at its start:<br>" + "<br>".join(items)


def write_map_pictures(
    table, folder: str | Path, start_plan: str | Path, *, colour_by: str = "arc", slice_half_width: float | None = None
) -> list[Path]:
    """Write ``map.png`` and ``map.html`` into the map folder; returns their paths.

    ``start_plan`` is the map's plan of the arm at its start (the arm drawn in the view).
    """
    folder = Path(folder)
    png = figure_map(table, folder / FIGURE, colour_by=colour_by, slice_half_width=slice_half_width)
    page = write_reach_map_html(start_plan, folder / VIEW, table.goals, goal_colours(table, colour_by), map_legend_html(table, colour_by))
    return [png, page]


# -- the offline meshcat view ------------------------------------------------------------


def add_point_cloud(vis: meshcat.Visualizer, points: np.ndarray, colours: np.ndarray, size: float, name: str = "reach_map") -> None:
    """Put points (k, 3) [m, world frame] with RGB colours (k, 3) in [0, 1] under the scene's root node."""
    geometry = mg.PointsGeometry(np.asarray(points, dtype=np.float32).T, np.asarray(colours, dtype=np.float32).T)
    vis[ROOT_NODE][name].set_object(mg.Points(geometry, mg.PointsMaterial(size=size)))  # meshcat sends vertexColors


def point_size(points: np.ndarray, radius: float) -> float:
    """A point size [m] of about half the spacing of ``points`` (k, 3), as if they filled their box evenly."""
    spread = np.ptp(points, axis=0) if len(points) > 1 else np.zeros(3)
    dims = int(np.sum(spread > 1e-9))
    if dims == 0:
        return max(0.01, 0.02 * radius)
    spacing = float(spread.max()) / max(len(points) ** (1.0 / dims) - 1.0, 1.0)
    return max(0.005, 0.5 * spacing)


def reach_map_html(start_plan: Plan | str | os.PathLike[str], points: np.ndarray, colours: np.ndarray, legend: str) -> str:
    """The offline HTML page of a reachability map: the arm at its start (``start_plan``) and the goals as a point cloud.

    Args:
        start_plan: The map's plan of the arm at its start (``DIR/start.json``).
        points: (k, 3) goal positions [m].
        colours: (k, 3) RGB colours in [0, 1], one per goal.
        legend: The legend, HTML.
    """
    plan = as_plan(start_plan)
    vis, window = recording_visualizer()
    info = build_scene(vis, plan, play=False)
    vis[ROOT_NODE]["goal"].delete()  # the scenario's own goal: not one of the map's
    add_point_cloud(vis, points, colours, size=point_size(np.asarray(points, dtype=float), info.radius))
    return recorded_html(window, f"hdc-pin reachability map: {plan.path.parent.name}", legend)


def write_reach_map_html(start_plan: Plan | str | os.PathLike[str], out: str | os.PathLike[str], points, colours, legend: str) -> Path:
    """Write :func:`reach_map_html` atomically to ``out`` and return its path."""
    plan = as_plan(start_plan)
    out = check_output_file(out, plan_file_inputs(plan))
    text = reach_map_html(plan, points, colours, legend)
    write_output(out, text, "the map's HTML view")
    return out
