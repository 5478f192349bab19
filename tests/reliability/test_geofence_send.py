"""Geofence property of the agent's send path: whatever the planner returns (NaN, infinities, huge
numbers included), every SET_POSITION_TARGET_GLOBAL_INT the agent puts on the wire lies inside the
arena box (shrunk by ``agent.geofence_margin_m``) and between the altitude limits.

The real path is driven: ``AgentCore.send_waypoint`` (what the state machine's SendWaypoint
runs) → geofence clamp → ``VehicleTracker.global_target`` → ``AutopilotLink.send_position_target``
→ a signed datagram on 127.0.0.1, read back by a fake autopilot socket, its signature verified,
decoded with pymavlink and converted back to the arena frame with ``swarm_mission.geo``.
"""

from __future__ import annotations

import asyncio
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.mission.fence import fence_box
from swarm_mission.agent.tracking import IN_AIR
from swarm_mission.geo import GeoPoint, to_e7
from swarm_mission.protocol.signing import SignatureVerifier, Verdict, signing_timestamp

from security_helpers import offline_agent, signed_case1
from udp_helpers import free_udp_socket

# Anything at all, or near the arena (so that some targets need no clamping and edges are hit).
ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.floats(-1.0, 4.0),
                      st.sampled_from([0.0, 2.4, 0.5, 3.0, -0.0, 1e308, -1e308, 5e-324]))
POSITION_ONLY = (mav.POSITION_TARGET_TYPEMASK_VX_IGNORE | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
E7_HALF_STEP_M = 0.5 * 1e-7 * math.pi / 180 * 6_378_137.0  # lat/lon are rounded to 1e-7 degrees


def _recv_target(sock, verifier, parser):
    data = sock.recv(65535)
    assert verifier.check(data, signing_timestamp(__import__("time").time())) is Verdict.ACCEPTED
    msgs = parser.parse_buffer(data)
    assert msgs and len(msgs) == 1
    return msgs[0]


def _check_on_the_wire(agent, msg, box, alt_limits):
    (x0, x1), (y0, y1) = box
    lo, hi = alt_limits
    assert msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    assert msg.target_system == agent.sysid and msg.target_component == 1
    assert msg.coordinate_frame == mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert msg.type_mask == POSITION_ONLY
    assert all(math.isfinite(v) for v in (msg.alt, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw,
                                          msg.yaw_rate))
    home = agent.tracker.home_amsl_m if agent.tracker.home_amsl_m is not None else agent.frame.origin.alt
    x, y, z = agent.frame.geo_to_arena(GeoPoint(msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt + home))
    tol = E7_HALF_STEP_M + 1e-4
    assert x0 - tol <= x <= x1 + tol and y0 - tol <= y <= y1 + tol, (x, y, box)
    assert lo - 1e-3 <= z <= hi + 1e-3, (z, alt_limits)


def _fix(agent, t_ms: int, x: float, y: float, home_offset_m: float, rel_m: float = 1.0) -> None:
    """A GLOBAL_POSITION_INT through the real tracker: the vehicle at (x, y), its home
    ``home_offset_m`` above the arena origin."""
    g = agent.frame.arena_to_geo(x, y, home_offset_m + rel_m)
    agent.tracker.position_fix(t_ms, to_e7(g.lat), to_e7(g.lon), int(round(g.alt * 1000)), int(round(rel_m * 1000)),
                               0, 0)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("margin", [0.0, 0.3])
def test_no_waypoint_target_leaves_the_fence(margin):
    config = signed_case1(1, f"agent.geofence_margin_m={margin}")
    a = config.agent
    box = fence_box(config.world.arena, margin)
    key = config.security.key()

    async def scenario():
        autopilot, swarm = free_udp_socket(), free_udp_socket()
        autopilot.settimeout(2.0)
        agent = offline_agent(config, 1, f"udpout:127.0.0.1:{autopilot.getsockname()[1]}",
                              f"udpout:127.0.0.1:{swarm.getsockname()[1]}")
        verifier, parser = SignatureVerifier(key), mav.MAVLink(None)
        clock = {"ms": 1000}
        sent = {"targets": 0, "adjusted": 0}

        @settings(max_examples=250, deadline=None, suppress_health_check=list(HealthCheck))
        @given(home_offset=st.floats(-30, 30), here=st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
               waypoints=st.lists(st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), min_size=1, max_size=4))
        def prop(home_offset, here, waypoints):
            clock["ms"] += 200
            _fix(agent, clock["ms"], here[0], here[1], home_offset)
            for wx, wy, walt in waypoints:
                before = agent.summary.geofence_adjusted
                agent._carry_out(agent.core.send_waypoint((wx, wy), walt))
                msg = _recv_target(autopilot, verifier, parser)
                _check_on_the_wire(agent, msg, box, (a.altitude_min_m, a.altitude_max_m))
                sent["targets"] += 1
                sent["adjusted"] += agent.summary.geofence_adjusted - before
                while not agent._outbox.empty():  # the PeerUpdates the send path queued
                    agent._outbox.get_nowait()

        try:
            prop()
        finally:
            agent.link.close()
            agent.swarm.close()
            autopilot.close()
            swarm.close()
        return sent

    sent = asyncio.run(scenario())
    assert sent["targets"] >= 250 and 0 < sent["adjusted"] < sent["targets"]


@pytest.mark.timeout(60)
def test_resume_climb_target_stays_inside_the_fence():
    """An agent restarted with its vehicle in the air climbs with a position target at the current
    position (NAV_TAKEOFF is refused in the air). That target, too, must be fenced: a vehicle that
    drifted out of the arena (or a bad fix) must not be held outside it."""
    config = signed_case1(1)
    a = config.agent
    box = fence_box(config.world.arena, a.geofence_margin_m)
    key = config.security.key()

    async def scenario():
        autopilot, swarm = free_udp_socket(), free_udp_socket()
        autopilot.settimeout(2.0)
        agent = offline_agent(config, 1, f"udpout:127.0.0.1:{autopilot.getsockname()[1]}",
                              f"udpout:127.0.0.1:{swarm.getsockname()[1]}")
        verifier, parser = SignatureVerifier(key), mav.MAVLink(None)
        try:
            agent.tracker.extended_state(IN_AIR)
            agent.core.last_armed = True
            _fix(agent, 1000, 40.0, -25.0, 0.0, rel_m=60.0)  # far outside the 2.4 m arena, high up
            agent._carry_out(agent.core.takeoff(1000.0))  # an absurd layer altitude as well
            msg = _recv_target(autopilot, verifier, parser)
            _check_on_the_wire(agent, msg, box, (a.altitude_min_m, a.altitude_max_m))
        finally:
            agent.link.close()
            agent.swarm.close()
            autopilot.close()
            swarm.close()

    asyncio.run(scenario())
