"""plan_next_waypoint: feasibility, determinism, variants, Algorithm 1's first decision and down-sampling."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.planning.params import PlannerParams
from swarm_mission.planning.planner import downsample, first_decision, plan_next_waypoint
from swarm_mission.types import PeerPlan


def field(X):
    return np.exp(-((X - [1.9, 2.3]) ** 2).sum(1) / 3) + 0.5 * np.exp(-((X - [1.5, 0.5]) ** 2).sum(1) / 0.5)


def case1_params(**kw):
    base = dict(arena=((0.0, 2.4), (0.0, 2.4)), speed=0.1, horizon=5.0, t_max=100.0, sensor_rate=1.0,
                lipschitz=20.0, first_fan_deg=90.0, optimizer_candidates=150)
    base.update(kw)
    return PlannerParams(**base)


def scene(seed, n=40, peers=3):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 2.4, (n, 2))
    plans = [PeerPlan(i + 2, tuple(rng.uniform(0, 2.4, 2)), tuple(rng.uniform(0, 2.4, 2))) for i in range(peers)]
    return X, field(X), plans, tuple(rng.uniform(0, 2.4, 2))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), t=st.floats(0, 100), variant=st.sampled_from(["bayes-swarm", "explorative",
                                                                                   "no-penalty"]))
def test_waypoint_within_reach_and_arena(seed, t, variant):
    X, y, plans, pos = scene(seed)
    p = case1_params(variant=variant)
    plan = plan_next_waypoint(pos, X, y, plans, p, t, np.random.default_rng(seed))
    w = np.array(plan.waypoint)
    assert np.linalg.norm(w - pos) <= p.reach + 1e-9
    assert 0 <= w[0] <= 2.4 and 0 <= w[1] <= 2.4


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10**6), t=st.floats(0, 100))
def test_sync_variant_keeps_every_leg_exactly_vt(seed, t):
    X, y, plans, pos = scene(seed)
    p = case1_params(variant="sync")
    plan = plan_next_waypoint(pos, X, y, plans, p, t, np.random.default_rng(seed))
    w = np.array(plan.waypoint)
    assert 0 <= w[0] <= 2.4 and 0 <= w[1] <= 2.4
    if not plan.clipped:  # only when no point of the circle lies in the arena (arena smaller than a leg)
        assert abs(np.linalg.norm(w - pos) - p.reach) <= 1e-6


def test_sync_leg_is_clipped_only_when_the_circle_misses_the_arena():
    p = PlannerParams(arena=((0.0, 0.3), (0.0, 0.3)), speed=0.1, horizon=5.0, t_max=100, sensor_rate=1.0,
                      lipschitz=20.0, variant="sync", optimizer_candidates=60)
    X = np.array([[0.1, 0.1], [0.2, 0.2], [0.05, 0.25]])
    plan = plan_next_waypoint((0.15, 0.15), X, field(X), [], p, 10.0, np.random.default_rng(0))
    assert plan.clipped
    w = plan.waypoint
    assert 0 <= w[0] <= 0.3 and 0 <= w[1] <= 0.3


def test_same_seed_same_plan():
    X, y, plans, pos = scene(42, n=80)
    p = case1_params()
    a = plan_next_waypoint(pos, X, y, plans, p, 30.0, np.random.default_rng(1))
    b = plan_next_waypoint(pos, X, y, plans, p, 30.0, np.random.default_rng(1))
    assert a.waypoint == b.waypoint and a.acquisition == b.acquisition and a.hyper == b.hyper


def test_variants_change_the_terms_as_the_paper_defines():
    X, y, plans, pos = scene(7, n=60, peers=4)
    t = 60.0
    full = plan_next_waypoint(pos, X, y, plans, case1_params(), t, np.random.default_rng(0))
    explorative = plan_next_waypoint(pos, X, y, plans, case1_params(variant="explorative"), t,
                                     np.random.default_rng(0))
    no_penalty = plan_next_waypoint(pos, X, y, plans, case1_params(variant="no-penalty"), t,
                                    np.random.default_rng(0))
    assert full.alpha == pytest.approx(1 / (1 + math.exp(-10 * (0.6 - 1 / 3))))
    assert explorative.alpha == 0.0
    assert no_penalty.gamma == 1.0
    assert full.acquisition == pytest.approx((full.alpha * full.omega + (1 - full.alpha) * 50 * full.sigma)
                                             * full.gamma, rel=1e-9)


def test_exploitation_heads_for_the_model_maximum_late_in_the_mission():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 2.4, (150, 2))
    plan = plan_next_waypoint((1.0, 1.0), X, field(X), [], case1_params(), 95.0, rng)
    x_star = np.array(plan.x_star)
    assert np.linalg.norm(x_star - [1.9, 2.3]) < 0.15
    # α ≈ 1: the waypoint is the reachable point nearest x̄*.
    direction = (x_star - [1.0, 1.0]) / np.linalg.norm(x_star - [1.0, 1.0])
    np.testing.assert_allclose(plan.waypoint, np.array([1.0, 1.0]) + 0.5 * direction, atol=0.02)


def test_first_decision_fans_out_as_algorithm_1():
    p = case1_params()
    # Δθ = 90 (not 360): θ = rΔθ/(m+1)
    for r in range(1, 6):
        w = first_decision((0.0, 0.0), r, 5, p)
        theta = math.radians(r * 90 / 6)
        np.testing.assert_allclose(w, (0.5 * math.cos(theta), 0.5 * math.sin(theta)), atol=1e-12)
    p360 = case1_params(first_fan_deg=360.0, arena=((-5, 5), (-5, 5)))
    w = first_decision((0.0, 0.0), 2, 4, p360)
    np.testing.assert_allclose(w, (0.5 * math.cos(math.pi), 0.5 * math.sin(math.pi)), atol=1e-12)
    plan = plan_next_waypoint((0.0, 0.0), np.zeros((0, 2)), np.zeros(0), [], p, 0.0, np.random.default_rng(0),
                              robot_index=3, n_robots=5, decision_index=0)
    assert plan.first_decision and plan.waypoint == first_decision((0.0, 0.0), 3, 5, p)


@settings(max_examples=200, deadline=None)
@given(n=st.integers(0, 50_000), n_max=st.integers(2, 5000))
def test_downsampling_really_bounds_the_set(n, n_max):
    X = np.zeros((n, 2))
    Xd, yd = downsample(X, np.zeros(n), n_max)
    assert len(Xd) <= n_max and len(Xd) == len(yd)
    assert len(Xd) == n if n <= n_max else len(Xd) >= n_max // 2


def test_bad_inputs_are_dropped_not_fatal():
    X, y, plans, pos = scene(5)
    X[3] = np.nan
    y[4] = np.inf
    plans.append(PeerPlan(9, (np.nan, 0.0), (1.0, 1.0)))
    plan = plan_next_waypoint(pos, X, y, plans, case1_params(), 10.0, np.random.default_rng(0))
    assert plan.samples_seen == len(X) - 2
    assert all(np.isfinite(plan.waypoint))
