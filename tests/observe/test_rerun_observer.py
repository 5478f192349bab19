"""The Rerun observer's recording, read back with the SDK (rerun.chunk.RrdReader)."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import time

import numpy as np
import pytest

from swarm_mission.observe import rerun_layout as layout
from swarm_mission.observe.rerun_observer import MAX_GP_GRID, RerunObserver, new_recording_id
from swarm_mission.observe.rrd_reader import (Recording, blueprint_views, image_shapes, images, mission_report,
                                              read_events)

VEHICLES = [1, 2, 3]


def test_one_recording_with_the_documented_entities(recording):
    assert recording.application_id == layout.APPLICATION_ID
    assert recording.vehicles() == VEHICLES
    for static in (layout.ARENA, layout.TRUTH_FIELD, layout.TRUTH_SOURCE):
        assert recording.has(static)
    assert recording.static(layout.TRUTH_SOURCE, "Points2D:positions") is not None
    for v in VEHICLES:
        for entity in (layout.position(v), layout.path(v), layout.plan(v), layout.observations(v),
                       layout.gp_mean(v), layout.gp_std(v)):
            assert recording.has(entity), entity
        for name in ("alpha", "omega", "sigma", "gamma", "acquisition", "samples", "planning_ms"):
            assert recording.has(layout.scalar(v, name)), name
    assert recording.has(layout.EVENTS)


def test_both_timelines_on_vehicle_data(recording):
    plans = recording.column(layout.plan(1), "Arrows2D:vectors")
    assert np.all(np.isfinite(plans.times)) and np.all(np.diff(plans.times) > 0)
    assert list(plans.steps) == list(range(len(plans)))  # step k: the vehicle's k-th decision


def test_every_path_has_the_simulators_waypoints(recording, fastsim_recording):
    for robot in fastsim_recording.result["per_robot"]:
        paths = recording.column(layout.path(robot["robot"]), "LineStrips2D:strips")
        last = np.array(paths.values[-1][0])
        expected = np.array([(x, y) for _, x, y in robot["path"]])
        assert last.shape == expected.shape
        np.testing.assert_allclose(last, expected, atol=1e-5)  # float32 in the file
        assert paths.times[-1] == pytest.approx(fastsim_recording.result["t_end"])


def test_observations_are_every_sample_coloured_by_value(recording, fastsim_recording):
    for robot in fastsim_recording.result["per_robot"]:
        entity = layout.observations(robot["robot"])
        points = recording.column(entity, "Points2D:positions")
        values = recording.column(entity, "value")
        colors = recording.column(entity, "Points2D:colors")
        assert len(points) == len(values) == len(colors) == robot["samples_taken"]
        assert np.all(np.diff(points.times) > 0)
        signal = np.array([v[0] for v in values.values])
        assert signal.min() >= 0.0 and signal.max() <= 1.0
        assert len({c[0] for c in colors.values}) > 3  # the colour follows the value


@pytest.mark.outcome
def test_found_event_names_the_finder(recording, fastsim_recording):
    result = fastsim_recording.result
    found = [e for e in read_events(recording) if e.kind == "found"]
    assert len(found) == 1
    assert found[0].vehicle == result["finder"] and found[0].t == pytest.approx(result["t_found"])
    assert found[0].level == "INFO" and found[0].text.startswith("FOUND") and found[0].finder == result["finder"]


def test_gp_images_only_at_replans_and_bounded(recording, fastsim_recording, case1_config):
    from swarm_mission.world import SignalField

    for robot in fastsim_recording.result["per_robot"]:
        v = robot["robot"]
        plan_times = recording.column(layout.plan(v), "Arrows2D:vectors").times
        alpha_times = recording.column(layout.scalar(v, "alpha"), "Scalars:scalars").times  # model-based only
        times, means = images(recording, layout.gp_mean(v))
        std_times, stds = images(recording, layout.gp_std(v))
        assert len(means) == robot["decisions"] - 1  # every replan but the first decision (gp_every = 1)
        np.testing.assert_allclose(times, alpha_times)
        assert set(np.round(times, 6)) <= set(np.round(plan_times, 6)) and 0.0 not in times
        np.testing.assert_allclose(std_times, times)
        for shape in image_shapes(recording, layout.gp_mean(v)) + image_shapes(recording, layout.gp_std(v)):
            assert max(shape) <= MAX_GP_GRID
        assert all(np.all(s >= 0) for s in stds)
        # Orientation: rows run along y, as the truth; by the end the model resembles the field.
        n = means[-1].shape[0]
        _, truth = SignalField(case1_config.world).grid(n)
        rmse = float(np.sqrt(np.mean((means[-1] - truth.reshape(n, n)) ** 2)))
        flipped = float(np.sqrt(np.mean((means[-1][::-1] - truth.reshape(n, n)) ** 2)))
        assert rmse < 0.1 and rmse < flipped


def test_images_carry_their_transform_into_metres(recording, case1_config):
    (x0, x1), (y0, y1) = case1_config.world.arena
    for entity in (layout.TRUTH_FIELD, layout.gp_mean(1)):
        translation = recording.static(entity, "Transform3D:translation")[0]
        scale = recording.static(entity, "Transform3D:scale")[0]
        height, width = image_shapes(recording, entity)[0] if entity != layout.TRUTH_FIELD else _static_shape(recording, entity)
        assert translation[:2] == pytest.approx([x0, y0])
        assert scale[0] * width == pytest.approx(x1 - x0, rel=1e-6) and scale[1] * height == pytest.approx(y1 - y0, rel=1e-6)
    assert recording.static(layout.WORLD, "Transform3D:mat3x3")[0] == pytest.approx(sum(layout.Y_UP, []))


def _static_shape(recording, entity):
    fmt = recording.static(entity, "DepthImage:format")[0]
    return fmt["height"], fmt["width"]


def test_blueprint_presets_the_layout(fastsim_recording):
    views = blueprint_views(fastsim_recording.rrd)
    names = {name for _, name in views}
    kinds = [kind for kind, _ in views]
    assert "arena" in names and "events" in names
    assert {f"GP mean v{v}" for v in VEHICLES} | {f"GP std v{v}" for v in VEHICLES} <= names
    assert kinds.count("2D") == 1 + 2 * len(VEHICLES) and kinds.count("TextLog") == 1 and kinds.count("TimeSeries") >= 5


def test_gp_every_k_and_the_grid_bound(tmp_path, case1_config):
    from swarm_mission.sim.engine import simulate

    with pytest.raises(ValueError):
        RerunObserver(tmp_path / "x.rrd", recording_id="x", gp_grid=MAX_GP_GRID + 1)
    observer = RerunObserver(tmp_path / "k.rrd", recording_id=new_recording_id("case1"), gp_every=3, gp_grid=16,
                             log_wall_time=False)
    result = simulate(case1_config, observer=observer, mapping="none")
    recording = Recording(tmp_path / "k.rrd")
    for robot in result.per_robot:
        replans = robot.decisions - 1
        times, means = images(recording, layout.gp_mean(robot.robot))
        assert len(means) == math.ceil(replans / 3) and all(m.shape == (16, 16) for m in means)


def test_drawing_the_model_is_not_planning_time(tmp_path, case1_config):
    """on_model runs after the planner's timings: an observer that takes 1000 s there changes nothing."""
    from swarm_mission.sim.engine import simulate

    offset = [0.0]

    def clock():
        return time.perf_counter() + offset[0]

    class SlowObserver(RerunObserver):
        def on_model(self, robot, t, X, y, hyper):
            offset[0] += 1000.0
            super().on_model(robot, t, X, y, hyper)

    observer = SlowObserver(tmp_path / "slow.rrd", recording_id="slow", gp_grid=8, log_wall_time=False)
    result = simulate(case1_config, observer=observer, clock=clock, mapping="none")
    assert offset[0] > 0 and max(result.planning_ms) < 1e5


