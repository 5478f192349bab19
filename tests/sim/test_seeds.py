"""Seeds that change something physical: world.start_jitter_m, one rule for the fast simulator and the stub,
and the new planner keys validated at the config edge."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_stub.server import homes_for
from swarm_mission.config import ConfigError, load_config
from swarm_mission.sim.engine import simulate
from swarm_mission.sim.experiments import distinct_taus

from simhelpers import CONFIGS, toward


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), robot=st.integers(0, 200), jitter=st.floats(0.0, 0.5))
def test_jittered_start_lies_within_the_radius_and_the_arena_and_repeats(seed, robot, jitter):
    world = load_config(CONFIGS / "case1.toml", [f"world.start_jitter_m={jitter}"]).world
    x, y = world.jittered_start(robot, seed)
    sx, sy = world.start_of(robot)
    assert math.hypot(x - sx, y - sy) <= jitter + 1e-12
    assert world.contains((x, y))
    assert world.jittered_start(robot, seed) == (x, y)


def test_seeds_move_the_starts_and_zero_jitter_does_not():
    world = load_config(CONFIGS / "case2.toml").world
    assert world.start_jitter_m > 0
    starts = {world.jittered_start(0, seed) for seed in range(10)}
    assert len(starts) == 10
    still = load_config(CONFIGS / "case2.toml", ["world.start_jitter_m=0"]).world
    assert {still.jittered_start(i, s) for i in range(3) for s in range(3)} == {still.start_of(0)}


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_the_stub_homes_and_the_fast_simulator_starts_follow_the_same_rule(case):
    config = load_config(CONFIGS / f"{case}.toml", ["mission.seed=7", "mission.robots=4"])
    assert config.sitl.home_spread_m == 0.0  # the paper's common start: the jittered start itself
    expected = [config.world.jittered_start(i, 7) for i in range(4)]
    assert np.allclose(homes_for(config, 4), expected, rtol=0, atol=1e-12)
    result = simulate(config, planner=toward(config.world.source), mapping="none")
    firsts = [tuple(r.path[0][1:]) for r in result.per_robot]
    assert np.allclose(firsts, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("robots", [3, 5])
def test_spread_homes_are_the_fast_simulators_starts_too(robots):
    """case2-drone's vehicles stand 3 m apart: the fast simulator's robots start there as well, each
    moved by the seed's jitter (before issue 14's check they all started at world.start)."""
    config = load_config(CONFIGS / "case2-drone.toml", ["mission.seed=3", f"mission.robots={robots}"])
    homes = homes_for(config, robots)
    assert config.sitl.home_spread_m == 3.0 and len(set(homes)) == robots
    cols = math.ceil(math.sqrt(robots))
    for i, (x, y) in enumerate(homes):  # the grid position, moved by at most the jitter
        jx, jy = config.world.jittered_start(i, 3)
        assert math.hypot(jx - config.world.start[0], jy - config.world.start[1]) <= config.world.start_jitter_m + 1e-12
        assert abs(x - jx - 3.0 * (i % cols - (cols - 1) / 2)) < 1e-9
    result = simulate(config, planner=toward(config.world.source), mapping="none")
    firsts = [tuple(r.path[0][1:]) for r in result.per_robot]
    assert np.allclose(firsts, homes, rtol=0, atol=1e-12)
    assert homes != homes_for(load_config(CONFIGS / "case2-drone.toml", ["mission.seed=4", f"mission.robots={robots}"]), robots)


def test_distinct_taus_counts_missions_not_seeds():
    rows = [{"found": True, "tau": 0.4089}, {"found": True, "tau": 0.4089 + 1e-9}, {"found": True, "tau": 0.45},
            {"found": False, "tau": None}]
    assert distinct_taus(rows) == 2


@pytest.mark.parametrize("optimizer", ["algorithm1", "global", "algorithm1-escape"])
def test_every_optimizer_value_loads_into_the_planner(optimizer):
    from swarm_mission.planning.params import params_from_config

    config = load_config(CONFIGS / "case2-drone.toml", [f"planner.optimizer={optimizer}"])
    assert config.planner.optimizer == optimizer == params_from_config(config).optimizer


@pytest.mark.parametrize("override, key", [
    ("planner.optimizer=sunflower", "planner.optimizer"),
    ("planner.optimizer=escape", "planner.optimizer"),
    ("planner.noise_floor=0", "planner.noise_floor"),
    ("planner.lipschitz=guess", "planner.lipschitz"),
    ("world.start_jitter_m=-1", "world.start_jitter_m"),
])
def test_bad_planner_keys_name_the_key(override, key):
    with pytest.raises(ConfigError) as info:
        load_config(CONFIGS / "case1.toml", [override])
    assert key in str(info.value)


def test_lipschitz_estimate_and_optimizer_load():
    config = load_config(CONFIGS / "case1.toml", ["planner.lipschitz=estimate", "planner.optimizer=global"])
    assert config.planner.lipschitz == "estimate" and config.planner.optimizer == "global"
    assert load_config(CONFIGS / "case1.toml").planner.optimizer == "robust"  # the default for flying
    assert np.isclose(load_config(CONFIGS / "case1.toml").planner.noise_floor, 1e-6)
