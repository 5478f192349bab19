"""The fast simulator: discrete-event, asynchronous Bayes-Swarm missions, no MAVLink.

One mission, as the event loop sees it (times in mission seconds, all events on one heap):

* ARRIVE(r, t): robot r reached its waypoint (t = 0: it is at its start). It takes the sensor
  samples of the leg just flown, plans its next waypoint with the injected planner (which takes
  no simulated time: it leaves at once, like the paper's asynchronous MATLAB simulation), and
  broadcasts the observations of its last leg and its new leg to its peers.
* DELIVER(msg, p, t): a broadcast reaches peer p, ``radio.latency_s`` after it was sent. With no
  latency it is delivered inside the sender's ARRIVE, so a peer planning at the same instant
  (simultaneous arrivals are handled in robot order) already knows it: the paper's "communication
  in a sequence among robots".
* FOUND(r, t): scheduled when a leg is planned if the leg enters the source's ε-disk: the exact
  first time along the segment (``world.detection.detection_time``), not only at waypoints.
* END(T_max).
* WAKE(r, t): with ``agent.decide_in_sequence``, a robot whose peers ahead in the schedule
  (``mission.schedule.peers_ahead``) had not planned yet when it arrived waits at its waypoint —
  as the agents do (agent/core_sequence.py) — until their plans are delivered or
  ``agent.sequence_wait_s`` has passed, then decides (this event). With the default radio it never
  waits: a plan is delivered inside its sender's ARRIVE, which comes first at a tie.

Ties at one instant go FOUND, END, DELIVER, ARRIVE, then by robot index (a touch at exactly
T_max counts as found; nobody plans at T_max). The ARRIVEs are the decision schedule of
``mission.schedule`` — each at the leg's ``legs.leg_duration`` after the last, ties by robot index
(= sysid) — which agents follow with ``agent.decide_in_sequence``. Randomness comes only
from generators spawned from ``SeedSequence(mission.seed)`` (per-robot planner and sensor
streams, one radio stream), and wall time only from the ``clock`` handed to the planner, so a
seed fixes the mission (planning-time figures aside).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from swarm_mission.config import MissionConfig
from swarm_mission.mission import streams
from swarm_mission.mission.decision import decision_inputs, take_decision
from swarm_mission.mission.fence import fence_waypoint
from swarm_mission.mission.legs import Leg, make_leg, min_leg_duration
from swarm_mission.mission.messages import PeerUpdate
from swarm_mission.mission.observations import ObservationSet
from swarm_mission.mission.peers import PeerTable
from swarm_mission.mission.schedule import TIME_DECIMALS, next_decision_time, on_grid, peers_ahead, turn
from swarm_mission.observe.base import MissionObserver, NullObserver
from swarm_mission.planning.params import params_from_config
from swarm_mission.types import Observation, Point
from swarm_mission.world import SignalField
from swarm_mission.world.detection import detection_time
from swarm_mission.world.sensing import sensor_readings
from swarm_mission.world.starts import robot_starts

from .exhaustive import LawnmowerPlanner
from .metrics import mapping_error, median, percentile, relative_completion_time, trap_step
from .result import MissionResult, RobotSummary

FOUND, END, DELIVER, ARRIVE, WAKE = 0, 1, 2, 3, 4  # tie order at one instant
MAPPING_MODES = ("swarm", "finder", "none")
GRID_SIZE = 100  # δ over a 100 × 100 grid of cell centres (10,000 points)


class Model(Protocol):
    def predict(self, points: np.ndarray) -> np.ndarray: ...


PlannerFn = Callable[..., Any]  # plan_next_waypoint's signature; returns a Plan (or None: robot done)
FitModelFn = Callable[..., Model]  # fit_model(X, y, params, warm_start=None) -> model with predict


@dataclass
class RobotState:
    index: int  # 1-based: the fan position and the system id (the same in the fast simulator)
    leg: Leg
    planner_rng: np.random.Generator
    sensor_rng: np.random.Generator
    knowledge: ObservationSet
    peers: PeerTable
    unshared: list = field(default_factory=list)  # own samples (Observations) since the last broadcast
    next_sample: int = 1  # samples are taken at k / sensor_rate, k = 1, 2, ... (the phase runs across legs)
    samples_taken: int = 0
    sampled_until: float = 0.0
    decisions: int = 0
    escapes: int = 0  # Plan.escaped decisions (planner.optimizer = "algorithm1-escape")
    peak_legs: int = 0  # decisions the robust optimizer flew straight at x̄* (Plan.optimizer == "peak")
    hyper: Any = None
    memory: Any = None  # the planner's memory (Plan.memory), handed back at the next decision
    distance_done: float = 0.0  # over completed legs
    parked: bool = False
    path: list = field(default_factory=list)
    decision_s: float = 0.0  # the next decision's nominal instant (mission.schedule)
    peer_next_s: dict = field(default_factory=dict)  # peer -> its next decision's nominal instant, as heard
    waiting: set | None = None  # agent.decide_in_sequence: the peers ahead it waits for at its waypoint
    wait_serial: int = 0
    waits: int = 0
    trap_run: tuple = (0, 0)  # the current (stall, cycle) run of its decision positions (metrics.trap_step)


def simulate(
    config: MissionConfig,
    *,
    planner: PlannerFn | None = None,
    observer: MissionObserver | None = None,
    clock: Callable[[], float] | None = None,
    fit_model: FitModelFn | None = None,
    mapping: str = "swarm",
    mapping_robots: int | None = None,
    max_events: int = 5_000_000,
    abandon_after_trap: int = 0,
) -> MissionResult:
    """Run one mission described by ``config`` (robots, variant and seed come from it).

    ``planner`` defaults to ``plan_next_waypoint`` (for the exhaustive variant: the lawnmower);
    ``fit_model`` (for δ) defaults to ``planning.planner.fit_model``. ``mapping``: 'swarm' fits every
    robot's model at the end (or ``mapping_robots`` of them, evenly spread, plus the finder's),
    'finder' only the finder's, 'none' skips δ. ``abandon_after_trap`` > 0 (sweeps only, to bound a
    sweep's cost): end the mission as not found once every robot has been in a stall or a two-leg
    cycle (``metrics.trap_step``) for that many decisions in a row (``MissionResult.abandoned``).
    """
    return MissionRun(config, planner=planner, observer=observer, clock=clock, fit_model=fit_model,
                      mapping=mapping, mapping_robots=mapping_robots, max_events=max_events,
                      abandon_after_trap=abandon_after_trap).run()


class MissionRun:
    """One mission's mutable state; ``simulate`` is the way in."""

    def __init__(self, config, *, planner, observer, clock, fit_model, mapping, mapping_robots, max_events,
                 abandon_after_trap: int = 0):
        if mapping not in MAPPING_MODES:
            raise ValueError(f"mapping must be one of {MAPPING_MODES}, got {mapping!r}")
        self.config = config
        self.world = config.world
        self.n = config.mission.robots
        self.variant = config.planner.variant
        self.seed = config.mission.seed
        self.speed = config.mission.speed
        self.sample_period = 1.0 / config.mission.sensor_rate
        self.field = SignalField(config.world)
        self.observer = observer or NullObserver()
        self.clock = clock
        self.max_events = max_events
        self.abandon_after_trap = abandon_after_trap
        self.abandoned = False
        # the vehicles' homes: the seed's jitter, spread as the stub's vehicles stand (one rule, world.starts)
        starts = robot_starts(config, self.n)
        self.exhaustive = self.variant == "exhaustive"
        if self.exhaustive:
            # The baseline runs without the T_max cap (scenarios.md) and its δ is not reported.
            self.params = params_from_config(config, "bayes-swarm")
            self.planner = planner or LawnmowerPlanner.for_mission(self.world.arena, starts, self.world.detection_radius)
            self.t_max = math.inf
            self.mapping = "none" if mapping == "swarm" else mapping
        else:
            self.params = params_from_config(config)
            if planner is None:
                from swarm_mission.planning.planner import plan_next_waypoint as planner
            self.planner = planner
            self.t_max = config.mission.t_max
            self.mapping = mapping
        self.mapping_robots = mapping_robots
        self.fit_model = fit_model
        self.radio_rng = streams.radio_stream(self.seed)
        self.fence_margin = config.agent.geofence_margin_m
        self.sequencing = config.agent.decide_in_sequence and self.n > 1 and not self.exhaustive
        self.robots = [
            RobotState(i + 1, Leg(starts[i], starts[i], 0.0, 0.0, self.speed), streams.planner_stream(self.seed, i + 1),
                       streams.sensor_stream(self.seed, i + 1), ObservationSet(i + 1),
                       PeerTable(i + 1, config.agent.peer_timeout_s))
            for i in range(self.n)
        ]
        self.heap: list = []
        self.sequence = 0
        self.events = 0
        self.planning_ms: list[float] = []
        self.samples_seen: list[int] = []
        self.messages = {"sent": 0, "delivered": 0, "lost": 0, "out_of_range": 0}

    # --- the event loop -------------------------------------------------------------------------

    def push(self, t: float, kind: int, robot: int, payload: Any = None) -> None:
        # Event times on a nanosecond grid: legs of equal length (the sync variant, the first fan-out)
        # must arrive at the same instant, not 1e-15 s apart in an order set by rounding.
        t = on_grid(t)
        self.sequence += 1
        heapq.heappush(self.heap, (t, kind, robot, self.sequence, payload))

    def run(self) -> MissionResult:
        self.observer.on_mission_start(self.config, self.n, self.field)
        for robot in self.robots:
            self.push(0.0, ARRIVE, robot.index)
        if math.isfinite(self.t_max):
            self.push(self.t_max, END, 0)
        while self.heap:
            t, kind, index, _, payload = heapq.heappop(self.heap)
            self.events += 1
            if self.events > self.max_events:
                raise RuntimeError(f"mission exceeded {self.max_events} events at t={t:.3f} s (a planner stuck on zero-length legs?)")
            if kind == FOUND:
                return self.finish(t, finder=index)
            if kind == END:
                return self.finish(t, finder=None)
            if kind == DELIVER:
                self.deliver(payload, self.robots[index - 1], t)
            elif kind == ARRIVE:
                self.arrive(self.robots[index - 1], t)
                if self.abandon_after_trap and self.all_trapped():
                    self.abandoned = True
                    return self.finish(t, finder=None)
            elif kind == WAKE:
                self.wake(self.robots[index - 1], t, payload)
        # Every robot parked (the lawnmower paths are done) without finding the source.
        return self.finish(max(r.leg.t_end for r in self.robots), finder=None)

    def arrive(self, robot: RobotState, t: float) -> None:
        self.take_samples(robot, t)
        robot.distance_done += robot.leg.length
        robot.path.append((t, *robot.leg.end))
        if len(robot.path) >= 2:
            before_last = robot.path[-3][1:] if len(robot.path) >= 3 else None
            robot.trap_run = trap_step(robot.trap_run, before_last, robot.path[-2][1:], robot.path[-1][1:],
                                       self.params.sample_spacing)
        if self.sequencing and robot.decisions > 0:
            live = {p: due for p, due in robot.peer_next_s.items() if robot.peers.is_alive(p, t)}
            ahead = peers_ahead(robot.decision_s, robot.index, live, self.config.mission.horizon)
            if ahead:  # hold at the waypoint for their plans (agent/core_sequence.py)
                robot.waiting = ahead
                robot.waits += 1
                robot.wait_serial += 1
                self.push(t + self.config.agent.sequence_wait_s, WAKE, robot.index, robot.wait_serial)
                return
        self.decide(robot, t)

    def all_trapped(self) -> bool:
        return all(max(r.trap_run) >= self.abandon_after_trap for r in self.robots if not r.parked)

    def wake(self, robot: RobotState, t: float, serial: int) -> None:
        """The wait at the waypoint is over (the peers ahead planned, or sequence_wait_s passed)."""
        if robot.waiting is None or serial != robot.wait_serial:
            return
        robot.waiting = None
        self.take_samples(robot, t)  # the samples of the hold at the waypoint
        self.decide(robot, t)

    def decide(self, robot: RobotState, t: float) -> None:
        position = robot.leg.end
        inputs = decision_inputs(position, robot.knowledge, robot.peers, t, fan_position=robot.index, n_robots=self.n,
                                 first=robot.decisions == 0, decisions_made=robot.decisions, warm_start=robot.hyper,
                                 memory=robot.memory)
        X, y = inputs.X, inputs.y
        started = self.clock() if self.clock else None
        plan = take_decision(self.planner, inputs, self.params, robot.planner_rng, clock=self.clock)
        elapsed_ms = (self.clock() - started) * 1e3 if self.clock else None
        robot.decisions += 1
        robot.escapes += int(getattr(plan, "escaped", False))
        robot.peak_legs += int(getattr(plan, "optimizer", "") == "peak")
        if plan is None:  # the robot has nothing more to do (end of a lawnmower path)
            robot.parked = True
            robot.leg = make_leg(position, position, t, self.speed)
            self.broadcast(robot, t, position, position, None)
            return
        if not self.exhaustive and not plan.first_decision:
            timings = plan.timings_ms or {}
            ms = timings.get("total", elapsed_ms)
            if ms is not None:
                self.planning_ms.append(float(ms))
                self.samples_seen.append(int(plan.samples_seen or len(y)))
        robot.hyper = plan.hyper
        robot.memory = getattr(plan, "memory", None)
        waypoint = fence_waypoint(plan.waypoint, self.world.arena, self.fence_margin)
        rate = self.config.mission.sensor_rate
        robot.leg = make_leg(position, waypoint, t, self.speed, min_duration=min_leg_duration(rate))
        robot.decision_s = next_decision_time(robot.decision_s, position, waypoint, self.speed, rate)
        self.broadcast(robot, t, position, waypoint, robot.decision_s)
        self.observer.on_plan(robot.index, t, position, plan, robot.leg)
        on_model = getattr(self.observer, "on_model", None)  # optional: observers that draw the robot's GP
        if on_model is not None and not plan.first_decision and getattr(plan, "hyper", None) is not None:
            on_model(robot.index, t, X, y, plan.hyper)  # after the planner's timings: drawing is not planning
        t_detect = detection_time(robot.leg, self.world.source, self.world.detection_radius)
        if t_detect is not None:
            self.push(t_detect, FOUND, robot.index)
        else:
            self.push(robot.leg.t_end, ARRIVE, robot.index)

    # --- sensing --------------------------------------------------------------------------------

    def take_samples(self, robot: RobotState, until: float) -> None:
        """Samples of the current leg at the sensor instants k / rate in (sampled_until, until]."""
        tolerance = 1e-9 * max(1.0, until)
        k_last = math.floor((until + tolerance) / self.sample_period)
        if k_last < robot.next_sample:
            robot.sampled_until = until
            return
        ks = np.arange(robot.next_sample, k_last + 1)
        times = ks * self.sample_period
        points = robot.leg.positions_at(times)
        values = sensor_readings(self.field(points), self.world.sensor_noise, robot.sensor_rng)
        robot.knowledge.extend(points, values)
        for k, t, p, v in zip(ks, times, points, values):
            obs = Observation(float(p[0]), float(p[1]), float(v), float(t), robot.index, int(k))
            robot.unshared.append(obs)
            self.observer.on_observation(robot.index, obs)
        robot.samples_taken += len(ks)
        robot.next_sample = int(k_last) + 1
        robot.sampled_until = until

    # --- the radio ------------------------------------------------------------------------------

    def broadcast(self, sender: RobotState, t: float, leg_start: Point, waypoint: Point, next_s: float | None) -> None:
        message = PeerUpdate(sender.index, sender.decisions, t, tuple(sender.unshared), leg_start, waypoint, next_s)
        sender.unshared = []
        radio = self.config.radio
        here = sender.leg.position_at(t)
        for peer in self.robots:
            if peer is sender:
                continue
            self.messages["sent"] += 1
            lost = radio.loss > 0 and self.radio_rng.random() < radio.loss  # drawn for every peer: streams stay aligned
            there = peer.leg.position_at(t)
            if math.isfinite(radio.range_m) and math.hypot(here[0] - there[0], here[1] - there[1]) > radio.range_m:
                self.messages["out_of_range"] += 1
                self.observer.on_message(message, peer.index, t, "out_of_range")
            elif lost:
                self.messages["lost"] += 1
                self.observer.on_message(message, peer.index, t, "lost")
            elif radio.latency_s > 0:
                self.push(t + radio.latency_s, DELIVER, peer.index, message)
            else:
                self.deliver(message, peer, t)

    def deliver(self, message: PeerUpdate, peer: RobotState, t: float) -> None:
        self.messages["delivered"] += 1
        X, y = message.arrays
        if len(y):
            peer.knowledge.extend(X, y)
        kept = peer.peers.update_plan(message.plan, t)  # the newest plan by its own stamp; heard now
        self.observer.on_message(message, peer.index, t, "delivered")
        if kept and message.next_decision_s is not None:
            sender = message.sender
            peer.peer_next_s[sender] = message.next_decision_s
            if peer.waiting is not None and sender in peer.waiting and \
                    turn(message.next_decision_s, sender) > turn(peer.decision_s, peer.index):
                peer.waiting.discard(sender)
                if not peer.waiting:  # its turn: decide now, after this event (a WAKE at this instant)
                    peer.wait_serial += 1
                    self.push(t, WAKE, peer.index, peer.wait_serial)

    # --- the end --------------------------------------------------------------------------------

    def finish(self, t_end: float, finder: int | None) -> MissionResult:
        for robot in self.robots:
            if not robot.parked and robot.sampled_until < t_end:
                self.take_samples(robot, min(t_end, robot.leg.t_end))
        finder_position = None
        if finder is not None:
            finder_position = self.robots[finder - 1].leg.position_at(t_end)
            self.observer.on_found(finder, t_end, finder_position)
        rmse_by_robot = self.mapping_errors(finder)
        summaries = []
        for robot in self.robots:
            end = robot.leg.position_at(t_end)
            flown = robot.distance_done + (0.0 if robot.parked else robot.leg.distance_flown_by(t_end))
            summaries.append(RobotSummary(robot.index, flown, robot.decisions, robot.samples_taken, robot.knowledge.n,
                                          rmse_by_robot.get(robot.index), robot.path + [(t_end, *end)],
                                          escapes=robot.escapes, peak_legs=robot.peak_legs))
        swarm = [v for k, v in rmse_by_robot.items() if k in self.swarm_sample]
        found = finder is not None
        result = MissionResult(
            config=self.config.name, variant=self.variant, seed=self.seed, robots=self.n, found=found,
            t_found=t_end if found else None,
            tau=relative_completion_time(t_end if found else None, self.config.t_idealized),
            t_idealized=self.config.t_idealized, t_end=t_end, finder=finder,
            finder_position=tuple(finder_position) if finder_position else None,
            mapping_rmse=float(np.mean(swarm)) if swarm and self.mapping == "swarm" else None,
            mapping_rmse_finder=rmse_by_robot.get(finder) if finder is not None else None,
            mapping_robots=len(swarm) if self.mapping == "swarm" else 0,
            decisions=sum(r.decisions for r in self.robots), escapes=sum(r.escapes for r in self.robots),
            peak_legs=sum(r.peak_legs for r in self.robots),
            planning_ms_median=median(self.planning_ms), planning_ms_p95=percentile(self.planning_ms, 95.0),
            max_samples=max(self.samples_seen, default=0),
            distance_m_mean=float(np.mean([s.distance_m for s in summaries])),
            messages_sent=self.messages["sent"], messages_delivered=self.messages["delivered"],
            messages_lost=self.messages["lost"], messages_out_of_range=self.messages["out_of_range"],
            events=self.events, per_robot=summaries, planning_ms=self.planning_ms, samples_seen=self.samples_seen,
            optimizer="lawnmower" if self.exhaustive else self.params.optimizer,
            abandoned=self.abandoned,
        )
        self.observer.on_mission_end(result)
        return result

    @property
    def swarm_sample(self) -> set[int]:
        if self.mapping != "swarm":
            return set()
        if self.mapping_robots is None or self.mapping_robots >= self.n:
            return set(range(1, self.n + 1))
        return {int(i) + 1 for i in np.unique(np.linspace(0, self.n - 1, max(1, self.mapping_robots)).round())}

    def mapping_errors(self, finder: int | None) -> dict[int, float]:
        """δ of each selected robot's model, fitted at the end on everything that robot knows."""
        if self.mapping == "none":
            return {}
        fit = self.fit_model
        if fit is None:
            from swarm_mission.planning import planner as planner_module

            fit = getattr(planner_module, "fit_model", None)
            if fit is None:
                return {}
        wanted = set(self.swarm_sample)
        if finder is not None:
            wanted.add(finder)
        grid, truth = self.field.grid(GRID_SIZE)
        errors = {}
        for index in sorted(wanted):
            robot = self.robots[index - 1]
            X, y = robot.knowledge.arrays()
            if len(y) < 2:
                continue
            model = fit(X.copy(), y.copy(), self.params, warm_start=robot.hyper)
            errors[index] = mapping_error(model.predict, grid, truth)
        return errors
