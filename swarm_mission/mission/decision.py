"""How a vehicle takes a decision (pure): what the planner is given, the same in both ways to fly.

``decision_inputs`` gathers, at mission time ``t``, everything the planner reads from the vehicle's
state — its observation set (``arrays()``), its peers' live plans (``PeerTable.active_plans(t)``,
in sysid order, expired ones left out) and the decision index k_r (0: takeFirstDecision, Algorithm
1) — and ``take_decision`` calls the planner on them. The fast simulator calls both at an ARRIVE;
the agent core builds the inputs on its event loop and the shell runs ``take_decision`` on a
worker thread. ``fan_position`` is the robot's place in the first-decision fan
(``planning.first_decision``), not its system id: peers are identified by sysid everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from swarm_mission.types import PeerPlan, Point

from .observations import ObservationSet
from .peers import PeerTable


def decision_index(first: bool, decisions_made: int) -> int:
    """k_r: 0 for the first decision, else the number of decisions made (at least 1: a resumed
    agent that never sent a waypoint in this run still takes a regular decision)."""
    return 0 if first else max(1, decisions_made)


@dataclass(frozen=True)
class DecisionInputs:
    position: Point
    X: np.ndarray
    y: np.ndarray
    peer_plans: tuple[PeerPlan, ...]
    mission_time: float
    fan_position: int
    n_robots: int
    decision_index: int
    warm_start: Any = None
    memory: Any = None  # the planner's memory from the robot's last Plan (``planner.optimizer = "robust"``)


def decision_inputs(position: Point, observations: ObservationSet, peers: PeerTable, t: float, *,
                    fan_position: int, n_robots: int, first: bool, decisions_made: int,
                    warm_start=None, memory=None) -> DecisionInputs:
    X, y = observations.arrays()
    return DecisionInputs(position, X, y, tuple(peers.active_plans(t)), t, fan_position, n_robots,
                          decision_index(first, decisions_made), warm_start, memory)


def take_decision(planner: Callable[..., Any], inputs: DecisionInputs, params, rng: np.random.Generator,
                  clock: Callable[[], float] | None = None):
    """``planner`` (``plan_next_waypoint``'s signature) on ``inputs``: its Plan (or None: done)."""
    i = inputs
    remembered = {} if i.memory is None else {"memory": i.memory}  # planners without memory never see the key
    return planner(i.position, i.X, i.y, list(i.peer_plans), params, i.mission_time, rng,
                   robot_index=i.fan_position, n_robots=i.n_robots, decision_index=i.decision_index,
                   warm_start=i.warm_start, clock=clock, **remembered)
