"""The agent core's transit rules (pure; parts of ``AgentCore``, agent/core.py): what runs on the
autopilot clock at each position fix (arrival and re-sends, the mission clock, peer expiry), the
planner's results, the waypoint, and — in ``TargetSender`` — the fenced position target and the
mission speed V (commanded once per GUIDED session, each leg judged)."""

from __future__ import annotations

import math

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.core_events import CommandSpeed, PlanComputed, PlanError, SendTarget, SpeedCommanded
from swarm_mission.agent.core_state import Effects, MissionStatus, Settings, TargetState, TransitState
from swarm_mission.agent.speed import LegSpeeds, SpeedCommand
from swarm_mission.agent.tracking import TargetProgress
from swarm_mission.mission.fence import clamp_to_geofence
from swarm_mission.mission.legs import make_leg, min_leg_ms


class TargetSender:
    """Every position target leaves through here, fenced; V follows a GUIDED session's first.

    Reads ``settings``, ``tracker`` (arena → WGS84). Writes ``aim``, ``speed_command`` and
    ``summary.targets_sent`` / ``geofence_adjusted``. Emits through ``fx``."""

    READS = ("settings", "tracker")
    WRITES = ("aim", "speed_command", "summary")
    CALLS = ("fx",)

    def __init__(self, settings: Settings, tracker, aim: TargetState, speed_command: SpeedCommand, summary,
                 fx: Effects):
        self.settings, self.tracker, self.aim = settings, tracker, aim
        self.speed_command, self.summary, self.fx = speed_command, summary, fx

    def fenced(self, x: float, y: float, alt: float, fallback=None):
        """The fence (mission.fence: arena box less the margin, altitude limits); adjustments are counted."""
        a = self.settings.agent
        fenced = clamp_to_geofence(x, y, alt, self.settings.config.world.arena, a.altitude_min_m, a.altitude_max_m,
                                   fallback=fallback, margin=a.geofence_margin_m)
        if fenced.adjusted:
            self.summary.geofence_adjusted += 1
            self.fx.note(f"geofence: {fenced.reason}")
        return fenced

    def send_to(self, target: tuple[float, float, float]) -> None:
        self.aim.target = target
        self.send()

    def send(self) -> None:
        """Send the current target (again), fenced."""
        aim = self.aim
        if aim.target is None:
            return
        fenced = self.fenced(*aim.target, fallback=aim.last_sent)
        aim.target = aim.last_sent = (fenced.x, fenced.y, fenced.alt)
        self.fx.emit(SendTarget(*self.tracker.global_target(*aim.target)))
        self.summary.targets_sent += 1
        if self.speed_command.target_sent():  # V after the GUIDED session's first target (agent.speed)
            self.fx.emit(CommandSpeed(self.settings.mission.speed))

    def mode_seen(self, mode: str) -> None:
        self.speed_command.mode_seen(mode)  # a new GUIDED session needs V again

    def on_speed_commanded(self, e: SpeedCommanded) -> None:
        v = self.settings.mission.speed
        if e.refused is None:
            self.fx.note(f"speed commanded: V = {v:g} m/s (GUIDED session {self.speed_command.session})")
        else:  # refused or lost: the next target tries again
            self.speed_command.failed()
            self.fx.note(f"speed V = {v:g} m/s not commanded: {e.refused}")


