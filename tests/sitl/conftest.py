"""Fixtures for sitl_stub tests: free ports in a high range, a stub factory, a pymavlink client."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from swarm_mission.config import load_config
from udp_helpers import free_udp_port, start_stub

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "configs" / "case1.toml"


@pytest.fixture
def udp_port():
    """A currently free UDP port on 127.0.0.1 (for a client that listens, e.g. MAVSDK udpin)."""
    return free_udp_port()


@pytest.fixture
def make_stub():
    """make_stub(vehicles=2, speedup=1, overrides=[...], ground_port=None) -> a started Stub (stopped after)."""
    stubs = []

    def factory(vehicles=2, speedup=1.0, overrides=(), ground_port=None, config=CASE1, **kw):
        # the firmware-like EKF start-up (sitl.ekf_ready_s, ~40 s) is skipped unless a test asks for it:
        # these tests arm at once (tests/sitl/test_startup.py tests the start-up itself)
        cfg = load_config(config, ["sitl.ekf_ready_s=0", *overrides])
        stub = start_stub(cfg, vehicles, speedup, ground_port, tries=20, **kw)
        stubs.append(stub)
        return stub

    yield factory
    for stub in stubs:
        stub.stop()


class Client:
    """A pymavlink client of one endpoint (udpout: the stub answers whoever talked last)."""

    def __init__(self, url: str, sysid: int = 255, compid: int = 190):
        self.conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                               dialect="ardupilotmega")
        self.mav = self.conn.mav

    def hello(self, timeout=3.0):
        """Say something so the stub learns our address, then wait for its heartbeat."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None:
                return hb
        raise TimeoutError("no HEARTBEAT")

    def recv(self, type, timeout=2.0, cond=None):
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            m = self.conn.recv_match(type=type, blocking=True, timeout=left)
            if m is not None and (cond is None or cond(m)):
                return m

    def fresh(self, type, stub, timeout=2.0):
        """The first message of ``type`` stamped after the stub's current sim time (skips buffered ones)."""
        t = stub.sim_time() - 0.05
        return self.recv(type, timeout, cond=lambda m: m.time_boot_ms / 1000.0 >= t)

    def command(self, target, cmd, *params, timeout=0.5):
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(target, 1, cmd, 0, *p)
        return self.recv("COMMAND_ACK", timeout, cond=lambda m: m.command == cmd)

    def command_int(self, target, cmd, frame, p1=0, p2=0, p3=0, p4=0, x=0, y=0, z=0.0, timeout=0.5):
        self.mav.command_int_send(target, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)
        return self.recv("COMMAND_ACK", timeout, cond=lambda m: m.command == cmd)

    def close(self):
        self.conn.close()


@pytest.fixture
def client():
    clients = []

    def factory(url, **kw):
        c = Client(url, **kw)
        clients.append(c)
        return c

    yield factory
    for c in clients:
        c.close()
