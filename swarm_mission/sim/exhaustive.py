"""The exhaustive-search baseline as a planner: each robot follows its precomputed lawnmower path."""

from __future__ import annotations

from typing import Sequence

from swarm_mission.planning.baselines import Point, exhaustive_paths
from swarm_mission.planning.planner import Plan


class LawnmowerPlanner:
    """Same call signature as ``plan_next_waypoint``; returns None once a robot's path is done."""

    def __init__(self, paths: Sequence[Sequence[Point]]):
        self.paths = [list(p) for p in paths]

    @classmethod
    def for_mission(cls, arena, starts: list[Point], detection_radius: float) -> "LawnmowerPlanner":
        return cls(exhaustive_paths(arena, starts, detection_radius))

    def __call__(self, position, X, y, peer_plans, params, mission_time, rng, *, robot_index=1, n_robots=1,
                 decision_index=1, warm_start=None, clock=None):
        path = self.paths[robot_index - 1]
        if decision_index >= len(path):
            return None
        return Plan(waypoint=path[decision_index], first_decision=decision_index == 0,
                    samples_seen=len(y), samples_used=0)
