"""The meshcat scene of a plan, and the self-contained HTML file that plays it offline.

With :mod:`hdc_pin.present.viewer` (the live server) and
:mod:`hdc_pin.present.reach_pictures` (the map's point cloud), the only
modules that import meshcat. The scene holds

- the robot with its URDF visual geometry (Pinocchio's ``MeshcatVisualizer``;
  meshes of example-robot-data arms resolved through ``package_dirs``),
- the whole motion as one meshcat animation (play, pause, reset and a time
  scrubber in the viewer's "Animations" panel): the base translating (and
  rotating, if it ever does) and the arm moving, keyframes at
  :data:`FRAME_RATE` over the plan's time, at most :data:`MAX_FRAMES`,
  played in real time,
- the end-effector path as line segments coloured by the primitive of each
  segment (:func:`hdc_pin.present.figures.primitive_color`), the base origin's path,
  and the goal as a small red sphere (a joint goal also as the arm drawn there,
  translucent red, on the plan's last base pose).

With ``thin`` (the default) every animation track and both paths keep only the
samples that the viewer's linear interpolation cannot reproduce to
:data:`~hdc_pin.present.thinning.POSITION_FRACTION` of the scene's radius
(and :data:`~hdc_pin.present.thinning.QUATERNION_TOLERANCE` per quaternion
component) (:mod:`hdc_pin.present.thinning`): the replay looks the same, the file is smaller.

Everything is placed under one node shifted so that the middle of the scene
sits at the viewer's origin (the orbit camera turns about the origin), with
a triad marking the world frame's origin.

Two modes:

- :func:`write_replay_html`: one HTML file that plays offline. It inlines
  meshcat's ``main.min.js`` and the scene commands (msgpack, base64) and
  fetches nothing from the network.
- :func:`replay_live`: a meshcat server bound to 127.0.0.1 only (meshcat's own
  ``zmqserver`` listens on every interface; see :class:`ViewerServer`), the
  URL printed, blocking until Ctrl-C, then the server process is stopped.
"""

from __future__ import annotations

import base64
import contextlib
import html
import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import umsgpack

with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop, deprecated in pyzmq 17
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.animation
    import meshcat.geometry as mg
    import meshcat.transformations as mtf
    from pinocchio.visualize import MeshcatVisualizer

from ..exceptions import ModelError, OptionError
from ..files import check_output_file, write_output
from ..model import FloatingArm, is_planar_arm
from ..planfile.format import Plan
from ..planfile.read import arm_of_plan, as_plan, plan_file_inputs
from ..verify import strict_plan
from .style import primitive_color, signed_label
from .thinning import POSITION_FRACTION, QUATERNION_TOLERANCE, arc_parameter, keep_indices

#: Animation keyframes per second of plan time [1/s].
FRAME_RATE = 30.0
#: Most keyframes in one animation (long plans get a lower keyframe rate).
MAX_FRAMES = 3000
#: Most end-effector path points drawn (a long plan's path is thinned evenly).
MAX_PATH_POINTS = 20000
#: A plan longer than this [s] plays faster by default, in about this long.
PLAYBACK_SECONDS = 30.0
#: The only address the live server listens on.
LOOPBACK = "127.0.0.1"
#: meshcat's viewer (``main.min.js``, ``index.html``).
VIEWER_DIST = Path(meshcat.__file__).resolve().parent / "viewer" / "dist"

#: The scene node holding everything of the plan.
ROOT_NODE = "hdc_pin"


# -- model and meshes ----------------------------------------------------------------


def package_dirs_for(urdf_path: str | os.PathLike[str]) -> list[str]:
    """Folders against which ``package://NAME/...`` mesh paths of a URDF are resolved.

    The URDF's folder and its parents (a package is usually a few levels up),
    example-robot-data's model folder for every package the URDF names, and
    ``ROS_PACKAGE_PATH``.
    """
    urdf_path = Path(urdf_path).resolve()
    dirs: list[Path] = [urdf_path.parent, *list(urdf_path.parents)[:4]]
    try:
        text = urdf_path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    packages = sorted(set(re.findall(r"package://([^/\"'\s]+)/", text)))
    if packages:
        from example_robot_data.utils import getModelPath  # a dependency of hdc-pin

        for name in packages:
            with contextlib.suppress(OSError):  # not an example-robot-data package
                dirs.append(Path(getModelPath(name)))
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry:
            dirs.append(Path(entry))
    unique: list[str] = []
    for d in dirs:
        if d.is_dir() and str(d) not in unique:
            unique.append(str(d))
    return unique


