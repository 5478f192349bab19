"""planner.optimizer = "algorithm1" (Algorithm 1 line 8 as written) and "algorithm1-escape" (its stall
escape), the noise floor and the estimated L."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.planning.gp import GaussianProcess, GPBounds
from swarm_mission.planning.optimize import feasible_arc, local_max_in_disk, local_max_on_circle
from swarm_mission.planning.params import PlannerParams
from swarm_mission.planning.planner import decide, estimate_lipschitz, fit_model, stalled

from test_planner import case1_params, field, scene

BOX = ((0.0, 10.0), (0.0, 10.0))


def two_bumps(points, grad=False):
    """Two Gaussian bumps: a small one at (3, 5) and a tall one at (7, 5)."""
    x = np.asarray(points, float).reshape(-1, 2)
    values, grads = np.zeros(len(x)), np.zeros_like(x)
    for centre, height in (((3.0, 5.0), 1.0), ((7.0, 5.0), 3.0)):
        d = x - centre
        g = height * np.exp(-(d * d).sum(1))
        values += g
        grads += -2.0 * d * g[:, None]
    return (values, grads) if grad else values


def test_one_local_solve_from_the_start_finds_the_nearby_mode_not_the_global_one():
    """The literal reading: started near the small bump, the solve stays on it (a global search would not)."""
    best = local_max_in_disk(two_bumps, (5.0, 5.0), 4.0, BOX, start=(3.2, 5.1))
    assert np.allclose(best.point, (3.0, 5.0), atol=1e-3)
    best = local_max_in_disk(two_bumps, (5.0, 5.0), 4.0, BOX, start=(6.5, 4.8))
    assert np.allclose(best.point, (7.0, 5.0), atol=1e-3)


def test_an_out_of_reach_start_is_projected_into_the_disk_and_the_answer_is_feasible():
    best = local_max_in_disk(two_bumps, (5.0, 5.0), 1.0, BOX, start=(9.5, 5.0))  # x̂₀ beyond the reach
    assert np.linalg.norm(best.point - (5.0, 5.0)) <= 1.0 + 1e-9
    assert best.point[0] > 5.5  # pulled toward the tall bump from the projected start (6, 5)


@settings(max_examples=30, deadline=None)
@given(px=st.floats(0, 10), py=st.floats(0, 10), sx=st.floats(-5, 15), sy=st.floats(-5, 15), reach=st.floats(0.1, 6))
def test_local_disk_solve_is_feasible_and_never_worse_than_its_start(px, py, sx, sy, reach):
    best = local_max_in_disk(two_bumps, (px, py), reach, BOX, start=(sx, sy))
    assert np.linalg.norm(best.point - (px, py)) <= reach + 1e-9
    assert 0 <= best.point[0] <= 10 and 0 <= best.point[1] <= 10
    from swarm_mission.planning.optimize import project_into_disk

    start = project_into_disk(np.array([sx, sy]), np.array([px, py]), reach, BOX)
    assert best.value >= two_bumps(start)[0] - 1e-12


@settings(max_examples=30, deadline=None)
@given(px=st.floats(0, 10), py=st.floats(0, 10), tx=st.floats(0, 10), ty=st.floats(0, 10), reach=st.floats(0.1, 6))
def test_local_circle_solve_stays_on_the_circle_and_in_the_arena(px, py, tx, ty, reach):
    best = local_max_on_circle(two_bumps, (px, py), reach, BOX, toward=(tx, ty))
    assert 0 <= best.point[0] <= 10 and 0 <= best.point[1] <= 10
    if not best.clipped:
        assert abs(np.linalg.norm(best.point - (px, py)) - reach) <= 1e-9


def test_circle_solve_starts_toward_the_best_observation():
    # From (5, 5) with reach 2: the circle passes (3, 5) and (7, 5); toward (3, 5) it stays on the small bump.
    west = local_max_on_circle(two_bumps, (5.0, 5.0), 2.0, BOX, toward=(1.0, 5.0))
    east = local_max_on_circle(two_bumps, (5.0, 5.0), 2.0, BOX, toward=(9.0, 5.0))
    assert np.allclose(west.point, (3.0, 5.0), atol=1e-4)
    assert np.allclose(east.point, (7.0, 5.0), atol=1e-4)


def test_feasible_arc_holds_the_angle_or_the_nearest_arc():
    # Robot in the corner (0, 0) of the box: only the quarter circle φ ∈ [0, π/2] is inside.
    lo, hi = feasible_arc(np.array([0.0, 0.0]), 2.0, BOX, angle=math.pi)  # pointing out of the box
    assert -1e-2 <= lo % (2 * math.pi) <= 1e-2 or abs(hi - math.pi / 2) < 1e-2
    assert hi - lo == pytest.approx(math.pi / 2, abs=3e-3)
    assert feasible_arc(np.array([0.1, 0.1]), 50.0, ((0.0, 0.3), (0.0, 0.3)), 0.0) is None


@pytest.mark.parametrize("variant", ["bayes-swarm", "sync", "explorative", "no-penalty"])
def test_every_optimizer_gives_feasible_plans_that_say_which_search_chose(variant):
    X, y, plans, pos = scene(3)
    for optimizer in ("algorithm1", "global", "algorithm1-escape"):
        p = case1_params(variant=variant, optimizer=optimizer)
        plan = decide(pos, X, y, plans, p, 30.0, np.random.default_rng(0), decision_index=2).plan
        expected = {"algorithm1": "algorithm1", "global": "global"}.get(optimizer) or (
            "global" if plan.escaped else "algorithm1")
        assert plan.optimizer == expected
        assert plan.escaped == (optimizer == "algorithm1-escape" and stalled(plan_of(pos, X, y, plans, p), pos, p))
        assert np.linalg.norm(np.array(plan.waypoint) - pos) <= p.reach + 1e-9


def plan_of(pos, X, y, plans, params, t=30.0, seed=0, optimizer="algorithm1"):
    """The waypoint ``optimizer`` gives for this decision (default: line 8's literal solve)."""
    return decide(pos, X, y, plans, replace(params, optimizer=optimizer), t, np.random.default_rng(seed),
                  decision_index=2).plan.waypoint


def stall_scene():
    """The stall: every sample within 0.25 m of the robot (less than the 0.5 m reach), peaked where it
    stands, so x̂₀ is the robot's own position and a local maximum of the acquisition."""
    position = np.array([1.2, 1.2])
    r = np.sqrt(np.linspace(0.0, 1.0, 60)) * 0.25
    theta = np.arange(60) * 2.399963
    X = position + np.column_stack([r * np.cos(theta), r * np.sin(theta)])
    return X, np.exp(-((X - position) ** 2).sum(1) / 0.1), tuple(position)


@pytest.mark.parametrize("t", [10.0, 33.0])
def test_escape_takes_the_global_search_when_the_literal_solve_stalls(t):
    X, y, pos = stall_scene()
    params = case1_params()
    assert params.sample_spacing == pytest.approx(0.1)  # V / sensor rate
    literal = decide(pos, X, y, [], params, t, np.random.default_rng(0), decision_index=3).plan
    assert math.dist(literal.waypoint, pos) < params.sample_spacing  # the stall: at most one new sample
    assert literal.optimizer == "algorithm1" and not literal.escaped

    escape_params = replace(params, optimizer="algorithm1-escape")
    escaped = decide(pos, X, y, [], escape_params, t, np.random.default_rng(0), decision_index=3).plan
    assert escaped.escaped and escaped.optimizer == "global"
    assert math.dist(escaped.waypoint, pos) > 0.9 * params.reach  # out to the unsampled ring, a full leg
    assert escaped.acquisition > literal.acquisition
    globally = decide(pos, X, y, [], replace(params, optimizer="global"), t, np.random.default_rng(0),
                      decision_index=3).plan
    assert escaped.waypoint == globally.waypoint  # the same code path as "global", the same random stream
    assert not globally.escaped


def literal_beside(optimizer, seed, t, variant, **decide_kw):
    """A random Case-1 scene's decision by line 8 and by ``optimizer``: (X, y, plans, pos, params, literal waypoint, plan)."""
    X, y, plans, pos = scene(seed)
    params = case1_params(variant=variant)
    literal = plan_of(pos, X, y, plans, params, t, seed)
    plan = decide(pos, X, y, plans, replace(params, optimizer=optimizer), t, np.random.default_rng(seed),
                  decision_index=2, **decide_kw).plan
    return X, y, plans, pos, params, literal, plan


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10**6), t=st.floats(0.0, 100.0),
       variant=st.sampled_from(["bayes-swarm", "sync", "explorative", "no-penalty"]))
