import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.planning.baselines import (boustrophedon, exhaustive_paths, lane_offsets, path_length, quarters,
                                              robots_per_region, split_among_robots)
from swarm_mission.sim.engine import simulate

CASE1 = ((0.0, 2.4), (0.0, 2.4))
CASE2 = ((-24.0, 24.0), (-24.0, 24.0))


def lane_segments(blocks):
    return [(b.x_range, y) for b in blocks for y in b.lane_ys]


def distance_to_nearest_lane(points, segments):
    best = np.full(len(points), np.inf)
    for (xa, xb), y in segments:
        dx = np.maximum(np.maximum(xa - points[:, 0], points[:, 0] - xb), 0.0)
        best = np.minimum(best, np.hypot(dx, points[:, 1] - y))
    return best


@pytest.mark.parametrize("arena,eps", [(CASE1, 0.05), (CASE2, 0.2)])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 20])
def test_every_point_lies_within_eps_of_a_lane(arena, eps, n):
    (x0, x1), (y0, y1) = arena
    g = np.linspace(0, 1, 241)
    gx, gy = np.meshgrid(x0 + g * (x1 - x0), y0 + g * (y1 - y0))
    points = np.column_stack([gx.ravel(), gy.ravel()])
    rng = np.random.default_rng(0)
    points = np.vstack([points, rng.uniform([x0, y0], [x1, y1], size=(5000, 2))])
    d = distance_to_nearest_lane(points, lane_segments(split_among_robots(arena, n, eps)))
    assert d.max() <= eps * (1 + 1e-9)


def test_lanes_are_at_most_two_eps_apart_and_inside():
    ys = lane_offsets(0.0, 1.2, 0.05)
    assert len(ys) == 12 and ys[0] == pytest.approx(0.05) and ys[-1] == pytest.approx(1.15)
    assert np.diff(ys).max() <= 0.1 + 1e-12
    assert lane_offsets(0.0, 0.05, 0.05).tolist() == [0.025]  # narrower than 2ε: one lane in the middle


def test_five_robots_split_as_in_the_paper():
    # "2 in 1 qtr, other 3 separately in 3 qtrs": SW (listed first) is shared.
    blocks = split_among_robots(CASE2, 5, 0.2)
    assert robots_per_region(5, 4) == [2, 1, 1, 1]
    regions = [b.region for b in blocks]
    q = quarters(CASE2)
    assert regions == [q[0], q[0], q[1], q[2], q[3]]
    assert len(blocks[0].lane_ys) == len(blocks[1].lane_ys) == 30 and all(len(b.lane_ys) == 60 for b in blocks[2:])
    assert set(blocks[0].lane_ys).isdisjoint(blocks[1].lane_ys)
    for b in blocks:  # lanes stay inside their quarter
        (rx0, rx1), (ry0, ry1) = b.region
        assert b.x_range == (rx0, rx1) and all(ry0 < y < ry1 for y in b.lane_ys)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 10, 100])
def test_any_swarm_size_gets_balanced_disjoint_shares(n):
    blocks = split_among_robots(CASE2, n, 0.2)
    assert len(blocks) == n
    by_region = {}
    for b in blocks:
        by_region.setdefault(b.region, []).append(len(b.lane_ys))
    counts = sorted(len(v) for v in by_region.values())
    assert counts[-1] - counts[0] <= 1  # robots dealt out evenly over the quarters
    for lanes in by_region.values():  # and a shared quarter's lanes split evenly
        assert max(lanes) - min(lanes) <= 1 and sum(lanes) == (120 if n < 4 else 60)
    seen = set()
    for b in blocks:
        for y in b.lane_ys:
            assert (b.x_range, y) not in seen
            seen.add((b.x_range, y))


def test_boustrophedon_alternates_and_starts_at_the_nearest_end():
    block = split_among_robots(CASE1, 1, 0.05)[0]
    path = boustrophedon(block, (2.4, 2.4))  # start at the NE corner: sweep from the top lane, right to left
    assert path[0] == (2.4, block.lane_ys[-1]) and path[1] == (0.0, block.lane_ys[-1])
    assert path[2] == (0.0, block.lane_ys[-2]) and path[3] == (2.4, block.lane_ys[-2])
    n = len(block.lane_ys)
    assert path_length((2.4, 2.4), path) == pytest.approx(0.05 + n * 2.4 + (n - 1) * (block.lane_ys[1] - block.lane_ys[0]))


def test_exhaustive_mission_finds_the_source_without_t_max(case1, case2):
    for config in (case1("planner.variant=exhaustive"), case2("planner.variant=exhaustive")):
        result = simulate(config)
        assert result.found and result.t_found > config.mission.t_max * (config.world.arena[0][1] - config.world.arena[0][0] > 10)
        assert result.mapping_rmse is None and result.planning_ms_median is None


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 2.4), st.floats(0.0, 2.4), st.integers(1, 6))
def test_exhaustive_search_finds_any_source(sx, sy, n):
    from swarm_mission.config import load_config
    from simhelpers import CONFIGS

    config = load_config(CONFIGS / "case1.toml", ["planner.variant=exhaustive", f"world.source=[{sx!r}, {sy!r}]", f"mission.robots={n}"])
    result = simulate(config)
    assert result.found
    assert math.hypot(result.finder_position[0] - sx, result.finder_position[1] - sy) <= 0.05 * (1 + 1e-6)