def load_visual_model(arm: FloatingArm) -> pin.GeometryModel:
    """The URDF's visual geometry for ``arm.model``, meshes resolved.

    Raises:
        ModelError: A mesh file that cannot be found or read (the message names it).
    """
    urdf = str(arm.urdf_path)
    try:
        return pin.buildGeomFromUrdf(arm.model, urdf, pin.GeometryType.VISUAL, package_dirs=package_dirs_for(urdf))
    except (ValueError, RuntimeError, OSError) as e:
        text = str(e)
        match = re.search(r"Mesh (\S+) could not be found", text) or re.search(r"Could not load resource (\S+)", text)
        if match:
            reason = f"mesh {match.group(1)} not found or unreadable"
        else:
            reason = (text.strip().splitlines() or [repr(e)])[-1]
        raise ModelError(urdf, f"cannot load the visual geometry: {reason}") from e


# -- the scene ------------------------------------------------------------------------


@dataclass(frozen=True)
class SceneInfo:
    """What :func:`build_scene` put in the viewer.

    Attributes:
        frames: Number of animation keyframes.
        frame_rate: Keyframes per second of playback [1/s].
        duration: Plan duration [s].
        speed: Playback speed: plan seconds per second of playback.
        geometry_nodes: Viewer paths of the robot's visual objects.
        centre: (3,) world point placed at the viewer's origin [m].
        radius: Radius of the scene's bounding sphere [m].
        keyframes: Keyframes written over all tracks (``frames`` per visual object unthinned).
        path_points: End-effector path points drawn.
    """

    frames: int
    frame_rate: float
    duration: float
    speed: float
    geometry_nodes: tuple[str, ...]
    centre: np.ndarray
    radius: float
    keyframes: int = 0
    path_points: int = 0


def playback_speed(duration: float) -> float:
    """The default playback speed of a plan of ``duration`` [s]: real time, or faster so that it plays in :data:`PLAYBACK_SECONDS`."""
    return max(1.0, duration / PLAYBACK_SECONDS)


def check_speed(speed: float) -> float:
    """A playback speed: finite and > 0.

    Raises:
        OptionError: Any other value (key ``--speed``).
    """
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        raise OptionError("--speed", f"must be a finite number > 0, got {speed!r}")
    return float(speed)


