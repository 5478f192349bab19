import math

import numpy as np
import pytest

from swarm_mission.world import SignalField
from swarm_mission.observe.base import RecordingObserver
from swarm_mission.sim.engine import simulate

from pathlib import Path

from simhelpers import ExactModel, field_rms, random_walk, toward

ROOT = Path(__file__).resolve().parents[2]


def summary(result):
    return (result.found, result.t_end, [tuple(map(tuple, r.path)) for r in result.per_robot],
            result.messages_delivered, result.messages_lost)


def test_same_seed_same_mission_other_seed_other_mission(case2):
    overrides = ("mission.t_max=300.0", "radio.loss=0.3", "world.sensor_noise=0.01")
    a = simulate(case2(*overrides, "mission.seed=7"), planner=random_walk, mapping="none")
    b = simulate(case2(*overrides, "mission.seed=7"), planner=random_walk, mapping="none")
    c = simulate(case2(*overrides, "mission.seed=8"), planner=random_walk, mapping="none")
    assert summary(a) == summary(b)
    assert summary(a) != summary(c)


def test_samples_every_period_of_travel_phase_carried_across_legs(case1):
    # Legs of 0.25 m at 0.1 m/s last 2.5 s: samples still fall at t = 1, 2, 3, ... s, across leg ends.
    def half_legs(position, X, y, peer_plans, params, t, rng, *, decision_index=1, **_):
        from swarm_mission.planning.planner import Plan
        return Plan(waypoint=(position[0] + 0.25, position[1]), first_decision=decision_index == 0)

    observer = RecordingObserver()
    result = simulate(case1("mission.robots=1", "mission.t_max=10.0", "world.start_jitter_m=0"), planner=half_legs,
                      observer=observer, mapping="none")  # from (0, 0) exactly
    times = [obs.t for _, obs in observer.of("observation")]
    assert times == pytest.approx([1, 2, 3, 4, 5, 6, 7, 8, 9, 10])
    xs = [obs.x for _, obs in observer.of("observation")]
    assert xs == pytest.approx([0.1 * t for t in times])  # flown at V the whole time
    plan_times = [t for _, t, *_ in observer.of("plan")]
    assert plan_times == pytest.approx([0, 2.5, 5.0, 7.5])
    assert result.per_robot[0].samples_taken == 10


def test_broadcasts_reach_peers_in_robot_order_at_one_instant(case1):
    observer = RecordingObserver()
    seen = {}

    def recording(position, X, y, peer_plans, params, t, rng, *, robot_index=1, decision_index=1, **kw):
        seen.setdefault(robot_index, []).append((t, len(y), sorted(p.vehicle for p in peer_plans)))
        return toward((1.9, 2.3))(position, X, y, peer_plans, params, t, rng, robot_index=robot_index,
                                  decision_index=decision_index, **kw)

    simulate(case1("mission.t_max=12.0"), planner=recording, observer=observer, mapping="none")
    # t = 0: robot r knows the plans of robots 1..r-1 (their broadcasts came first).
    assert [seen[r][0][2] for r in range(1, 6)] == [[], [1], [1, 2], [1, 2, 3], [1, 2, 3, 4]]
    # t = 5 (all arrive together): robot 1 has its own 5 samples, robot 5 all 25 (as in the paper's Fig. 3b).
    assert seen[1][1][:2] == (5.0, 5) and seen[5][1][:2] == (5.0, 25)


def test_total_loss_isolates_every_robot(case1):
    observer = RecordingObserver()
    result = simulate(case1("radio.loss=1.0", "mission.t_max=20.0"), planner=random_walk, observer=observer, mapping="none")
    assert result.messages_delivered == 0 and result.messages_lost == result.messages_sent > 0
    for robot in result.per_robot:
        assert robot.samples_known == robot.samples_taken


def test_partial_loss_rate(case2):
    result = simulate(case2("radio.loss=0.25", "mission.t_max=400.0"), planner=random_walk, mapping="none")
    n = result.messages_sent
    assert n > 400
    assert abs(result.messages_lost / n - 0.25) < 4 * math.sqrt(0.25 * 0.75 / n)


