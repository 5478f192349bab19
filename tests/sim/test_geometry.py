import math

import pytest

from swarm_mission.sim.engine import simulate
from swarm_mission.world.detection import detection_time, first_entry
from swarm_mission.mission.legs import make_leg

from simhelpers import toward


def test_first_entry_through_the_middle():
    # x-axis leg from (0,0) to (10,0), disk of radius 1 at (5, 0.6): enters at x = 5 - sqrt(1 - 0.36) = 4.2
    s = first_entry((0.0, 0.0), (10.0, 0.0), (5.0, 0.6), 1.0)
    assert s == pytest.approx((5 - 0.8) / 10)


def test_first_entry_misses_starts_inside_and_stops_short():
    assert first_entry((0.0, 0.0), (10.0, 0.0), (5.0, 1.5), 1.0) is None  # passes 1.5 away
    assert first_entry((5.0, 0.5), (10.0, 0.0), (5.0, 0.0), 1.0) == 0.0  # already inside
    assert first_entry((0.0, 0.0), (3.0, 0.0), (5.0, 0.0), 1.0) is None  # ends 2 short of the centre
    assert first_entry((0.0, 0.0), (-3.0, 0.0), (5.0, 0.0), 1.0) is None  # flies away
    assert first_entry((0.0, 0.0), (0.0, 0.0), (5.0, 0.0), 1.0) is None  # zero-length leg outside
    assert first_entry((0.0, 0.0), (10.0, 0.0), (5.0, 1.0), 1.0) == pytest.approx(0.5, abs=1e-4)  # tangent: a touch at exactly ε counts


def test_detection_time_on_a_leg():
    leg = make_leg((0.0, 0.0), (10.0, 0.0), t_start=20.0, speed=2.0)
    assert leg.t_end == 25.0
    assert detection_time(leg, (5.0, 0.6), 1.0) == pytest.approx(20.0 + 4.2 / 2.0)


def test_short_legs_hold_for_a_sample_period():
    leg = make_leg((0.0, 0.0), (0.01, 0.0), t_start=3.0, speed=0.1, min_duration=1.0)
    assert leg.t_arrive == pytest.approx(3.1)
    assert leg.t_end == 4.0
    assert leg.position_at(3.5) == (0.01, 0.0)


def test_a_leg_passing_the_source_mid_segment_ends_the_mission_then(case1):
    # One robot from (0,0) aims beyond the source (1.9, 2.3) along the line through it: it crosses the
    # ε-disk in the middle of a 0.5 m leg, never at a waypoint. Entry distance = |source| - ε.
    config = case1("mission.robots=1", "world.start_jitter_m=0")  # from (0, 0) exactly
    far = (1.9 * 1.04, 2.3 * 1.04)
    result = simulate(config, planner=toward(far), mapping="none")
    assert result.found and result.finder == 1
    expected = (math.hypot(1.9, 2.3) - 0.05) / 0.1
    assert result.t_found == pytest.approx(expected, abs=1e-9)
    waypoint_times = [t for t, _, _ in result.per_robot[0].path[:-1]]
    assert all(abs(t - expected) > 0.1 for t in waypoint_times)  # not at a waypoint
    assert result.tau == pytest.approx((expected - config.t_idealized) / config.t_idealized)
    assert result.per_robot[0].distance_m == pytest.approx(expected * 0.1)


def test_a_leg_passing_beside_the_source_does_not_count(case1):
    # Offset the line by 2ε sideways: the robot passes within 2ε but never within ε; it times out.
    config = case1("mission.robots=1")
    ux, uy = 1.9 / math.hypot(1.9, 2.3), 2.3 / math.hypot(1.9, 2.3)
    target = (1.9 - 0.1 * uy + 0.3 * ux, 2.3 + 0.1 * ux + 0.3 * uy)
    result = simulate(config, planner=toward(target), mapping="none")
    assert not result.found and result.t_end == config.mission.t_max and result.tau is None
