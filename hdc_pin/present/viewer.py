"""The live meshcat viewer: a server bound to 127.0.0.1 that serves a plan's replay until Ctrl-C.

meshcat's own ``zmqserver`` listens on every interface; :class:`ViewerServer`
starts it in a child process whose web server listens on the loopback
address only, and which exits when this process goes away.
"""

from __future__ import annotations

import contextlib
import io
import os
import queue
import subprocess
import sys
import threading
import warnings
import webbrowser
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import zmq

with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop, deprecated in pyzmq 17
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat

from ..exceptions import ViewerError
from ..planfile.format import Plan
from ..verify import strict_plan
from .scene import LOOPBACK, MAX_FRAMES, build_scene, check_speed, load_visual_model, write_replay_html

# -- live viewer ----------------------------------------------------------------------

# The server process: meshcat's bridge, with its web server bound to the
# loopback address (meshcat 0.3.2 calls ``app.listen(port)``, which listens on
# every interface) and ZeroMQ on tcp://127.0.0.1. It exits when its stdin
# closes, so it never outlives this process.
_SERVER_SCRIPT = r"""
import os, sys, threading
from meshcat.servers import zmqserver

HOST = sys.argv[1]

class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address=HOST, **kw)
        return app

def watch_parent():
    sys.stdin.read()
    os._exit(0)

threading.Thread(target=watch_parent, daemon=True).start()
zmq_url = "tcp://%s:%s" % (HOST, sys.argv[2]) if sys.argv[2] else None
bridge = LoopbackBridge(zmq_url=zmq_url, host=HOST, port=int(sys.argv[3]) if sys.argv[3] else None)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


class ViewerServer:
    """A meshcat server subprocess listening on 127.0.0.1 only.

    Use as a context manager; :meth:`close` stops the process.

    Args:
        http_port: Port of the viewer page (default: first free from 7000).
        zmq_port: Port of the ZeroMQ command socket (default: first free from 6000).
        timeout: Seconds to wait for the server to start, and for each command's answer.

    Attributes:
        web_url: ``http://127.0.0.1:<port>/static/``.
        zmq_url: ``tcp://127.0.0.1:<port>``.
        http_port, zmq_port: The ports in use.
        process: The server process.

    Raises:
        ViewerError: The server did not start in time.
    """

    def __init__(self, *, http_port: int | None = None, zmq_port: int | None = None, timeout: float = 30.0) -> None:
        self.timeout = timeout
        self._stderr = io.BytesIO()
        self._visualizers: list[meshcat.Visualizer] = []
        args = [sys.executable, "-u", "-c", _SERVER_SCRIPT, LOOPBACK, str(zmq_port or ""), str(http_port or "")]
        self.process = subprocess.Popen(
            args,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,  # Ctrl-C in the terminal reaches us, and we stop it
        )
        lines: queue.Queue[str | None] = queue.Queue()

        def read_stdout() -> None:
            for raw in self.process.stdout:
                lines.put(raw.decode("utf-8", "replace").strip())
            lines.put(None)

        def drain_stderr() -> None:  # keep the pipe from filling up; keep the start for errors
            for raw in self.process.stderr:
                if self._stderr.tell() < 20000:
                    self._stderr.write(raw)

        threading.Thread(target=read_stdout, daemon=True).start()
        threading.Thread(target=drain_stderr, daemon=True).start()
        found: dict[str, str] = {}
        try:
            while len(found) < 2:
                try:
                    line = lines.get(timeout=timeout)
                except queue.Empty:
                    raise ViewerError(f"the meshcat server did not start within {timeout:g} s") from None
                if line is None:
                    detail = self._stderr.getvalue().decode("utf-8", "replace").strip().splitlines()
                    raise ViewerError(f"the meshcat server exited at start ({detail[-1] if detail else 'no message'})")
                key, _, value = line.partition("=")
                if key in ("zmq_url", "web_url"):
                    found[key] = value
        except BaseException:
            self.close()
            raise
        self.zmq_url = found["zmq_url"]
        self.web_url = found["web_url"]
        self.zmq_port = int(self.zmq_url.rsplit(":", 1)[1])
        self.http_port = int(self.web_url.split("://", 1)[1].split("/", 1)[0].rsplit(":", 1)[1])

    def visualizer(self) -> meshcat.Visualizer:
        """A meshcat visualizer connected to this server (commands time out after ``timeout``)."""
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; we do it ourselves
            vis = meshcat.Visualizer(zmq_url=self.zmq_url)
        socket = vis.window.zmq_socket
        socket.setsockopt(zmq.RCVTIMEO, int(1000 * self.timeout))
        socket.setsockopt(zmq.SNDTIMEO, int(1000 * self.timeout))
        socket.setsockopt(zmq.LINGER, 0)
        self._visualizers.append(vis)
        return vis

    @property
    def running(self) -> bool:
        """True while the server process is alive."""
        return self.process.poll() is None

    def close(self) -> None:
        """Stop the server process (closing its stdin, then terminate, then kill) and the client sockets."""
        for vis in self._visualizers:
            with contextlib.suppress(Exception):
                vis.window.zmq_socket.close(linger=0)
        self._visualizers.clear()
        proc = self.process
        if proc.poll() is None:
            with contextlib.suppress(OSError):
                proc.stdin.close()
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.terminate()
                try:
                    proc.wait(timeout=3.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=3.0)
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.close()

    def __enter__(self) -> ViewerServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def replay_live(
    plan: Plan | str | os.PathLike[str],
    *,
    open_browser: bool = False,
    http_port: int | None = None,
    out: TextIO | None = None,
    stop: threading.Event | None = None,
    on_ready: Callable[[ViewerServer], None] | None = None,
    speed: float | None = None,
    **options,
) -> None:
    """Serve the plan's replay on 127.0.0.1, print the URL and block until Ctrl-C (or ``stop``).

    Args:
        plan: A loaded plan or a plan file.
        open_browser: Also open the URL in the default browser.
        http_port: Port of the viewer page (default: first free from 7000).
        out: Where the URL is printed (default ``sys.stdout``).
        stop: Returns when this event is set (for scripts and tests).
        on_ready: Called with the server once the scene is loaded.
        speed: Plan seconds per second of playback (None: :func:`playback_speed`).
        **options: ``max_frames``, ``thin`` (see :func:`~hdc_pin.present.scene.build_scene`).

    Raises:
        PlanFileError, ModelError: As :func:`write_replay_html`.
        ViewerError: The server did not start or stopped answering.
    """
    plan, arm = strict_plan(plan)  # records that disagree with the samples (primitive 999): refused
    visual_model = load_visual_model(arm)  # fail on meshes before starting anything
    stop = stop or threading.Event()
    out = out or sys.stdout
    with ViewerServer(http_port=http_port) as server:
        try:
            build_scene(server.visualizer(), plan, arm=arm, visual_model=visual_model, speed=speed, **options)
        except zmq.ZMQError as e:
            raise ViewerError(f"the server did not take the scene ({e})") from e
        print(f"meshcat replay of {plan.path} at {server.web_url} (Ctrl-C to stop)", file=out, flush=True)
        if open_browser:
            webbrowser.open(server.web_url, new=2)
        if on_ready is not None:
            on_ready(server)
        try:
            while not stop.wait(0.2):
                if not server.running:
                    raise ViewerError("the meshcat server stopped unexpectedly")
        except KeyboardInterrupt:
            print("stopping the meshcat server", file=out, flush=True)


def replay(
    plan: str | os.PathLike[str] | Plan,
    html_out: str | os.PathLike[str] | None = None,
    *,
    open_browser: bool = False,
    speed: float | None = None,
    max_frames: int = MAX_FRAMES,
    thin: bool = True,
) -> Path | None:
    """``hdc-pin replay PLAN [--html OUT.html] [--speed S] [--max-frames N] [--no-thinning]``: write the
    HTML file, or serve live until Ctrl-C.

    Returns:
        The HTML file written, or None after a live session.
    """
    if speed is not None:
        check_speed(speed)
    if html_out is not None:
        return write_replay_html(plan, html_out, speed=speed, max_frames=max_frames, thin=thin)
    replay_live(plan, open_browser=open_browser, speed=speed, max_frames=max_frames, thin=thin)
    return None