def test_range_limits_who_hears_whom(case2):
    # Two robots fly apart along ±x; with a 10 m range they hear each other until they are 10 m apart.
    def apart(position, X, y, peer_plans, params, t, rng, *, robot_index=1, decision_index=1, **kw):
        target = (24.0, 0.0) if robot_index == 1 else (-24.0, 0.0)
        return toward(target)(position, X, y, peer_plans, params, t, rng, decision_index=decision_index)

    observer = RecordingObserver()
    simulate(case2("mission.robots=2", "radio.range_m=10.0", "mission.t_max=100.0"), planner=apart,
             observer=observer, mapping="none")
    outcomes = [(t, outcome) for _, _, t, outcome in observer.of("message")]
    # separation 2·V·t = 0.4 t: within 10 m up to t = 25 s
    assert all(outcome == "delivered" for t, outcome in outcomes if t <= 20.0)
    assert all(outcome == "out_of_range" for t, outcome in outcomes if t > 25.0)
    assert any(outcome == "out_of_range" for _, outcome in outcomes)


def test_latency_delays_delivery(case1):
    observer = RecordingObserver()
    simulate(case1("radio.latency_s=1.5", "mission.t_max=12.0"), planner=toward((1.9, 2.3)), observer=observer,
             mapping="none")
    delivered = [(message.stamp, t) for message, _, t, outcome in observer.of("message") if outcome == "delivered"]
    assert delivered and all(t == pytest.approx(sent + 1.5) for sent, t in delivered)


def test_timeout_is_a_failure_with_samples_up_to_t_max(case1):
    result = simulate(case1("mission.t_max=12.5", "mission.robots=1"), planner=toward((0.0, 2.4)), mapping="none")
    assert not result.found and result.t_found is None and result.tau is None
    assert result.t_end == 12.5 and result.per_robot[0].samples_taken == 12
    assert result.per_robot[0].distance_m == pytest.approx(1.25)


def test_mapping_error_swarm_mean_and_finder(case1):
    config = case1()
    exact = simulate(config, planner=toward((1.9, 2.3)), fit_model=lambda X, y, params, warm_start=None: ExactModel(SignalField(config.world)))
    assert exact.mapping_rmse == 0.0 and exact.mapping_rmse_finder == 0.0 and exact.mapping_robots == 5

    class Zero:
        def predict(self, points, return_std=False):
            return np.zeros(len(points))

    zero = simulate(config, planner=toward((1.9, 2.3)), fit_model=lambda *a, **k: Zero())
    assert zero.mapping_rmse == pytest.approx(field_rms(config))
    assert zero.mapping_rmse_finder == pytest.approx(field_rms(config))


def test_planning_statistics_skip_first_decisions(case1):
    result = simulate(case1(), planner=toward((1.9, 2.3)), mapping="none")
    assert result.decisions == sum(r.decisions for r in result.per_robot)
    assert len(result.planning_ms) == result.decisions - 5  # the toward planner reports 1 ms each
    assert result.planning_ms_median == 1.0 and result.planning_ms_p95 == 1.0
    assert result.max_samples == max(result.samples_seen) > 0


def test_observer_sees_the_mission_from_start_to_end(case1):
    from swarm_mission.observe.base import MissionObserver, NullObserver

    assert isinstance(NullObserver(), MissionObserver) and isinstance(RecordingObserver(), MissionObserver)
    observer = RecordingObserver()
    result = simulate(case1(), planner=toward((1.9, 2.3)), observer=observer, mapping="none")
    kinds = [kind for kind, _ in observer.events]
    assert kinds[0] == "mission_start" and kinds[-1] == "mission_end" and kinds.count("found") == 1
    assert observer.of("mission_start")[0][1] == 5
    (robot, t, position), = observer.of("found")
    assert (robot, t) == (result.finder, result.t_found)
    assert math.hypot(position[0] - 1.9, position[1] - 2.3) <= 0.05 + 1e-9
    assert len(observer.of("observation")) == sum(r.samples_taken for r in result.per_robot)
    assert len(observer.of("plan")) == result.decisions


