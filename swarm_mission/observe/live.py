"""Live viewing: ``--rerun spawn|connect[=URL]`` streams a recording to a Rerun viewer while the
mission runs, beside its ``.rrd`` file (the same entities, the same recording id).

``spawn`` starts a viewer (the ``rerun`` executable of rerun-sdk) listening on 127.0.0.1:9876 and
connects to it; ``connect`` connects to a viewer already running there, ``connect=URL`` to another
one on this machine (``rerun+http://127.0.0.1:PORT/proxy``). Networking stays on 127.0.0.1.

A viewer costs the live stream, never the mission or its file:

- no display, no ``rerun`` executable, a viewer that does not start, or (``connect``) no viewer
  listening: ``start_viewer`` says so in one line and the mission runs without a live stream;
- the live stream is a ``RecordingStream`` of its own, fed by a worker thread from a bounded
  queue (``LiveStream``): the mission's thread only enqueues. A viewer too slow to keep up (the
  queue full) or gone loses the stream from then on, with one warning; closing waits for the
  viewer a bounded time (``CLOSE_WAIT_S``), then leaves it behind.
- ``TeeStream`` writes the file stream as before and mirrors every call to the live one.
"""

from __future__ import annotations

import logging
import os
import queue
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

DEFAULT_VIEWER_PORT = 9876
DEFAULT_VIEWER_URL = f"rerun+http://127.0.0.1:{DEFAULT_VIEWER_PORT}/proxy"
LOCAL_HOSTS = ("127.0.0.1", "localhost")
SPAWN_WAIT_S = 10.0  # wall seconds a spawned viewer gets to listen (it takes ~0.1 s on an idle machine)
PROBE_TIMEOUT_S = 0.5  # a TCP connect to a local port answers at once, or not at all
CLOSE_WAIT_S = 2.0  # wall seconds closing waits for the live stream to drain
QUEUE_CALLS = 20_000  # calls the live stream may lag behind (a Case 2 mission logs ~10,000)

log = logging.getLogger(__name__)


class LiveViewError(ValueError):
    """A bad --rerun value; one line for the user."""


def parse_live(spec: str) -> tuple[bool, str]:
    """``spawn`` / ``connect`` / ``connect=URL`` -> (spawn a viewer first?, the gRPC URL to stream to)."""
    mode, _, url = spec.partition("=")
    if mode not in ("spawn", "connect") or (mode == "spawn" and url):
        raise LiveViewError(f"--rerun {spec!r}: expected spawn, connect or connect=rerun+http://127.0.0.1:PORT/proxy")
    url = url or DEFAULT_VIEWER_URL
    parsed = urlparse(url)
    if parsed.scheme not in ("rerun+http", "rerun+https", "rerun") or parsed.hostname not in LOCAL_HOSTS:
        raise LiveViewError(f"--rerun {spec!r}: the viewer must be on this machine "
                            "(rerun+http://127.0.0.1:PORT/proxy)")
    return mode == "spawn", url


def _port(url: str) -> int:
    return urlparse(url).port or DEFAULT_VIEWER_PORT


def viewer_listening(url: str, timeout_s: float = PROBE_TIMEOUT_S) -> bool:
    """Something accepts connections on ``url``'s port on 127.0.0.1."""
    with socket.socket() as probe:
        probe.settimeout(timeout_s)
        return probe.connect_ex(("127.0.0.1", _port(url))) == 0


def rerun_executable() -> str | None:
    """rerun-sdk's ``rerun`` (next to this Python first: a venv not on PATH), else PATH's."""
    return shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")


def has_display(environ=os.environ, platform: str = sys.platform) -> bool:
    """A window can open: always on macOS and Windows; elsewhere an X11 or Wayland display is set."""
    return platform in ("darwin", "win32") or bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


NO_LIVE = "the mission runs without a live viewer; its .rrd is written as usual (open it later with `rerun FILE`)"


def start_viewer(spawn: bool, url: str, *, executable: str | None = None, environ=os.environ,
                 wait_s: float = SPAWN_WAIT_S) -> tuple[str | None, str | None]:
    """(the URL to stream to, or None; one line saying why there is no live stream, or None).

    ``spawn``: a viewer already listening there is used; else one is started (``executable``,
    default ``rerun_executable()``) if there is a display, and given ``wait_s`` to listen.
    ``connect``: the viewer must be listening already."""
    if not spawn:
        if viewer_listening(url):
            return url, None
        return None, f"--rerun connect: no viewer listening at {url}: {NO_LIVE}"
    if viewer_listening(url):
        return url, None
    if not has_display(environ):
        return None, f"--rerun spawn: no display (DISPLAY and WAYLAND_DISPLAY unset), no viewer started: {NO_LIVE}"
    executable = executable or rerun_executable()
    if executable is None:
        return None, f"--rerun spawn: no `rerun` executable (rerun-sdk's viewer) found: {NO_LIVE}"
    try:
        viewer = subprocess.Popen([executable, "--port", str(_port(url)), "--bind", "127.0.0.1"],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  env={**environ, "RERUN_APP_ONLY": "true"}, start_new_session=True)
    except OSError as exc:
        return None, f"--rerun spawn: cannot run {executable} ({exc.strerror or exc}): {NO_LIVE}"
    deadline = time.monotonic() + wait_s  # an outside process starting: wall time is what it takes
    while time.monotonic() < deadline:
        if viewer_listening(url):
            return url, None
        if viewer.poll() is not None:
            return None, f"--rerun spawn: the viewer exited at once (status {viewer.returncode}): {NO_LIVE}"
        time.sleep(0.05)
    return None, f"--rerun spawn: the viewer did not listen on port {_port(url)} within {wait_s:g} s: {NO_LIVE}"


