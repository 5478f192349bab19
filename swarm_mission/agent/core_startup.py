"""The agent core's start-up rules (pure; a part of ``AgentCore``, agent/core.py): connecting, the
autopilot that never finishes booting, the heartbeat's mode and armed bit, the watchdog's verdict,
the refused-ARM back-off (issue 14; agent.arming.ArmRetry), the takeoff and its deadline, and the
start barrier that lets the swarm leave together."""

from __future__ import annotations

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.core_events import (READY_NAME, READY_PERIOD_MS, TURN_NAME, WATCHDOG_MIN_WALL_S, ArmRefused,
                                             ArmRetryDue, AutopilotHeartbeat, AutopilotNotReady, Command,
                                             ConnectAborted, Connected, LandedState, LinkSilence, RetryArm,
                                             SendReady, StatusText, SwarmNamedInt)
from swarm_mission.agent.tracking import IN_AIR, LANDING, ON_GROUND, TAKEOFF


class StartUpRules:
    """``AgentCore``'s connect, heartbeat, arming, takeoff and start-barrier handlers (its state is
    the core's: ``connected``, ``last_mode``/``last_armed``, ``link_lost``, ``arm_retry``,
    ``takeoff_*``, ``barrier_*``, ``peers_ready``)."""

    # ===================================================================== connecting, heartbeat, watchdog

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
        self._finish(False, f"stopped while waiting for {e.waiting_for}" if e.waiting_for
                     else "stopped before the vehicle answered")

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

    def _on_silence(self, e: LinkSilence) -> None:
        timeout = self.agent_cfg.link_timeout_s
        if self.connected and not self.link_lost and e.silent_s > timeout and e.wall_s > WATCHDOG_MIN_WALL_S:
            self.link_lost = True
            self.summary.link_losses += 1
            self._note(f"autopilot silent for {e.silent_s:.2f} s (timeout {timeout:g} s): link lost "
                       f"({e.wall_s:.2f} s of wall at {e.rate:.3g}x)")
            self._step(sm.LinkLost())

    # ===================================================================== arming (issue 14)

    @property
    def arming(self) -> bool:
        return self.state.phase is sm.Phase.ARMING and not self.finished

    def _arm_command(self, now_s: float | None) -> Command:
        """One ARM attempt, waiting for the position estimate at most what is left of the window."""
        return Command(sm.Command.ARM, ready_wait_s=self.arm_retry.window_left(now_s))

    def _on_status_text(self, e: StatusText) -> None:
        if self.arming:  # "Arm: ..." / "PreArm: ..." say why an ARM is refused; other texts are not ours
            self.arm_retry.reason(e.text)

    def _on_arm_refused(self, e: ArmRefused) -> None:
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
            self._note(f"MAV_CMD_COMPONENT_ARM_DISARM rejected: {result} "
                       f"(refusal {retry.refusals}, after the {retry.give_up_after_s:g} s window)")
            self._step(sm.CommandRejected(sm.Command.ARM, result))
            return
        if first:
            self._note(f"arm refused ({retry.describe() or e.result_name}): retrying for up to "
                       f"{retry.give_up_after_s:g} s of autopilot time")
        self._out.append(RetryArm(wait))

    def _on_arm_retry_due(self, e: ArmRetryDue) -> None:
        if self.arming:  # not after a stop request or another ending during the back-off
            self.arm_retry.attempt(e.autopilot_s)
            self._out.append(self._arm_command(e.autopilot_s))

    # ===================================================================== takeoff, start barrier

    def takeoff(self, altitude_m: float) -> list:
        """The Takeoff action's effect, as actions (also for tests of the fence's send path)."""
        return self._actions_of(self._takeoff, altitude_m)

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
        if e.name == TURN_NAME:
            return self._on_turn_announced(e.sender, e.value)  # the decision sequence (core_sequence)
        if e.name == READY_NAME and e.value >= 1:
            self.peers_ready.add(e.sender)
