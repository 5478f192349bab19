"""What the autopilot and the swarm link said, as the agent core's events (pure).

The shell's links hand every MAVLink message they dispatch to one of the functions here; what
the message means for the mission — whose heartbeat it is, whether the vehicle is armed, which
fields make a position fix, what a STATUSTEXT or a NAMED_VALUE says — is decided here, not in
the shell. Messages are read as plain attributes (pymavlink's objects, or anything shaped like
them); the MAVLink numbers are common.xml's (a pure module imports no pymavlink; a test checks
them against pymavlink's). The flight mode's name and the wall clock come in from the shell
(``mode_name``, ``wall_s``): the mode table is pymavlink's, the clock is the shell's.
"""

from __future__ import annotations

from typing import Callable

from swarm_mission.agent.core_events import (AutopilotHeartbeat, Connected, LandedState, NamedFloat, NamedInt,
                                             PositionFix, StatusText, SwarmNamedInt)

# common.xml
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_AUTOPILOT_INVALID = 8
MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
MSG_SYS_STATUS, MSG_SYSTEM_TIME, MSG_GLOBAL_POSITION_INT = 1, 2, 33
MSG_EKF_STATUS_REPORT, MSG_EXTENDED_SYS_STATE = 193, 245


def stream_rates(position_rate_hz: float) -> dict[int, float]:
    """The telemetry the agent asks for (message id -> Hz): positions at ``agent.position_rate_hz``,
    the landed state, the battery/health, the EKF's state (when to arm) and the boot clock's place
    on a common one (SYSTEM_TIME)."""
    return {MSG_GLOBAL_POSITION_INT: position_rate_hz, MSG_EXTENDED_SYS_STATE: 2.0, MSG_SYS_STATUS: 1.0,
            MSG_EKF_STATUS_REPORT: 1.0, MSG_SYSTEM_TIME: 1.0}


def is_autopilot_heartbeat(msg) -> bool:
    """A vehicle's autopilot, not a ground station or another companion computer on the link."""
    return (msg.get_srcComponent() == MAV_COMP_ID_AUTOPILOT1 and msg.autopilot != MAV_AUTOPILOT_INVALID
            and msg.type not in (MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER))


def armed(msg) -> bool:
    return bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)


def connected(heartbeat, mode_name: Callable) -> Connected:
    """The vehicle's heartbeat once the start-up waits are over."""
    return Connected(mode_name(heartbeat), armed(heartbeat))


def heartbeat(msg, mode_name: Callable) -> AutopilotHeartbeat | None:
    return AutopilotHeartbeat(mode_name(msg), armed(msg)) if is_autopilot_heartbeat(msg) else None


def position_fix(msg, wall_s: float) -> PositionFix:
    """GLOBAL_POSITION_INT as numbers, with the shell's monotonic wall (the start barrier's floor)."""
    return PositionFix(msg.time_boot_ms, msg.lat, msg.lon, msg.alt, msg.relative_alt, msg.vx, msg.vy, wall_s)


def landed_state(msg) -> LandedState:
    return LandedState(msg.landed_state)


def name_of(msg) -> str:
    """A NAMED_VALUE_*'s name: bytes or str, NUL-padded."""
    name = msg.name
    if isinstance(name, bytes):
        name = name.decode("ascii", "replace")
    return name.rstrip("\x00")


def named_float(msg) -> NamedFloat:
    return NamedFloat(name_of(msg), msg.time_boot_ms, float(msg.value))


def named_int(msg) -> NamedInt:
    return NamedInt(name_of(msg), msg.time_boot_ms, int(msg.value))


def swarm_named_int(msg) -> SwarmNamedInt:
    """A peer's NAMED_VALUE_INT on the swarm link (SWREADY, SWTURN), by its sender's sysid."""
    return SwarmNamedInt(name_of(msg), msg.get_srcSystem(), int(msg.value))


def status_text(msg) -> StatusText:
    text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("ascii", "replace")
    return StatusText(text.rstrip("\x00"))