def test_escape_keeps_every_waypoint_of_the_literal_solve_that_is_a_leg(seed, t, variant):
    X, y, plans, pos, params, literal, plan = literal_beside("algorithm1-escape", seed, t, variant)
    if math.dist(literal, pos) >= params.sample_spacing:
        assert plan.waypoint == literal and not plan.escaped and plan.optimizer == "algorithm1"
    else:
        assert plan.escaped and plan.waypoint == plan_of(pos, X, y, plans, params, t, seed, optimizer="global")


def test_global_search_is_at_least_as_good_as_the_local_solve():
    X, y, plans, pos = scene(11)
    values = {}
    for optimizer in ("algorithm1", "global"):
        values[optimizer] = decide(pos, X, y, plans, case1_params(optimizer=optimizer), 30.0,
                                   np.random.default_rng(0), decision_index=2).plan.acquisition
    assert values["global"] >= values["algorithm1"] - 1e-9


def test_noise_floor_is_the_lower_bound_the_fit_sits_on_with_noise_free_data():
    X, y, _, _ = scene(5, n=60)
    for floor in (1e-8, 1e-6, 1e-4):
        gp = fit_model(X, y, case1_params(noise_floor=floor))
        assert gp.hyper_.noise_var == pytest.approx(floor, rel=1e-3)
        assert GPBounds.for_arena(((0, 1), (0, 1)), floor).noise_var[0] == floor


