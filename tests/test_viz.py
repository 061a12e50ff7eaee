"""Tests of hdc_pin.viz: the scene and animation, the offline HTML (rendered in headless
Chromium), mesh resolution and errors, and the live server on the loopback address."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from conftest import ROOT
from PIL import Image

import hdc_pin
from hdc_pin.exceptions import ModelError, OutputError, PlanFileError
from hdc_pin.planfile import load_plan
from hdc_pin.planfile.read import arm_of_plan
from hdc_pin.present.scene import (
    FRAME_RATE,
    MAX_FRAMES,
    VIEWER_DIST,
    RecordingWindow,
    animation_times,
    build_scene,
    load_visual_model,
    recording_visualizer,
    write_replay_html,
)
from hdc_pin.present.style import primitive_color
from hdc_pin.present.viewer import ViewerServer, replay

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
#: Seconds any network step (HTTP fetch, server start, Chromium run) may take before the test fails.
TIMEOUT = 30.0




def _decoded(window: RecordingWindow) -> list[dict]:
    return [umsgpack.unpackb(c) for c in window.commands]


# -- the scene --------------------------------------------------------------------------


def test_animation_times():
    t = np.array([0.0, 1.0, 1.0, 5.2])  # a velocity jump stored twice
    times = animation_times(t)
    assert times.size == 157 and times[0] == 0.0 and times[-1] == 5.2  # 5.2 s at 30 fps, both ends
    # 1e-12 s: linspace spacing equals 1/30 s up to rounding.
    np.testing.assert_allclose(np.diff(times), 1 / FRAME_RATE, atol=1e-12)
    long = animation_times(np.array([0.0, 1000.0]))
    assert long.size == MAX_FRAMES and long[-1] == 1000.0
    assert animation_times(np.array([0.0, 0.0])).size == 2
    with pytest.raises(ValueError):
        animation_times(t, frame_rate=0.0)


def test_scene_animates_the_whole_motion(planar_plan):
    """The animation covers the plan in real time and ends where the plan ends (every keyframe and
    sample kept: the thinned scene is checked against this one in test_thinning.py)."""
    plan = load_plan(planar_plan)
    arm = arm_of_plan(plan)
    visual = load_visual_model(arm)
    vis, window = recording_visualizer()
    info = build_scene(vis, plan, arm=arm, visual_model=visual, thin=False)
    commands = _decoded(window)

    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    assert set(clips) == {f"/meshcat/{node}" for node in info.geometry_nodes}
    assert len(clips) == visual.ngeoms == 4  # base box and three cylinders
    assert info.frames == 157 and info.duration == pytest.approx(5.2, abs=1e-12)

    # Independent placement of every visual at the plan's last sample.
    data, gdata = arm.create_data(), visual.createData()
    q = arm.configuration(plan.joints_path[-1])
    q[:3], q[3:7] = plan.base_position[-1], plan.base_orientation_xyzw[-1]
    pin.forwardKinematics(arm.model, data, q)
    pin.updateGeometryPlacements(arm.model, data, visual, gdata)
    for g, node in enumerate(info.geometry_nodes):
        clip = clips[f"/meshcat/{node}"]
        tracks = {t["name"]: t["keys"] for t in clip["tracks"]}
        position, quaternion = tracks[".position"], tracks[".quaternion"]
        assert len(position) == len(quaternion) == info.frames
        # Key times are frames of the clip's fps: the last one is the plan's duration.
        assert position[-1]["time"] / clip["fps"] == pytest.approx(plan.time[-1], abs=1e-9)
        # 1e-9 m, 1e-9: the last keyframe is the last sample exactly (no interpolation there).
        np.testing.assert_allclose(position[-1]["value"], gdata.oMg[g].translation, atol=1e-9)
        expected = pin.Quaternion(gdata.oMg[g].rotation).coeffs()
        assert abs(abs(np.dot(quaternion[-1]["value"], expected)) - 1) < 1e-9

    # The base moves (it balances the arm): its clip's positions are not constant.
    base_node = next(n for n in info.geometry_nodes if n.endswith("/base_0"))
    base_tracks = {t["name"]: t["keys"] for t in clips[f"/meshcat/{base_node}"]["tracks"]}
    base_positions = np.array([k["value"] for k in base_tracks[".position"]])
    assert np.ptp(base_positions, axis=0).max() > 0.01  # the base travels 30 mm in this plan

    # End-effector line: one segment per sample interval, coloured by the segments' primitives.
    (line,) = [c for c in commands if c["type"] == "set_object" and c["path"].endswith("/end_effector_path")]
    attributes = line["object"]["geometries"][0]["data"]["attributes"]
    vertices = np.frombuffer(attributes["position"]["array"].data, dtype=np.float32).reshape(-1, 3)
    colours = np.frombuffer(attributes["color"]["array"].data, dtype=np.float32).reshape(-1, 3)
    assert len(vertices) == 2 * (plan.time.size - 1)
    expected_colours = {tuple(np.float32(primitive_color(s.primitive))) for s in plan.segments}
    assert {tuple(c) for c in colours} == expected_colours
    # float32 storage: 1e-6 m on coordinates of a few metres.
    np.testing.assert_allclose(vertices[-1], plan.end_effector_path[-1], atol=1e-6)

    (goal,) = [c for c in commands if c["type"] == "set_transform" and c["path"].endswith("/goal")]
    np.testing.assert_allclose(np.array(goal["matrix"]).reshape(4, 4, order="F")[:3, 3], plan.goal, atol=1e-12)


# -- meshes ----------------------------------------------------------------------------


def test_ur5_meshes_resolve_from_package_urls(ur5_urdf, tmp_path):
    """package:// mesh paths (as in example-robot-data's own URDF) resolve to existing files."""
    text = ur5_urdf.read_text()
    absolute = re.search(r'filename="(/[^"]+)/ur_description/meshes/', text)
    assert absolute, "the composed URDF has absolute mesh paths"
    packaged = tmp_path / "ur5_packaged.urdf"
    packaged.write_text(text.replace(absolute.group(1) + "/", "package://"))
    assert "package://ur_description/meshes/ur5/visual/base.dae" in packaged.read_text()
    from hdc_pin.model import load_floating_arm

    visual = load_visual_model(load_floating_arm(packaged, "tool0", "xyz"))
    meshes = [g.meshPath for g in visual.geometryObjects if g.meshPath.endswith(".dae")]
    assert len(meshes) == 7 and all(Path(m).is_file() for m in meshes)