class TransitRules:
    """Arrival, re-sends, the mission clock, peer expiry, planner results and waypoints.

    Reads ``settings``, ``mission``, ``tracker``, ``aim`` (a new waypoint's fallback: the target
    before it; ``targets`` writes it). Writes ``leg``,
    ``leg_speeds``, ``planning`` (the times), ``peers`` (expiry) and ``summary.waypoints`` /
    ``waypoint_resends`` / ``escapes`` / ``peak_legs``. Sends through ``targets``, broadcasts through ``sharing``
    (``broadcast_own``), tells ``sequence`` of arrivals, plans and the clock; emits through ``fx``."""

    READS = ("settings", "mission", "tracker", "aim")
    WRITES = ("leg", "leg_speeds", "planning", "peers", "summary")
    CALLS = ("targets", "sharing", "sequence", "fx")

    def __init__(self, settings: Settings, mission: MissionStatus, tracker, leg: TransitState, aim: TargetState,
                 leg_speeds: LegSpeeds, planning, peers, summary, targets: TargetSender, sharing, sequence,
                 fx: Effects):
        self.settings, self.mission, self.tracker, self.leg, self.aim = settings, mission, tracker, leg, aim
        self.leg_speeds, self.planning, self.peers, self.summary = leg_speeds, planning, peers, summary
        self.targets, self.sharing, self.sequence, self.fx = targets, sharing, sequence, fx

    # ===================================================================== fixes, the autopilot clock

    def flown_speed(self, vn_cms: int, ve_cms: int) -> None:
        """A fix's ground speed: the leg's flown speed while in TRANSIT."""
        if self.mission.state.phase is sm.Phase.TRANSIT:
            self.leg_speeds.sample(math.hypot(vn_cms, ve_cms) / 100.0)

    def at_fix(self, phase: sm.Phase, now_ms: int) -> None:
        """At each position fix (``phase`` as it was before it): arrival or a re-send, then the
        mission clock (T_max is the table's), peer expiry and the sequence's deadlines."""
        fx = self.fx
        if phase is sm.Phase.TRANSIT and self.leg.progress is not None:
            outcome = self.leg.progress.update(self.tracker.position(), now_ms)
            if outcome == "arrived":
                self.leg_flown()
                self.sequence.leg_arrived()  # the next decision is on the nominal clock
                fx.step(sm.ArrivedAtWaypoint())
            elif outcome == "resend":
                self.summary.waypoint_resends += 1
                self.targets.send()
        if self.tracker.started and not self.mission.finished:
            t = self.tracker.mission_time()
            if phase in sm.SEARCHING | {sm.Phase.OPERATOR_CONTROL, sm.Phase.LINK_LOST_HOLD}:
                fx.step(sm.ClockAdvanced(t))  # T_max is the table's rule
            for vehicle in self.peers.expire(t):
                fx.note(f"peer {vehicle} silent for {self.peers.timeout_s:g} s: its plan no longer counts")
            self.sequence.tick(t)

    # ===================================================================== planning

    def on_plan_computed(self, e: PlanComputed) -> None:
        plan, leg = e.plan, self.leg
        self.planning.add(plan.timings_ms.get("total", math.nan), plan.first_decision, e.cpu_ms,
                          getattr(plan, "samples_used", None))
        if not plan.first_decision:  # an observer may draw the GP (optional: on_model)
            self.fx.observe("on_model", self.settings.sysid, e.inputs.mission_time, e.inputs.X, e.inputs.y,
                            plan.hyper)
        self.summary.escapes += int(getattr(plan, "escaped", False))  # planner.optimizer = "algorithm1-escape"
        self.summary.peak_legs += int(getattr(plan, "optimizer", "") == "peak")  # planner.optimizer = "robust"
        leg.warm_start = plan.hyper
        leg.planner_memory = getattr(plan, "memory", None)  # planner.optimizer = "robust" (planning/robust.py)
        leg.last_plan = plan
        self.sequence.plan_made(e.inputs.position)  # the planned leg's start: the schedule's duration
        leg.last_plan_peers = sorted(p.vehicle for p in e.inputs.peer_plans)
        self.fx.step(sm.PlanReady(plan.waypoint, e.request_id))

    def on_plan_error(self, e: PlanError) -> None:
        self.fx.step(sm.PlanFailed(e.request_id, e.reason))

    # ===================================================================== waypoints

    def send_waypoint(self, waypoint, altitude_m: float) -> None:
        m, leg = self.settings.mission, self.leg
        fenced = self.targets.fenced(waypoint[0], waypoint[1], altitude_m, fallback=self.aim.target)
        leg_start = self.tracker.position() or fenced.point
        now_ms = self.tracker.clock.now_ms or 0
        # a leg lasts at least one sensor period (mission.legs): the fast simulator's rule
        leg.progress = TargetProgress(fenced.point, now_ms, self.settings.acceptance_m,
                                      int(self.settings.agent.waypoint_resend_s * 1000),
                                      min_leg_ms=min_leg_ms(m.sensor_rate))
        self.targets.send_to((fenced.x, fenced.y, fenced.alt))
        self.summary.waypoints += 1
        self.leg_speeds.start_leg(leg.decisions, math.dist(leg_start, fenced.point))
        t = self.tracker.mission_time()
        number = leg.decisions
        leg.decisions += 1
        next_s = self.sequence.schedule_next(fenced.point)  # our next decision on the nominal clock
        self.sharing.broadcast_own(leg_start, fenced.point, plan_record=dict(n=number, wp=list(fenced.point),
                                                                             ls=list(leg_start), t=t,
                                                                             peers=list(leg.last_plan_peers)),
                                   next_s=next_s)
        self.fx.journal("sync")
        self.fx.observe("on_plan", self.settings.sysid, t, leg_start, leg.last_plan,
                        make_leg(leg_start, fenced.point, t, m.speed))

    def leg_flown(self) -> None:
        leg = self.leg_speeds.end_leg()
        if leg is not None and leg.off:
            v = self.leg_speeds.v
            self.fx.note(f"leg {leg.index} flown at {leg.vmax_m_s:.2f} m/s, V = {v:g} m/s "
                         f"({(leg.vmax_m_s / v - 1) * 100:+.0f} %, over {self.leg_speeds.tolerance:.0%} off)")
