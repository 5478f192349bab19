"""``swarm-mission agent`` as a process: an unreachable vehicle is one line and exit 2; SIGKILL and a
restart on the same journal resume the mission; SIGTERM ends it with an RTL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from swarm_mission.agent.journal import journal_path, replay

from agent_shell_helpers import CASE1, ROOT, case1
from udp_helpers import free_port_range

pytestmark = [pytest.mark.integration]


def agent_argv(sysid, ap_port, swarm_port, *extra, robots=1):
    return [sys.executable, "-m", "swarm_mission.gcs.cli", "agent", "--config", str(CASE1), "--sysid", str(sysid),
            "--autopilot", f"udpout:127.0.0.1:{ap_port}", "--swarm", f"udpout:127.0.0.1:{swarm_port}",
            "--set", f"mission.robots={robots}", *extra]


def start(argv):
    return subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})


def wait_until(pred, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def plans_in(path) -> int:
    return replay(path).decisions


@pytest.mark.timeout(60)
def test_unreachable_vehicle_is_one_line_and_exit_2():
    base = free_port_range(4)
    proc = subprocess.run(agent_argv(1, base, base + 1, "--set", "agent.connect_timeout_s=1.0"), cwd=ROOT,
                          capture_output=True, text=True, timeout=50)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "unreachable" in lines[0] and "no HEARTBEAT" in lines[0], proc.stderr


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_sigkill_then_restart_on_the_journal_resumes(make_stub, tmp_path):
    stub = make_stub(case1(1), speedup=20.0)
    ep = stub.endpoint(1)
    argv = agent_argv(1, ep.autopilot_port, ep.swarm_port, "--journal", str(tmp_path))
    path = journal_path(tmp_path, 1)
    first = start(argv)
    try:
        wait_until(lambda: plans_in(path) >= 3 or first.poll() is not None, 60, "three decisions")
        assert first.poll() is None, first.communicate()
        first.send_signal(signal.SIGKILL)
        first.wait(10)
    finally:
        if first.poll() is None:
            first.kill()
    before = replay(path)
    assert before.end is None and len(before.observations) > 5
    state = stub.vehicle_state(1)
    assert state["armed"] and not state["landed"]

    second = start(argv)
    try:
        out, err = second.communicate(timeout=100)
    finally:
        if second.poll() is None:
            second.kill()
    assert second.returncode == 0, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["resumed"] and summary["final_phase"] == "done" and summary["success"]
    assert summary["events"][0].startswith("resumed from journal")
    assert "GUIDED, armed, airborne" in summary["events"][1]  # found flying: no second takeoff
    assert summary["observations_total"] >= len(before.observations)
    assert summary["decisions"] > before.decisions
    after = replay(path)
    known = {(o.vehicle, o.seq): o for o in after.observations}
    for o in before.observations:
        assert known[(o.vehicle, o.seq)] == o
    v = stub.vehicle_state(1)
    assert v["landed"] and not v["armed"]


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_sigterm_returns_to_launch(make_stub, tmp_path):
    stub = make_stub(case1(1), speedup=20.0)
    ep = stub.endpoint(1)
    proc = start(agent_argv(1, ep.autopilot_port, ep.swarm_port, "--journal", str(tmp_path)))
    path = journal_path(tmp_path, 1)
    try:
        wait_until(lambda: plans_in(path) >= 1 or proc.poll() is not None, 60, "the first decision")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err  # the mission did not complete
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "stopped by signal" in summary["reason"] and summary["final_phase"] == "returning"
    assert stub.vehicle_state(1)["mode"] == 6  # RTL: the autopilot brings it home on its own
    assert replay(path).end["reason"] == summary["reason"]
    # its own RTL is not logged as an operator's (issue 13)
    text = json.dumps(summary)
    assert "mode changed to RTL externally" not in text and "operator RTL" not in text


@pytest.mark.timeout(90)
def test_sigterm_while_returning_after_the_find_is_a_success(make_stub, tmp_path):
    """Issue 13: sim's wall limit stopped agents flying home after the source was found, and every
    vehicle reported success=false, rc 1."""
    stub = make_stub(case1(1, "world.detection_radius=3.5"), speedup=20.0)
    ep = stub.endpoint(1)
    proc = start(agent_argv(1, ep.autopilot_port, ep.swarm_port, "--journal", str(tmp_path),
                            "--set", "world.detection_radius=3.5"))
    path = journal_path(tmp_path, 1)
    try:
        wait_until(lambda: replay(path).ending is not None or proc.poll() is not None, 80, "the find")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert proc.returncode == 0, (err, summary["reason"])
    assert summary["success"] is True and summary["found"] is True
    assert "stopped by signal while returning" in summary["reason"], summary["reason"]
