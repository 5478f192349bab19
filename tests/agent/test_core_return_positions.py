"""The agent logs its own positions through the return and the landing (agent/core.py,
``on_position``), without a socket: while it searches its samples carry its positions, so no
position observation is emitted then; from the fix that ends the search (T_max, a find) every
fix during RTL, LAND and on the ground until the disarm is one ``on_position`` at its mission time."""

from __future__ import annotations

import math

import pytest

from swarm_mission.agent import core as ac
from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.tracking import IN_AIR

from test_agent_core import Drive, config, of

P = sm.Phase
ON_GROUND = 1  # MAV_LANDED_STATE_ON_GROUND


def positions(actions) -> list[tuple]:
    return [a.args for a in of(actions, ac.Observe) if a.method == "on_position"]


def fly_home(d: Drive, start: tuple[float, float]) -> list:
    """RTL towards home (the arena origin), descending, LAND, on the ground, disarmed: the actions."""
    out: list = []
    x, y = start
    alt = d.core.rules.altitude_m
    d.feed(ac.LandedState(IN_AIR))
    d.feed(ac.AutopilotHeartbeat("RTL", True))
    for k in range(30):  # back home at the layer
        x, y = x * 0.9, y * 0.9
        out += d.fix(x, y, alt)
    assert d.core.state.phase is P.RETURNING
    out += d.feed(ac.AutopilotHeartbeat("LAND", True))
    assert d.core.state.phase is P.LANDING
    for k in range(20):
        out += d.fix(x, y, alt * (1 - (k + 1) / 20))
    out += d.feed(ac.LandedState(ON_GROUND))
    assert d.core.state.phase is P.LANDED
    for _ in range(5):
        out += d.fix(x, y, 0.0)
    out += d.feed(ac.AutopilotHeartbeat("LAND", False))  # disarmed: the mission ends
    assert d.core.finished and of(out, ac.Finished)
    assert not positions(d.fix(x, y, 0.0))  # after the end: nothing more
    return out


def check_track(track, t_from: float) -> None:
    assert all(robot == 1 for robot, _, _ in track)
    times = [t for _, t, _ in track]
    assert times[0] >= t_from and times == sorted(times) and len(set(times)) == len(times)  # one per fix


def test_fixes_after_t_max_are_logged_through_rtl_and_landing():
    d = Drive(config("mission.robots=1", "mission.t_max=3"))
    d.searching()
    alt = d.core.rules.altitude_m
    search: list = []
    while d.core.state.phase is not P.RETURNING:
        out = d.fix(2.0, 1.0, alt)
        (search if d.core.state.phase is not P.RETURNING else []).extend(out)
        if d.core.state.phase is P.RETURNING:
            ending = out
    assert not positions(search)  # while it searches: its samples carry its positions
    assert d.core.state.ending_reason is sm.EndingReason.T_MAX
    first = positions(ending)  # the fix that reached T_max is the return's first row
    assert len(first) == 1 and first[0][1] == pytest.approx(3.0, abs=0.11)
    rest = fly_home(d, (2.0, 1.0))
    track = first + positions(rest)
    assert len(track) == 1 + 30 + 20 + 5  # every fix from T_max to the disarm
    check_track(track, 3.0 - 0.11)
    assert math.dist(track[0][2], (2.0, 1.0)) < 0.1  # where the search ended ...
    assert math.hypot(*track[-1][2]) < 0.5  # ... to where it landed (home; the Kalman filter lags a little)


def test_fixes_after_the_find_are_logged_through_rtl_and_landing():
    d = Drive(config("mission.robots=1", "mission.t_max=60"))
    d.searching()
    alt = d.core.rules.altitude_m
    assert not positions(d.fix(1.5, 1.5, alt) + d.fix(1.5, 1.5, alt))
    out = d.feed(ac.NamedInt(d.core.agent_cfg.detector_name, d.ms, 1))  # the detector: FOUND
    assert d.core.state.phase is P.RETURNING and d.core.summary.found and not positions(out)
    t_found = d.core.summary.t_found
    track = positions(fly_home(d, (1.5, 1.5)))
    assert len(track) == 30 + 20 + 5
    check_track(track, t_found)


def test_an_operators_rtl_during_the_search_logs_the_return():
    """Any ending under way counts, not only a find or T_max: a pilot's RTL mid-search."""
    d = Drive(config("mission.robots=1"))
    d.searching()
    d.feed(ac.AutopilotHeartbeat("RTL", True))
    assert d.core.state.phase is P.RETURNING and d.core.state.ending_reason is sm.EndingReason.OPERATOR_RTL
    track = positions(d.fix(0.4, 0.4, d.core.rules.altitude_m))
    assert len(track) == 1 and track[0][0] == 1 and track[0][2] == pytest.approx((0.4, 0.4), abs=0.1)


def test_no_position_before_the_mission_starts():
    d = Drive(config("mission.robots=1", "agent.start_barrier_s=0"))
    d.fix(0.5, 0.5, 0.0)
    d.feed(ac.LandedState(ON_GROUND))
    d.feed(ac.Connected("GUIDED", True))
    d.feed(ac.LandedState(IN_AIR))
    assert not positions(d.actions)  # on the ground and climbing: no mission time yet
