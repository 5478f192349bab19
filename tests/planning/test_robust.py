"""planner.optimizer = "robust" (planning/robust.py): line 8 wherever it leaves no trap, the explorative
decision in a stall or a return, and the memory that keeps a robot out of the trap until the swarm's
best sample improves."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.planning.planner import decide, plan_next_waypoint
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
    """Where line 8 works the robust optimizer is line 8, bit for bit (the paper's bias toward x̂₀)."""
    X, y, plans, pos, params, literal, plan = literal_beside("robust", seed, t, variant, memory=SearchMemory())
    if math.dist(literal, pos) >= params.sample_spacing:
        assert plan.waypoint == literal and plan.optimizer == "algorithm1" and not plan.escaped
        assert not plan.memory.exploring
    else:
        assert plan.escaped and plan.optimizer == "explore" and plan.memory.exploring
    assert plan.memory.recent[-1] == pos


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
