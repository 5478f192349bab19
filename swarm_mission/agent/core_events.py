"""The agent core's vocabulary (pure): the events the shell feeds ``AgentCore`` and the actions it
gets back, with the constants the core's rules share. Re-exported by agent/core.py (``ac.PositionFix``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.speed import SPEED_TYPE_GROUND
from swarm_mission.mission.decision import DecisionInputs
from swarm_mission.protocol import tunnel

PHASE_INDEX = {phase: i for i, phase in enumerate(sm.Phase)}  # MSTATE values (docs/agent.md)
WATCHDOG_MIN_WALL_S = 0.5  # the watchdog never calls a link lost after less wall silence than this
MAX_SAMPLES_PER_UPDATE = tunnel.SAMPLES_PER_FRAGMENT * 200  # well under the codec's 255 fragments
PLAUSIBLE_SIGNAL_FACTOR = 100.0  # a peer's sample beyond this many times planner.max_signal is a lie
READY_NAME = "SWREADY"  # NAMED_VALUE_INT on the swarm link: this vehicle is at its layer (the start barrier)
READY_PERIOD_MS = 200  # autopilot ms between READY announcements while waiting
TURN_NAME = "SWTURN"  # NAMED_VALUE_INT on the swarm link: at my waypoint for the decision due at `value` ms (nominal)
DECIDING_PHASES = frozenset({sm.Phase.FIRST_DECISION, sm.Phase.PLANNING})  # "inside a decision" (DECIDING = 1)
DECIDING, DONE = 1, 0  # protocol.decision's values


# --- events (what the shell hears) ----------------------------------------------------------


@dataclass(frozen=True)
class Connected:
    """The first heartbeat, after the start-up telemetry wait: the vehicle's mode and armed bit."""

    mode: str
    armed: bool


@dataclass(frozen=True)
class ConnectAborted:
    """A stop request came before the mission could start: while ``waiting_for`` (the vehicle's first
    heartbeat unless it says otherwise)."""

    waiting_for: str = ""


@dataclass(frozen=True)
class AutopilotNotReady:
    timeout_s: float  # autopilot s its heartbeat stayed in MAV_STATE_BOOT ("ArduPilot Ready" never came)


@dataclass(frozen=True)
class SpeedCommanded:
    """A ``CommandSpeed``'s outcome: accepted (``refused`` None), else why not (refused, timed out, unsendable)."""

    refused: str | None = None


@dataclass(frozen=True)
class StatusText:
    """An autopilot STATUSTEXT (the shell feeds every one; the core keeps refusal reasons while arming)."""

    text: str


@dataclass(frozen=True)
class ArmRefused:
    """One ARM attempt refused by the pre-arm checks (MAV_RESULT_FAILED / TEMPORARILY_REJECTED):
    the result's name, when it was refused and when the attempt began (before its wait for the
    position estimate), in autopilot seconds."""

    result_name: str
    autopilot_s: float
    attempt_s: float | None = None


@dataclass(frozen=True)
class ArmRetryDue:
    """A ``RetryArm``'s back-off has passed; ``autopilot_s`` is now on the autopilot's clock."""

    autopilot_s: float


@dataclass(frozen=True)
class AutopilotHeartbeat:
    mode: str
    armed: bool


@dataclass(frozen=True)
class PositionFix:
    """GLOBAL_POSITION_INT's numbers; ``wall_s`` a monotonic wall stamp (the start barrier's floor)."""

    time_boot_ms: int
    lat_e7: int
    lon_e7: int
    alt_mm: int
    relative_alt_mm: int
    vn_cms: int
    ve_cms: int
    wall_s: float = 0.0


@dataclass(frozen=True)
class LandedState:
    landed_state: int


@dataclass(frozen=True)
class NamedFloat:
    name: str
    time_boot_ms: int
    value: float


@dataclass(frozen=True)
class NamedInt:
    name: str
    time_boot_ms: int
    value: int


@dataclass(frozen=True)
class SwarmNamedInt:
    name: str
    sender: int
    value: int


