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


def agent_file(path, recording_id, config, vehicle: int, start_ms: int, fixes_ms: list[int], home):
    """An agent's own file as the agent writes it: samples while it searches, then ``on_position``
    at every fix of its return and landing (its own mission time: from its own start)."""
    from swarm_mission.observe.rerun_observer import RerunObserver
    from swarm_mission.types import Observation

    observer = RerunObserver(path, recording_id=recording_id, vehicles=[vehicle], log_truth=False,
                             log_wall_time=False, config=config, sample_batch=8)
    for k in range(20):  # the search: a sample every 0.5 s
        observer.on_observation(vehicle, Observation(1.0 + k, 2.0, 0.5, 0.5 * k, vehicle, k))
    t_own = [(ms - start_ms) / 1000.0 for ms in fixes_ms]
    for k, t in enumerate(t_own):  # after the find: every fix, towards home
        f = 1.0 - k / (len(t_own) - 1)
        observer.on_position(vehicle, t, (home[0] + 20.0 * f, home[1] + 2.0 * f))
    observer.on_mission_end({"found": True, "found_by": vehicle, "t_found": 9.5, "t_end": t_own[-1]})
    return t_own


def test_an_agent_that_logs_its_return_gets_no_ground_row_twice_nor_out_of_order(case1_config, tmp_path):
    """The agent logs its fixes through the landing: the ground heard the same fixes, stamped on the
    same boot clock but through another sum (the stub's boot offset, the swarm's start), so only the
    ground's rows after the agent's last fix join, in time order, none of them twice."""
    from swarm_mission.observe.rerun_streams import new_recording_id

    rid = new_recording_id(case1_config.name)
    boot_offset = {1: 12.345678, 2: 3.217}  # each autopilot's boot clock minus the sim clock
    start_ms = {1: 20_000, 2: 11_190}  # each agent's mission start on its own boot clock
    start_sim = {v: start_ms[v] / 1000.0 - boot_offset[v] for v in (1, 2)}
    swarm_start = min(start_sim.values())
    offsets = {v: start_sim[v] - swarm_start for v in (1, 2)}  # as summary.json's give them
    homes = {1: (3.0, 4.0), 2: (6.0, 4.0)}
    paths, own, ground = [], {}, {}
    for v in (1, 2):
        fixes = [start_ms[v] + 10_000 + 100 * k + (7 if k % 3 else 0) for k in range(60)]  # 10 Hz, a jitter
        paths.append(tmp_path / f"agent{v}.rrd")
        own[v] = agent_file(paths[-1], rid, case1_config, v, start_ms[v], fixes, homes[v])
        heard = fixes + [fixes[-1] + 100 * k for k in range(1, 11)]  # the agent has stopped: on the ground
        track = [(ms / 1000.0 - boot_offset[v] - swarm_start, *homes[v]) for ms in heard]
        ground[v] = track[::-1] if v == 2 else track  # the order heard does not matter
    out = tmp_path / "mission.rrd"
    merge_recordings(paths, out, clock_offsets=offsets, clock_reference="stub sim time", positions=ground)

    recording = Recording(out)
    for v in (1, 2):
        merged = recording.column(layout.position(v), "Points2D:positions")
        times = [float(t) for t in merged.times]
        agent_rows = 20 + 60  # its samples, then every fix of its return
        assert len(times) == agent_rows + 10  # the ground adds the 10 fixes after the agent's last, no more
        assert times == sorted(times) and len(set(round(t, 6) for t in times)) == len(times)
        shifted = [t + offsets[v] for t in own[v]]
        assert times[20:agent_rows] == pytest.approx(shifted, abs=1e-6)  # its own rows, on the swarm's clock
        assert times[agent_rows:] == pytest.approx([shifted[-1] + 0.1 * k for k in range(1, 11)], abs=1e-6)
        assert tuple(map(float, merged.values[-1][0])) == pytest.approx(homes[v])
