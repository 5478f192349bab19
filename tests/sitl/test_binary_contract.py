"""``sitl-stub`` standing in for the ArduPilot SITL binary (issue 14): one vehicle, -I/--sysid/--home/
--speedup/--defaults, MAVLink on TCP 5760 + 10·I (SERIAL0), the firmware-like start-up, no payload sensor."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from sitl_stub.instance import parse_defaults, parse_home, serial0_port

ROOT = Path(__file__).resolve().parents[2]
M = mavutil.mavlink


def test_contract_parsing():
    assert serial0_port(0) == 5760 and serial0_port(3) == 5790
    assert parse_home("47.1,8.2,400,90")[1] == 90.0 and parse_home("47.1, 8.2, 400")[0].alt == 400.0
    for bad in ("47,8", "x,8,1,0", "95,8,1,0"):
        with pytest.raises(ValueError):
            parse_home(bad)
    assert parse_defaults("# c\nWPNAV_SPEED 250\nrtl_alt,300 # m\n\n") == {"WPNAV_SPEED": 250.0, "RTL_ALT": 300.0}
    with pytest.raises(ValueError, match="x.parm:2"):
        parse_defaults("A 1\nB\n", "x.parm")


def command(conn, sysid, cmd, *params, timeout=2.0):
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if ack is not None and ack.command == cmd:
            return ack
    raise AssertionError(f"no ACK for {cmd}")


@pytest.mark.timeout(60)
def test_sitl_stub_serves_one_binary_like_instance_on_tcp(tmp_path):
    instance = random.randrange(20, 50)
    port = serial0_port(instance)
    parm = tmp_path / "copter.parm"
    parm.write_text("FRAME_CLASS 1\nFRAME_TYPE 0\nWPNAV_SPEED 250\nRTL_ALT 400\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    argv = [sys.executable, "-m", "sitl_stub.cli", "-I", str(instance), "--sysid", "3", "--home=-35.36320,149.16530,584,0",
            "--speedup", "5", "--defaults", str(parm), "--base-port", str(random.randrange(20000, 59000, 100)),
            "--ground", "", "--set", "sitl.ekf_ready_s=3"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        text = "".join(proc.stdout.readline() for _ in range(3))
        assert f"SERIAL0 on TCP port {port}" in text, text
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb.get_srcSystem() == 3
        conn.mav.param_request_read_send(3, 1, b"WPNAV_SPEED", -1)
        p = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert p is not None and p.param_value == pytest.approx(250.0)  # from --defaults
        assert command(conn, 3, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
        home = conn.recv_match(type="HOME_POSITION", blocking=True, timeout=3)
        assert abs(home.latitude / 1e7 + 35.36320) < 1e-6 and abs(home.longitude / 1e7 - 149.16530) < 1e-6  # --home (ArduPilot's CMAC field)
        refused = 0
        while (ack := command(conn, 3, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result != M.MAV_RESULT_ACCEPTED:
            assert ack.result == M.MAV_RESULT_FAILED
            refused += 1
            time.sleep(0.1)
        assert refused >= 1  # the firmware-like start-up, over TCP
        end = time.monotonic() + 2.0
        while time.monotonic() < end:  # the binary has no payload sensor: no SIGNAL / SRC_DET
            m = conn.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.2)
            assert m is None
        conn.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    bad = subprocess.run([*argv[:3], "-I", "1", "--home", "95,8,1,0"], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=20)
    assert bad.returncode == 2 and "--home" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.timeout(60)
def test_without_a_frame_in_its_defaults_the_binary_like_stub_refuses_to_arm(tmp_path):
    """The binary's own FRAME_CLASS is 0: with defaults that set no frame every ARM is refused, after
    the start-up too, with the firmware's reason, as the real binary does (its launcher's copter.parm
    sets FRAME_CLASS 1); a forced ARM too."""
    instance = random.randrange(20, 50)
    port = serial0_port(instance)
    parm = tmp_path / "no-frame.parm"
    parm.write_text("WPNAV_SPEED 250\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    argv = [sys.executable, "-m", "sitl_stub.cli", "-I", str(instance), "--sysid", "2", "--speedup", "5",
            "--defaults", str(parm), "--base-port", str(random.randrange(20000, 59000, 100)), "--ground", "",
            "--set", "sitl.ekf_ready_s=0"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        proc.stdout.readline()  # bound
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        conn.mav.param_request_read_send(2, 1, b"FRAME_CLASS", -1)
        p = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert p is not None and p.param_value == 0.0
        for force in (0.0, 2989.0):
            assert command(conn, 2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, force).result == M.MAV_RESULT_FAILED
            said = [m.text for m in iter(lambda: conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5), None)]
            assert "Arm: Motors: Check frame class and type" in said, said
        conn.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0


@pytest.mark.timeout(60)
def test_agent_link_arms_over_the_binarys_tcp_port(tmp_path):
    """The agent's AutopilotLink over TCP (pymavlink ``tcp:``), as against the real binary: waits for
    "ArduPilot Ready"; an ARM during the start-up is refused with the firmware's reason (a STATUSTEXT);
    an attempt that waits for EKF_STATUS_REPORT's position estimate is accepted once it is there."""
    import asyncio

    from swarm_mission.agent.arming import arm_refusal_reason
    from swarm_mission.agent.link import ArmRefused, AutopilotLink

    instance = random.randrange(20, 50)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    frame = tmp_path / "frame.parm"  # what the launcher's copter.parm sets: the binary's own FRAME_CLASS is 0
    frame.write_text("FRAME_CLASS 1\nFRAME_TYPE 0\n")
    proc = subprocess.Popen([sys.executable, "-m", "sitl_stub.cli", "-I", str(instance), "--sysid", "2",
                             "--defaults", str(frame), "--speedup", "5", "--base-port", str(random.randrange(20000, 59000, 100)), "--ground", "",
                             "--set", "sitl.ekf_ready_s=4"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)

    async def scenario():
        link = AutopilotLink(f"tcp:127.0.0.1:{serial0_port(instance)}", 2, command_timeout_s=1.0)
        reasons = []
        link.link.on("STATUSTEXT", lambda m: reasons.append(arm_refusal_reason(m.text)))
        link.start()
        rx = asyncio.create_task(link.link.receive_forever())
        try:
            await link.wait_heartbeat(10.0)
            await link.request_streams({M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0})
            assert await link.wait_ready(10.0)
            with pytest.raises(ArmRefused) as refused:  # no EKF report yet: no wait, refused at once
                await link.arm_when_ready(30.0)
            await link.request_streams({M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 5.0})
            while link.ekf_flags is None:  # the first report (the link does not wait for one that never comes)
                await asyncio.sleep(0.02)
            result = await link.arm_when_ready(30.0)  # waits for the position estimate, then ARMs once
            return refused.value, [r for r in reasons if r], result, link.autopilot_s()
        finally:
            rx.cancel()
            link.close()

    try:
        proc.stdout.readline()  # bound
        refused, reasons, result, armed_s = asyncio.run(asyncio.wait_for(scenario(), 40))
        assert refused.result == M.MAV_RESULT_FAILED and refused.attempt_s <= refused.refused_s < 4.0
        assert reasons, "the refusal's STATUSTEXT"
        assert result == M.MAV_RESULT_ACCEPTED and armed_s >= 4.0  # sitl.ekf_ready_s on its own clock
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
