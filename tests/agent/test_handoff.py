"""The firmware hand-offs (agent/handoff.py): MAVLink messages in, the core's events out, without a socket."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from swarm_mission.agent import core as ac  # noqa: E402
from swarm_mission.agent import handoff  # noqa: E402


def _from(msg, system: int = 1, component: int = 1):
    """A message as a link dispatches it: decoded, with its sender's ids."""
    encoder = mav.MAVLink(None, srcSystem=system, srcComponent=component)
    return encoder.decode(bytearray(msg.pack(encoder)))


def test_numbers_are_mavlinks():
    for ours, theirs in [("MAV_MODE_FLAG_SAFETY_ARMED", "MAV_MODE_FLAG_SAFETY_ARMED"),
                         ("MAV_COMP_ID_AUTOPILOT1", "MAV_COMP_ID_AUTOPILOT1"),
                         ("MAV_AUTOPILOT_INVALID", "MAV_AUTOPILOT_INVALID"), ("MAV_TYPE_GCS", "MAV_TYPE_GCS"),
                         ("MAV_TYPE_ONBOARD_CONTROLLER", "MAV_TYPE_ONBOARD_CONTROLLER"),
                         ("MSG_SYS_STATUS", "MAVLINK_MSG_ID_SYS_STATUS"),
                         ("MSG_SYSTEM_TIME", "MAVLINK_MSG_ID_SYSTEM_TIME"),
                         ("MSG_GLOBAL_POSITION_INT", "MAVLINK_MSG_ID_GLOBAL_POSITION_INT"),
                         ("MSG_EKF_STATUS_REPORT", "MAVLINK_MSG_ID_EKF_STATUS_REPORT"),
                         ("MSG_EXTENDED_SYS_STATE", "MAVLINK_MSG_ID_EXTENDED_SYS_STATE")]:
        assert getattr(handoff, ours) == getattr(mav, theirs), ours
    assert set(handoff.stream_rates(10.0)) == {33, 245, 1, 193, 2} and handoff.stream_rates(10.0)[33] == 10.0


def test_only_an_autopilots_heartbeat_counts():
    guided_armed = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                 mav.MAV_MODE_FLAG_SAFETY_ARMED | 1, 4, mav.MAV_STATE_ACTIVE, 3)
    mode = lambda m: "GUIDED"  # noqa: E731 (the link's mode table)
    assert handoff.heartbeat(_from(guided_armed), mode) == ac.AutopilotHeartbeat("GUIDED", True)
    assert handoff.connected(_from(guided_armed), mode) == ac.Connected("GUIDED", True)
    gcs = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    assert handoff.heartbeat(_from(gcs, 255, 190), mode) is None
    other_component = _from(guided_armed, 1, 191)
    assert handoff.heartbeat(other_component, mode) is None
    disarmed = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 4, 4, 3)
    assert handoff.heartbeat(_from(disarmed), mode) == ac.AutopilotHeartbeat("GUIDED", False)


def test_telemetry_and_named_values_become_events():
    fix = mav.MAVLink_global_position_int_message(1234, 515000000, -1000000, 600000, 5000, 120, -40, 3, 0)
    assert handoff.position_fix(_from(fix), 7.5) == ac.PositionFix(1234, 515000000, -1000000, 600000, 5000, 120,
                                                                   -40, 7.5)
    assert handoff.landed_state(_from(mav.MAVLink_extended_sys_state_message(0, 2))) == ac.LandedState(2)
    signal = _from(mav.MAVLink_named_value_float_message(900, b"SIGNAL", 0.25))
    assert handoff.named_float(signal) == ac.NamedFloat("SIGNAL", 900, 0.25)
    detector = _from(mav.MAVLink_named_value_int_message(901, b"SRC_DET", 1))
    assert handoff.named_int(detector) == ac.NamedInt("SRC_DET", 901, 1)
    ready = _from(mav.MAVLink_named_value_int_message(5, ac.READY_NAME.encode(), 1), system=3, component=191)
    assert handoff.swarm_named_int(ready) == ac.SwarmNamedInt(ac.READY_NAME, 3, 1)


def test_status_text_is_decoded_and_unpadded():
    text = _from(mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING, b"PreArm: Need Position Estimate"))
    assert handoff.status_text(text) == ac.StatusText("PreArm: Need Position Estimate")

    class Raw:  # a text the link left as bytes, NUL-padded
        text = b"Arm: System not initialised\x00\x00"

    assert handoff.status_text(Raw()) == ac.StatusText("Arm: System not initialised")
