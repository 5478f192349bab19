"""Shared helpers for the simulator tests: small deterministic planners and config builders."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # the package may not be installed into the venv
    sys.path.insert(0, str(ROOT))

from swarm_mission.config import load_config  # noqa: E402
from swarm_mission.planning.planner import Plan  # noqa: E402

CONFIGS = ROOT / "configs"


def toward(target):
    """A planner that flies straight at ``target``, at most V·T per leg (then holds there)."""

    def plan(position, X, y, peer_plans, params, mission_time, rng, *, robot_index=1, n_robots=1,
             decision_index=1, warm_start=None, clock=None):
        dx, dy = target[0] - position[0], target[1] - position[1]
        d = math.hypot(dx, dy)
        step = min(d, params.reach)
        waypoint = (position[0] + dx / d * step, position[1] + dy / d * step) if d > 0 else tuple(position)
        return Plan(waypoint=waypoint, first_decision=decision_index == 0, samples_seen=len(y),
                    timings_ms={"total": 1.0})

    return plan


def random_walk(position, X, y, peer_plans, params, mission_time, rng, *, robot_index=1, n_robots=1,
                decision_index=1, warm_start=None, clock=None):
    """Uniform in the reachable disk (then clamped by the simulator): uses the robot's generator."""
    r = params.reach * math.sqrt(rng.random())
    a = 2 * math.pi * rng.random()
    return Plan(waypoint=(position[0] + r * math.cos(a), position[1] + r * math.sin(a)),
                first_decision=decision_index == 0, samples_seen=len(y))


class ExactModel:
    def __init__(self, field):
        self.field = field

    def predict(self, points, return_std=False):
        return self.field(points)


@pytest.fixture
def case1():
    return lambda *overrides: load_config(CONFIGS / "case1.toml", list(overrides))


@pytest.fixture
def case2():
    return lambda *overrides: load_config(CONFIGS / "case2.toml", list(overrides))


def field_rms(config) -> float:
    from swarm_mission.world import SignalField

    _, values = SignalField(config.world).grid(100)
    return float(np.sqrt(np.mean(values**2)))
