"""End-to-end with the real Bayes-Swarm planner (passes once plan_next_waypoint has landed)."""

import time

import pytest

from swarm_mission.sim.engine import simulate


@pytest.mark.outcome
@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_case1_found_with_the_real_planner(case1, seed):
    config = case1(f"mission.seed={seed}")
    result = simulate(config, clock=time.perf_counter, mapping="finder")
    assert result.found, result.one_line()
    assert result.t_found < config.mission.t_max
    assert result.planning_ms_median is not None and result.max_samples > 0
    if result.mapping_rmse_finder is not None:  # fit_model available
        assert result.mapping_rmse_finder < 0.2