def animation_times(time: np.ndarray, frame_rate: float = FRAME_RATE, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Keyframe times [s]: uniform at ``frame_rate`` over ``time``, at most ``max_frames``, both ends included."""
    if not (frame_rate > 0 and max_frames >= 2):
        raise ValueError("frame_rate must be > 0 and max_frames >= 2")
    t0, t1 = float(time[0]), float(time[-1])
    count = int(min(max_frames, max(2, math.ceil((t1 - t0) * frame_rate - 1e-9) + 1)))
    return np.linspace(t0, t1, count)


def _sample_motion(plan: Plan, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints, base position and base quaternion (xyzw) at ``times``, linear between plan samples.

    Plan samples are at most 0.01 rad apart, so linear interpolation is exact
    to the eye. A boundary stored twice (same time, same configuration) is harmless.
    """
    t = plan.time
    joints = np.column_stack([np.interp(times, t, plan.joints_path[:, k]) for k in range(plan.joints_path.shape[1])])
    base = np.column_stack([np.interp(times, t, plan.base_position[:, k]) for k in range(3)])
    quat = np.column_stack([np.interp(times, t, plan.base_orientation_xyzw[:, k]) for k in range(4)])
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return joints, base, quat


def _scene_bounds(plan: Plan, arm: FloatingArm, visual_model: pin.GeometryModel) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners [m] of a box holding the paths, the goal and the robot's
    visual geometry (bounding spheres) at the start, middle and end of the motion."""
    data, geom_data = arm.create_data(), visual_model.createData()
    spheres = []
    for g in visual_model.geometryObjects:
        with contextlib.suppress(Exception):  # a geometry without a local AABB just counts as a point
            g.geometry.computeLocalAABB()
        radius = float(getattr(g.geometry, "aabb_radius", 0.0))
        centre = np.asarray(getattr(g.geometry, "aabb_center", np.zeros(3)), dtype=float)
        if not (math.isfinite(radius) and radius > 0 and np.all(np.isfinite(centre))):
            radius, centre = 0.0, np.zeros(3)
        spheres.append((centre, radius * float(np.max(np.abs(g.meshScale)))))
    lo = np.min([plan.end_effector_path.min(axis=0), plan.base_position.min(axis=0), plan.goal], axis=0)
    hi = np.max([plan.end_effector_path.max(axis=0), plan.base_position.max(axis=0), plan.goal], axis=0)
    for k in (0, plan.time.size // 2, plan.time.size - 1):
        q = arm.configuration_with_base(plan.joints_path[k], plan.base_position[k], plan.base_orientation_xyzw[k])
        pin.forwardKinematics(arm.model, data, q)
        pin.updateGeometryPlacements(arm.model, data, visual_model, geom_data)
        for M, (centre, radius) in zip(geom_data.oMg, spheres):
            c = M.act(centre)
            lo, hi = np.minimum(lo, c - radius), np.maximum(hi, c + radius)
    return lo, hi


def _sample_primitives(plan: Plan) -> np.ndarray:
    """(N,) signed primitive of each plan sample."""
    primitives = np.array([seg.primitive for seg in plan.segments] or [0])
    index = np.clip(plan.segment_index, 0, primitives.size - 1)
    return primitives[index]


def path_samples(count: int, most: int = MAX_PATH_POINTS) -> np.ndarray:
    """Indices of the plan samples drawn as the end-effector path: all, or every k-th (first and last kept)."""
    stride = max(1, math.ceil(count / most))
    return np.unique(np.r_[np.arange(0, count, stride), count - 1])


def _path_segments(points: np.ndarray, primitives: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (3, 2(N-1)) and colours of the line segments between consecutive samples."""
    starts, ends = points[:-1], points[1:]
    vertices = np.empty((2 * len(starts), 3))
    vertices[0::2], vertices[1::2] = starts, ends
    colours = np.array([primitive_color(int(p)) for p in primitives[1:]])  # a segment takes its end's primitive
    return vertices.T.astype(np.float32), np.repeat(colours, 2, axis=0).T.astype(np.float32)


def _goal_base_pose(arm: FloatingArm, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """Base position and quaternion (xyzw) of the goal ghost: the plan's last, or for a manoeuvre the commanded
    attitude about the fixed CoM ``c_0``: ``p_b = c_0 - R_cmd c(phi_end)`` (``c`` the CoM in the base frame)."""
    if plan.base_rpy is None:
        return plan.base_position[-1], plan.base_orientation_xyzw[-1]
    data = arm.create_data()
    c0 = pin.centerOfMass(arm.model, data, arm.configuration_with_base(plan.joints_path[0], plan.base_position[0], plan.base_orientation_xyzw[0]))
    c_end = pin.centerOfMass(arm.model, data, arm.configuration(plan.goal_joints))
    R = plan.base_rotation
    return c0 - R @ c_end, pin.Quaternion(R).coeffs()


def build_scene(
    vis: meshcat.Visualizer,
    plan: Plan,
    *,
    arm: FloatingArm | None = None,
    visual_model: pin.GeometryModel | None = None,
    frame_rate: float = FRAME_RATE,
    max_frames: int = MAX_FRAMES,
    speed: float | None = None,
    play: bool = True,
    thin: bool = True,
) -> SceneInfo:
    """Put the plan's robot, paths, goal and animation into a meshcat visualizer.

    Args:
        vis: A visualizer (connected to a server, or recording for the HTML file).
        plan: The plan.
        arm: Its floating arm (default :func:`hdc_pin.verify.arm_of_plan`).
        visual_model: Its visual geometry (default :func:`load_visual_model`).
        frame_rate: Keyframes per second of playback.
        max_frames: Most keyframes.
        speed: Plan seconds per second of playback (None: :func:`playback_speed`).
        play: Start playing the animation once loaded.
        thin: Drop the keyframes and path points that interpolation reproduces (module docstring).

    Raises:
        ModelError: Meshes missing or unreadable.
    """
    arm = arm or arm_of_plan(plan)
    visual_model = visual_model or load_visual_model(arm)
    lo, hi = _scene_bounds(plan, arm, visual_model)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.1)

    # Viewer furniture: hide meshcat's axes at the viewer origin (it is not the world
    # origin here), put the grid under the scene, aim the camera from the side and above.
    vis["/Axes"].set_property("visible", False)
    vis["/Grid"].set_transform(mtf.translation_matrix([0.0, 0.0, lo[2] - centre[2] - 0.05 * radius]))
    root = vis[ROOT_NODE]
    root.set_transform(mtf.translation_matrix(-centre))
    planar = is_planar_arm(arm, plan.start)
    direction = np.array([0.0, -0.5, 1.0]) if planar else np.array([1.0, -1.2, 0.7])
    offset = 1.6 * radius * direction / np.linalg.norm(direction)  # the 75 deg field of view then holds the scene
    vis["/Cameras/default/rotated/<object>"].set_property("position", [offset[0], offset[2], -offset[1]])  # three.js y-up
    root["world_frame"].set_object(mg.triad(scale=min(0.5, 0.3 * radius)))

    # Robot: Pinocchio's visualizer under the shifted root.
    robot = MeshcatVisualizer(arm.model, None, visual_model)
    robot.initViewer(viewer=vis)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot.loadViewerModel(rootNodeName=f"{ROOT_NODE}/robot")
    problems = [str(w.message).splitlines() for w in caught if issubclass(w.category, UserWarning)]
    if problems:
        detail = "; ".join(" ".join(p).strip() for p in problems[:2])
        raise ModelError(str(arm.urdf_path), f"cannot show the visual geometry: {detail}")
    q0 = arm.configuration_with_base(plan.joints_path[0], plan.base_position[0], plan.base_orientation_xyzw[0])
    robot.display(q0)
    if plan.goal_joints is not None:  # a joint goal: the arm there, translucent red, on the plan's last base pose
        # (a manoeuvre's: the whole robot, bus included, at the commanded base attitude)
        ghost = MeshcatVisualizer(arm.model, None, visual_model)
        ghost.initViewer(viewer=vis)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the robot above reported any problem with the meshes
            ghost.loadViewerModel(rootNodeName=f"{ROOT_NODE}/goal_configuration", visual_color=list(GOAL_GHOST_RGBA))
        ghost.display(arm.configuration_with_base(plan.goal_joints, *_goal_base_pose(arm, plan)))

    # End-effector path coloured by primitive, base origin path, goal.
    tolerance = POSITION_FRACTION * radius
    shown = path_samples(plan.time.size)
    points, primitives = plan.end_effector_path[shown], _sample_primitives(plan)[shown]
    if thin:  # the primitive switches kept on both sides: every segment keeps its colour
        switches = np.flatnonzero(primitives[1:] != primitives[:-1])
        kept = keep_indices(arc_parameter(points), points, tolerance, fixed=np.r_[switches, switches + 1])
        points, primitives = points[kept], primitives[kept]
    vertices, colours = _path_segments(points, primitives)
    root["end_effector_path"].set_object(
        mg.LineSegments(mg.PointsGeometry(vertices, colours), mg.LineBasicMaterial(vertexColors=True, linewidth=3))
    )
    if np.ptp(plan.base_position, axis=0).max() > 0:
        base_points = plan.base_position
        if thin:
            base_points = base_points[keep_indices(arc_parameter(base_points), base_points, tolerance)]
        root["base_path"].set_object(mg.Line(mg.PointsGeometry(base_points.T.astype(np.float32)), mg.LineBasicMaterial(color=0x8B5A2B)))
    marker = max(plan.tolerance, 0.015 * radius)
    root["goal"].set_object(mg.Sphere(marker), mg.MeshLambertMaterial(color=0xE01010))
    root["goal"].set_transform(mtf.translation_matrix(plan.goal))
    if plan.goal_orientation_xyzw is not None:  # a pose goal: the end-effector frame's goal orientation as a triad
        x, y, z, w = (float(v) for v in plan.goal_orientation_xyzw)
        pose = mtf.quaternion_matrix([w, x, y, z])  # meshcat's transformations take (w, x, y, z)
        pose[:3, 3] = plan.goal
        root["goal_frame"].set_object(mg.triad(scale=max(0.1 * radius, 4 * marker)))
        root["goal_frame"].set_transform(pose)
    root["start"].set_object(mg.Sphere(0.6 * marker), mg.MeshLambertMaterial(color=0x202020))
    root["start"].set_transform(mtf.translation_matrix(plan.end_effector_path[0]))

    # The motion: one clip per visual object, position and quaternion tracks.
    speed = playback_speed(float(plan.time[-1] - plan.time[0])) if speed is None else check_speed(speed)
    times = animation_times(plan.time, frame_rate / speed, max_frames)
    joints, base, quat = _sample_motion(plan, times)
    model, data = arm.model, arm.create_data()
    geom_data = visual_model.createData()
    keys = ((times - times[0]) * frame_rate / speed).tolist()  # in frames of the clip's fps: plan time / speed
    nodes = [robot.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in visual_model.geometryObjects]
    positions = [[] for _ in nodes]
    quaternions = [[] for _ in nodes]
    for k in range(times.size):
        pin.forwardKinematics(model, data, arm.configuration_with_base(joints[k], base[k], quat[k]))
        pin.updateGeometryPlacements(model, data, visual_model, geom_data)
        for g, M in enumerate(geom_data.oMg):
            positions[g].append(M.translation.tolist())
            quaternions[g].append(pin.Quaternion(M.rotation).coeffs().tolist())  # x, y, z, w as three.js
    animation = meshcat.animation.Animation(default_framerate=frame_rate)
    key_array, written = np.asarray(keys), 0
    limits = np.r_[np.full(3, tolerance), np.full(4, QUATERNION_TOLERANCE)]
    for g, node in enumerate(nodes):
        kept = np.arange(times.size)
        if thin:
            kept = keep_indices(key_array, np.column_stack([positions[g], quaternions[g]]), limits)
        track_keys = key_array[kept].tolist()
        written += kept.size
        tracks = {
            "position": meshcat.animation.AnimationTrack("position", "vector3", track_keys, [positions[g][k] for k in kept]),
            "quaternion": meshcat.animation.AnimationTrack("quaternion", "quaternion", track_keys, [quaternions[g][k] for k in kept]),
        }
        animation.clips[vis[node].path] = meshcat.animation.AnimationClip(tracks=tracks, fps=frame_rate)
    vis.set_animation(animation, play=play, repetitions=1)
    return SceneInfo(
        frames=int(times.size),
        frame_rate=frame_rate,
        duration=float(times[-1] - times[0]),
        speed=speed,
        geometry_nodes=tuple(nodes),
        centre=centre,
        radius=radius,
        keyframes=written,
        path_points=len(points),
    )


# -- static HTML ----------------------------------------------------------------------


class RecordingWindow:
    """A stand-in for meshcat's ``ViewerWindow`` that keeps the commands instead of sending them."""

    web_url = None

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        """Record one command (anything with ``lower()``), msgpack-encoded as meshcat sends it."""
        self.commands.append(umsgpack.packb(command.lower()))


def recording_visualizer() -> tuple[meshcat.Visualizer, RecordingWindow]:
    """A meshcat visualizer without a server, and the window that records what it is sent."""
    window = RecordingWindow()
    return meshcat.Visualizer(window=window), window


_HTML = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #hdc-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 6px 10px; background: rgba(255,255,255,0.85);
    font: 12px sans-serif; border-radius: 4px; max-width: 45vw; }}
  #hdc-legend span.swatch {{ display: inline-block; width: 14px; height: 4px; margin: 0 4px 2px 8px; vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="hdc-legend">{legend}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [{commands}];
  for (var i = 0; i < commands.length; i++) {{
    var raw = atob(commands[i]);
    var bytes = new Uint8Array(raw.length);
    for (var k = 0; k < raw.length; k++) bytes[k] = raw.charCodeAt(k);
    viewer.handle_command_bytearray(bytes);  // in order: objects, transforms, then the animation
  }}
}})();
</script>
</body>
</html>
"""


#: Colour of the arm drawn at a joint goal (RGBA in [0, 1]: translucent red).
GOAL_GHOST_RGBA = (0.88, 0.06, 0.06, 0.3)


def _legend_html(plan: Plan, info: SceneInfo) -> str:
    items = []
    for p in sorted({seg.primitive for seg in plan.segments}, key=lambda v: (abs(v), -v)):
        r, g, b = (int(255 * c) for c in primitive_color(p))
        items.append(f'<span class="swatch" style="background: rgb({r},{g},{b})"></span>{html.escape(signed_label(p))}')
    if plan.kind == "continuous":
        r, g, b = (int(255 * c) for c in primitive_color(0))
        items.append(f'<span class="swatch" style="background: rgb({r},{g},{b})"></span>continuous (every joint moving)')
    made_of = "a continuous path" if plan.kind == "continuous" else f"{len(plan.segments)} segments"
    return (
        f"<b>{html.escape(plan.path.name)}</b>: {made_of}, {info.duration:.3g} s"
        + (f", played {info.speed:.3g}x faster" if info.speed != 1.0 else "")
        + " (Open Controls &gt; Animations &gt; default: play, pause, reset, time)."
        f"<br>end-effector path by primitive:{''.join(items)}"
        f'<br><span class="swatch" style="background: #e01010; height: 8px; width: 8px"></span>goal '
        f'<span class="swatch" style="background: #202020; height: 8px; width: 8px"></span>start'
        + ('<br><span class="swatch" style="background: rgba(224,16,16,0.3)"></span>'
           + ("the commanded base attitude (manoeuvre), the arm at its end configuration" if plan.base_rpy is not None
              else "goal configuration (the joint goal)")
           if plan.goal_joints is not None else "")
        + ("<br>goal frame (the pose goal): the triad at the goal point, x red, y green, z blue" if plan.goal_orientation_xyzw is not None else "")
    )


def static_html(
    plan: Plan | str | os.PathLike[str],
    *,
    frame_rate: float = FRAME_RATE,
    max_frames: int = MAX_FRAMES,
    speed: float | None = None,
    thin: bool = True,
) -> str:
    """The self-contained HTML replay of a plan (viewer JS and scene inlined; no network).

    Raises:
        ModelError: Meshes missing or unreadable.
    """
    plan = as_plan(plan)
    vis, window = recording_visualizer()
    info = build_scene(vis, plan, frame_rate=frame_rate, max_frames=max_frames, speed=speed, thin=thin)
    return recorded_html(window, f"hdc-pin replay: {plan.path.name}", _legend_html(plan, info))


def recorded_html(window: RecordingWindow, title: str, legend: str) -> str:
    """The self-contained HTML page that plays the commands ``window`` recorded (``legend``: HTML)."""
    viewer_js = (VIEWER_DIST / "main.min.js").read_text(encoding="utf-8")
    if "</script" in viewer_js.lower():  # would end the inline <script> early
        viewer_js = re.sub(r"</(script)", r"<\\/\1", viewer_js, flags=re.IGNORECASE)
    commands = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in window.commands)
    return _HTML.format(title=html.escape(title), legend=legend, viewer_js=viewer_js, commands=commands)


def write_replay_html(plan: Plan | str | os.PathLike[str], out: str | os.PathLike[str], **options) -> Path:
    """Write the offline HTML replay of a plan atomically and return its path.

    Args:
        plan: A loaded plan or a plan file.
        out: The HTML file to write.
        **options: ``frame_rate``, ``max_frames``, ``speed``, ``thin`` (see :func:`build_scene`).

    Raises:
        PlanFileError: Missing, corrupt or foreign plan, or its URDF is gone.
        ModelError: Meshes missing or unreadable.
        OutputError: ``out`` is a folder, an input (the plan, its URDF, a mesh)
            or cannot be written; checked before the scene is built.
    """
    plan, _ = strict_plan(plan)  # records that disagree with the samples (primitive 999): refused
    out = check_output_file(out, plan_file_inputs(plan))  # before the scene is built
    text = static_html(plan, **options)
    write_output(out, text, "the HTML replay")
    return out