def _plan_with_urdf(plan_path: Path, urdf_text: str, folder: Path) -> Path:
    """A copy of a plan whose robot.urdf is a new file next to it."""
    (folder / "robot.urdf").write_text(urdf_text)
    doc = json.loads(plan_path.read_text())
    doc["robot"]["urdf"] = "robot.urdf"
    out = folder / "plan.json"
    out.write_text(json.dumps(doc))
    return out


def test_missing_mesh_is_a_model_error(ur5_plan, ur5_urdf, tmp_path):
    text = ur5_urdf.read_text().replace("visual/wrist2.dae", "visual/no_such_mesh.dae")
    plan = _plan_with_urdf(ur5_plan, text, tmp_path)
    html = tmp_path / "replay.html"
    with pytest.raises(ModelError, match="no_such_mesh.dae"):
        write_replay_html(plan, html)
    assert not html.exists()


def test_bad_plans_are_plan_file_errors(planar_plan, tmp_path):
    html = tmp_path / "out.html"
    with pytest.raises(PlanFileError, match="missing.json"):
        write_replay_html(tmp_path / "missing.json", html)
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text('{"format": "hdc-pin-plan", "version": 1, "robot"')
    with pytest.raises(PlanFileError, match="corrupt.json"):
        write_replay_html(corrupt, html)
    gone = _plan_with_urdf(planar_plan, (ROOT / "models" / "planar3_satellite.urdf").read_text(), tmp_path)
    loaded = load_plan(gone)
    (tmp_path / "robot.urdf").unlink()
    for source in (gone, loaded):  # as a file, and a plan loaded before its URDF went
        with pytest.raises(PlanFileError, match="plan.json.*robot.urdf"):
            write_replay_html(source, html)
    assert not html.exists()
    with pytest.raises(OutputError):
        write_replay_html(planar_plan, corrupt / "inside_a_file.html")


