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
against V (agent.speed.LegSpeeds), and the refused-ARM back-off (``ArmRefused`` -> ``RetryArm`` or
``CommandRejected(ARM)``, with the reasons from ``StatusText``; agent.arming.ArmRetry). The phase
rules — T_max, the stop policy, the ending, its journal record and the final broadcast — are the
state machine's (``state_machine``).

By phase, in parts that ``AgentCore`` inherits (one object, one state): agent/core_startup.py
(connecting, heartbeat, watchdog, arming, takeoff, start barrier), agent/core_transit.py (fixes
and the autopilot clock, planning results, waypoints and the fence, the speed V),
agent/core_sharing.py (samples, detector, tunnel in, broadcasts), agent/core_sequence.py (decisions
due at one instant go in a sequence, as in the paper's simulation); the events and actions are
agent/core_events.py, re-exported here.
"""

from __future__ import annotations

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.arming import ArmRetry
from swarm_mission.agent.core_events import (  # noqa: F401 (re-exported: ac.PositionFix, ...)
    PHASE_INDEX, WATCHDOG_MIN_WALL_S, MAX_SAMPLES_PER_UPDATE, PLAUSIBLE_SIGNAL_FACTOR, READY_NAME,
    READY_PERIOD_MS, DECIDING_PHASES, DECIDING, DONE, Connected, ConnectAborted, AutopilotNotReady,
    SpeedCommanded, StatusText, ArmRefused, ArmRetryDue, AutopilotHeartbeat, PositionFix, LandedState,
    NamedFloat, NamedInt, SwarmNamedInt, TunnelReceived, LinkSilence, PlanComputed, PlanError, SendTarget,
    SendPhase, SendDecision, SendReady, Command, RetryArm, CommandSpeed, StopCommand, Broadcast,
    DECISION_DONE, Plan, Journal, Observe, Note, Finished, TURN_NAME, SendTurn, TurnHoldTimer, TurnHoldDue)
from swarm_mission.agent.core_sequence import SequenceRules
from swarm_mission.agent.core_sharing import SharingRules
from swarm_mission.agent.core_startup import StartUpRules
from swarm_mission.agent.core_transit import TransitRules
from swarm_mission.agent.journal import JournalState
from swarm_mission.agent.speed import LegSpeeds, SpeedCommand
from swarm_mission.agent.summary import AgentSummary, PlanningTimes
from swarm_mission.agent.tracking import TargetProgress, VehicleTracker
from swarm_mission.estimation.kalman import KalmanSettings
from swarm_mission.geo import arena_frame
from swarm_mission.mission.decision import DecisionInputs, decision_inputs
from swarm_mission.mission.observations import ObservationSet
from swarm_mission.mission.peers import PeerTable
from swarm_mission.mission.streams import planner_stream
from swarm_mission.planning.params import params_from_config
from swarm_mission.protocol import tunnel


class AgentCore(StartUpRules, TransitRules, SharingRules, SequenceRules):
    """The facade: the state, the way in (``feed``), the queries the shell makes, the state machine
    and reporting; the phase handlers are its parts' (agent/core_startup.py, core_transit.py,
    core_sharing.py)."""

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
        self.planner_memory = None  # the planner's memory between decisions (a restart begins afresh)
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
        self.arm_retry = ArmRetry(cfg.agent.arm_ready_timeout_s)  # fed by ArmRefused / StatusText
        self.speed_command = SpeedCommand()
        self.leg_speeds = LegSpeeds(cfg.mission.speed)
        self._init_sequence()  # decisions due at one instant go in a sequence (agent/core_sequence.py)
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
                               warm_start=self.warm_start, memory=self.planner_memory)

    @property
    def raw_clock_ms(self) -> int | None:
        return self.tracker.clock.raw_ms

    # ===================================================================== the state machine

    def _step(self, event) -> None:
        if self.finished:
            return
        self.state, actions = sm.step(self.state, event)
        for action in actions:
            self._execute(action)
        self._sequence_upkeep()
        self._announce_decision()

    def _execute(self, action) -> None:
        C = sm.Command
        if isinstance(action, sm.LogTransition):
            self._on_transition(action)
        elif isinstance(action, sm.SetMode):
            self._out.append(Command(C.SET_GUIDED, mode=action.mode))
        elif isinstance(action, sm.Arm):  # the window left: none after a final refusal
            self._out.append(self._arm_command(self.arm_retry.last_s))
        elif isinstance(action, sm.Takeoff):
            self._takeoff(action.altitude_m)
        elif isinstance(action, sm.StartPlanning):
            self._begin_plan(action.request_id, action.first)  # now, or after the peers ahead (core_sequence)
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
        clock meanwhile (sitl_stub's lockstep); a real autopilot forwards or ignores it. Waiting for
        peers ahead in the sequence is inside a decision only once they have all arrived: before
        that, their legs must go on (agent/core_sequence.py)."""
        deciding = self.state.phase in DECIDING_PHASES and not self.finished and (self.turn is None or self.turn.holding)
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
        return self._actions_of(self._note, text)

    def _actions_of(self, rule, *args) -> list:
        """The actions ``rule(*args)`` emits, apart from those of the event being handled."""
        saved, self._out = self._out, []
        try:
            rule(*args)
            return self._out
        finally:
            self._out = saved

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
        s.sequence = self.sequence.as_dict()
        return s


_HANDLERS = {
    Connected: AgentCore._on_connected, ConnectAborted: AgentCore._on_connect_aborted,
    AutopilotNotReady: AgentCore._on_not_ready, SpeedCommanded: AgentCore._on_speed_commanded,
    StatusText: AgentCore._on_status_text, ArmRefused: AgentCore._on_arm_refused,
    ArmRetryDue: AgentCore._on_arm_retry_due,
    AutopilotHeartbeat: AgentCore._on_heartbeat, PositionFix: AgentCore._on_fix, LandedState: AgentCore._on_landed_state,
    NamedFloat: AgentCore._on_named_float, NamedInt: AgentCore._on_named_int,
    SwarmNamedInt: AgentCore._on_swarm_named_int, TunnelReceived: AgentCore._on_tunnel,
    TurnHoldDue: AgentCore._on_turn_hold_due,
    LinkSilence: AgentCore._on_silence, PlanComputed: AgentCore._on_plan_computed, PlanError: AgentCore._on_plan_error,
}
