"""Per-agent recordings of one mission merge into one mission.rrd that reads back completely."""

from __future__ import annotations

from collections import Counter

import pytest
from rerun.chunk import RrdReader

from swarm_mission.observe import rerun_layout as layout
from swarm_mission.observe.rerun_observer import RerunObserver
from swarm_mission.observe.rrd_merge import merge_recordings
from swarm_mission.observe.rrd_reader import (Recording, blueprint_views, clock_info, clock_offsets, mission_report,
                                             read_events)


def temporal_rows(path) -> Counter:
    """Rows per entity on the mission_time timeline (static data may be deduplicated by a merge)."""
    rows = Counter()
    for chunk in RrdReader(path).stream():
        if layout.MISSION_TIME in chunk.timeline_names:
            rows[chunk.entity_path] += chunk.num_rows
    return rows


def test_each_agent_file_holds_its_own_vehicle(per_agent):
    _, paths, recording_id, _ = per_agent
    for v, path in enumerate(paths, start=1):
        recording = Recording(path)
        assert recording.recording_id == recording_id and recording.vehicles() == [v]


def test_merge_gives_one_recording_with_every_vehicle_and_the_truth(per_agent, case1_config, tmp_path):
    from swarm_mission.world import SignalField

    _, paths, recording_id, result = per_agent
    out = tmp_path / "mission.rrd"
    merged = merge_recordings(paths, out, truth=SignalField(case1_config.world))
    assert merged.recording_id == recording_id and merged.vehicles == [1, 2, 3] and merged.inputs == 3
    reader = RrdReader(out)
    assert [s.recording_id for s in reader.recordings()] == [recording_id]
    assert reader.blueprints()  # one blueprint for the whole swarm
    names = {name for _, name in blueprint_views(out)}
    assert {"GP mean v1", "GP mean v2", "GP mean v3", "arena"} <= names

    expected = Counter()
    for path in paths:
        expected += temporal_rows(path)
    assert temporal_rows(out) == expected  # nothing lost, nothing duplicated

    report = mission_report(Recording(out))
    assert report.has_truth and report.found == result.found and report.finder == result.finder
    assert {v.vehicle: v.samples for v in report.per_vehicle} == {r.robot: r.samples_taken for r in result.per_robot}


def test_merge_refuses_mixed_recordings_and_overwriting_an_input(per_agent, tmp_path, case1_config):
    _, paths, _, _ = per_agent
    other = RerunObserver(tmp_path / "other.rrd", recording_id="another-mission", vehicles=[1], log_truth=False)
    other.on_mission_start(case1_config, 3, None)
    other.close()
    with pytest.raises(ValueError, match="different recordings"):
        merge_recordings([paths[0], other.path], tmp_path / "m.rrd")
    with pytest.raises(ValueError, match="also an input"):
        merge_recordings(paths, paths[0])
    with pytest.raises(ValueError):
        merge_recordings([], tmp_path / "m.rrd")


def test_ground_station_events_join_the_merged_event_log(per_agent, tmp_path):
    """The orchestrator adds what only it saw (a lockstep hold released for a dead or silent agent)."""
    _, paths, _, _ = per_agent
    out = tmp_path / "mission.rrd"
    text = "lockstep: vehicle 2's hold released (silent) after 5.0 s of wall"
    merge_recordings(paths, out, events=[(12.5, text, 2)])
    events = [e for e in read_events(Recording(out)) if e.kind == "lockstep"]
    assert [(e.t, e.text, e.vehicle, e.level) for e in events] == [(pytest.approx(12.5), text, 2, "WARN")]


@pytest.mark.outcome
def test_merge_puts_every_agent_on_the_swarms_clock_and_the_swarms_figures(per_agent, tmp_path):
    """Issue 13: inspect and the PNG said t_found on the finder's own clock (from its own takeoff)
    and decisions = the finder's own, while summary.json said the swarm's."""
    _, paths, _, result = per_agent
    plain = mission_report(Recording(paths))
    finder = plain.finder
    assert plain.found and finder is not None
    offsets = {v: 0.1 * v for v in (1, 2, 3)}  # each agent took off 0.1·v s after the swarm's t = 0
    out = tmp_path / "mission.rrd"
    merge_recordings(paths, out, clock_offsets=offsets, result={"decisions": 99, "t_found": 1.0, "tau": 0.5})
    report = mission_report(Recording(out))
    assert report.t_found == pytest.approx(plain.t_found + offsets[finder])
    assert report.result["decisions"] == 99 and report.result["tau"] == 0.5
    shifted = {(e.vehicle, e.text): e.t for e in report.events}
    for e in plain.events:
        if e.vehicle in offsets:
            assert shifted[(e.vehicle, e.text)] == pytest.approx(e.t + offsets[e.vehicle])
    assert [e.t for e in report.events] == sorted(e.t for e in report.events)