# -- static HTML --------------------------------------------------------------------------


#: URLs allowed in the HTML: XML namespace names inside three.js, identifiers that are never fetched.
NAMESPACE_URL = re.compile(r"^http://www\.w3\.org/")


@pytest.fixture(scope="module")
def planar_html(planar_plan, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html") / "replay.html"
    assert replay(planar_plan, out) == out
    return out


def test_html_is_self_contained(planar_html):
    text = planar_html.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    viewer_js = (VIEWER_DIST / "main.min.js").read_text(encoding="utf-8")
    assert viewer_js[:2000] in text and viewer_js[-2000:] in text  # the viewer is inlined whole
    # Nothing loaded from elsewhere: no src/href attributes, imports, or CSS urls.
    assert not re.search(r"<(script|link|img|iframe)[^>]*\s(src|href)\s*=", text, re.IGNORECASE)
    assert not re.search(r"@import|url\(\s*['\"]?https?:", text, re.IGNORECASE)
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", text))
    assert all(NAMESPACE_URL.match(u) for u in urls), urls
    assert not [p for p in planar_html.parent.iterdir() if p.name.startswith(".")], "temporary file left behind"


def _chromium_command(html: Path, png: Path, profile: Path) -> list[str]:
    return [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--window-size=1024,768",
        "--virtual-time-budget=5000",
        "--use-angle=swiftshader",  # WebGL in software (SwiftShader)
        "--enable-unsafe-swiftshader",
        "--proxy-server=http://127.0.0.1:9",  # any network fetch fails: the page must work offline
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--screenshot={png}",
        html.as_uri(),
    ]


#: Real seconds one Chromium run may take. Measured here: 2-6 s alone, 4-12 s for three in
#: parallel with both cores loaded.
SCREENSHOT_SECONDS = 45.0
#: Headless Chromium sometimes never exits: a known intermittent hang of ``--screenshot`` with
#: ``--virtual-time-budget`` (here: once in CI, and 2 of 91 runs by hand, both before the PNG
#: was written). Such a run is killed and started again, this many times in all.
SCREENSHOT_ATTEMPTS = 3


def _start_chromium(html: Path, png: Path, profile: Path) -> subprocess.Popen:
    png.unlink(missing_ok=True)
    # stderr to a file, not a pipe: an undrained pipe can block Chromium. Own process group:
    # a kill reaches the GPU and renderer children too.
    with open(profile.with_suffix(".log"), "wb") as log:
        return subprocess.Popen(
            _chromium_command(html, png, profile), stdout=subprocess.DEVNULL, stderr=log, start_new_session=True
        )


def _stop_chromium(proc: subprocess.Popen, profile: Path) -> str:
    """Kill the run's whole process group (if still there) and return its stderr."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
    return profile.with_suffix(".log").read_text(errors="replace")


def _read_png(png: Path) -> np.ndarray | None:
    try:
        with Image.open(png) as image:
            return np.asarray(image.convert("RGB")).astype(int)
    except (OSError, SyntaxError):  # not written, or written partly
        return None


def _screenshots(pages: dict[str, Path], folder: Path) -> dict[str, np.ndarray]:
    """Screenshots (768, 1024, 3) of local pages, taken in parallel by headless Chromium.

    A run that does not exit within ``SCREENSHOT_SECONDS`` is killed; its PNG is used if it
    was written whole, else the page is tried again (``SCREENSHOT_ATTEMPTS`` in all).
    """
    shots: dict[str, np.ndarray] = {}
    errors: dict[str, str] = {}
    for attempt in range(1, SCREENSHOT_ATTEMPTS + 1):
        todo = [name for name in pages if name not in shots]
        if not todo:
            break
        profiles = {name: folder / f"profile_{name}_{attempt}" for name in todo}
        procs = {name: _start_chromium(pages[name], folder / f"{name}.png", profiles[name]) for name in todo}
        deadline = time.monotonic() + SCREENSHOT_SECONDS
        for name, proc in procs.items():
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.0))
                hung = False
            except subprocess.TimeoutExpired:
                hung = True
            err = _stop_chromium(proc, profiles[name])
            shot = _read_png(folder / f"{name}.png")
            if shot is not None:
                shots[name] = shot
            elif not hung:  # exited without a screenshot: a real failure, not a hang
                pytest.fail(f"no screenshot of {name}: {err[-500:]}")
            else:
                errors[name] = f"attempt {attempt}: no exit and no screenshot in {SCREENSHOT_SECONDS:g} s"
    missing = [name for name in pages if name not in shots]
    assert not missing, f"chromium gave no screenshot of {missing}: {errors}"
    return shots


#: A pixel "differs" when some channel changes by more than this (of 255): far above
#: SwiftShader's dithering/anti-aliasing noise (two runs of one page give identical pixels).
PIXEL_THRESHOLD = 30
#: The HTML legend (a DOM box, not WebGL) sits in the bottom-left corner, under 80 px
#: tall; rows below this are left out so that only the 3-D rendering is compared.
RENDER_ROWS = 640


def _orange_pixels(image: np.ndarray) -> int:
    r, g, b = (image[:, :, k] for k in range(3))
    return int(np.sum((r > 150) & (r - b > 90) & (g > 0.3 * r) & (g < 0.75 * r)))


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_html_renders_in_headless_chromium(planar_html, ur5_plan, tmp_path):
    empty = tmp_path / "empty.html"
    viewer_js = (VIEWER_DIST / "main.min.js").read_text(encoding="utf-8")
    empty.write_text(
        '<!DOCTYPE html><html><head><meta charset="utf-8"><style>body {margin: 0;} '
        "#meshcat-pane {width: 100vw; height: 100vh; overflow: hidden;}</style></head><body>"
        f'<div id="meshcat-pane"></div><script>{viewer_js}</script>'
        '<script>var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));</script></body></html>'
    )
    ur5_html = write_replay_html(ur5_plan, tmp_path / "ur5.html")
    shots = _screenshots({"empty": empty, "planar": planar_html, "ur5": ur5_html}, tmp_path)
    reference = shots["empty"][:RENDER_ROWS]
    assert reference.std() > 5, "the empty scene did not render (no background gradient)"
    for name in ("planar", "ur5"):
        shot = shots[name][:RENDER_ROWS]
        differs = float(np.mean(np.abs(shot - reference).max(axis=2) > PIXEL_THRESHOLD))
        # Measured: 12 % (planar) and 14 % (UR5) of the pixels differ. The robot alone covers
        # over 3 % of the view (the planar base box about 3 %, the UR5's satellite more); a
        # page whose WebGL scene failed would differ by 0 % (legend rows excluded).
        assert differs > 0.05, f"{name}: only {differs:.1%} of the pixels differ from an empty scene"
    # The planar arm's first link is orange (URDF rgba 0.85 0.45 0.1): such pixels exist only
    # if the robot itself was rendered (the background is blue, the grid grey, the axes pure
    # red/green/blue). The 1 m link is about 130 x 8 px in this view (1395 px measured).
    assert _orange_pixels(shots["planar"][:RENDER_ROWS]) > 300
    assert _orange_pixels(reference) == 0


# -- live server ----------------------------------------------------------------------------


def _listening(port: int) -> list[str]:
    """Local addresses (hex, as in /proc/net/tcp*) of the sockets listening on ``port``."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            address, state = fields[1], fields[3]
            if state == "0A" and int(address.rsplit(":", 1)[1], 16) == port:  # 0A = LISTEN
                found.append(address.rsplit(":", 1)[0])
    return found


def _refused(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=2.0):
            return False
    except OSError:
        return True


def test_live_server_binds_loopback_only(planar_plan):
    plan = load_plan(planar_plan)
    start = time.monotonic()
    with ViewerServer(timeout=TIMEOUT) as server:
        assert server.web_url == f"http://127.0.0.1:{server.http_port}/static/"
        assert server.zmq_url == f"tcp://127.0.0.1:{server.zmq_port}"
        page = urllib.request.urlopen(server.web_url, timeout=TIMEOUT).read().decode()
        assert "MeshCat.Viewer" in page and "main.min.js" in page
        js = urllib.request.urlopen(server.web_url + "main.min.js", timeout=TIMEOUT).read()
        assert len(js) == (VIEWER_DIST / "main.min.js").stat().st_size

        for port in (server.http_port, server.zmq_port):
            if Path("/proc/net/tcp").exists():
                # 0100007F is 127.0.0.1; 00000000 would be 0.0.0.0 and any tcp6 entry [::].
                assert _listening(port) == ["0100007F"], (port, _listening(port))
            if sys.platform.startswith("linux"):
                assert _refused("127.0.0.2", port)  # another loopback address: refused unless bound to all

        info = build_scene(server.visualizer(), plan)
        scene = server.visualizer().static_html()  # the server's copy of the scene
        assert scene.count('fetch("data:') > len(info.geometry_nodes)
        http_port, process = server.http_port, server.process
    assert process.poll() is not None, "server still running after close()"
    assert _refused("127.0.0.1", http_port)
    assert time.monotonic() - start < TIMEOUT


def test_replay_live_stops_on_ctrl_c(planar_plan):
    """The command-line path: URL printed, page served, SIGINT stops everything, exit 0."""
    code = f"from hdc_pin.present.viewer import replay; replay({str(planar_plan)!r})"
    proc = subprocess.Popen([sys.executable, "-u", "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + TIMEOUT
        while not any("http://" in line for line in lines):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no URL printed"
            time.sleep(0.05)
        url = re.search(r"http://127\.0\.0\.1:(\d+)/static/", "".join(lines))
        assert url, lines
        port = int(url.group(1))
        assert "MeshCat" in urllib.request.urlopen(url.group(0), timeout=TIMEOUT).read().decode()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=TIMEOUT) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=5)
    assert "stopping the meshcat server" in "".join(lines)
    assert _refused("127.0.0.1", port)


def test_long_plan_plays_faster_and_draws_a_thinned_path(tmp_path):
    """A 120 s plan of 200 segments plays in 30 s by default (4x), any --speed on request; the path is thinned."""
    from conftest import PAPER_SCENARIO, simulate_plan

    from hdc_pin.present.scene import PLAYBACK_SECONDS, path_samples, playback_speed

    segments = ",".join(f"{(k % 3) + 1 if k % 2 else -((k % 3) + 1)}:0.6" for k in range(200))
    plan = load_plan(simulate_plan(PAPER_SCENARIO, segments, tmp_path / "long.json"))
    assert plan.time[-1] == pytest.approx(120.0)
    assert playback_speed(120.0) == pytest.approx(120.0 / PLAYBACK_SECONDS) and playback_speed(5.0) == 1.0
    for speed, expected in ((None, 4.0), (10.0, 10.0)):
        vis, window = recording_visualizer()
        info = build_scene(vis, plan, speed=speed)
        assert info.speed == pytest.approx(expected)
        (animation,) = [c for c in _decoded(window) if c["type"] == "set_animation"]
        clip = animation["animations"][0]["clip"]
        last = clip["tracks"][0]["keys"][-1]["time"] / clip["fps"]
        assert last == pytest.approx(120.0 / expected, abs=1e-9)  # seconds of playback
    shown = path_samples(plan.time.size, most=1000)
    assert shown[0] == 0 and shown[-1] == plan.time.size - 1 and shown.size <= 1001
    with pytest.raises(hdc_pin.OptionError, match="--speed"):
        build_scene(recording_visualizer()[0], plan, speed=0.0)
