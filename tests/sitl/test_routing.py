"""ArduPilot-style routing: a companion computer's broadcast messages reach the ground station."""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

pytestmark = [pytest.mark.integration]
M = mavutil.mavlink


@pytest.mark.timeout(30)
def test_companion_broadcasts_are_forwarded_to_the_ground_and_commands_are_not(make_stub, udp_port):
    stub = make_stub(vehicles=2, speedup=2.0, ground_port=udp_port)
    ground = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}", dialect="ardupilotmega")
    companion = mavutil.mavlink_connection(stub.endpoint(1).autopilot_url, source_system=1, source_component=191,
                                           dialect="ardupilotmega")
    # a stranger on vehicle 1's link claiming another system: not ours to route
    stranger = mavutil.mavlink_connection(stub.endpoint(1).autopilot_url, source_system=77, source_component=191,
                                          dialect="ardupilotmega")
    seen = {}
    end = time.monotonic() + 8
    while time.monotonic() < end and not {"MSTATE", "STATUSTEXT"} <= set(seen):
        companion.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        companion.mav.named_value_int_send(0, b"MSTATE", 5)
        companion.mav.statustext_send(M.MAV_SEVERITY_INFO, b"agent 1: transit")
        stranger.mav.named_value_int_send(0, b"FAKE", 9)
        msg = ground.recv_match(type=["NAMED_VALUE_INT", "STATUSTEXT"], blocking=True, timeout=0.3)
        while msg is not None:
            if msg.get_type() == "NAMED_VALUE_INT":
                seen.setdefault(msg.name, (msg.get_srcSystem(), msg.get_srcComponent(), msg.value))
            elif msg.get_srcComponent() == 191:
                seen["STATUSTEXT"] = (msg.get_srcSystem(), msg.get_srcComponent(), msg.text)
            msg = ground.recv_match(type=["NAMED_VALUE_INT", "STATUSTEXT"], blocking=False)
    assert seen.get("MSTATE") == (1, 191, 5)
    assert seen.get("STATUSTEXT", (None,))[0] == 1
    assert "FAKE" not in seen  # another system's frame on this link is not forwarded as ours
    assert stub.stats()["ground_routed"] > 0
    for c in (ground, companion, stranger):
        c.close()
