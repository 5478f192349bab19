"""Fleet: ground-link messages folded into vehicle views (pure: messages built with pymavlink's codec)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.agent.state_machine import Phase
from swarm_mission.gcs.groundlink import Fleet, pymavlink_url
from swarm_mission.geo import arena_frame, to_e7


def encoder(sysid: int, compid: int = 1) -> mav.MAVLink:
    return mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def decoded(enc: mav.MAVLink, msg):
    """The message as a receiver sees it (source ids from the header)."""
    return mav.MAVLink(None).decode(bytearray(msg.pack(enc)))


def heartbeat(sysid, custom_mode=4, armed=True, compid=1, autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
              type_=mav.MAV_TYPE_QUADROTOR):
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    enc = encoder(sysid, compid)
    return decoded(enc, enc.heartbeat_encode(type_, autopilot, base, custom_mode, mav.MAV_STATE_ACTIVE))


def test_modes_armed_position_battery_text_and_mission_state():
    frame = arena_frame(-35.363261, 149.165230, 584.0)
    fleet = Fleet(frame)
    assert fleet.ingest(heartbeat(2, custom_mode=6), now=10.0) == 2  # new vehicle
    assert fleet.ingest(heartbeat(2, custom_mode=6), now=11.0) is None
    enc = encoder(2)
    g = frame.arena_to_geo(1.5, 2.0, 3.0)
    fleet.ingest(decoded(enc, enc.global_position_int_encode(5000, to_e7(g.lat), to_e7(g.lon), int(g.alt * 1000),
                                                             3000, 0, 0, 0, 0)))
    fleet.ingest(decoded(enc, enc.sys_status_encode(0, 0, 0, 0, 15800, 0, 87, 0, 0, 0, 0, 0, 0)))
    fleet.ingest(decoded(enc, enc.statustext_encode(mav.MAV_SEVERITY_INFO, b"PreArm: Fault injected")))
    agent = encoder(2, 191)  # the agent's own component on the same system
    fleet.ingest(decoded(agent, agent.named_value_int_encode(6000, b"MSTATE", list(Phase).index(Phase.TRANSIT))))
    fleet.ingest(decoded(enc, enc.named_value_int_encode(7000, b"SRC_DET", 1)))
    v = fleet.vehicles[2]
    assert (v.mode, v.armed, v.battery_pct, v.voltage) == ("RTL", True, 87, 15.8)
    assert abs(v.arena_xy[0] - 1.5) < 0.01 and abs(v.arena_xy[1] - 2.0) < 0.01 and v.alt_rel == 3.0  # 1e-7 deg: ~1 cm
    assert v.last_text == "PreArm: Fault injected"
    assert v.mission_state == "transit"
    assert fleet.first_detection == (2, 7.0) and v.boot_s == 7.0
    assert v.heartbeat_age(now=12.5) == 1.5


def test_agents_and_ground_stations_are_not_vehicles():
    fleet = Fleet()
    fleet.ingest(heartbeat(3, compid=191, autopilot=mav.MAV_AUTOPILOT_INVALID, type_=mav.MAV_TYPE_ONBOARD_CONTROLLER))
    fleet.ingest(heartbeat(255, compid=190, autopilot=mav.MAV_AUTOPILOT_INVALID, type_=mav.MAV_TYPE_GCS))
    enc = encoder(4)
    fleet.ingest(decoded(enc, enc.sys_status_encode(0, 0, 0, 0, 15800, 0, 87, 0, 0, 0, 0, 0, 0)))  # before its heartbeat
    assert fleet.vehicles == {}
    fleet.ingest(heartbeat(1, custom_mode=0, armed=False))
    assert fleet.vehicles[1].mode == "STABILIZE" and not fleet.vehicles[1].armed


def test_connection_urls_in_either_spelling():
    assert pymavlink_url("udpin:0.0.0.0:14550") == "udpin:0.0.0.0:14550"
    assert pymavlink_url("udpin://0.0.0.0:14550") == "udpin:0.0.0.0:14550"
    assert pymavlink_url("udp://:14550") == "udpin:0.0.0.0:14550"
    assert pymavlink_url("udpout://127.0.0.1:14598") == "udpout:127.0.0.1:14598"
    assert pymavlink_url("tcp://127.0.0.1:5760") == "tcp:127.0.0.1:5760"
