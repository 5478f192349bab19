"""The world suite's parts: random worlds (sim/worlds.py) and the trap measure and summary
(sim/metrics.py, sim/world_suite.py)."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.config import load_config
from swarm_mission.sim.metrics import longest_traps
from swarm_mission.sim.world_suite import SuiteSpec, markdown_rows, mission_specs, summarize
from swarm_mission.sim.worlds import MIN_SOURCE_DISTANCE, PEAKS, random_world, signal

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


@settings(max_examples=15, deadline=None)
@given(index=st.integers(0, 10_000), scale=st.sampled_from(["drone", "case2"]))
def test_a_world_has_its_source_at_the_fields_maximum_far_from_the_start(index, scale):
    world = random_world(index, scale)
    assert world == random_world(index, scale)  # the same index and seed: the same world
    assert PEAKS[0] <= len(world.peaks) <= PEAKS[1]
    half = {"drone": 120.0, "case2": 24.0}[scale]
    assert math.dist(world.source, (0.0, 0.0)) >= MIN_SOURCE_DISTANCE * half
    f = signal(world.peaks)
    axis = np.linspace(-half, half, 301)
    gx, gy = np.meshgrid(axis, axis)
    dense = f(np.column_stack([gx.ravel(), gy.ravel()]))
    assert float(f(np.array(world.source))) >= dense.max() - 1e-9  # no point of a denser grid is higher


def test_a_world_flies_as_overrides_on_its_base_config():
    world = random_world(3, "drone")
    config = load_config(ROOT / world.config_path, list(world.overrides()))
    assert config.world.source == world.source
    assert [(p.center, p.amplitude, p.width) for p in config.world.peaks] == list(world.peaks)
    assert config.world.arena == ((-120.0, 120.0), (-120.0, 120.0))


def test_traps_are_stalls_and_two_leg_cycles():
    spacing = 1.0
    stall = [(0.0, 0.0), (20.0, 0.0)] + [(20.0 + 0.1 * i, 0.0) for i in range(1, 7)]
    assert longest_traps(stall, spacing) == (6, 0)
    cycle = [(0.0, 0.0), (20.0, 0.0), (0.3, 0.0), (20.2, 0.0), (0.1, 0.0)]
    assert longest_traps(cycle, spacing) == (0, 3)
    search = [(20.0 * i, 0.0) for i in range(6)]
    assert longest_traps(search, spacing) == (0, 0)


@settings(max_examples=30, deadline=None)
@given(points=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=30))
def test_no_run_is_longer_than_the_path(points):
    stall, cycle = longest_traps(points, 1.0)
    assert 0 <= stall <= len(points) - 1 and 0 <= cycle <= max(0, len(points) - 2)


def _mission(world, optimizer, found, tau, robots=3, stall=0):
    return {"world": world, "robots": robots, "seed": 0, "optimizer": optimizer, "found": found, "tau": tau,
            "decisions": 10, "explored": 0, "abandoned": not found, "longest_stall": stall, "longest_cycle": 0,
            "planning_ms_median": 5.0, "t_end": 1.0}


def test_summary_compares_optimizers_over_the_missions_all_of_them_found():
    records = [_mission("w0", "algorithm1", True, 1.0), _mission("w0", "robust", True, 1.0),
               _mission("w1", "algorithm1", False, None, stall=40), _mission("w1", "robust", True, 5.0),
               _mission("w2", "algorithm1", True, 0.5), _mission("w2", "robust", True, 0.7)]
    rows = {r["optimizer"]: r for r in summarize(records, ("algorithm1", "robust"), (3,))}
    assert rows["robust"]["found"] == 3 and rows["algorithm1"]["found"] == 2
    assert rows["robust"]["tau_median"] == 1.0 and rows["robust"]["tau_median_all_found"] == 0.85
    assert rows["algorithm1"]["tau_median_all_found"] == 0.75 and rows["robust"]["all_found_missions"] == 2
    assert rows["algorithm1"]["stalled_missions"] == 1 and rows["algorithm1"]["abandoned"] == 1
    lines = markdown_rows({"summary": list(rows.values())})
    assert any(line.startswith("| 3 | robust | 3/3 | 1.000 |") for line in lines)


def test_suite_specs_cover_worlds_robots_optimizers_and_the_named_members():
    specs = mission_specs(SuiteSpec(worlds=2, robots=(3, 5), optimizers=("algorithm1", "robust"), named=("case1",)))
    assert len(specs) == 2 * 2 * 2 + 1 * 2 * 2
    assert {s.label for s in specs} == {"drone-w0", "drone-w1", "case1"}
    assert all(f"planner.optimizer={s.row}" in s.overrides for s in specs)
    assert all(s.abandon_after_trap == 30 for s in specs)
