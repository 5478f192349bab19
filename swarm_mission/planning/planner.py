"""plan_next_waypoint: Algorithm 1 (takeDecision / takeFirstDecision) of the paper."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from swarm_mission.types import PeerPlan, Point

from .params import PlannerParams


@dataclass(frozen=True)
class Plan:
    """The next waypoint and why: the acquisition's terms at the chosen point."""

    waypoint: Point
    first_decision: bool
    x_star: Point | None = None  # argmax μ over the arena (Eq. sourceSeeking)
    alpha: float = 0.0  # Eq. alpha-adapt
    omega: float = 0.0  # Ω at the waypoint
    sigma: float = 0.0  # Σ at the waypoint
    gamma: float = 1.0  # Γ at the waypoint
    acquisition: float = 0.0  # (αΩ + (1-α)βΣ)Γ at the waypoint
    samples_seen: int = 0
    samples_used: int = 0  # after down-sampling to N_max
    pending_used: int = 0  # peers' pending samples σ was conditioned on
    hyper: object | None = None  # fitted GP hyperparameters: pass back as warm_start next time
    timings_ms: dict = field(default_factory=dict)


def plan_next_waypoint(
    position: Point,
    X: np.ndarray,
    y: np.ndarray,
    peer_plans: Sequence[PeerPlan],
    params: PlannerParams,
    mission_time: float,
    rng: np.random.Generator,
    *,
    robot_index: int = 1,
    n_robots: int = 1,
    decision_index: int = 1,
    warm_start: object | None = None,
    clock: Callable[[], float] | None = None,
) -> Plan:
    raise NotImplementedError
