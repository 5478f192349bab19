"""The merged recording follows each vehicle home: the positions the ground heard after the last
one its agent logged (an agent logs its own only until the find or T_max) join its position
entity, so inspect's last logged position and the PNG's flown paths include the return legs."""

from __future__ import annotations

import pytest

from swarm_mission.observe import rerun_layout as layout
from swarm_mission.observe.rrd_merge import merge_recordings
from swarm_mission.observe.rrd_reader import Recording, mission_report


def test_ground_positions_after_an_agents_last_one_join_its_track(per_agent, tmp_path):
    _, paths, _, _ = per_agent
    before = Recording(paths[1]).column(layout.position(2), "Points2D:positions")
    t_last = float(before.times[-1])
    home = (3.0, 4.0)
    ground = {2: [(t_last - 5.0, 99.0, 99.0),  # the agent logged this stretch itself: not added
                  (t_last + 1.0, 50.0, 50.0), (t_last + 20.0, 20.0, 20.0), (t_last + 40.0, *home)],
              7: [(1.0, 1.0, 1.0)]}  # a vehicle the recording does not hold: nothing to add it to
    out = tmp_path / "mission.rrd"
    merged = merge_recordings(paths, out, positions=ground)
    assert merged.vehicles == [1, 2, 3]

    recording = Recording(out)
    after = recording.column(layout.position(2), "Points2D:positions")
    assert len(after) == len(before) + 3
    assert [float(t) for t in after.times[-3:]] == pytest.approx([t_last + 1.0, t_last + 20.0, t_last + 40.0])
    assert (99.0, 99.0) not in [tuple(map(float, v[0])) for v in after.values]
    report = mission_report(recording)
    final = {v.vehicle: v.final_position for v in report.per_vehicle}
    assert final[2] == pytest.approx(home)  # the last logged position is where it landed
    other = Recording(paths[0]).column(layout.position(1), "Points2D:positions")
    assert final[1] == pytest.approx(tuple(map(float, other.values[-1][0])))  # no ground fixes: as it was
    assert not recording.has(layout.position(7))
