"""The agent core's start-up rules (pure; a part of ``AgentCore``, agent/core.py): the heartbeat's
mode and armed bit, the watchdog's verdict, the refused-ARM back-off (agent.arming.ArmRetry), the
takeoff and its deadline, and the start barrier that lets the swarm leave together."""

from __future__ import annotations

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.arming import ArmRetry
from swarm_mission.agent.core_events import (READY_PERIOD_MS, WATCHDOG_MIN_WALL_S, ArmRefused, ArmRetryDue,
                                             AutopilotHeartbeat, Command, Connected, LandedState, LinkSilence,
                                             RetryArm, SendReady, StatusText)
from swarm_mission.agent.core_state import (AutopilotState, BarrierState, ClimbState, Effects, MissionStatus,
                                            ResumeState, Settings)
from swarm_mission.agent.tracking import IN_AIR, LANDING, ON_GROUND, TAKEOFF


class StartUpRules:
    """Connect, heartbeat, watchdog, arming, takeoff and start-barrier rules.

    Reads ``settings``, ``mission``, ``resume`` (an ending under way). Writes ``tracker`` (the
    landed state; otherwise it reads position, altitudes, the clock), ``autopilot``, ``arm_retry``,
    ``climb``, ``barrier`` and ``summary.link_losses``. Sends through ``targets`` (the climb target
    of a vehicle already airborne; a new mode, for V's GUIDED session) and ``fx``. (``READS``,
    ``WRITES``, ``CALLS``: the constructor's arguments, checked in tests/agent/test_core_parts.py.)"""

    READS = ("settings", "mission", "resume")
    WRITES = ("tracker", "autopilot", "arm_retry", "climb", "barrier", "summary")  # tracker: the landed state
    CALLS = ("targets", "fx")

    def __init__(self, settings: Settings, mission: MissionStatus, resume: ResumeState, tracker,
                 autopilot: AutopilotState, arm_retry: ArmRetry, climb: ClimbState, barrier: BarrierState,
                 summary, targets, fx: Effects):
        self.settings, self.mission, self.resume, self.tracker = settings, mission, resume, tracker
        self.autopilot, self.arm_retry, self.climb, self.barrier = autopilot, arm_retry, climb, barrier
        self.summary, self.targets, self.fx = summary, targets, fx

    # ===================================================================== connecting, heartbeat, watchdog

    def on_connected(self, e: Connected) -> None:
        ap, fx = self.autopilot, self.fx
        airborne = self.tracker.airborne(e.armed, min(0.5, 0.5 * self.settings.rules.altitude_m))
        ap.last_mode, ap.last_armed, ap.connected = e.mode, e.armed, True
        self.targets.mode_seen(e.mode)
        fx.note(f"connected: {e.mode}, {'armed' if e.armed else 'disarmed'}, "
                f"{'airborne' if airborne else 'on the ground'}")
        fx.step(sm.HeartbeatSeen(e.mode, e.armed, airborne))
        ending = self.resume.replayed_ending
        if ending is not None and not self.mission.finished:  # the mission was ending when we went down: end again
            if ending.get("why") == sm.EndingReason.T_MAX.value:  # the journal's EndingReason, not its words
                fx.step(sm.MissionTimeUp())
            else:
                fx.step(sm.PeerFoundReceived(int(ending.get("by") or 0), tuple(ending.get("pos") or (0.0, 0.0))))

    def on_heartbeat(self, e: AutopilotHeartbeat) -> None:
        ap, fx = self.autopilot, self.fx
        if not ap.connected:
            return
        if ap.link_lost:
            ap.link_lost = False
            ap.last_mode, ap.last_armed = e.mode, e.armed
            self.targets.mode_seen(e.mode)
            fx.note(f"autopilot link restored ({e.mode}, {'armed' if e.armed else 'disarmed'})")
            fx.step(sm.LinkRestored(e.mode, e.armed))
            return
        if e.mode != ap.last_mode:
            ap.last_mode = e.mode
            self.targets.mode_seen(e.mode)  # a new GUIDED session needs V again
            fx.step(sm.ModeChanged(e.mode))
        if e.armed != ap.last_armed:
            ap.last_armed = e.armed
            fx.step(sm.Armed() if e.armed else sm.Disarmed())

    def on_landed_state(self, e: LandedState) -> None:
        previous = self.tracker.extended_state(e.landed_state)
        if self.autopilot.connected and e.landed_state == ON_GROUND and previous in (IN_AIR, LANDING, TAKEOFF):
            self.fx.step(sm.Landed())

    def silence_counts(self, silent_s: float) -> bool:
        """Whether a measured silence is worth a ``LinkSilence`` event (the shell's watchdog asks)."""
        ap = self.autopilot
        return ap.connected and not ap.link_lost and silent_s > self.settings.agent.link_timeout_s

    def on_silence(self, e: LinkSilence) -> None:
        timeout = self.settings.agent.link_timeout_s
        if self.silence_counts(e.silent_s) and e.wall_s > WATCHDOG_MIN_WALL_S:
            self.autopilot.link_lost = True
            self.summary.link_losses += 1
            self.fx.note(f"autopilot silent for {e.silent_s:.2f} s (timeout {timeout:g} s): link lost "
                         f"({e.wall_s:.2f} s of wall at {e.rate:.3g}x)")
            self.fx.step(sm.LinkLost())

    # ===================================================================== arming

    @property
    def arming(self) -> bool:
        return self.mission.state.phase is sm.Phase.ARMING and not self.mission.finished

    def arm_command(self, now_s: float | None) -> Command:
        """One ARM attempt, waiting for the position estimate at most what is left of the window."""
        return Command(sm.Command.ARM, ready_wait_s=self.arm_retry.window_left(now_s))

    def on_status_text(self, e: StatusText) -> None:
        if self.arming:  # "Arm: ..." / "PreArm: ..." say why an ARM is refused; other texts are not ours
            self.arm_retry.reason(e.text)

    def on_arm_refused(self, e: ArmRefused) -> None:
        """Back off and try again within ``agent.arm_ready_timeout_s`` from the first attempt; after
        it the refusal is final: the state machine's CommandRejected, naming the reasons seen."""
        if not self.arming:
            return
        retry = self.arm_retry
        retry.attempt(e.autopilot_s if e.attempt_s is None else e.attempt_s)
        first = retry.refusals == 0
        wait = retry.refused(e.autopilot_s)
        if wait is None:
            result = f"{e.result_name}: {retry.describe()}" if retry.reasons else e.result_name
            self.fx.note(f"MAV_CMD_COMPONENT_ARM_DISARM rejected: {result} "
                         f"(refusal {retry.refusals}, after the {retry.give_up_after_s:g} s window)")
            self.fx.step(sm.CommandRejected(sm.Command.ARM, result))
            return
        if first:
            self.fx.note(f"arm refused ({retry.describe() or e.result_name}): retrying for up to "
                         f"{retry.give_up_after_s:g} s of autopilot time")
        self.fx.emit(RetryArm(wait))

    def on_arm_retry_due(self, e: ArmRetryDue) -> None:
        if self.arming:  # not after a stop request or another ending during the back-off
            self.arm_retry.attempt(e.autopilot_s)
            self.fx.emit(self.arm_command(e.autopilot_s))

    # ===================================================================== takeoff, start barrier

    def takeoff(self, altitude_m: float) -> None:
        """NAV_TAKEOFF from the ground; a climb with a position target when already airborne
        (ArduPilot refuses a takeoff in the air). The deadline: ``agent.takeoff_timeout_s`` of
        autopilot time."""
        tracker = self.tracker
        position = tracker.position()
        here = position or tracker.frame.geo_to_arena(tracker.frame.origin)[:2]
        self.climb.rel_alt = tracker.relative_altitude_of(here[0], here[1], altitude_m)
        wait_ms = int(self.settings.agent.takeoff_timeout_s * 1000)
        self.climb.deadline_ms = (tracker.clock.now_ms or 0) + wait_ms
        airborne = tracker.airborne(bool(self.autopilot.last_armed), min(0.5, 0.5 * altitude_m))
        if airborne and position is not None:
            self.targets.send_to((position[0], position[1], altitude_m))
            return
        self.fx.emit(Command(sm.Command.TAKEOFF, altitude_m=self.climb.rel_alt))

    def at_fix(self, phase: sm.Phase, now_ms: int, wall_s: float) -> None:
        """At each position fix (``phase`` as it was before it): the takeoff's tolerance, the
        barrier, the deadline."""
        climb = self.climb
        if phase is not sm.Phase.TAKING_OFF or climb.rel_alt is None:
            return
        rel = self.tracker.relative_alt_m
        tolerance = max(0.05, 0.05 * self.settings.rules.altitude_m)  # the takeoff tolerance
        if rel is not None and abs(rel - climb.rel_alt) <= tolerance:
            if self.start_barrier_passed(now_ms, wall_s):
                climb.rel_alt = climb.deadline_ms = None
                self.fx.step(sm.ReachedAltitude())
        elif climb.deadline_ms is not None and now_ms >= climb.deadline_ms:
            climb.rel_alt = climb.deadline_ms = None
            self.fx.step(sm.CommandTimedOut(sm.Command.TAKEOFF))

    def start_barrier_passed(self, now_ms: int, wall: float) -> bool:
        """The swarm starts together, as the fast simulator's robots all leave at t = 0: at its layer an
        agent announces READY on the swarm link and holds until every peer (``mission.robots`` − 1)
        is heard ready or searching, or ``agent.start_barrier_s`` has passed on the autopilot's clock
        and on the wall (the later of the two).
        Without it each mission started at its own agent's takeoff, spread by the agents' start-up
        (up to ~4 s of sim time at 10x on a loaded machine) and the climbs to different layers."""
        agent, b, fx = self.settings.agent, self.barrier, self.fx
        wait_ms = int(agent.start_barrier_s * 1000)
        others = self.settings.mission.robots - 1
        if wait_ms <= 0 or others <= 0 or self.tracker.started:
            return True
        if b.since_ms is None:
            b.since_ms, b.since_wall = now_ms, wall
            fx.note(f"at altitude: waiting up to {agent.start_barrier_s:g} s for {others} peers")
        if b.ready_sent_ms is None or now_ms - b.ready_sent_ms >= READY_PERIOD_MS:
            b.ready_sent_ms = now_ms
            fx.emit(SendReady(now_ms & 0xFFFFFFFF))
        ready = len(b.peers_ready - {self.settings.sysid})
        if ready >= others:
            fx.note(f"start: all {others} peers ready after {(now_ms - b.since_ms) / 1000:.2f} s")
            return True
        # gives up on missing peers after start_barrier_s of autopilot time *and* of wall: their start-up
        # (an interpreter importing numpy, connecting, arming, climbing) is wall-bound, so at 20x 5 s of
        # autopilot time is 0.25 s of wall, and on a loaded host the swarm left up to 2.8 s (sim) apart
        if now_ms - b.since_ms >= wait_ms and wall - b.since_wall >= wait_ms / 1000:
            waited = (now_ms - b.since_ms) / 1000
            fx.note(f"start: {ready} of {others} peers ready after {waited:.2f} s")
            return True
        return False

    def peer_ready(self, sender: int, value: int) -> None:
        """A peer's SWREADY on the swarm link."""
        if value >= 1:
            self.barrier.peers_ready.add(sender)