class LiveStream:
    """A ``RecordingStream`` to a viewer, fed from a worker thread: callers only enqueue.

    Calls are replayed in order on the worker. Rerun's times are per thread, so each call carries
    its caller's thread and the worker restores that thread's timeline state before a ``log``.
    A full queue (a viewer too slow or gone) ends the stream: later calls are dropped and
    ``lost`` says so; the file beside it is not touched."""

    def __init__(self, stream, *, capacity: int = QUEUE_CALLS):
        self.stream = stream
        self.lost: str | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=capacity)
        self._times: dict[int, dict[str, dict]] = {}  # caller thread -> timeline -> set_time kwargs
        self._current: int | None = None  # whose times the worker's stream has now
        self._worker = threading.Thread(target=self._run, name="rerun-live", daemon=True)
        self._worker.start()

    def call(self, method: str, *args, **kwargs) -> None:
        if self.lost is not None:
            return
        try:
            self._queue.put_nowait((threading.get_ident(), method, args, kwargs))
        except queue.Full:
            self._give_up("the viewer did not keep up (live queue full)")

    def _give_up(self, why: str) -> None:
        if self.lost is None:
            self.lost = why
            log.warning("live viewer: %s; the live stream stops here, the .rrd goes on", why)

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if self.lost is not None:
                if item is None:
                    return
                continue  # drained, not sent: the stream has stopped
            try:
                if item is None:  # closing: start the viewer's flush, never wait for it
                    self.stream.flush(timeout_sec=0.0)
                    return
                self._replay(*item)
            except Exception as exc:  # noqa: BLE001 - the viewer's trouble is never the mission's
                self._give_up(f"{type(exc).__name__}: {exc}")

    def _replay(self, caller: int, method: str, args: tuple, kwargs: dict) -> None:
        times = self._times.setdefault(caller, {})
        if method == "set_time":
            times[args[0]] = kwargs
        elif method == "disable_timeline":
            times.pop(args[0], None)
        elif method == "reset_time":
            times.clear()
        if method in ("set_time", "disable_timeline", "reset_time"):
            if self._current != caller:
                return  # applied when this caller next logs
        elif self._current != caller:
            self.stream.reset_time()
            for timeline, when in times.items():
                self.stream.set_time(timeline, **when)
            self._current = caller
        getattr(self.stream, method)(*args, **kwargs)

    def close(self, wait_s: float = CLOSE_WAIT_S) -> None:
        """Let the viewer take what is queued within ``wait_s`` (its flush is started, not waited
        for: the SDK finishes it at exit), then leave it behind."""
        if self.lost is not None:
            try:
                self._queue.put_nowait(None)  # the worker ends once it is unstuck, if ever (a daemon)
            except queue.Full:
                pass
            return
        try:
            self._queue.put(None, timeout=wait_s)
        except queue.Full:
            self._give_up("closing: the viewer did not drain the live queue")
            return
        self._worker.join(wait_s)
        if self._worker.is_alive():
            self._give_up(f"closing: the viewer took more than {wait_s:g} s")


class TeeStream:
    """The file's ``RecordingStream`` (every call, as before, its result returned) mirrored to a
    ``LiveStream``; ``disconnect`` closes both, the file first."""

    def __init__(self, file_stream, live: LiveStream):
        self.file_stream = file_stream
        self.live = live

    def __getattr__(self, name):
        target = getattr(self.file_stream, name)
        if not callable(target):
            return target

        def both(*args, **kwargs):
            result = target(*args, **kwargs)
            if name == "disconnect":
                self.live.close()
            elif name != "flush":  # the file's flush waits for the file; the viewer's is at close
                self.live.call(name, *args, **kwargs)
            return result

        return both


def open_live(application_id: str, recording_id: str, url: str, **kwargs) -> LiveStream:
    """A ``LiveStream`` to the viewer at ``url`` under ``recording_id``."""
    import rerun as rr

    stream = rr.RecordingStream(application_id, recording_id=recording_id, **kwargs)
    stream.connect_grpc(url)
    return LiveStream(stream)


class Nowhere:
    """A file stream that writes nothing (``TeeStream`` to the viewer alone)."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None