def test_agent_events_levels_and_no_truth(tmp_path, case1_config):
    """An agent's own file: its vehicle only, state transitions and failsafes in the event log."""
    from swarm_mission.types import Observation

    path = tmp_path / "agent2.rrd"
    observer = RerunObserver(path, recording_id="m-1", vehicles=[2])
    observer.on_mission_start(case1_config, 3, None)
    observer.on_state(2, 0.5, "TAKEOFF", "armed")
    observer.on_observation(2, Observation(0.1, 0.2, 0.3, 1.0, 2, 1))
    observer.on_observation(1, Observation(0.5, 0.5, 0.3, 1.0, 1, 1))  # not this agent's vehicle
    observer.on_event(2, 2.0, "FAILSAFE: link lost for 5 s")
    observer.on_event(2, 3.0, "command rejected: GUIDED (MAV_RESULT_DENIED)")
    observer.on_mission_end({"found": False, "t_end": 4.0})
    recording = Recording(path)
    assert recording.recording_id == "m-1" and recording.vehicles() == [2]
    assert len(recording.column(layout.observations(2), "Points2D:positions")) == 1
    assert not recording.has(layout.TRUTH_FIELD) and recording.has(layout.ARENA)
    events = read_events(recording)
    by_kind = {e.kind: e for e in events}
    assert by_kind["state"].text == "v2 → TAKEOFF (armed)" and by_kind["state"].vehicle == 2
    assert by_kind["failsafe"].level == "WARN" and by_kind["command"].level == "WARN"
    assert [e.kind for e in events][0] == "start" and events[-1].kind == "end" and events[-1].t == 4.0
    assert all(e.vehicle == 2 for e in events)