def test_unknown_optimizer_and_lipschitz_word_are_rejected():
    with pytest.raises(ValueError, match="optimizer"):
        case1_params(optimizer="sunflower")
    with pytest.raises(ValueError, match="lipschitz"):
        case1_params(lipschitz="guess")


def test_estimated_lipschitz_bounds_the_model_gradient():
    rng = np.random.default_rng(2)
    X = rng.uniform(0, 2.4, (80, 2))
    gp = GaussianProcess(bounds=GPBounds.for_arena(((0, 2.4), (0, 2.4)), 1e-6)).fit(X, field(X))
    L = estimate_lipschitz(gp, ((0, 2.4), (0, 2.4)))
    probe = rng.uniform(0, 2.4, (2000, 2))
    norms = np.linalg.norm(gp.mean_and_gradient(probe)[1], axis=1)
    assert norms.max() <= L * 1.02  # the lattice max refined by a local solve: ≥ every probe, up to 2 %
    assert L <= norms.max() * 1.5  # and not a loose bound either


def test_estimated_lipschitz_reaches_the_penalty_and_the_plan():
    X, y, plans, pos = scene(7)
    plan = decide(pos, X, y, plans, case1_params(lipschitz="estimate"), 30.0, np.random.default_rng(0),
                  decision_index=2).plan
    assert plan.lipschitz is not None and 0 < plan.lipschitz < 20.0  # the paper's L = 20 is far above max ‖∇μ‖
    fixed = decide(pos, X, y, plans, case1_params(), 30.0, np.random.default_rng(0), decision_index=2).plan
    assert fixed.lipschitz == 20.0


def test_planner_params_default_to_algorithm1():
    assert PlannerParams(arena=BOX, speed=1, horizon=1, t_max=10, sensor_rate=1, lipschitz=1).optimizer == "algorithm1"