def mission_times_ns(path, entity: str) -> list[int]:
    """Every mission_time stamp (ns) of ``entity`` in one file, sorted."""
    stamps = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity and layout.MISSION_TIME in chunk.timeline_names:
            stamps += chunk.to_record_batch().column(layout.MISSION_TIME).cast("int64").to_pylist()
    return sorted(stamps)


# Issue 14: each agent's own mission clock starts at its own mission start; these are the seconds
# from the swarm's start to each agent's (vehicle 1 started first).
OFFSETS = {1: 0.0, 2: 1.5, 3: 0.75}


@pytest.fixture(scope="module")
def shifted(per_agent, tmp_path_factory):
    _, paths, _, _ = per_agent
    out = tmp_path_factory.mktemp("shifted") / "mission.rrd"
    merged = merge_recordings(paths, out, clock_offsets=OFFSETS, clock_reference="SYSTEM_TIME",
                              events=[(2.0, "lockstep: vehicle 2's hold released (silent)", 2)])
    return out, merged


def test_merge_moves_each_vehicles_rows_by_its_own_offset(per_agent, shifted):
    """Every temporal row of a vehicle's entities lands at its own time + its offset, exactly (ns);
    the step timeline and static data are as they were."""
    _, paths, _, _ = per_agent
    out, merged = shifted
    assert merged.shifted == OFFSETS
    for v, path in zip((1, 2, 3), paths):
        delta = round(OFFSETS[v] * 1e9)
        for entity in (layout.position(v), layout.observations(v), layout.plan(v), layout.gp_mean(v),
                       layout.scalar(v, "signal")):
            own = mission_times_ns(path, "/" + entity)
            assert own, entity
            assert mission_times_ns(out, "/" + entity) == [t + delta for t in own], entity
        before, after = Recording(path), Recording(out)
        for entity, component in ((layout.position(v), "Points2D:positions"), (layout.plan(v), "Arrows2D:vectors")):
            assert list(after.column(entity, component).steps) == list(before.column(entity, component).steps)
            assert after.column(entity, component).values == before.column(entity, component).values
        for component in ("Points2D:colors", "Points2D:labels", "Points2D:radii"):  # the static look
            assert after.static(layout.position(v), component) == before.static(layout.position(v), component)
    # the ground station's events are on the swarm's clock already: as given
    lockstep = [e for e in read_events(Recording(out)) if e.kind == "lockstep"]
    assert [e.t for e in lockstep] == [pytest.approx(2.0)]


@pytest.mark.outcome
def test_a_shifted_merge_reads_back_on_one_clock_without_adding_the_offsets_again(per_agent, shifted):
    _, paths, _, _ = per_agent
    out, _ = shifted
    recording = Recording(out)
    assert clock_offsets(recording) == {}  # nothing left to add at read time
    assert clock_info(recording) == {"reference": "SYSTEM_TIME", "applied": True, "offsets": OFFSETS, "own_clock": []}
    report = mission_report(recording)
    assert report.clock["reference"] == "SYSTEM_TIME" and report.clock["applied"] is True
    own = {v: mission_report(Recording(p)) for v, p in zip((1, 2, 3), paths)}  # each file on its own clock
    for v in (1, 2, 3):
        for e in own[v].events:
            assert any(m.text == e.text and m.vehicle == v and m.t == pytest.approx(e.t + OFFSETS[v], abs=1e-9)
                       for m in report.events), (v, e.text)
    finder = report.finder
    assert finder is not None and own[finder].found
    assert report.t_found == pytest.approx(own[finder].t_found + OFFSETS[finder], abs=1e-9)
    assert report.found_position == own[finder].found_position  # looked up on the shifted positions
    assert [e.t for e in report.events] == sorted(e.t for e in report.events)