def test_agent_observer_set_up_from_its_config_hears_a_peers_found(tmp_path, case1_config):
    """An agent that never calls on_mission_start still gets the arena and blueprint (config=)."""
    path = tmp_path / "agent1.rrd"
    observer = RerunObserver(path, recording_id="m-2", vehicles=[1], config=case1_config, log_truth=False)
    observer.on_found(3, 12.5, (1.9, 2.28))  # a peer's FOUND, as the agent learns it
    observer.on_mission_end({"found": True, "found_by": 3, "t_found": 12.5, "t_end": 14.0, "decisions": 4})
    recording = Recording(path)
    assert recording.has(layout.ARENA) and blueprint_views(path)
    events = read_events(recording)
    assert [e.kind for e in events] == ["found_heard", "end"]
    assert events[0].vehicle == 1 and "from v3" in events[0].text and "found by v3" in events[1].text
    assert recording.property(layout.RESULT_PROPERTY)["found_by"] == 3
    report = mission_report(recording)
    assert report.found and report.finder == 3 and report.t_found == 12.5


@pytest.mark.skipif(shutil.which("rerun", path=os.path.dirname(os.sys.executable)) is None,
                    reason="the rerun CLI is not installed next to this Python")
def test_the_rerun_cli_verifies_the_file(fastsim_recording):
    rerun = shutil.which("rerun", path=os.path.dirname(os.sys.executable))
    done = subprocess.run([rerun, "rrd", "verify", str(fastsim_recording.rrd)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]


def test_two_recordings_in_one_process_and_background_gp_images(tmp_path, case1_config):
    """Two observers side by side (their own streams): GP images drawn on a worker thread are the same."""
    from swarm_mission.observe.fanout import FanOutObserver
    from swarm_mission.sim.engine import simulate

    inline = RerunObserver(tmp_path / "inline.rrd", recording_id="a", gp_grid=12, log_wall_time=False)
    worker = RerunObserver(tmp_path / "worker.rrd", recording_id="b", gp_grid=12, log_wall_time=False,
                           background_models=True)
    simulate(case1_config, observer=FanOutObserver(inline, worker), mapping="none")
    a, b = Recording(inline.path), Recording(worker.path)
    assert (a.recording_id, b.recording_id) == ("a", "b")
    for v in VEHICLES:
        (ta, ia), (tb, ib) = images(a, layout.gp_mean(v)), images(b, layout.gp_mean(v))
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(a.column(layout.gp_mean(v), "DepthImage:buffer").steps,
                                      b.column(layout.gp_mean(v), "DepthImage:buffer").steps)
        for x, y in zip(ia, ib):
            np.testing.assert_allclose(x, y, atol=1e-6)


def events_sorted_in_file(path) -> bool:
    """Every /events chunk of ``path`` sorted on mission_time (what `rerun rrd stats` checks)."""
    from rerun.chunk import RrdReader

    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/" + layout.EVENTS and layout.MISSION_TIME in chunk.timeline_names:
            t = chunk.to_record_batch().column(layout.MISSION_TIME).cast("int64").to_pylist()
            if t != sorted(t):
                return False
    return True


def test_a_heard_found_is_on_the_hearers_clock_and_the_event_log_stays_sorted(tmp_path, case1_config):
    path = tmp_path / "agent5.rrd"
    observer = RerunObserver(path, recording_id="m-3", vehicles=[5], config=case1_config, log_truth=False,
                             compact=False)
    observer.on_event(5, 34.0, "failsafe: a warning at 34 s")
    observer.on_found(3, 33.9, (1.9, 2.28), 34.5)  # stamped by v3 at 33.9 s on its clock; v5 heard it at 34.5 s
    observer.on_mission_end({"found": True, "found_by": 3, "t_found": 33.9, "t_end": 40.0})
    events = read_events(Recording(path))
    heard = next(e for e in events if e.kind == "found_heard")
    assert heard.t == 34.5 and heard.t_found == 33.9 and "33.90 s on its clock" in heard.text
    assert events_sorted_in_file(path)
    report = mission_report(Recording(path))
    assert report.finder == 3 and report.t_found == 33.9  # the finder's stamp, not the hearing time


def test_a_heard_found_without_a_hearing_time_is_never_before_what_the_file_logged(tmp_path, case1_config):
    path = tmp_path / "agent5.rrd"
    observer = RerunObserver(path, recording_id="m-4", vehicles=[5], config=case1_config, log_truth=False,
                             compact=False)
    observer.on_event(5, 34.0, "failsafe: a warning at 34 s")
    observer.on_found(3, 33.9, (1.9, 2.28))
    observer.close()
    heard = next(e for e in read_events(Recording(path)) if e.kind == "found_heard")
    assert heard.t == 34.0 and events_sorted_in_file(path)
