"""``--rerun spawn|connect[=URL]``: the recording also streams to a viewer's gRPC endpoint on 127.0.0.1.

No GUI here and no viewer is ever spawned: a local gRPC server (``RecordingStream.serve_grpc``, the
message proxy a viewer hosts) stands in for the viewer.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_mission.observe.live import DEFAULT_VIEWER_URL, LiveViewError, parse_live
from swarm_mission.observe.rrd_reader import Recording, mission_report
from udp_helpers import free_tcp_port

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("spec,expected", [
    ("spawn", (True, DEFAULT_VIEWER_URL)),
    ("connect", (False, DEFAULT_VIEWER_URL)),
    ("connect=rerun+http://127.0.0.1:9999/proxy", (False, "rerun+http://127.0.0.1:9999/proxy")),
    ("connect=rerun+http://localhost:9999/proxy", (False, "rerun+http://localhost:9999/proxy")),
])
def test_parse_live(spec, expected):
    assert parse_live(spec) == expected


@pytest.mark.parametrize("spec", ["view", "spawn=rerun+http://127.0.0.1:1/proxy",
                                  "connect=rerun+http://192.168.1.5:9876/proxy", "connect=http://127.0.0.1:1"])
def test_bad_live_values_are_refused(spec):
    with pytest.raises(LiveViewError):
        parse_live(spec)


def test_fastsim_streams_to_a_local_grpc_sink_and_still_writes_the_same_file(tmp_path, fastsim_recording):
    import rerun as rr

    sink = rr.RecordingStream("swarm-mission-test-sink")
    url = sink.serve_grpc(grpc_port=free_tcp_port())  # a viewer's proxy, without the viewer
    rrd = tmp_path / "live.rrd"
    try:
        proc = subprocess.run([sys.executable, "-m", "swarm_mission.gcs.cli", "fastsim", "configs/case1.toml",
                               "--set", "mission.robots=3", "--mapping", "none", "--rrd", str(rrd),
                               "--rerun", f"connect={url}"], capture_output=True, text=True, timeout=180, cwd=ROOT)
    finally:
        sink.disconnect()
    assert proc.returncode == 0, proc.stderr
    assert f"streamed live to {url}" in proc.stderr
    live, plain = Recording(rrd), Recording(fastsim_recording.rrd)
    assert live.entities() == plain.entities() and live.blueprints == plain.blueprints == 1
    assert mission_report(live).t_found == mission_report(plain).t_found


def test_rerun_without_rrd_is_a_user_error():
    proc = subprocess.run([sys.executable, "-m", "swarm_mission.gcs.cli", "fastsim", "configs/case1.toml",
                           "--rerun", "connect"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2 and "--rrd" in proc.stderr and "Traceback" not in proc.stderr


def test_what_the_viewer_receives_is_the_mission(tmp_path, fastsim_recording):
    """Read back what a listening viewer got: ``rerun --save`` (rerun-sdk's own executable, no GUI) is
    the receiving end of the gRPC stream and writes what arrives to a file."""
    import os
    import shutil
    import signal
    import time

    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if exe is None:
        pytest.skip("rerun-sdk's rerun executable is not installed")
    port, received = free_tcp_port(), tmp_path / "received.rrd"
    viewer = subprocess.Popen([exe, "--port", str(port), "--bind", "127.0.0.1", "--save", str(received)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                              env={**os.environ, "RERUN_TELEMETRY_ENABLED": "false"})
    try:
        deadline = time.monotonic() + 60  # slack for a loaded machine: it is up within 0.1 s when idle
        while time.monotonic() < deadline:
            with socket.socket() as probe:
                if probe.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert viewer.poll() is None, viewer.stderr.read()
            time.sleep(0.05)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        proc = subprocess.run([sys.executable, "-m", "swarm_mission.gcs.cli", "fastsim", "configs/case1.toml",
                               "--set", "mission.robots=3", "--mapping", "none", "--rrd", str(tmp_path / "m.rrd"),
                               "--rerun", f"connect={url}"], capture_output=True, text=True, timeout=180, cwd=ROOT)
        assert proc.returncode == 0, proc.stderr
    finally:
        viewer.send_signal(signal.SIGINT)  # it flushes what it received and exits
        try:
            viewer.wait(timeout=30)
        except subprocess.TimeoutExpired:
            viewer.kill()
    live, plain = Recording(received), Recording(fastsim_recording.rrd)
    assert live.entities() == plain.entities() and live.blueprints == plain.blueprints == 1
    assert mission_report(live).t_found == mission_report(plain).t_found


# --- a viewer that is absent, cannot start or is slow costs the live stream, never the mission ---------

from swarm_mission.observe import live as live_view  # noqa: E402


def dead_url() -> str:
    return f"rerun+http://127.0.0.1:{free_tcp_port()}/proxy"  # nothing listens there


def test_spawn_without_a_display_says_so_and_starts_nothing():
    url, why = live_view.start_viewer(True, dead_url(), environ={}, executable="/nonexistent/rerun")
    assert url is None and "no display" in why and "\n" not in why


def test_spawn_without_the_rerun_executable_says_so(monkeypatch):
    monkeypatch.setattr(live_view, "rerun_executable", lambda: None)
    url, why = live_view.start_viewer(True, dead_url(), environ={"DISPLAY": ":0"})
    assert url is None and "no `rerun` executable" in why


@pytest.mark.parametrize("executable,words", [("/nonexistent/rerun", "cannot run"), ("/bin/false", "exited at once")])
def test_a_viewer_that_cannot_start_is_one_line(executable, words):
    url, why = live_view.start_viewer(True, dead_url(), environ={"DISPLAY": ":0"}, executable=executable)
    assert url is None and words in why and "the mission runs without a live viewer" in why


def test_connect_with_no_viewer_listening_is_one_line_not_a_wait():
    url, why = live_view.start_viewer(False, dead_url())
    assert url is None and "no viewer listening" in why


@pytest.mark.outcome
@pytest.mark.parametrize("spec", ["spawn", "connect=DEAD"])
def test_fastsim_with_no_viewer_runs_to_its_end_and_writes_its_file(tmp_path, spec):
    import os

    rrd = tmp_path / "live.rrd"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    spec = spec.replace("DEAD", dead_url())
    proc = subprocess.run([sys.executable, "-m", "swarm_mission.gcs.cli", "fastsim", "configs/case1.toml",
                           "--set", "mission.robots=3", "--mapping", "none", "--rrd", str(rrd), "--rerun", spec],
                          capture_output=True, text=True, timeout=180, cwd=ROOT, env=env)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr
    notes = [line for line in proc.stderr.splitlines() if "--rerun" in line]
    assert len(notes) == 1 and "the mission runs without a live viewer" in notes[0]
    assert "found by robot" in proc.stdout and mission_report(Recording(rrd)).found


class StuckStream:
    """A viewer's stream whose calls never return (a viewer that stopped reading)."""

    def __init__(self):
        import threading

        self.release = threading.Event()
        self.calls = 0

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.calls += 1
            self.release.wait()
        return call


def test_a_stuck_viewer_never_blocks_the_caller_and_loses_only_the_live_stream():
    import time

    stuck = StuckStream()
    live = live_view.LiveStream(stuck, capacity=10)
    started = time.monotonic()
    for i in range(1000):
        live.call("log", "a", i)
    assert live.lost is not None and "did not keep up" in live.lost
    live.close(wait_s=0.2)
    assert time.monotonic() - started < 10.0  # bounded: 0.4 s of waits, plus slack for a loaded machine
    assert stuck.calls <= 1  # at most the first call reached the viewer (and is stuck there); the rest dropped
    stuck.release.set()


def test_a_failing_viewer_stream_leaves_the_file_whole(tmp_path, case1_config):
    from swarm_mission.observe.rerun_observer import RerunObserver
    from swarm_mission.observe.rrd_reader import read_events

    class Broken:
        def __getattr__(self, name):
            def fail(*args, **kwargs):
                raise RuntimeError("gRPC connection severed")
            return fail

    observer = RerunObserver(tmp_path / "agent1.rrd", recording_id="m-live", vehicles=[1], config=case1_config,
                             log_truth=False)
    observer.stream = live_view.TeeStream(observer.stream, live_view.LiveStream(Broken()))
    observer.on_event(1, 2.0, "failsafe: a warning")
    observer.on_mission_end({"found": False, "t_end": 3.0})
    assert "gRPC connection severed" in observer.stream.live.lost
    assert [e.t for e in read_events(Recording(observer.path))][-1] == 3.0


def test_the_live_stream_replays_each_callers_times():
    """Rerun's times are per thread: GP images logged on a worker thread keep their own mission time."""
    import threading

    class Recorder:
        def __init__(self):
            self.times, self.logged = {}, []

        def reset_time(self):
            self.times = {}

        def set_time(self, timeline, **when):
            self.times[timeline] = when

        def log(self, entity, *args, **kwargs):
            self.logged.append((entity, dict(self.times)))

        def flush(self, timeout_sec):
            self.flushed = timeout_sec

    recorder = Recorder()
    live = live_view.LiveStream(recorder)
    live.call("set_time", "mission_time", duration=5.0)
    other = threading.Thread(target=lambda: (live.call("set_time", "mission_time", duration=3.0),
                                             live.call("log", "gp/1/mean")))
    other.start()
    other.join()
    live.call("log", "world/vehicles/1/position")
    live.close()
    assert recorder.logged == [("gp/1/mean", {"mission_time": {"duration": 3.0}}),
                               ("world/vehicles/1/position", {"mission_time": {"duration": 5.0}})]
    assert live.lost is None and recorder.flushed == 0.0  # started at close, never waited for


def test_an_observer_streaming_to_an_absent_viewer_closes_without_waiting_for_it(tmp_path, case1_config):
    """What hung the agents of `sim --rerun spawn`: the file's flush waited for a viewer that never came."""
    import time

    from swarm_mission.observe.rerun_observer import RerunObserver
    from swarm_mission.observe.rrd_reader import read_events

    observer = RerunObserver(tmp_path / "agent2.rrd", recording_id="m-absent", vehicles=[2], config=case1_config,
                             log_truth=False, live_url=dead_url())
    for t in range(50):
        observer.on_event(2, float(t), f"v2: event {t}")
    started = time.monotonic()
    observer.on_mission_end({"found": False, "t_end": 60.0})
    assert time.monotonic() - started < 30.0  # CLOSE_WAIT_S twice at most, plus slack; it used to never return
    assert read_events(Recording(observer.path))[-1].t == pytest.approx(60.0)