@dataclass(frozen=True)
class TurnHoldDue:
    """A ``TurnHoldTimer`` ran out (wall): stop holding the clock for the peers ahead."""

    serial: int


@dataclass(frozen=True)
class TunnelReceived:
    event: Any  # a protocol.tunnel receiver event


@dataclass(frozen=True)
class LinkSilence:
    """The watchdog's measure: autopilot seconds of silence, wall seconds, the clock rate."""

    silent_s: float
    wall_s: float
    rate: float


@dataclass(frozen=True)
class PlanComputed:
    request_id: int
    plan: Any
    cpu_ms: float
    inputs: DecisionInputs


@dataclass(frozen=True)
class PlanError:
    request_id: int
    reason: str


# --- actions (what the shell does) ----------------------------------------------------------


@dataclass(frozen=True)
class SendTarget:
    lat_e7: int
    lon_e7: int
    relative_alt_m: float


@dataclass(frozen=True)
class SendPhase:
    """MSTATE and a STATUSTEXT to our autopilot."""

    index: int
    text: str


@dataclass(frozen=True)
class SendDecision:
    """DECIDING (protocol.decision) to our autopilot, stamped with its raw clock."""

    value: int
    stamp_ms: int | None


@dataclass(frozen=True)
class SendReady:
    stamp_ms: int


@dataclass(frozen=True)
class Command:
    """A MAVLink command for ``command``; ``altitude_m`` for TAKEOFF (relative), ``mode`` for SET_GUIDED,
    ``ready_wait_s`` for ARM (one attempt: at most this many autopilot seconds of waiting while the
    EKF has no position estimate, then one ARM; a refusal comes back as ``ArmRefused``).
    Its effect (when it has one) is ``AgentCore.command_took_effect``."""

    command: sm.Command
    mode: str | None = None
    altitude_m: float | None = None
    ready_wait_s: float = 0.0


@dataclass(frozen=True)
class RetryArm:
    """A refused ARM is tried again: wait ``after_s`` autopilot seconds, then feed ``ArmRetryDue``."""

    after_s: float


@dataclass(frozen=True)
class CommandSpeed:
    """MAV_CMD_DO_CHANGE_SPEED (``speed_type``, ``speed_m_s``): the firmware flies GUIDED legs at
    WPNAV_SPEED otherwise; answered with ``SpeedCommanded``."""

    speed_m_s: float
    speed_type: float = SPEED_TYPE_GROUND


@dataclass(frozen=True)
class StopCommand:
    """The stop request's RTL/LAND: fire and watch; a failure is fed back as StopRequested(second=True)."""

    command: sm.Command


@dataclass(frozen=True)
class Broadcast:
    """A PeerUpdate or FoundReport for the swarm link, or DECISION_DONE (queued behind them)."""

    message: Any


DECISION_DONE = "decision_done"


@dataclass(frozen=True)
class SendTurn:
    """Tell the swarm we are at our waypoint for the decision due at ``decision_ms`` (nominal clock, ms):
    NAMED_VALUE_INT ``TURN_NAME`` on the swarm link (agent/core_sequence.py)."""

    decision_ms: int


@dataclass(frozen=True)
class TurnHoldTimer:
    """Feed ``TurnHoldDue(serial)`` after ``wall_s`` of wall time (the longest a wait holds the clock)."""

    serial: int
    wall_s: float


@dataclass(frozen=True)
class Plan:
    """Start planning request ``request_id`` (the shell asks ``plan_inputs`` when it gets to it)."""

    request_id: int
    first: bool


@dataclass(frozen=True)
class Journal:
    """``Journal.<method>(*args, **kwargs)`` (agent.journal)."""

    method: str
    args: tuple = ()
    kwargs: tuple = ()  # (name, value) pairs


@dataclass(frozen=True)
class Observe:
    method: str
    args: tuple


@dataclass(frozen=True)
class Note:
    """A line for the log (already in the summary's events)."""

    text: str


@dataclass(frozen=True)
class Finished:
    """The mission is over: the shell drains its outbox and stops."""
