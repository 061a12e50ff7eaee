"""Goal sets of a reachability map: a grid, a sphere (circle) of directions, or a targets file.

Every goal set is a :class:`GoalSet`: the goal positions (k, 3) in the world
frame [m] and a plain description of how they were made (stored in the map's
``reach.json``, so that a rerun can tell whether it asks for the same map).

- :func:`grid_goals`: a grid of spacing ``s`` around the start end effector,
  ``start + s * (i, j, k)`` for every integer ``|i s| <= e_x`` (and y, z).
- :func:`sphere_goals`: ``start + r * d`` for ``N`` directions ``d``: a
  Fibonacci sphere for a spatial arm, ``N`` angles evenly on the circle in the
  plane of motion for a planar arm.
- :func:`read_targets`: points from a CSV or JSON file.

A planar arm (:func:`hdc_pin.model.is_planar_arm`: it holds only the z attitude and its end
effector cannot leave the plane z = const) gets its goals in that plane.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import ScenarioError
from ..options import check_positive

#: Most goals in one map: a typo in ``--grid`` (0.001 instead of 0.1) would otherwise make billions.
MAX_GOALS = 200_000
#: Largest targets file [bytes]: 200000 goals of three full-precision numbers fit well below it.
MAX_TARGETS_BYTES = 32 << 20


@dataclass(frozen=True)
class GoalSet:
    """Goal positions and how they were made.

    Attributes:
        points: (k, 3) goal positions, world frame [m].
        kind: ``"grid"``, ``"sphere"``, ``"targets"`` or ``"points"`` (given in Python).
        parameters: The values that made them (spacing, extent, radius, directions, file), plain JSON data.
    """

    points: np.ndarray
    kind: str
    parameters: dict

    def __len__(self) -> int:
        return len(self.points)

    def describe(self) -> dict:
        """The plain description stored in ``reach.json``: kind, parameters and the points."""
        return {"kind": self.kind, "parameters": self.parameters, "count": len(self), "points": self.points.tolist()}


def check_points(points: Sequence[Sequence[float]] | np.ndarray, key: str = "goals") -> np.ndarray:
    """Goal positions as a finite (k, 3) float array, k >= 1 and at most :data:`MAX_GOALS`.

    Raises:
        ScenarioError: ``key``: not k x 3 numbers, a NaN or infinite value, none, too many.
    """
    try:
        array = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(key, "expected a list of X,Y,Z points in metres") from None
    if array.ndim != 2 or array.shape[1] != 3:
        raise ScenarioError(key, f"expected a list of X,Y,Z points (k x 3), got shape {array.shape}")
    if len(array) == 0:
        raise ScenarioError(key, "no goals")
    if len(array) > MAX_GOALS:
        raise ScenarioError(key, f"{len(array)} goals, more than the {MAX_GOALS} a map takes")
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        i = int(bad[0][0])
        raise ScenarioError(key, f"goal {i} is not finite: {array[i].tolist()}")
    return array


def as_goal_set(goals: GoalSet | Sequence[Sequence[float]] | np.ndarray) -> GoalSet:
    """A :class:`GoalSet` as it is, or points given in Python (``kind = "points"``)."""
    if isinstance(goals, GoalSet):
        return goals
    return GoalSet(check_points(goals), "points", {})


def grid_goals(start: np.ndarray, spacing: float, extent: Sequence[float], planar: bool) -> GoalSet:
    """A grid of goals around ``start`` (3,) [m].

    Args:
        start: The end effector at the start, world frame [m].
        spacing: Distance between neighbouring goals [m], > 0.
        extent: Half-widths of the grid [m], >= 0: one value for every axis,
            ``(e_x, e_y)`` (``e_z = 0``) or ``(e_x, e_y, e_z)``.
        planar: The arm is planar: the grid lies in its plane (``e_z`` must be 0 or left out).

    Raises:
        ScenarioError: Bad spacing or extent, ``e_z > 0`` for a planar arm, too many goals.
    """
    spacing = check_positive("--grid", spacing)
    extent = tuple(float(e) for e in extent)
    if len(extent) == 1:
        extent = (extent[0], extent[0], 0.0 if planar else extent[0])
    elif len(extent) == 2:
        extent = (extent[0], extent[1], 0.0)
    if len(extent) != 3 or not all(math.isfinite(e) and e >= 0 for e in extent):
        raise ScenarioError("--extent", f"expected 1, 2 or 3 finite half-widths >= 0 [m], got {extent}")
    if planar and extent[2] > 0:
        raise ScenarioError("--extent", "the arm is planar (its end effector stays in z = const): give E or EX,EY")
    ratios = [e / spacing for e in extent]  # may be huge or inf (1e300 / 1e-10): no integer made of it yet
    count = math.prod(2 * r + 1 for r in ratios)
    if not count <= 2 * MAX_GOALS:  # the grid has about this many goals: far too many, said without the number
        raise ScenarioError(
            "--grid", f"spacing {spacing:g} m over extent {', '.join(f'{e:g}' for e in extent)} m makes more than {MAX_GOALS} goals"
        )
    steps = [int(math.floor(r + 1e-9)) for r in ratios]
    count = math.prod(2 * k + 1 for k in steps)
    if count > MAX_GOALS:
        raise ScenarioError("--grid", f"spacing {spacing:g} m over extent {', '.join(f'{e:g}' for e in extent)} m makes {count} goals, more than {MAX_GOALS}")
    axes = [spacing * np.arange(-k, k + 1) for k in steps]
    offsets = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    points = np.asarray(start, dtype=float) + offsets
    return GoalSet(points, "grid", {"spacing": spacing, "extent": list(extent), "centre": list(map(float, start))})


def fibonacci_directions(count: int) -> np.ndarray:
    """``count`` unit vectors (count, 3) spread evenly over the sphere (golden-angle spiral)."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    angle = math.pi * (3.0 - math.sqrt(5.0)) * np.arange(count)
    return np.column_stack([r * np.cos(angle), r * np.sin(angle), z])


