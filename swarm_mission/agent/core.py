"""The agent core (pure): one vehicle's mission as ``feed(event) -> actions``.

``AgentCore`` holds everything the agent knows — the tracker (Kalman filter and the one boot-clock
rule), the observation set, the peer table, the state machine's state, the summary — and turns
what the shell hears (autopilot messages as numbers, tunnel events, planner results, the
watchdog's silence, a stop request) into actions for the shell to carry out (MAVLink sends,
commands, broadcasts, journal records, observer calls, planning). No asyncio, no sockets, no
clock of its own: every time comes in an event (the autopilot's ``time_boot_ms``; the wall,
for the start barrier's floor, as ``PositionFix.wall_s``).

Rules kept here (each ends in a state-machine event): the takeoff tolerance and deadline
(``ReachedAltitude`` / ``CommandTimedOut(TAKEOFF)``), the start barrier (``ReachedAltitude`` only
once the swarm is ready), arrival and re-sends of a waypoint (``ArrivedAtWaypoint``), the mission
clock (``ClockAdvanced``: T_max is the table's), peer expiry, the watchdog's verdict
(``LinkLost``), the detector (``SourceDetected``); issue 14's firmware rules: the mission fails when
the autopilot never finishes booting (``AutopilotNotReady``), V is commanded once per GUIDED session
after its first target (``CommandSpeed``, agent.speed.SpeedCommand), each leg's flown speed is judged
against V (agent.speed.LegSpeeds), and the refused-ARM back-off is ``arm_retry`` (agent.arming.ArmRetry,
whose waits the link carries out). The phase rules — T_max, the stop policy, the
ending, its journal record and the final broadcast — are the state machine's (``state_machine``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.arming import ArmRetry
from swarm_mission.agent.journal import JournalState
from swarm_mission.agent.observations import plausible, tag_reading
from swarm_mission.agent.speed import SPEED_TYPE_GROUND, LegSpeeds, SpeedCommand
from swarm_mission.agent.summary import AgentSummary, PlanningTimes
from swarm_mission.agent.tracking import IN_AIR, LANDING, ON_GROUND, TAKEOFF, TargetProgress, VehicleTracker
from swarm_mission.estimation.kalman import KalmanSettings
from swarm_mission.geo import arena_frame
from swarm_mission.mission.decision import DecisionInputs, decision_inputs
from swarm_mission.mission.fence import clamp_to_geofence
from swarm_mission.mission.legs import make_leg, min_leg_ms
from swarm_mission.mission.messages import PeerUpdate
from swarm_mission.mission.observations import ObservationSet
from swarm_mission.mission.peers import PeerTable
from swarm_mission.mission.streams import planner_stream
from swarm_mission.planning.params import params_from_config
from swarm_mission.protocol import tunnel

PHASE_INDEX = {phase: i for i, phase in enumerate(sm.Phase)}  # MSTATE values (docs/agent.md)
WATCHDOG_MIN_WALL_S = 0.5  # the watchdog never calls a link lost after less wall silence than this
MAX_SAMPLES_PER_UPDATE = tunnel.SAMPLES_PER_FRAGMENT * 200  # well under the codec's 255 fragments
PLAUSIBLE_SIGNAL_FACTOR = 100.0  # a peer's sample beyond this many times planner.max_signal is a lie
READY_NAME = "SWREADY"  # NAMED_VALUE_INT on the swarm link: this vehicle is at its layer (the start barrier)
READY_PERIOD_MS = 200  # autopilot ms between READY announcements while waiting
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
    """A stop request came before the vehicle answered."""


@dataclass(frozen=True)
class AutopilotNotReady:
    timeout_s: float  # autopilot s its heartbeat stayed in MAV_STATE_BOOT ("ArduPilot Ready" never came)


@dataclass(frozen=True)
class SpeedCommanded:
    """A ``CommandSpeed``'s outcome: accepted (``refused`` None), else why not (refused, timed out, unsendable)."""

    refused: str | None = None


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
    """A MAVLink command for ``command``; ``altitude_m`` for TAKEOFF (relative), ``mode`` for SET_GUIDED.
    Its effect (when it has one) is ``AgentCore.command_took_effect``."""

    command: sm.Command
    mode: str | None = None
    altitude_m: float | None = None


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