@pytest.mark.outcome
def test_an_older_merge_without_the_applied_flag_is_shifted_when_read(per_agent, tmp_path):
    """Files merged before the merge shifted the data carry only the offsets: the reader adds them."""
    from rerun import AnyValues

    from swarm_mission.observe.rerun_observer import open_recording

    _, paths, recording_id, _ = per_agent
    old = tmp_path / "old.rrd"
    stream = open_recording(old, recording_id, application_id=layout.APPLICATION_ID, send_properties=False)
    for path in paths:
        stream.send_chunks(RrdReader(path).stream().to_chunks())
    stream.send_property(layout.CLOCK_PROPERTY, AnyValues(**{f"v{v}": s for v, s in OFFSETS.items()}))
    stream.flush()
    stream.disconnect()
    recording = Recording(old)
    assert clock_offsets(recording) == OFFSETS and clock_info(recording)["applied"] is False
    plain = mission_report(Recording(paths))
    report = mission_report(recording)
    assert report.t_found == pytest.approx(plain.t_found + OFFSETS[plain.finder], abs=1e-9)
    assert report.found_position == plain.found_position


def test_a_vehicle_without_an_offset_stays_on_its_own_clock_and_the_property_says_so(per_agent, tmp_path):
    _, paths, _, _ = per_agent
    out = tmp_path / "mission.rrd"
    merged = merge_recordings(paths, out, clock_offsets={1: 0.0, 2: 1.5, 7: 9.0}, clock_reference="stub sim time")
    assert merged.shifted == {1: 0.0, 2: 1.5}  # vehicle 7 has no file: its offset applies to nothing
    assert mission_times_ns(out, "/" + layout.position(3)) == mission_times_ns(paths[2], "/" + layout.position(3))
    info = clock_info(Recording(out))
    assert info["own_clock"] == [3] and info["offsets"] == {1: 0.0, 2: 1.5} and info["reference"] == "stub sim time"


def test_offsets_refuse_a_file_holding_several_vehicles(fastsim_recording, tmp_path):
    """One clock per file: the fast simulator's single file (all vehicles) cannot take per-vehicle offsets."""
    with pytest.raises(ValueError, match="holds vehicles 1, 2, 3"):
        merge_recordings([fastsim_recording.rrd], tmp_path / "m.rrd", clock_offsets={1: 0.0, 2: 1.0, 3: 2.0})
    merged = merge_recordings([fastsim_recording.rrd], tmp_path / "m.rrd")  # no offsets: merged as it is
    assert merged.shifted is None and clock_info(Recording(tmp_path / "m.rrd")) == {}


def test_inspect_says_which_clock_a_merged_recording_is_on(shifted, capsys):
    from swarm_mission.gcs.cli import main

    out, _ = shifted
    capsys.readouterr()
    assert main(["inspect", str(out)]) == 0
    text = " ".join(capsys.readouterr().out.split())  # rich wraps long lines
    assert ("clock: the swarm's mission clock via SYSTEM_TIME; offsets applied at the merge: "
            "v1 +0.000 s, v2 +1.500 s, v3 +0.750 s") in text


def test_the_merged_event_log_is_sorted_on_mission_time(tmp_path, case1_config):
    """Two agents' events interleave in time; after the merge every /events chunk is in mission-time order."""
    from rerun.chunk import RrdReader

    observers = {v: RerunObserver(tmp_path / f"agent{v}.rrd", recording_id="m-5", vehicles=[v], config=case1_config,
                                  log_truth=False) for v in (1, 3)}
    for v, times in ((1, (1.0, 3.0, 5.0)), (3, (2.0, 4.0))):
        observers[v].at(0.0, v)
        observers[v].log_position(v, (0.5, 0.5))  # the file's vehicle, for its clock offset
        for t in times:
            observers[v].on_event(v, t, f"v{v}: an event at {t} s")
        observers[v].close()
    out = tmp_path / "mission.rrd"
    merge_recordings([o.path for o in observers.values()], out, clock_offsets={1: 0.0, 3: 0.5})
    stamps = [chunk.to_record_batch().column(layout.MISSION_TIME).cast("int64").to_pylist()
              for chunk in RrdReader(out).stream() if chunk.entity_path == "/" + layout.EVENTS]
    assert stamps and all(s == sorted(s) for s in stamps)
    assert [e.t for e in read_events(Recording(out))] == [1.0, 2.5, 3.0, 4.5, 5.0]