def circle_directions(count: int) -> np.ndarray:
    """``count`` unit vectors (count, 3) evenly on the circle in the x-y plane, the first along +x."""
    angle = 2.0 * math.pi * np.arange(count) / count
    return np.column_stack([np.cos(angle), np.sin(angle), np.zeros(count)])


def sphere_goals(start: np.ndarray, radii: Sequence[float], directions: int, planar: bool) -> GoalSet:
    """Goals at distance ``r`` from ``start`` for each radius [m], in ``directions`` directions.

    Raises:
        ScenarioError: A radius not > 0, fewer than one direction, too many goals.
    """
    radii = [check_positive("--radius", r) for r in radii]
    if not radii:
        raise ScenarioError("--radius", "no radius")
    if isinstance(directions, bool) or not isinstance(directions, int) or directions < 1:
        raise ScenarioError("--directions", f"must be an integer >= 1, got {directions!r}")
    if directions * len(radii) > MAX_GOALS:
        raise ScenarioError("--directions", f"{directions * len(radii)} goals, more than {MAX_GOALS}")
    unit = circle_directions(directions) if planar else fibonacci_directions(directions)
    points = np.concatenate([np.asarray(start, dtype=float) + r * unit for r in radii])
    return GoalSet(
        points,
        "sphere",
        {"radius": radii, "directions": directions, "planar": planar, "centre": list(map(float, start))},
    )


def _csv_points(text: str, path: Path) -> list[list[float]]:
    """Rows of X,Y,Z from CSV text: an optional header (``x,y,z`` or ``goal_x,goal_y,goal_z``), blank lines skipped."""
    rows = []
    reader = csv.reader(io.StringIO(text))
    try:
        for n, row in enumerate(reader, start=1):
            if row and any(c.strip() for c in row):
                rows.append((n, row))
                if len(rows) > MAX_GOALS + 1:  # a header and MAX_GOALS points at most: stop reading
                    raise ScenarioError("--targets", f"{path}: more than the {MAX_GOALS} goals a map takes")
    except csv.Error as e:
        raise ScenarioError("--targets", f"{path} line {reader.line_num}: not CSV ({e})") from None
    columns = (0, 1, 2)
    if rows:
        header = [c.strip().lower() for c in rows[0][1]]
        names = [next((h for h in (f"{a}", f"goal_{a}") if h in header), None) for a in "xyz"]
        if all(names):
            columns = tuple(header.index(name) for name in names)
            rows = rows[1:]
    points = []
    for n, row in rows:
        try:
            values = [float(row[c]) for c in columns]
        except (IndexError, ValueError):
            raise ScenarioError("--targets", f"{path} line {n}: expected X,Y,Z numbers, got {','.join(row)!r}") from None
        if len(row) != 3 and columns == (0, 1, 2):
            raise ScenarioError("--targets", f"{path} line {n}: expected 3 values X,Y,Z, got {len(row)}")
        if not all(math.isfinite(v) for v in values):
            raise ScenarioError("--targets", f"{path} line {n}: not finite: {','.join(row)}")
        points.append(values)
    return points


