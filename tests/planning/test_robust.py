"""planner.optimizer = "robust" (planning/robust.py): line 8 wherever it leaves no trap, the explorative
decision in a stall or a return, and the memory that keeps a robot out of the trap until the swarm's
best sample improves."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.planning.planner import decide, peak_in_reach, plan_next_waypoint
from swarm_mission.planning.robust import RECENT, SearchMemory, leaves_no_trap

from test_algorithm1 import literal_beside, plan_of, stall_scene
from test_planner import case1_params, scene


def robust(params):
    return replace(params, optimizer="robust")


def test_memory_explores_until_the_best_sample_improves():
    memory = SearchMemory().after(np.array([0.1, 0.5]))
    assert memory.best_value == 0.5 and not memory.exploring
    trapped = memory.trapped()
    assert trapped.after(np.array([0.1, 0.5, 0.4])).exploring  # nothing better: still in the trap
    assert not trapped.after(np.array([0.1, 0.5, 0.6])).exploring  # a better sample: line 8 again
    assert trapped.after(np.array([])).exploring


def test_memory_keeps_the_last_decision_positions():
    memory = SearchMemory()
    for i in range(RECENT + 3):
        memory = memory.remember((float(i), 0.0))
    assert memory.recent == tuple((float(i), 0.0) for i in range(3, RECENT + 3))


def test_a_stall_and_a_return_are_traps_a_leg_elsewhere_is_not():
    memory = SearchMemory(recent=((0.0, 0.0), (5.0, 5.0)))
    assert not leaves_no_trap((1.05, 1.0), (1.0, 1.0), memory, 0.1)  # a stall: less than one spacing
    assert not leaves_no_trap((0.05, 0.0), (1.0, 1.0), memory, 0.1)  # back to a recent decision position
    assert leaves_no_trap((2.0, 1.0), (1.0, 1.0), memory, 0.1)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10**6), t=st.floats(0.0, 100.0),
       variant=st.sampled_from(["bayes-swarm", "sync", "explorative", "no-penalty"]))
def test_robust_keeps_every_literal_waypoint_that_leaves_no_trap(seed, t, variant):
    """Where line 8 works the robust optimizer is line 8, bit for bit (the paper's bias toward x̂₀),
    unless the model's peak is a sure improvement in reach: then a leg straight at x̄*."""
    X, y, plans, pos, params, literal, plan = literal_beside("robust", seed, t, variant, memory=SearchMemory())
    model = decide(pos, X, y, plans, params, t, np.random.default_rng(seed), decision_index=2).model
    if peak_in_reach(model, plan.x_star, y, pos, params):
        assert plan.optimizer == "peak" and not plan.escaped and not plan.memory.exploring
        assert plan.waypoint == leg_toward(plan.x_star, pos, params)
    elif math.dist(literal, pos) >= params.sample_spacing:
        assert plan.waypoint == literal and plan.optimizer == "algorithm1" and not plan.escaped
        assert not plan.memory.exploring
    else:
        assert plan.escaped and plan.optimizer == "explore" and plan.memory.exploring
    assert plan.memory.recent[-1] == pos


def leg_toward(point, position, params):
    from swarm_mission.planning.optimize import project_into_disk

    x = project_into_disk(np.asarray(point, float), np.asarray(position, float), params.reach, params.arena)[0]
    return float(x[0]), float(x[1])


def ring_around_a_peak():
    """Case 1's arena sampled everywhere but within 0.35 m of a peak at its centre: the model knows
    the top (σ ~1e-3) and predicts it well above every sample (a gain of ~0.26, the range ~0.73)."""
    X = np.random.default_rng(0).uniform(0.0, 2.4, (120, 2))
    X = X[np.linalg.norm(X - [1.2, 1.2], axis=1) > 0.35]
    return X, np.exp(-((X - [1.2, 1.2]) ** 2).sum(1) / 0.5)


@pytest.mark.parametrize("variant", ["bayes-swarm", "no-penalty"])
def test_a_sure_peak_in_reach_gets_a_leg_straight_at_it(variant):
    """x̄* 1.2 legs away, sure: a full leg at it (not a trap: the memory stays as it was); 1.6 legs
    away it is out of reach and line 8 decides."""
    X, y = ring_around_a_peak()
    params = robust(case1_params(variant=variant))
    near = (1.2 + 1.2 * params.reach, 1.2)
    plan = decide(near, X, y, [], params, 30.0, np.random.default_rng(0), decision_index=2,
                  memory=SearchMemory()).plan
    assert math.dist(plan.x_star, (1.2, 1.2)) < 0.01
    assert plan.optimizer == "peak" and not plan.escaped and not plan.memory.exploring
    assert plan.waypoint == leg_toward(plan.x_star, near, params)
    assert math.dist(plan.waypoint, near) == pytest.approx(params.reach)
    far = (1.2 + 1.6 * params.reach, 1.2)
    plan = decide(far, X, y, [], params, 30.0, np.random.default_rng(0), decision_index=2,
                  memory=SearchMemory()).plan
    assert plan.optimizer == "algorithm1"
    assert plan.waypoint == plan_of(far, X, y, [], case1_params(variant=variant))


@pytest.mark.parametrize("variant", ["explorative", "sync"])
def test_variants_that_never_exploit_or_end_a_leg_short_get_no_peak_leg(variant):
    X, y = ring_around_a_peak()
    params = robust(case1_params(variant=variant))
    near = (1.2 + 1.2 * params.reach, 1.2)
    plan = decide(near, X, y, [], params, 30.0, np.random.default_rng(0), decision_index=2,
                  memory=SearchMemory()).plan
    assert plan.optimizer != "peak"


def test_the_peak_is_in_reach_when_near_and_sure_of_a_gain():
    """peak_in_reach: at most 1.5 legs away and a sample spacing at least, the predicted gain above
    5 % of the samples' range and above 3 σ(x̄*)."""
    from types import SimpleNamespace

    params = case1_params()
    y = np.array([0.0, 1.0])
    position = (1.0, 1.0)

    def model(mu, sd=0.001):
        def predict(p, return_std=False):
            mean = np.full(len(p), mu)
            return (mean, np.full(len(p), sd)) if return_std else mean
        return SimpleNamespace(predict=predict)

    at = lambda legs: (1.0 + legs * params.reach, 1.0)  # noqa: E731
    assert peak_in_reach(model(1.1), at(1.0), y, position, params)
    assert peak_in_reach(model(1.1), at(1.49), y, position, params)
    assert not peak_in_reach(model(1.1), at(1.51), y, position, params)  # out of reach
    assert not peak_in_reach(model(1.1), (1.0 + 0.5 * params.sample_spacing, 1.0), y, position, params)  # here
    assert not peak_in_reach(model(1.04), at(1.0), y, position, params)  # below 5 % of the range
    assert not peak_in_reach(model(1.1, sd=0.04), at(1.0), y, position, params)  # a gain of 2.5 σ: unsure
    assert peak_in_reach(model(1.1, sd=0.03), at(1.0), y, position, params)
    assert not peak_in_reach(model(1.1), at(1.0), y, position, replace(params, variant="explorative"))


@pytest.mark.parametrize("t", [10.0, 90.0])
def test_a_stall_is_left_by_the_explorative_decision(t):
    """At x̂₀, a local maximum of the acquisition, line 8 stays put; the robust optimizer flies a full
    leg out to the unsampled ring, with α = 0 even late in the mission (where "global" hovers)."""
    X, y, pos = stall_scene()
    params = case1_params()
    assert math.dist(plan_of(pos, X, y, [], params, t), pos) < params.sample_spacing
    plan = plan_next_waypoint(pos, X, y, [], robust(params), t, np.random.default_rng(0), decision_index=3)
    assert plan.escaped and plan.optimizer == "explore" and plan.alpha == 0.0
    assert math.dist(plan.waypoint, pos) > 0.9 * params.reach
    assert plan.memory.exploring
    model = decide(pos, X, y, [], params, t, np.random.default_rng(0), decision_index=3).model
    _, std = model.predict(np.array([plan.waypoint, pos]), return_std=True)
    assert std[0] > 10 * std[1]  # out where the swarm knows least


def test_a_return_to_a_recent_position_is_refused():
    """The two-leg cycle: line 8 wants the robot back where it decided a leg ago."""
    X, y, plans, pos = scene(5)
    params = case1_params()
    literal = plan_of(pos, X, y, plans, params)
    memory = SearchMemory().after(y).remember(literal)
    plan = decide(pos, X, y, plans, robust(params), 30.0, np.random.default_rng(0), decision_index=2,
                  memory=memory).plan
    assert plan.escaped and plan.optimizer == "explore" and plan.memory.exploring
    assert plan.waypoint != literal


def test_exploring_lasts_until_a_better_sample_then_line_8_is_back():
    X, y, plans, pos = scene(7)
    params = robust(case1_params())
    exploring = SearchMemory().after(y).trapped()
    plan = decide(pos, X, y, plans, params, 30.0, np.random.default_rng(0), decision_index=2, memory=exploring).plan
    assert plan.escaped and plan.memory.exploring
    better = np.append(y, y.max() + 0.1)
    X2 = np.vstack([X, [[0.3, 0.3]]])
    plan = decide(pos, X2, better, plans, params, 30.0, np.random.default_rng(0), decision_index=2,
                  memory=plan.memory).plan
    literal = plan_of(pos, X2, better, plans, case1_params())
    if math.dist(literal, pos) >= params.sample_spacing and all(
            math.dist(literal, p) >= params.sample_spacing for p in exploring.recent):
        assert not plan.escaped and plan.waypoint == literal and not plan.memory.exploring


def test_first_decision_starts_the_memory_and_other_optimizers_have_none():
    X, y, plans, pos = scene(2)
    first = plan_next_waypoint(pos, X[:1], y[:1], [], robust(case1_params()), 0.0, np.random.default_rng(0),
                               decision_index=0)
    assert first.first_decision and first.memory.recent == (pos,)
    plan = plan_next_waypoint(pos, X, y, plans, case1_params(), 30.0, np.random.default_rng(0), decision_index=2)
    assert plan.memory is None


def west_half_model(params):
    """A model of Case 1's arena sampled densely over its west half only."""
    from swarm_mission.planning.planner import fit_model

    g = np.linspace(0.0, 1.2, 13)
    X = np.array([(a, b) for a in g for b in np.linspace(0.0, 2.4, 25)])
    return fit_model(X, np.exp(-((X - [0.6, 1.2]) ** 2).sum(1)), params)


def test_the_least_known_point_is_far_from_the_data_and_from_the_peers_pending_legs():
    from swarm_mission.planning.planner import least_known_point
    from swarm_mission.types import PeerPlan

    params = case1_params()
    gp = west_half_model(params)
    alone, sigma = least_known_point(gp, [], params)
    assert alone[0] > 1.8 and sigma > 0.05  # in the unsampled east, far from known
    peer = PeerPlan(2, (1.9, alone[1]), tuple(alone))  # a peer flies there already
    shared, _ = least_known_point(gp, [peer], params)
    assert math.dist(shared, alone) > 0.3


def test_a_far_exploration_keeps_its_goal_until_the_leg_that_reaches_it():
    """A robot flying to the arena's least known point does not re-choose it at every decision (that
    turned a 3-robot swarm back and forth between corners in a random drone world until T_max)."""
    X, y, plans, pos = scene(3)
    params = robust(case1_params())
    far_goal = (2.3, 0.1)  # a corner farther than one leg
    assert math.dist(far_goal, pos) > params.reach
    memory = SearchMemory().after(y).trapped(far_goal)
    plan = decide(pos, X, y, plans, params, 30.0, np.random.default_rng(0), decision_index=2, memory=memory).plan
    heading = np.subtract(plan.waypoint, pos) / math.dist(plan.waypoint, pos)
    assert np.allclose(heading, np.subtract(far_goal, pos) / math.dist(far_goal, pos), atol=1e-6)
    assert math.dist(plan.waypoint, pos) == pytest.approx(params.reach, rel=1e-6)
    assert plan.memory.exploring and plan.memory.goal == far_goal
    near_goal = tuple(np.add(pos, [0.2, 0.0]))  # within reach: this leg ends on it, and the goal is done
    plan = decide(pos, X, y, plans, params, 30.0, np.random.default_rng(0), decision_index=2,
                  memory=SearchMemory().after(y).trapped(near_goal)).plan
    assert math.dist(plan.waypoint, near_goal) < 1e-9 and plan.memory.goal is None and plan.memory.exploring


def test_a_better_sample_ends_the_goal_with_the_trap():
    memory = SearchMemory().after(np.array([0.1, 0.5])).trapped((1.0, 2.0))
    assert memory.after(np.array([0.1, 0.5, 0.4])).goal == (1.0, 2.0)
    assert memory.after(np.array([0.1, 0.5, 0.6])).goal is None
    assert memory.remember((0.0, 0.0)).goal == (1.0, 2.0)


def test_the_model_is_worth_a_leg_where_another_peak_beats_the_best_sample():
    """In a trap, x̄* is flown to when the model predicts it 5 % of the samples' range above the best
    sample, or above it at all a leg or more away from it (the flank of another peak), unless the
    model knows x̄* as well as a sample and cannot tell it from the best one (a known tie)."""
    from types import SimpleNamespace

    from swarm_mission.planning.planner import model_predicts_better

    params = case1_params()
    y = np.array([0.0, 1.0])
    best = np.array([0.5, 0.5])

    def model(mu, sd=0.001):
        def predict(p, return_std=False):
            mean = np.full(len(p), mu)
            return (mean, np.full(len(p), sd)) if return_std else mean
        return SimpleNamespace(predict=predict)

    far = best + [params.reach, 0.0]
    near = best + [0.5 * params.reach, 0.0]
    assert model_predicts_better(model(1.06, sd=0.5), near, y, best, params)  # 6 % of the range above: anywhere
    assert not model_predicts_better(model(1.01), near, y, best, params)  # a little above, on the same peak
    assert model_predicts_better(model(1.01), far, y, best, params)  # a little above, a leg away, sure of it
    assert model_predicts_better(model(1.01, sd=0.03), far, y, best, params)  # unsure, room for a real rise
    assert not model_predicts_better(model(1.0002, sd=0.001), far, y, best, params)  # a known tie
    assert not model_predicts_better(model(0.99), far, y, best, params)  # below the best sample


def test_the_nearest_frontier_is_the_well_unknown_node_closest_to_the_robot():
    from swarm_mission.planning.planner import FAR_EXPLORATION, least_known_point

    params = case1_params()
    gp = west_half_model(params)
    corner, largest = least_known_point(gp, [], params)
    robot = (1.1, 0.3)
    frontier, same_largest = least_known_point(gp, [], params, near=robot)
    assert same_largest == largest
    assert math.dist(frontier, robot) < math.dist(corner, robot)
    assert frontier[0] > 1.2  # beyond the sampled half
    _, std = gp.predict(np.array([frontier]), return_std=True)
    assert std[0] >= FAR_EXPLORATION * largest * 0.999  # well unknown (the lattice's σ, with no pending legs)
