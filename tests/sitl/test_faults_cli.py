"""Faults from config and at run time (Python API and control interface); the sitl-stub command."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from sitl_stub.control import request

M = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.integration]


def count(c, type, seconds):
    n, end = 0, time.monotonic() + seconds
    while time.monotonic() < end:
        if c.recv(type, timeout=max(0.01, end - time.monotonic())) is not None:
            n += 1
    return n


@pytest.mark.timeout(40)
def test_faults_from_config_and_at_run_time(make_stub, client):
    stub = make_stub(vehicles=3, speedup=10.0, overrides=[
        'faults=[{kind="kill", vehicle=3, at=15.0}, {kind="deny_arm", vehicle=2, at=0.0, duration=1000.0}]'])
    c1, c2, c3 = (client(stub.endpoint(s).autopilot_url) for s in (1, 2, 3))
    for c in (c1, c2, c3):
        c.hello()
    # deny_arm: refused with a PreArm STATUSTEXT; forced arming bypasses it like ArduPilot's checks
    c2.command(2, M.MAV_CMD_DO_SET_MODE, 1, 4)
    assert c2.command(2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_FAILED
    assert "PreArm" in c2.recv("STATUSTEXT").text
    assert c2.command(2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989).result == M.MAV_RESULT_ACCEPTED
    # kill at t = 2 s sim: all traffic of vehicle 3 stops for good
    assert not stub.vehicle_state(3)["dead"]
    stub.wait_sim(max(0.0, 15.2 - stub.sim_time()), timeout=5)  # killed at 15 s sim
    while c3.conn.recv_match(blocking=False) is not None:
        pass
    assert c3.recv("HEARTBEAT", timeout=0.5) is None
    assert c3.command(3, M.MAV_CMD_DO_SET_MODE, 1, 4, timeout=0.3) is None
    assert stub.vehicle_state(3)["dead"]

    # freeze vehicle 1 for 3 s sim (0.3 s wall) through the control interface
    reply = request(stub.control_port, {"op": "fault", "kind": "freeze", "vehicle": 1, "duration": 3.0})
    assert reply["ok"]
    t0 = stub.sim_time()
    assert c1.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, timeout=0.15) is None  # nothing in, nothing out
    stub.wait_sim(max(0.0, t0 + 3.2 - stub.sim_time()), timeout=5)
    assert c1.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED  # back afterwards

    # drop 50% of vehicle 1's packets (Python API), then clear it
    assert c1.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYSTEM_TIME, 20_000).result == 0
    base = count(c1, "SYSTEM_TIME", 0.5)
    fid = stub.inject_fault("drop", 1, fraction=0.5, links=["autopilot"])
    dropped = count(c1, "SYSTEM_TIME", 0.5)
    assert 0.3 * base < dropped < 0.7 * base
    assert stub.clear_faults(fault_id=fid) == 1
    pos = request(stub.control_port, {"op": "true_position", "vehicle": 1})
    assert pos["ok"] and pos["z"] == 0.0
    assert request(stub.control_port, {"op": "state", "vehicle": 3})["dead"] is True
    assert request(stub.control_port, {"op": "fault", "kind": "drop", "vehicle": 1})["ok"] is False  # no fraction


@pytest.mark.timeout(30)
def test_cli_runs_prints_layout_and_stops_on_sigterm(udp_port):
    import random

    base = random.randrange(20000, 60000, 10)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "sitl_stub.cli", "--vehicles", "2", "--base-port", str(base),
                             "--speedup", "5", "--ground", f"127.0.0.1:{udp_port}", "--set", "radio.loss=0.1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        lines = [proc.stdout.readline() for _ in range(5)]
        text = "".join(lines)
        assert f"udpout:127.0.0.1:{base}" in text and f"udpout:127.0.0.1:{base + 11}" in text
        assert f"127.0.0.1:{udp_port}" in text and str(base - 1) in text
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{base + 10}", source_system=255)
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb is not None and hb.get_srcSystem() == 2
        conn.close()
        assert request(base - 1, {"op": "info"})["vehicles"] == 2
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    bad = subprocess.run([sys.executable, "-m", "sitl_stub.cli", "--set", "radio.loss=7"], capture_output=True,
                         text=True, env=env, cwd=ROOT, timeout=20)
    assert bad.returncode == 2 and "radio.loss" in bad.stderr