def _json_points(text: str, path: Path) -> list:
    """Points from JSON: ``[[x, y, z], ...]``, ``[{"x":..,"y":..,"z":..}, ...]`` or ``{"targets": [...]}``."""
    try:  # integers read as floats: a 400-digit one is inf (refused as not finite), not an OverflowError
        doc = json.loads(
            text, parse_int=float, parse_constant=lambda token: (_ for _ in ()).throw(ValueError(f"{token} is not a number"))
        )
    except RecursionError:
        raise ScenarioError("--targets", f"{path}: JSON nested too deeply") from None
    except ValueError as e:
        raise ScenarioError("--targets", f"{path}: malformed JSON ({e})") from None
    if isinstance(doc, dict) and "targets" in doc:
        doc = doc["targets"]
    if not isinstance(doc, list):
        raise ScenarioError("--targets", f"{path}: expected a list of [x, y, z] points")
    if len(doc) > MAX_GOALS:
        raise ScenarioError("--targets", f"{path}: {len(doc)} goals, more than the {MAX_GOALS} a map takes")
    points = []
    for i, item in enumerate(doc):
        if isinstance(item, dict):
            item = [item.get(a, item.get(f"goal_{a}")) for a in "xyz"]
        if not (isinstance(item, list) and len(item) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in item)):
            raise ScenarioError("--targets", f"{path}: point {i} is not three numbers x, y, z: {item!r}")
        points.append([float(v) for v in item])
        if not all(math.isfinite(v) for v in points[-1]):
            raise ScenarioError("--targets", f"{path}: point {i} is not finite: {points[-1]}")
    return points


def _read_targets_text(path: Path) -> str:
    """The text of a targets file: a regular file of at most :data:`MAX_TARGETS_BYTES`, UTF-8 (a BOM is dropped).

    Opened without blocking (a FIFO does not wait for a writer) and refused unless
    it is a regular file; at most ``MAX_TARGETS_BYTES + 1`` bytes are read.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ScenarioError("--targets", f"{path}: file not found") from None
    except IsADirectoryError:
        raise ScenarioError("--targets", f"{path}: is a folder, not a targets file") from None
    except OSError as e:
        raise ScenarioError("--targets", f"{path}: cannot read ({e.strerror or e})") from None
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(f.fileno())
        if stat.S_ISDIR(info.st_mode):
            raise ScenarioError("--targets", f"{path}: is a folder, not a targets file")
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError("--targets", f"{path}: not a regular file (a pipe, a device or a socket): give a file of goals")
        try:
            data = f.read(MAX_TARGETS_BYTES + 1)
        except OSError as e:
            raise ScenarioError("--targets", f"{path}: cannot read ({e.strerror or e})") from None
    if len(data) > MAX_TARGETS_BYTES:
        raise ScenarioError("--targets", f"{path}: larger than {MAX_TARGETS_BYTES // (1 << 20)} MiB (a map takes at most {MAX_GOALS} goals)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ScenarioError("--targets", f"{path}: not a UTF-8 text file ({e.reason})") from None


def read_targets(path: str | Path) -> GoalSet:
    """Goal positions [m] (world frame) from a ``.json`` file, or CSV (any other name).

    The file must be a regular file of at most :data:`MAX_TARGETS_BYTES`; reading
    stops at :data:`MAX_GOALS` points (a header line allowed, a UTF-8 BOM dropped).

    Raises:
        ScenarioError: ``--targets``: missing, unreadable, not a regular file or too
            large, a bad row, too many points, no points, NaN.
    """
    path = Path(path)
    text = _read_targets_text(path)
    points = _json_points(text, path) if path.suffix.lower() == ".json" else _csv_points(text, path)
    if not points:
        raise ScenarioError("--targets", f"{path}: no points")
    return GoalSet(check_points(points, "--targets"), "targets", {"file": str(path.resolve())})
