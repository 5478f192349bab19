"""The agent core's transit rules (pure; a part of ``AgentCore``, agent/core.py): the position fix and
everything that runs on the autopilot clock at it (takeoff tolerance and deadline, arrival and
re-sends, the mission clock, peer expiry), the planner's results, the waypoint and its fenced
target, and the mission speed V (issue 14: commanded once per GUIDED session, each leg judged)."""

from __future__ import annotations

import math

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.core_events import (CommandSpeed, PlanComputed, PlanError, PositionFix, SendTarget,
                                             SpeedCommanded)
from swarm_mission.agent.tracking import TargetProgress
from swarm_mission.mission.fence import clamp_to_geofence
from swarm_mission.mission.legs import make_leg, min_leg_ms


class TransitRules:
    """``AgentCore``'s fix, planning, waypoint and speed handlers (its state is the core's:
    ``target``, ``progress``, ``last_plan``, ``warm_start``, ``speed_command``, ``leg_speeds``)."""

    # ===================================================================== fixes, the autopilot clock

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
                self.arrived_on_schedule = True  # the next decision is on the nominal clock (core_sequence)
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
            self._sequence_tick(t)

    # ===================================================================== planning

    def _on_plan_computed(self, e: PlanComputed) -> None:
        plan = e.plan
        self.planning.add(plan.timings_ms.get("total", math.nan), plan.first_decision, e.cpu_ms,
                          getattr(plan, "samples_used", None))
        if not plan.first_decision:  # an observer may draw the GP (optional: on_model)
            self._observe("on_model", self.sysid, e.inputs.mission_time, e.inputs.X, e.inputs.y, plan.hyper)
        self.summary.escapes += int(getattr(plan, "escaped", False))  # planner.optimizer = "algorithm1-escape"
        self.warm_start = plan.hyper
        self.planner_memory = getattr(plan, "memory", None)  # planner.optimizer = "robust" (planning/robust.py)
        self.last_plan = plan
        self.plan_position = e.inputs.position  # the planned leg's start: the schedule's duration (core_sequence)
        self.last_plan_peers = sorted(p.vehicle for p in e.inputs.peer_plans)
        self._step(sm.PlanReady(plan.waypoint, e.request_id))

    def _on_plan_error(self, e: PlanError) -> None:
        self._step(sm.PlanFailed(e.request_id, e.reason))

    # ===================================================================== waypoints and targets

    def send_waypoint(self, waypoint, altitude_m: float) -> list:
        """SendWaypoint's effect, as actions (also for tests of the fence's send path)."""
        return self._actions_of(self._send_waypoint, waypoint, altitude_m)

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
        next_s = self._schedule_next(fenced.point)  # our next decision on the nominal clock (mission.schedule)
        self._broadcast_own(leg_start, fenced.point, plan_record=dict(n=number, wp=list(fenced.point),
                                                                      ls=list(leg_start), t=t,
                                                                      peers=list(self.last_plan_peers)),
                            next_s=next_s)
        self._journal("sync")
        leg = make_leg(leg_start, fenced.point, t, self.config.mission.speed)
        self._observe("on_plan", self.sysid, t, leg_start, self.last_plan, leg)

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