class AgentCore:
    def __init__(self, config, sysid: int, fan_position: int | None = None):
        self.config = cfg = config
        self.agent_cfg = cfg.agent
        self.sysid = sysid
        self.fan_position = fan_position or sysid  # the place in the first-decision fan, not an identity
        self.params = params_from_config(cfg)
        self.rules = sm.rules_from_config(cfg.agent, sysid, cfg.mission.t_max)
        self.state = sm.initial_state(self.rules)
        self.frame = arena_frame(cfg.geo.origin_lat, cfg.geo.origin_lon, cfg.geo.origin_alt)
        self.tracker = VehicleTracker(sysid, self.frame, KalmanSettings.from_agent_config(cfg.agent))
        self.obs = ObservationSet(sysid)
        self.peers = PeerTable(sysid, cfg.agent.peer_timeout_s)
        self.rng = planner_stream(cfg.mission.seed, self.fan_position)  # the fast simulator's stream for this robot
        self.max_abs_value = PLAUSIBLE_SIGNAL_FACTOR * cfg.planner.max_signal
        self.acceptance_m = cfg.agent.acceptance_radius_m or 0.05 * cfg.mission.speed * cfg.mission.horizon
        self.summary = AgentSummary(sysid=sysid)
        self.planning = PlanningTimes()
        self.transitions: list[tuple[float, str, str, str]] = []
        self.decisions = 0
        self.batch = 0
        self.warm_start = None
        self.target: tuple[float, float, float] | None = None  # arena x, y, alt above the origin
        self._last_sent_target: tuple[float, float, float] | None = None  # the fence's fallback for a NaN target
        self.progress: TargetProgress | None = None
        self.takeoff_deadline_ms: int | None = None
        self.takeoff_rel_alt: float | None = None
        self.last_plan = None
        self.last_plan_peers: list[int] = []
        self.last_mode: str | None = None
        self.last_armed: bool | None = None
        self.connected = False
        self.link_lost = False
        self.detected = False
        self.peers_ready: set[int] = set()  # peers heard at their layer (READY) or already searching
        self.barrier_since_ms: int | None = None
        self.barrier_since_wall: float | None = None
        self.ready_sent_ms: int | None = None
        self.final_broadcast_sent = False
        self.resumed = False
        self.deciding = False  # announced DECIDING = 1 and not yet 0
        self.finished = False
        self.journaling = False
        self.replayed_ending: dict | None = None
        # issue 14: the firmware's start-up and speed rule (agent/arming.py, agent/speed.py)
        self.arm_retry = ArmRetry(cfg.agent.arm_ready_timeout_s)  # the link's arm_when_ready waits it out
        self.speed_command = SpeedCommand()
        self.leg_speeds = LegSpeeds(cfg.mission.speed)
        self._out: list = []

    # ===================================================================== the way in

    def feed(self, event) -> list:
        """One event in, the actions it calls for out (in order)."""
        self._out = []
        handler = _HANDLERS.get(type(event))
        if handler is not None:  # telemetry is still tracked after the end; the state machine is not fed
            handler(self, event)
        else:  # a state-machine event (CommandRejected, CommandTimedOut, StopRequested, ...)
            self._step(event)
        out, self._out = self._out, []
        return out

    def restore(self, journal: JournalState | None, journal_path: str | None = None) -> bool:
        """Take a replayed journal; True if it says the mission already ended."""
        self.journaling = journal is not None
        if journal is None:
            return False
        self.summary.journal = {"path": journal_path, "replayed_records": journal.records, "torn_lines": journal.torn}
        for o in journal.observations:
            self.obs.add(o)
        if journal.end is not None:
            self.summary.final_phase = str(journal.end.get("phase", "done"))
            self.summary.success = bool(journal.end.get("success", False))
            self.summary.reason = f"the journal says this mission already ended: {journal.end.get('reason', '')}"
            self.summary.observations_total = len(self.obs)
            self.summary.observations_own = self.obs.own_count()
            return True
        self.obs.mark_sent_through(journal.sent_through_seq)
        for plan, received in journal.peer_plans.values():
            self.peers.update_plan(plan, received)
        self.decisions = journal.decisions
        self.batch = tunnel.next_batch_id(journal.last_batch) if journal.last_batch is not None else 0
        if journal.mission_start_ms is not None:
            self.tracker.start_mission(journal.mission_start_ms)
        if journal.last_waypoint is not None:
            self.target = (*journal.last_waypoint, self.rules.altitude_m)
        self.replayed_ending = journal.ending
        self.resumed = not journal.empty
        return False

    # ===================================================================== queries the shell makes

    @property
    def recording(self) -> bool:
        """Samples count from the mission start until the mission starts ending."""
        return (self.tracker.started and not self.state.ending and self.state.phase in (
            sm.Phase.FIRST_DECISION, sm.Phase.TRANSIT, sm.Phase.PLANNING, sm.Phase.OPERATOR_CONTROL))

    def command_took_effect(self, command: sm.Command) -> bool | None:
        """Whether an accepted command shows in the heartbeat; None: it has no visible effect to wait for."""
        if command is sm.Command.SET_GUIDED:
            return self.last_mode == sm.GUIDED
        if command is sm.Command.ARM:
            return self.last_armed is True
        if command is sm.Command.RTL:
            return self.last_mode in (sm.RTL, sm.LAND)
        if command is sm.Command.LAND:
            return self.last_mode == sm.LAND
        return None

    def plan_inputs(self, request_id: int, first: bool) -> DecisionInputs | None | str:
        """The planner's inputs for request ``request_id`` now; None if superseded; a reason if impossible."""
        if request_id != self.state.plan_request:
            return None
        position = self.tracker.position()
        if position is None:
            return "no position fix"
        t = self.tracker.mission_time()
        return decision_inputs(position, self.obs, self.peers, t, fan_position=self.fan_position,
                               n_robots=self.config.mission.robots, first=first, decisions_made=self.decisions,
                               warm_start=self.warm_start)

    @property
    def raw_clock_ms(self) -> int | None:
        return self.tracker.clock.raw_ms

    # ===================================================================== inbound autopilot

    def _on_connected(self, e: Connected) -> None:
        airborne = self.tracker.airborne(e.armed, min(0.5, 0.5 * self.rules.altitude_m))
        self.last_mode, self.last_armed, self.connected = e.mode, e.armed, True
        self.speed_command.mode_seen(e.mode)
        self._note(f"connected: {e.mode}, {'armed' if e.armed else 'disarmed'}, "
                   f"{'airborne' if airborne else 'on the ground'}")
        self._step(sm.HeartbeatSeen(e.mode, e.armed, airborne))
        ending = self.replayed_ending
        if ending is not None and not self.finished:  # the mission was ending when we went down: end again
            if ending.get("why") == sm.EndingReason.T_MAX.value:  # the journal's EndingReason, not its words
                self._step(sm.MissionTimeUp())
            else:
                self._step(sm.PeerFoundReceived(int(ending.get("by") or 0), tuple(ending.get("pos") or (0.0, 0.0))))

    def _on_connect_aborted(self, e: ConnectAborted) -> None:
        self._finish(False, "stopped before the vehicle answered")

    def _on_not_ready(self, e: AutopilotNotReady) -> None:
        # nothing that changes state before "ArduPilot Ready": a mode set earlier reverts (issue 14)
        self._finish(False, f"the autopilot did not finish booting within {e.timeout_s:g} s")

    def _on_heartbeat(self, e: AutopilotHeartbeat) -> None:
        if not self.connected:
            return
        if self.link_lost:
            self.link_lost = False
            self.last_mode, self.last_armed = e.mode, e.armed
            self.speed_command.mode_seen(e.mode)
            self._note(f"autopilot link restored ({e.mode}, {'armed' if e.armed else 'disarmed'})")
            self._step(sm.LinkRestored(e.mode, e.armed))
            return
        if e.mode != self.last_mode:
            self.last_mode = e.mode
            self.speed_command.mode_seen(e.mode)  # a new GUIDED session needs V again
            self._step(sm.ModeChanged(e.mode))
        if e.armed != self.last_armed:
            self.last_armed = e.armed
            self._step(sm.Armed() if e.armed else sm.Disarmed())

    def _on_landed_state(self, e: LandedState) -> None:
        previous = self.tracker.extended_state(e.landed_state)
        if self.connected and e.landed_state == ON_GROUND and previous in (IN_AIR, LANDING, TAKEOFF):
            self._step(sm.Landed())

    def _on_fix(self, e: PositionFix) -> None:
        if not self.tracker.position_fix(e.time_boot_ms, e.lat_e7, e.lon_e7, e.alt_mm, e.relative_alt_mm,
                                         e.vn_cms, e.ve_cms):
            return
        if self.state.phase is sm.Phase.TRANSIT:  # the leg's flown ground speed
            self.leg_speeds.sample(math.hypot(e.vn_cms, e.ve_cms) / 100.0)
        self._tick(e.wall_s)

    def _tick(self, wall_s: float) -> None:
        """Everything that runs on the autopilot clock, evaluated at each position fix."""
        now_ms = self.tracker.clock.now_ms
        phase = self.state.phase
        if phase is sm.Phase.TAKING_OFF and self.takeoff_rel_alt is not None:
            rel = self.tracker.relative_alt_m
            tolerance = max(0.05, 0.05 * self.rules.altitude_m)  # the takeoff tolerance
            if rel is not None and abs(rel - self.takeoff_rel_alt) <= tolerance:
                if self._start_barrier_passed(now_ms, wall_s):
                    self.takeoff_rel_alt = self.takeoff_deadline_ms = None
                    self._step(sm.ReachedAltitude())
            elif self.takeoff_deadline_ms is not None and now_ms >= self.takeoff_deadline_ms:
                self.takeoff_rel_alt = self.takeoff_deadline_ms = None
                self._step(sm.CommandTimedOut(sm.Command.TAKEOFF))
        if phase is sm.Phase.TRANSIT and self.progress is not None:
            outcome = self.progress.update(self.tracker.position(), now_ms)
            if outcome == "arrived":
                self._leg_flown()
                self._step(sm.ArrivedAtWaypoint())
            elif outcome == "resend":
                self.summary.waypoint_resends += 1
                self._send_target()
        if self.tracker.started and not self.finished:
            t = self.tracker.mission_time()
            if phase in sm.SEARCHING | {sm.Phase.OPERATOR_CONTROL, sm.Phase.LINK_LOST_HOLD}:
                self._step(sm.ClockAdvanced(t))  # T_max is the table's rule
            for vehicle in self.peers.expire(t):
                self._note(f"peer {vehicle} silent for {self.peers.timeout_s:g} s: its plan no longer counts")

    def _start_barrier_passed(self, now_ms: int, wall: float) -> bool:
        """The swarm starts together, as the fast simulator's robots all leave at t = 0: at its layer an
        agent announces READY on the swarm link and holds until every peer (``mission.robots`` − 1)
        is heard ready or searching, or ``agent.start_barrier_s`` has passed on the autopilot's clock
        and on the wall (the later of the two).
        Without it each mission started at its own agent's takeoff, spread by the agents' start-up
        (up to ~4 s of sim time at 10x on a loaded machine) and the climbs to different layers."""
        wait_ms = int(self.agent_cfg.start_barrier_s * 1000)
        others = self.config.mission.robots - 1
        if wait_ms <= 0 or others <= 0 or self.tracker.started:
            return True
        if self.barrier_since_ms is None:
            self.barrier_since_ms, self.barrier_since_wall = now_ms, wall
            self._note(f"at altitude: waiting up to {self.agent_cfg.start_barrier_s:g} s for {others} peers")
        if self.ready_sent_ms is None or now_ms - self.ready_sent_ms >= READY_PERIOD_MS:
            self.ready_sent_ms = now_ms
            self._out.append(SendReady(now_ms & 0xFFFFFFFF))
        ready = len(self.peers_ready - {self.sysid})
        if ready >= others:
            self._note(f"start: all {others} peers ready after {(now_ms - self.barrier_since_ms) / 1000:.2f} s")
            return True
        # gives up on missing peers after start_barrier_s of autopilot time *and* of wall: their start-up
        # (an interpreter importing numpy, connecting, arming, climbing) is wall-bound, so at 20x 5 s of
        # autopilot time is 0.25 s of wall, and on a loaded host the swarm left up to 2.8 s (sim) apart
        if now_ms - self.barrier_since_ms >= wait_ms and wall - self.barrier_since_wall >= wait_ms / 1000:
            waited = (now_ms - self.barrier_since_ms) / 1000
            self._note(f"start: {ready} of {others} peers ready after {waited:.2f} s")
            return True
        return False

    def _on_swarm_named_int(self, e: SwarmNamedInt) -> None:
        if e.name == READY_NAME and e.value >= 1:
            self.peers_ready.add(e.sender)

    def _on_named_float(self, e: NamedFloat) -> None:
        if e.name != self.agent_cfg.signal_name or not self.recording:
            return
        stamp = self.tracker.clock.peek(e.time_boot_ms)  # one clock: the filter's and mission time's
        tagged = tag_reading(self.tracker.kf, stamp, float(e.value))
        if tagged is None:
            return
        x, y, _ = tagged
        obs = self.obs.new_own(x, y, float(e.value), self.tracker.mission_time(stamp))
        if obs is None:
            return
        self._journal("observation", obs)
        self._observe("on_observation", self.sysid, obs)

    def _on_named_int(self, e: NamedInt) -> None:
        if e.name != self.agent_cfg.detector_name or e.value < 1 or self.detected or not self.recording:
            return
        position = self.tracker.position()
        if position is None:
            return
        self.detected = True
        t = self.tracker.mission_time(self.tracker.clock.peek(e.time_boot_ms))
        self.summary.found, self.summary.found_by, self.summary.t_found = True, self.sysid, t
        self.summary.found_position = position
        self._observe("on_found", self.sysid, t, position)
        self._step(sm.SourceDetected(position))

    def _on_silence(self, e: LinkSilence) -> None:
        timeout = self.agent_cfg.link_timeout_s
        if self.connected and not self.link_lost and e.silent_s > timeout and e.wall_s > WATCHDOG_MIN_WALL_S:
            self.link_lost = True
            self.summary.link_losses += 1
            self._note(f"autopilot silent for {e.silent_s:.2f} s (timeout {timeout:g} s): link lost "
                       f"({e.wall_s:.2f} s of wall at {e.rate:.3g}x)")
            self._step(sm.LinkLost())

    # ===================================================================== inbound tunnel

    def _on_tunnel(self, e: TunnelReceived) -> None:
        event = e.event
        now = self.tracker.mission_time()
        if isinstance(event, tunnel.BatchComplete):
            return
        self.peers_ready.add(event.sender)  # a peer that talks on the tunnel is past its start
        self.peers.heard(event.sender, now)
        self._observe("on_message", event, self.sysid, now, "delivered")
        if isinstance(event, tunnel.ObservationsReceived):
            for o in event.observations:
                if not plausible(o, self.config.world.arena, self.max_abs_value):
                    self.summary.peer_samples_implausible += 1
                    continue
                if self.obs.add(o):
                    self._journal("observation", o)
        elif isinstance(event, tunnel.PlanReceived):
            plan = event.as_peer_plan()
            if self.peers.update_plan(plan, now):
                self._journal("peer_plan", plan, now)
        elif isinstance(event, tunnel.FoundReceived):
            self.peers.mark_found(event.sender, event.position, now)
            if not self.summary.found:
                self.summary.found, self.summary.found_by = True, event.sender
                self.summary.t_found, self.summary.found_position = event.stamp, event.position
                self._observe("on_found", event.sender, event.stamp, event.position)
            self._step(sm.PeerFoundReceived(event.sender, event.position))

    # ===================================================================== planning

    def _on_plan_computed(self, e: PlanComputed) -> None:
        plan = e.plan
        self.planning.add(plan.timings_ms.get("total", math.nan), plan.first_decision, e.cpu_ms,
                          getattr(plan, "samples_used", None))
        if not plan.first_decision:  # an observer may draw the GP (optional: on_model)
            self._observe("on_model", self.sysid, e.inputs.mission_time, e.inputs.X, e.inputs.y, plan.hyper)
        self.summary.escapes += int(getattr(plan, "escaped", False))  # planner.optimizer = "algorithm1-escape"
        self.warm_start = plan.hyper
        self.last_plan = plan
        self.last_plan_peers = sorted(p.vehicle for p in e.inputs.peer_plans)
        self._step(sm.PlanReady(plan.waypoint, e.request_id))

    def _on_plan_error(self, e: PlanError) -> None:
        self._step(sm.PlanFailed(e.request_id, e.reason))

    # ===================================================================== the mission speed V (issue 14)

    def _on_speed_commanded(self, e: SpeedCommanded) -> None:
        v = self.config.mission.speed
        if e.refused is None:
            self._note(f"speed commanded: V = {v:g} m/s (GUIDED session {self.speed_command.session})")
        else:  # refused or lost: the next target tries again
            self.speed_command.failed()
            self._note(f"speed V = {v:g} m/s not commanded: {e.refused}")

    def _leg_flown(self) -> None:
        leg = self.leg_speeds.end_leg()
        if leg is not None and leg.off:
            v = self.leg_speeds.v
            self._note(f"leg {leg.index} flown at {leg.vmax_m_s:.2f} m/s, V = {v:g} m/s "
                       f"({(leg.vmax_m_s / v - 1) * 100:+.0f} %, over {self.leg_speeds.tolerance:.0%} off)")

    # ===================================================================== the state machine

    def _step(self, event) -> None:
        if self.finished:
            return
        self.state, actions = sm.step(self.state, event)
        for action in actions:
            self._execute(action)
        self._announce_decision()

    def _execute(self, action) -> None:
        C = sm.Command
        if isinstance(action, sm.LogTransition):
            self._on_transition(action)
        elif isinstance(action, sm.SetMode):
            self._out.append(Command(C.SET_GUIDED, mode=action.mode))
        elif isinstance(action, sm.Arm):
            self._out.append(Command(C.ARM))
        elif isinstance(action, sm.Takeoff):
            self._takeoff(action.altitude_m)
        elif isinstance(action, sm.StartPlanning):
            self._out.append(Plan(action.request_id, action.first))
        elif isinstance(action, sm.SendWaypoint):
            self._send_waypoint(action.waypoint, action.altitude_m)
        elif isinstance(action, sm.BroadcastFound):
            # stamped with the detection's own instant (the detector's time_boot_ms), not the latest fix
            stamp = self.summary.t_found if self.detected and self.summary.t_found is not None \
                else self.tracker.mission_time()
            self._out.append(Broadcast(tunnel.FoundReport(self.sysid, self._next_batch(), stamp, action.position)))
        elif isinstance(action, sm.ReturnToLaunch):
            self._out.append(Command(C.RTL))
        elif isinstance(action, sm.Land):
            self._out.append(Command(C.LAND))
        elif isinstance(action, sm.StopVehicle):
            self._note(f"stop requested: commanding {action.command.value.upper()}")
            self._out.append(StopCommand(action.command))
        elif isinstance(action, sm.JournalEnding):
            pos = list(self.summary.found_position) if self.summary.found_position else None
            self._journal("append", "ending", reason=action.text, why=action.reason.value, by=self.summary.found_by,
                          pos=pos)
        elif isinstance(action, sm.BroadcastFinal):
            self._broadcast_final()
        elif isinstance(action, sm.MissionEnded):
            self._finish(action.success, action.reason)

    def _on_transition(self, a: sm.LogTransition) -> None:
        t = self.tracker.mission_time()
        self.transitions.append((t, a.from_phase.value, a.to_phase.value, a.reason))
        self._out.append(Note(f"[t={t:.1f}] {a.from_phase.value} -> {a.to_phase.value}: {a.reason}"))
        if not self.tracker.started and a.to_phase in (sm.Phase.FIRST_DECISION, sm.Phase.PLANNING):
            start = self.tracker.start_mission()
            self._journal("append", "start", ms=start)
            t = 0.0
        self._observe("on_state", self.sysid, t, a.to_phase.value, a.reason)
        self._out.append(SendPhase(PHASE_INDEX[a.to_phase], f"{a.to_phase.value}: {a.reason}"))

    def _announce_decision(self) -> None:
        """DECIDING = 1 to our own autopilot as a decision begins (arrival, mission start), 0 once
        its waypoint is sent and its plan broadcast (protocol.decision). A simulator may hold its
        clock meanwhile (sitl_stub's lockstep); a real autopilot forwards or ignores it."""
        deciding = self.state.phase in DECIDING_PHASES and not self.finished
        if deciding == self.deciding or not self.agent_cfg.announce_decisions:
            return
        self.deciding = deciding
        if deciding:
            self._out.append(SendDecision(DECIDING, self.raw_clock_ms))
        elif not self.finished:
            self._out.append(Broadcast(DECISION_DONE))  # behind the plan's PeerUpdate
        else:
            self._out.append(SendDecision(DONE, self.raw_clock_ms))

    def _finish(self, success: bool, reason: str) -> None:
        if self.finished:
            return
        self._broadcast_final()
        self.finished = True
        if self.deciding:  # a decision the mission's end cut short
            self.deciding = False
            self._out.append(SendDecision(DONE, self.raw_clock_ms))
        self.summary.success, self.summary.reason = success, reason
        self._journal("append", "end", success=success, reason=reason, phase=self.state.phase.value)
        self._journal("sync")
        self._note(f"mission over ({'success' if success else 'failure'}): {reason}")
        self._out.append(Finished())

    # ===================================================================== commands, waypoints

    def _takeoff(self, altitude_m: float) -> None:
        """NAV_TAKEOFF from the ground; a climb with a position target when already airborne
        (ArduPilot refuses a takeoff in the air). The deadline: ``agent.takeoff_timeout_s`` of
        autopilot time."""
        position = self.tracker.position()
        here = position or self.tracker.frame.geo_to_arena(self.tracker.frame.origin)[:2]
        self.takeoff_rel_alt = self.tracker.relative_altitude_of(here[0], here[1], altitude_m)
        wait_ms = int(self.agent_cfg.takeoff_timeout_s * 1000)
        self.takeoff_deadline_ms = (self.tracker.clock.now_ms or 0) + wait_ms
        airborne = self.tracker.airborne(bool(self.last_armed), min(0.5, 0.5 * altitude_m))
        if airborne and position is not None:
            self.target = (position[0], position[1], altitude_m)
            self._send_target()
            return
        self._out.append(Command(sm.Command.TAKEOFF, altitude_m=self.takeoff_rel_alt))

    def _fenced(self, x: float, y: float, alt: float, fallback=None):
        """The fence (mission.fence: arena box less the margin, altitude limits); adjustments are counted."""
        a = self.agent_cfg
        fenced = clamp_to_geofence(x, y, alt, self.config.world.arena, a.altitude_min_m, a.altitude_max_m,
                                   fallback=fallback, margin=a.geofence_margin_m)
        if fenced.adjusted:
            self.summary.geofence_adjusted += 1
            self._note(f"geofence: {fenced.reason}")
        return fenced

    def _send_target(self) -> None:
        """Send the current target — every position target leaves through here, fenced."""
        if self.target is None:
            return
        fenced = self._fenced(*self.target, fallback=self._last_sent_target)
        self.target = self._last_sent_target = (fenced.x, fenced.y, fenced.alt)
        self._out.append(SendTarget(*self.tracker.global_target(*self.target)))
        self.summary.targets_sent += 1
        if self.speed_command.target_sent():  # V after the GUIDED session's first target (agent.speed)
            self._out.append(CommandSpeed(self.config.mission.speed))

    def send_waypoint(self, waypoint, altitude_m: float) -> list:
        """SendWaypoint's effect, as actions (also for tests of the fence's send path)."""
        saved, self._out = self._out, []
        self._send_waypoint(waypoint, altitude_m)
        out, self._out = self._out, saved
        return out

    def takeoff(self, altitude_m: float) -> list:
        saved, self._out = self._out, []
        self._takeoff(altitude_m)
        out, self._out = self._out, saved
        return out

    def _send_waypoint(self, waypoint, altitude_m: float) -> None:
        a = self.agent_cfg
        fenced = self._fenced(waypoint[0], waypoint[1], altitude_m, fallback=self.target)
        leg_start = self.tracker.position() or fenced.point
        self.target = (fenced.x, fenced.y, fenced.alt)
        now_ms = self.tracker.clock.now_ms or 0
        # a leg lasts at least one sensor period (mission.legs): the fast simulator's rule
        self.progress = TargetProgress(fenced.point, now_ms, self.acceptance_m, int(a.waypoint_resend_s * 1000),
                                       min_leg_ms=min_leg_ms(self.config.mission.sensor_rate))
        self._send_target()
        self.summary.waypoints += 1
        self.leg_speeds.start_leg(self.decisions, math.dist(leg_start, fenced.point))
        t = self.tracker.mission_time()
        number = self.decisions
        self.decisions += 1
        self._broadcast_own(leg_start, fenced.point, plan_record=dict(n=number, wp=list(fenced.point),
                                                                      ls=list(leg_start), t=t,
                                                                      peers=list(self.last_plan_peers)))
        self._journal("sync")
        leg = make_leg(leg_start, fenced.point, t, self.config.mission.speed)
        self._observe("on_plan", self.sysid, t, leg_start, self.last_plan, leg)

    def _next_batch(self) -> int:
        batch = self.batch
        self.batch = tunnel.next_batch_id(batch)
        return batch

    def _broadcast_own(self, leg_start, waypoint, plan_record: dict | None = None) -> None:
        """Our unsent samples (in chunks the codec can carry), the first chunk with the plan."""
        samples = self.obs.take_unsent()
        t = self.tracker.mission_time()
        first = True
        while first or samples:
            chunk, samples = samples[:MAX_SAMPLES_PER_UPDATE], samples[MAX_SAMPLES_PER_UPDATE:]
            batch = self._next_batch()
            with_plan = first and waypoint is not None
            if first and plan_record is not None:
                self._journal("append", "plan", batch=batch, **plan_record)
            if chunk or with_plan:
                self._out.append(Broadcast(PeerUpdate(self.sysid, batch, t, tuple(chunk),
                                                      leg_start if with_plan else None,
                                                      waypoint if with_plan else None)))
            first = False

    def _broadcast_final(self) -> None:
        if self.final_broadcast_sent:
            return
        self.final_broadcast_sent = True
        self._broadcast_own(None, None)

    # ===================================================================== reporting

    def _journal(self, method: str, *args, **kwargs) -> None:
        if self.journaling:
            self._out.append(Journal(method, args, tuple(kwargs.items())))

    def _note(self, text: str) -> None:
        self.summary.events.append(text)
        self._out.append(Note(text))
        self._observe("on_event", self.sysid, self.tracker.mission_time(), text)

    def _observe(self, method: str, *args) -> None:
        self._out.append(Observe(method, args))

    def note(self, text: str) -> list:
        """A shell's line for the summary, log and observer (a command's outcome, a stop failure)."""
        saved, self._out = self._out, []
        self._note(text)
        out, self._out = self._out, saved
        return out

    def fill_summary(self, wall_s: float) -> AgentSummary:
        s = self.summary
        s.final_phase = self.state.phase.value if s.final_phase is None else s.final_phase
        s.mission_start_ms = self.tracker.mission_start_ms
        s.t_end = self.tracker.mission_time()
        s.decisions = self.decisions
        s.observations_total = len(self.obs)
        s.observations_own = self.obs.own_count()
        s.observations_duplicate = self.obs.duplicates
        s.planning = self.planning.as_dict()
        s.resumed = self.resumed
        s.transitions = len(self.transitions)
        s.wall_s = wall_s
        s.kalman = self.tracker.counters()
        s.peers = {**vars(self.peers.counters), "table": self.peers.snapshot()}
        r = self.arm_retry
        s.arming = {"refusals": r.refusals, "reasons": list(r.reasons), "timeout_s": r.give_up_after_s}
        s.leg_speed = self.leg_speeds.summary()
        return s


_HANDLERS = {
    Connected: AgentCore._on_connected, ConnectAborted: AgentCore._on_connect_aborted,
    AutopilotNotReady: AgentCore._on_not_ready, SpeedCommanded: AgentCore._on_speed_commanded,
    AutopilotHeartbeat: AgentCore._on_heartbeat, PositionFix: AgentCore._on_fix, LandedState: AgentCore._on_landed_state,
    NamedFloat: AgentCore._on_named_float, NamedInt: AgentCore._on_named_int,
    SwarmNamedInt: AgentCore._on_swarm_named_int, TunnelReceived: AgentCore._on_tunnel,
    LinkSilence: AgentCore._on_silence, PlanComputed: AgentCore._on_plan_computed, PlanError: AgentCore._on_plan_error,
}
