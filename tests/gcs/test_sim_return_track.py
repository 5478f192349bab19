"""A sim run's recordings follow every vehicle home: its positions go on after the find (or T_max)
through the return and the landing, so inspect's last logged position is where the vehicle landed
and the PNG draws the return legs. Each agent logs its own fixes through the landing (its agent.rrd
follows it home too); mission.rrd holds those rows once each, and the ground's fixes only after them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from test_sim import assert_nothing_left, start_sim
from swarm_mission.gcs.recording import agent_rrd
from swarm_mission.observe import rerun_layout as layout
from swarm_mission.observe.rrd_reader import Recording, mission_report

pytestmark = [pytest.mark.integration]


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_the_merged_recording_holds_each_vehicles_return_and_landing(tmp_path):
    out = tmp_path / "run"
    proc = start_sim(out, "--vehicles", "3", "--speedup", "15")
    text, _ = proc.communicate(timeout=140)
    assert proc.returncode in (0, 1), text  # the outcome is the planner's; the track is the point
    s = json.loads((out / "summary.json").read_text())
    assert [v["final_state"] for v in s["per_vehicle"]] == ["done"] * 3, text  # landed, every one

    recording = Recording(out / "mission.rrd")
    report = {v.vehicle: v for v in mission_report(recording).per_vehicle}
    for v in (1, 2, 3):
        positions = recording.column(layout.position(v), "Points2D:positions")
        samples = recording.column(layout.observations(v), "Points2D:positions")
        home = np.array(positions.values[0][0], float)
        last = np.array(positions.values[-1][0], float)
        search_end = float(np.nanmax(samples.times))
        # the search ended far from home (the samples reach into the arena) and the track goes on
        assert float(np.linalg.norm(np.array(samples.values[-1][0]) - home)) > 0.2, v
        assert float(positions.times[-1]) > search_end + 1.0, (v, positions.times[-1], search_end)
        assert float(np.linalg.norm(last - home)) < 0.1, (v, last, home)  # landed where it took off
        assert report[v].final_position == pytest.approx(tuple(last))
        # the agent's own file follows it home: its rows are mission.rrd's up to its last, once each
        mine = Recording(agent_rrd(out, v)).column(layout.position(v), "Points2D:positions")
        offset = next(p["mission_start_sim_s"] for p in s["per_vehicle"] if p["sysid"] == v) - s["mission_start_sim_s"]
        mine_end = float(mine.times[-1]) + offset
        assert mine_end > search_end + 1.0, (v, mine_end, search_end)
        assert float(np.linalg.norm(np.array(mine.values[-1][0], float) - home)) < 0.1, v  # it landed in it
        assert int((positions.times <= mine_end + 1e-6).sum()) == len(mine), v
        assert np.all(np.diff(positions.times) >= 0), v
    assert_nothing_left(out)
