"""The planning hover without lockstep: per decision in sim seconds, as a share of the leg time,
the speedup that keeps it under 5 %, the one-line warning, and what ``inspect`` and ``sim`` print."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from swarm_mission.agent.journal import Journal, journal_path, replay
from swarm_mission.gcs.commands.sim import _report
from swarm_mission.gcs.planning_hover import HOVER_SHARE_LIMIT, hover_lines, swarm_hover, vehicle_hover


def test_hover_per_decision_is_planning_wall_time_times_the_speedup_and_its_share_of_the_leg():
    # 400 ms of wall per decision at 5x: 2 s of hover; decisions 20 s of sim time apart
    h = vehicle_hover([400.0, 400.0, 400.0], [10.0, 30.0, 50.0], speedup=5.0)
    assert h["hover_sim_s_mean"] == pytest.approx(2.0) and h["hover_sim_s_median"] == pytest.approx(2.0)
    assert h["leg_time_sim_s_mean"] == pytest.approx(20.0) and h["share_of_leg_time"] == pytest.approx(0.10)
    # the flight (18 s) does not change with the speedup, the hover (0.4 s x speedup) does:
    # 0.4 s' / (18 + 0.4 s') = 5 %  <=>  s' = 0.05 * 18 / (0.95 * 0.4)
    keeps = h["speedup_for_limit"]
    assert keeps == pytest.approx(0.05 * 18 / (0.95 * 0.4))
    assert 0.4 * keeps / (18 + 0.4 * keeps) == pytest.approx(HOVER_SHARE_LIMIT)
    assert vehicle_hover([], [1.0, 2.0], 5.0) is None
    assert vehicle_hover([100.0], [3.0], 5.0)["share_of_leg_time"] is None  # one decision: no leg timed


def test_the_run_warns_in_one_line_past_five_percent_and_names_the_speedup():
    slow = vehicle_hover([400.0] * 3, [10.0, 30.0, 50.0], 5.0)  # 10 %
    fast = vehicle_hover([40.0] * 3, [10.0, 30.0, 50.0], 5.0)  # 1 %
    swarm = swarm_hover({1: fast, 2: slow, 3: None}, 5.0, lockstep=False)
    assert swarm["worst_vehicle"] == 2 and swarm["share_max"] == pytest.approx(0.10)
    assert swarm["speedup_for_limit"] == pytest.approx(slow["speedup_for_limit"])
    warning = swarm["warning"]
    assert "\n" not in warning and "vehicle 2" in warning and "10.0% of its leg time" in warning
    assert f"a speedup of {slow['speedup_for_limit']:.2g} or less would keep it under 5%" in warning
    assert swarm_hover({1: fast}, 5.0, lockstep=False)["warning"] is None  # under the limit: quiet
    hopeless = swarm_hover({1: vehicle_hover([2000.0] * 3, [0.0, 12.0, 24.0], 5.0)}, 5.0, lockstep=False)
    assert "even 1x would not keep it under 5%" in hopeless["warning"]
    assert swarm_hover({1: slow}, 5.0, lockstep=True) == {
        "lockstep": True, "note": "the clock holds while an agent decides: planning takes no simulated time"}


def test_inspect_and_the_sim_report_state_it(tmp_path, capsys):
    slow = vehicle_hover([400.0] * 3, [10.0, 30.0, 50.0], 5.0)
    summary = {"planning_hover": swarm_hover({1: slow}, 5.0, lockstep=False),
               "per_vehicle": [{"sysid": 1, "planning_hover": slow}]}
    lines = hover_lines(summary)
    assert lines[0].startswith("vehicle 1: planning hover 2.00 s of sim time per decision") and "10.0% of its leg" in lines[0]
    assert lines[-1].startswith("warning: planning hover: vehicle 1")
    assert hover_lines({"planning_hover": {"lockstep": True}, "per_vehicle": []}) == [] and hover_lines(None) == []
    base = {"found": False, "t_found": None, "tau": None, "finder": None, "mapping_rmse": None, "decisions": 3,
            "wall_s": 3.0, "real_time_factor": None, "speedup": 5.0, "lockstep": {}, "ended_by": "every agent finished",
            "interrupted": False, "notes": [], "rrd": None, "per_vehicle": [], "rrd_note": "none"}
    _report({**base, **summary, "per_vehicle": []}, SimpleNamespace(run_dir=tmp_path))
    out = capsys.readouterr().out
    assert sum(line.startswith("sim: warning: planning hover:") for line in out.splitlines()) == 1


def test_the_journal_keeps_each_decisions_mission_time(tmp_path):
    journal = Journal(journal_path(tmp_path, 1))
    for n, t in enumerate((4.0, 9.5)):
        journal.append("plan", n=n, wp=[1.0, 2.0], ls=[0.0, 0.0], t=t, batch=n, peers=[])
    journal.close()
    assert replay(journal.path).plan_times == [4.0, 9.5]