def test_escaped_decisions_are_counted_per_robot_and_per_mission(case1):
    """Plan.escaped ("algorithm1-escape" handed a stalled solve to the global search) is counted."""
    from swarm_mission.planning.planner import Plan

    def every_third_escapes(position, X, y, peer_plans, params, t, rng, *, decision_index=1, **_):
        return Plan(waypoint=(position[0] + 0.25, position[1]), first_decision=decision_index == 0,
                    escaped=decision_index % 3 == 2)

    result = simulate(case1("mission.robots=2", "mission.t_max=20.0"), planner=every_third_escapes, mapping="none")
    per_robot = [r.escapes for r in result.per_robot]
    assert per_robot == [sum(1 for k in range(r.decisions) if k % 3 == 2) for r in result.per_robot]
    assert result.escapes == sum(per_robot) > 0
    assert result.summary()["escapes"] == result.escapes and f"escapes={result.escapes}" in result.one_line()


# --- agent.decide_in_sequence: the agents' waits, in the fast simulator (mission.schedule) -----


def test_the_sequence_changes_nothing_with_the_default_radio(case1):
    """A plan is delivered inside its sender's ARRIVE, which comes first at a tie, and a robot that
    never waits decides exactly at its nominal instants (one grid, one arithmetic): nobody waits,
    with the real planner's legs of every length (their near-ties keep the fast simulator's order)."""
    from threadpoolctl import threadpool_limits

    for seed in (1, 3):  # seeds whose missions a millisecond schedule would have changed
        sets = (f"mission.seed={seed}",)
        with threadpool_limits(1):
            plain = simulate(case1(*sets, "agent.decide_in_sequence=false"), mapping="none")
            sequenced = simulate(case1(*sets, "agent.decide_in_sequence=true"), mapping="none")
        assert summary(sequenced) == summary(plain) and sequenced.tau == plain.tau


@pytest.mark.outcome
def test_the_sequence_restores_the_tie_order_under_radio_latency():
    """configs/case2-drone.toml, 3 robots, the global search: nearly every decision is a tie. With a
    1 ms latency ties decide concurrently (docs/algorithm.md, choice 11: τ 3.386 against 0.548); with
    the sequence each robot waits for the lower sysids' plans and the mission is the default radio's."""
    from swarm_mission.config import load_config
    from threadpoolctl import threadpool_limits

    def tau(*sets):
        cfg = load_config(ROOT / "configs" / "case2-drone.toml",
                          ["mission.robots=3", "mission.seed=0", "planner.optimizer=global", *sets])
        with threadpool_limits(1):
            return simulate(cfg, mapping="none").tau

    paper = tau("agent.decide_in_sequence=false")
    assert abs(tau("radio.latency_s=0.001", "agent.decide_in_sequence=false") - paper) > 1.0
    assert tau("radio.latency_s=0.001", "agent.decide_in_sequence=true") == pytest.approx(paper, abs=0.005)


def test_a_lost_plan_holds_the_robot_for_sequence_wait_s(case1):
    from swarm_mission.sim.engine import MissionRun

    cfg = case1("mission.robots=3", "mission.t_max=30.0", "radio.loss=0.5", "agent.decide_in_sequence=true",
                "agent.sequence_wait_s=1.5")
    observer = RecordingObserver()
    run = MissionRun(cfg, planner=random_walk, observer=observer, clock=None, fit_model=None, mapping="none",
                     mapping_robots=None, max_events=100_000)
    result = run.run()
    assert sum(r.waits for r in run.robots) >= 3
    delays = []  # from each arrival to the decision taken there
    for r in result.per_robot:
        arrivals = [t for t, *_ in r.path[:-1]]
        decided = [t for robot, t, *_ in observer.of("plan") if robot == r.robot]
        delays += [d - a for a, d in zip(arrivals, decided)]
    assert all(-1e-9 <= d <= 1.5 + 1e-9 for d in delays)
    assert any(d == pytest.approx(1.5) for d in delays)  # a lost plan: the whole sequence_wait_s
    assert any(0 < d < 1.5 for d in delays)  # released by a peer's plan before the time was up
