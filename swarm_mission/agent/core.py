"""The agent core (pure): one vehicle's mission as ``feed(event) -> actions``.

``AgentCore`` holds everything the agent knows — the tracker (Kalman filter and the one boot-clock
rule), the observation set, the peer table, the state machine's state, the summary — and turns
what the shell hears (autopilot messages as numbers, tunnel events, planner results, the
watchdog's silence, a stop request) into actions for the shell to carry out (MAVLink sends,
commands, broadcasts, journal records, observer calls, planning). No asyncio, no sockets, no
clock of its own: every time comes in an event (the autopilot's ``time_boot_ms``; the wall,
for the start barrier's floor, as ``PositionFix.wall_s``).

Rules kept (each ends in a state-machine event): the takeoff tolerance and deadline
(``ReachedAltitude`` / ``CommandTimedOut(TAKEOFF)``), the start barrier (``ReachedAltitude`` only
once the swarm is ready), arrival and re-sends of a waypoint (``ArrivedAtWaypoint``), the mission
clock (``ClockAdvanced``: T_max is the table's), peer expiry, the watchdog's verdict
(``LinkLost``), the detector (``SourceDetected``); the firmware's start-up and speed rules: the
mission fails when the autopilot never finishes booting (``AutopilotNotReady``), V is commanded
once per GUIDED session after its first target (``CommandSpeed``, agent.speed.SpeedCommand), each
leg's flown speed is judged against V (agent.speed.LegSpeeds), and the refused-ARM back-off
(``ArmRefused`` -> ``RetryArm`` or ``CommandRejected(ARM)``, with the reasons from ``StatusText``;
agent.arming.ArmRetry). The phase rules — T_max, the stop policy, the ending, its journal record
and the final broadcast — are the state machine's (``state_machine``).

The rules by phase are parts the core composes, each handed in its constructor only the state
pieces it reads and writes (agent/core_state.py) and ``Effects``, the one way out:
``StartUpRules`` (agent/core_startup.py: heartbeat, watchdog, arming, takeoff, start barrier),
``TransitRules`` and ``TargetSender`` (agent/core_transit.py: fixes and the autopilot clock,
planning results, waypoints; the fenced target and V), ``SharingRules`` (agent/core_sharing.py:
samples, detector, tunnel in, broadcasts), ``SequenceRules`` (agent/core_sequence.py: decisions
due at one instant go in a sequence, as in the paper's simulation). The facade keeps the way in,
the state machine, the ending and reporting. The events and actions are agent/core_events.py,
re-exported here.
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
from swarm_mission.agent.core_sequence import SequenceRules, SequenceState
from swarm_mission.agent.core_sharing import SharingRules
from swarm_mission.agent.core_startup import StartUpRules
from swarm_mission.agent.core_state import (AutopilotState, BarrierState, ClimbState, Effects, MissionStatus,
                                            ResumeState, Settings, SharingState, TargetState, TransitState)
from swarm_mission.agent.core_transit import TargetSender, TransitRules
from swarm_mission.agent.journal import JournalState
from swarm_mission.agent.speed import LegSpeeds, SpeedCommand
from swarm_mission.agent.summary import AgentSummary, PlanningTimes
from swarm_mission.agent.tracking import VehicleTracker
from swarm_mission.estimation.kalman import KalmanSettings
from swarm_mission.geo import arena_frame
from swarm_mission.mission.decision import DecisionInputs, decision_inputs
from swarm_mission.mission.observations import ObservationSet
from swarm_mission.mission.peers import PeerTable
from swarm_mission.mission.streams import planner_stream
from swarm_mission.planning.params import params_from_config
from swarm_mission.protocol import tunnel


def _through(part: str, name: str, doc: str = "") -> property:
    """A core attribute that is a field of one of its state pieces (read, and for tests and the
    shell's fuzzing, written)."""
    return property(lambda self: getattr(getattr(self, part), name),
                    lambda self, value: setattr(getattr(self, part), name, value), doc=doc)


class AgentCore:
    """The facade: the state pieces, the rules composed over them, the way in (``feed``), the
    queries the shell makes, the state machine and reporting."""

    def __init__(self, config, sysid: int, fan_position: int | None = None):
        self.config = cfg = config
        self.agent_cfg = cfg.agent
        self.sysid = sysid
        self.fan_position = fan_position or sysid  # the place in the first-decision fan, not an identity
        self.params = params_from_config(cfg)
        self.rules = sm.rules_from_config(cfg.agent, sysid, cfg.mission.t_max)
        self.frame = arena_frame(cfg.geo.origin_lat, cfg.geo.origin_lon, cfg.geo.origin_alt)
        self.tracker = tracker = VehicleTracker(sysid, self.frame, KalmanSettings.from_agent_config(cfg.agent))
        self.obs = ObservationSet(sysid)
        self.peers = PeerTable(sysid, cfg.agent.peer_timeout_s)
        self.rng = planner_stream(cfg.mission.seed, self.fan_position)  # the fast simulator's stream for this robot
        self.summary = summary = AgentSummary(sysid=sysid)
        self.planning = PlanningTimes()
        self.transitions: list[tuple[float, str, str, str]] = []
        self.deciding = False  # announced DECIDING = 1 and not yet 0
        # the state, in the pieces the rules are handed (agent/core_state.py)
        self.settings = settings = Settings(
            cfg, sysid, self.rules, cfg.agent.acceptance_radius_m or 0.05 * cfg.mission.speed * cfg.mission.horizon,
            PLAUSIBLE_SIGNAL_FACTOR * cfg.planner.max_signal)
        self.mission = mission = MissionStatus(sm.initial_state(self.rules))
        self.autopilot = AutopilotState()
        self.climb = ClimbState()
        self.barrier = BarrierState()
        self.aim = TargetState()
        self.leg = TransitState()
        self.shared = SharingState()
        self.seq = SequenceState()
        self.resume = ResumeState()
        self.arm_retry = ArmRetry(cfg.agent.arm_ready_timeout_s)  # fed by ArmRefused / StatusText (agent/arming.py)
        self.speed_command = SpeedCommand()  # V once per GUIDED session (agent/speed.py)
        self.leg_speeds = LegSpeeds(cfg.mission.speed)
        self.fx = fx = Effects(sysid, tracker, summary, lambda event: self._step(event))
        # the rules by phase, each handed what it reads and writes
        self.sequence = SequenceRules(settings, mission, tracker, self.peers, self.seq, fx,
                                      lambda: self._announce_decision())
        self.sharing = SharingRules(settings, mission, tracker, self.shared, self.obs, self.peers, self.barrier,
                                    summary, self.sequence, fx)
        self.targets = TargetSender(settings, tracker, self.aim, self.speed_command, summary, fx)
        self.transit = TransitRules(settings, mission, tracker, self.leg, self.aim, self.leg_speeds, self.planning,
                                    self.peers, summary, self.targets, self.sharing, self.sequence, fx)
        self.startup = StartUpRules(settings, mission, self.resume, tracker, self.autopilot, self.arm_retry,
                                    self.climb, self.barrier, summary, self.targets, fx)
        st, tr, sh, sq = self.startup, self.transit, self.sharing, self.sequence
        self._handlers = {
            Connected: st.on_connected, ConnectAborted: self._on_connect_aborted, AutopilotNotReady: self._on_not_ready,
            SpeedCommanded: self.targets.on_speed_commanded, StatusText: st.on_status_text,
            ArmRefused: st.on_arm_refused, ArmRetryDue: st.on_arm_retry_due, AutopilotHeartbeat: st.on_heartbeat,
            PositionFix: self._on_fix, LandedState: st.on_landed_state, NamedFloat: sh.on_named_float,
            NamedInt: sh.on_named_int, SwarmNamedInt: self._on_swarm_named_int, TunnelReceived: sh.on_tunnel,
            TurnHoldDue: sq.on_turn_hold_due, LinkSilence: st.on_silence, PlanComputed: tr.on_plan_computed,
            PlanError: tr.on_plan_error,
        }

    # the pieces' fields under the names the shell and the tests read
    state = _through("mission", "state")
    finished = _through("mission", "finished")
    journaling = _through("fx", "journaling")
    connected = _through("autopilot", "connected")
    link_lost = _through("autopilot", "link_lost")
    last_mode = _through("autopilot", "last_mode")
    last_armed = _through("autopilot", "last_armed")
    target = _through("aim", "target")
    decisions = _through("leg", "decisions")
    progress = _through("leg", "progress")
    last_plan = _through("leg", "last_plan")
    resumed = _through("resume", "resumed")
    decision_s = _through("seq", "decision_s")
    next_s = _through("seq", "next_s")
    peer_next_s = _through("seq", "peer_next_s")
    plan_position = _through("seq", "plan_position")

    # ===================================================================== the way in

    def feed(self, event) -> list:
        """One event in, the actions it calls for out (in order)."""
        fx = self.fx
        fx.out = []
        handler = self._handlers.get(type(event))
        if handler is not None:  # telemetry is still tracked after the end; the state machine is not fed
            handler(event)
        else:  # a state-machine event (CommandRejected, CommandTimedOut, StopRequested, ...)
            self._step(event)
        out, fx.out = fx.out, []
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
        self.leg.decisions = journal.decisions
        self.shared.batch = tunnel.next_batch_id(journal.last_batch) if journal.last_batch is not None else 0
        if journal.mission_start_ms is not None:
            self.tracker.start_mission(journal.mission_start_ms)
        if journal.last_waypoint is not None:
            self.aim.target = (*journal.last_waypoint, self.rules.altitude_m)
        self.resume.replayed_ending = journal.ending
        self.resume.resumed = not journal.empty
        return False

    # ===================================================================== events the facade routes

    def _on_fix(self, e: PositionFix) -> None:
        if not self.tracker.position_fix(e.time_boot_ms, e.lat_e7, e.lon_e7, e.alt_mm, e.relative_alt_mm,
                                         e.vn_cms, e.ve_cms):
            return
        self.transit.flown_speed(e.vn_cms, e.ve_cms)
        phase, now_ms = self.state.phase, self.tracker.clock.now_ms  # everything on the autopilot clock
        self.startup.at_fix(phase, now_ms, e.wall_s)  # the takeoff, the start barrier
        self.transit.at_fix(phase, now_ms)  # arrival, re-send, T_max's clock, peer expiry, the sequence
        self._observe_position()

    def _observe_position(self) -> None:
        """Once the search is over (or not flying it: an ending under way, the return, the landing,
        a link-loss hold), where the vehicle is at this fix (``on_position``): while it searches its
        samples carry its positions, and after the find or T_max the recording follows it home."""
        if self.finished or not self.tracker.started or self.recording or self.state.phase in sm.TERMINAL:
            return
        position = self.tracker.position()
        if position is not None:
            self.fx.observe("on_position", self.sysid, self.tracker.mission_time(), position)

    def _on_swarm_named_int(self, e: SwarmNamedInt) -> None:
        if e.name == TURN_NAME:
            return self.sequence.on_turn_announced(e.sender, e.value)  # the decision sequence
        if e.name == READY_NAME:
            self.startup.peer_ready(e.sender, e.value)  # the start barrier

    def _on_connect_aborted(self, e: ConnectAborted) -> None:
        self._finish(False, f"stopped while waiting for {e.waiting_for}" if e.waiting_for
                     else "stopped before the vehicle answered")

    def _on_not_ready(self, e: AutopilotNotReady) -> None:
        # nothing that changes state before "ArduPilot Ready": a mode set earlier reverts
        self._finish(False, f"the autopilot did not finish booting within {e.timeout_s:g} s")

    # ===================================================================== queries the shell makes

    @property
    def recording(self) -> bool:
        """Samples count from the mission start until the mission starts ending."""
        return self.mission.recording(self.tracker.started)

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
                               warm_start=self.leg.warm_start, memory=self.leg.planner_memory)

    def silence_counts(self, silent_s: float) -> bool:
        """Whether the watchdog's measured silence is worth a ``LinkSilence`` event."""
        return self.startup.silence_counts(silent_s)

    @property
    def raw_clock_ms(self) -> int | None:
        return self.tracker.clock.raw_ms

    # the actions of one rule, outside an event (the shell's send path; tests of the fence)
    def takeoff(self, altitude_m: float) -> list:
        """The Takeoff action's effect, as actions."""
        return self.fx.capture(self.startup.takeoff, altitude_m)

    def send_waypoint(self, waypoint, altitude_m: float) -> list:
        """SendWaypoint's effect, as actions."""
        return self.fx.capture(self.transit.send_waypoint, waypoint, altitude_m)

    def note(self, text: str) -> list:
        """A shell's line for the summary, log and observer (a command's outcome, a stop failure)."""
        return self.fx.capture(self.fx.note, text)

    # ===================================================================== the state machine

    def _step(self, event) -> None:
        if self.finished:
            return
        self.state, actions = sm.step(self.state, event)
        for action in actions:
            self._execute(action)
        self.sequence.upkeep()
        self._announce_decision()

    def _execute(self, action) -> None:
        C, fx = sm.Command, self.fx
        if isinstance(action, sm.LogTransition):
            self._on_transition(action)
        elif isinstance(action, sm.SetMode):
            fx.emit(Command(C.SET_GUIDED, mode=action.mode))
        elif isinstance(action, sm.Arm):  # the window left: none after a final refusal
            fx.emit(self.startup.arm_command(self.arm_retry.last_s))
        elif isinstance(action, sm.Takeoff):
            self.startup.takeoff(action.altitude_m)
        elif isinstance(action, sm.StartPlanning):
            self.sequence.begin_plan(action.request_id, action.first)  # now, or after the peers ahead
        elif isinstance(action, sm.SendWaypoint):
            self.transit.send_waypoint(action.waypoint, action.altitude_m)
        elif isinstance(action, sm.BroadcastFound):
            self.sharing.broadcast_found(action.position)
        elif isinstance(action, sm.ReturnToLaunch):
            fx.emit(Command(C.RTL))
        elif isinstance(action, sm.Land):
            fx.emit(Command(C.LAND))
        elif isinstance(action, sm.StopVehicle):
            fx.note(f"stop requested: commanding {action.command.value.upper()}")
            fx.emit(StopCommand(action.command))
        elif isinstance(action, sm.JournalEnding):
            pos = list(self.summary.found_position) if self.summary.found_position else None
            fx.journal("append", "ending", reason=action.text, why=action.reason.value, by=self.summary.found_by,
                       pos=pos)
        elif isinstance(action, sm.BroadcastFinal):
            self.sharing.broadcast_final()
        elif isinstance(action, sm.MissionEnded):
            self._finish(action.success, action.reason)

    def _on_transition(self, a: sm.LogTransition) -> None:
        fx = self.fx
        t = self.tracker.mission_time()
        self.transitions.append((t, a.from_phase.value, a.to_phase.value, a.reason))
        fx.emit(Note(f"[t={t:.1f}] {a.from_phase.value} -> {a.to_phase.value}: {a.reason}"))
        if not self.tracker.started and a.to_phase in (sm.Phase.FIRST_DECISION, sm.Phase.PLANNING):
            start = self.tracker.start_mission()
            fx.journal("append", "start", ms=start)
            t = 0.0
        fx.observe("on_state", self.sysid, t, a.to_phase.value, a.reason)
        fx.emit(SendPhase(PHASE_INDEX[a.to_phase], f"{a.to_phase.value}: {a.reason}"))

    def _announce_decision(self) -> None:
        """DECIDING = 1 to our own autopilot as a decision begins (arrival, mission start), 0 once
        its waypoint is sent and its plan broadcast (protocol.decision). A simulator may hold its
        clock meanwhile (sitl_stub's lockstep); a real autopilot forwards or ignores it. Waiting for
        peers ahead in the sequence is inside a decision only once they have all arrived: before
        that, their legs must go on (agent/core_sequence.py)."""
        turn = self.seq.turn
        deciding = self.state.phase in DECIDING_PHASES and not self.finished and (turn is None or turn.holding)
        if deciding == self.deciding or not self.agent_cfg.announce_decisions:
            return
        self.deciding = deciding
        if deciding:
            self.fx.emit(SendDecision(DECIDING, self.raw_clock_ms))
        elif not self.finished:
            self.fx.emit(Broadcast(DECISION_DONE))  # behind the plan's PeerUpdate
        else:
            self.fx.emit(SendDecision(DONE, self.raw_clock_ms))

    def _finish(self, success: bool, reason: str) -> None:
        if self.finished:
            return
        fx = self.fx
        self.sharing.broadcast_final()
        self.finished = True
        if self.deciding:  # a decision the mission's end cut short
            self.deciding = False
            fx.emit(SendDecision(DONE, self.raw_clock_ms))
        self.summary.success, self.summary.reason = success, reason
        fx.journal("append", "end", success=success, reason=reason, phase=self.state.phase.value)
        fx.journal("sync")
        fx.note(f"mission over ({'success' if success else 'failure'}): {reason}")
        fx.emit(Finished())

    # ===================================================================== reporting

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
        s.sequence = self.sequence.counts.as_dict()
        return s
