"""Helpers for ground-station tests: stubs on free high ports, a pymavlink pilot (fixtures in conftest)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from swarm_mission.config import load_config
from udp_helpers import start_stub

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "configs" / "case1.toml"
M = mavutil.mavlink


def wait_for(pred, timeout, step=0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return False


@pytest.fixture
def make_stub():
    """make_stub(vehicles, speedup, overrides, ground_port) -> a started in-process Stub, stopped after."""
    stubs = []

    def factory(vehicles=3, speedup=1.0, overrides=(), ground_port=None, config=CASE1):
        # these tests' scripted pilots arm at once: no firmware-like EKF start-up (sitl.ekf_ready_s)
        cfg = load_config(config, ["sitl.ekf_ready_s=0", *overrides])
        stub = start_stub(cfg, vehicles, speedup, ground_port, tries=20)
        stubs.append(stub)
        return stub

    yield factory
    for stub in stubs:
        stub.stop()


class Pilot:
    """A pymavlink client on one vehicle's autopilot link: enough to get it flying in GUIDED."""

    def __init__(self, url: str):
        self.conn = mavutil.mavlink_connection(url, source_system=254, source_component=191, dialect="ardupilotmega")

    def command(self, cmd, *params, timeout=1.0):
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(3):
            self.conn.mav.command_long_send(0, 1, cmd, 0, *p)
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                m = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=end - time.monotonic())
                if m is not None and m.command == cmd:
                    return m.result
        raise TimeoutError(f"no ACK for {cmd}")

    def take_off(self, altitude: float) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3) is not None
        assert self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == M.MAV_RESULT_ACCEPTED
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude) == M.MAV_RESULT_ACCEPTED

    def close(self):
        self.conn.close()


@pytest.fixture
def pilot():
    pilots = []

    def factory(url):
        p = Pilot(url)
        pilots.append(p)
        return p

    yield factory
    for p in pilots:
        p.close()
