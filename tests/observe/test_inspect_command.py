"""``swarm-mission inspect`` reports a recorded mission from the .rrd alone."""

from __future__ import annotations

import json
import shutil

import pytest

from swarm_mission.gcs.cli import main


def inspect_json(path, capsys) -> dict:
    capsys.readouterr()
    assert main(["inspect", str(path), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.outcome
def test_inspect_reports_vehicles_found_and_finder(fastsim_recording, capsys):
    result = fastsim_recording.result
    data = inspect_json(fastsim_recording.rrd, capsys)
    assert data["vehicles"] == [1, 2, 3]
    assert data["found"] is True and data["finder"] == result["finder"]
    assert abs(data["t_found"] - result["t_found"]) < 1e-6 and abs(data["duration_s"] - result["t_end"]) < 1e-6
    per_vehicle = {v["vehicle"]: v for v in data["per_vehicle"]}
    for robot in result["per_robot"]:
        v = per_vehicle[robot["robot"]]
        assert v["samples"] == robot["samples_taken"] and v["decisions"] == robot["decisions"]
        assert v["path_points"] == len(robot["path"])
    assert data["mission"]["config"] == "case1" and data["mission"]["robots"] == 3
    assert data["result"]["finder"] == result["finder"]
    assert any(e["kind"] == "found" and e["vehicle"] == result["finder"] for e in data["events"])


def test_inspect_a_run_folder_reads_summary_json(fastsim_recording, capsys):
    data = inspect_json(fastsim_recording.folder, capsys)
    assert data["summary"]["finder"] == data["finder"]


@pytest.mark.outcome
def test_inspect_reads_per_agent_files_together(fastsim_recording, tmp_path, capsys):
    # A folder without mission.rrd: its *.rrd files are one mission's per-agent files.
    shutil.copy(fastsim_recording.rrd, tmp_path / "agent1.rrd")
    data = inspect_json(tmp_path, capsys)
    assert data["files"] == [str(tmp_path / "agent1.rrd")] and data["found"] is True


@pytest.mark.outcome
def test_inspect_prints_a_readable_report(fastsim_recording, capsys):
    capsys.readouterr()
    assert main(["inspect", str(fastsim_recording.rrd)]) == 0
    out = capsys.readouterr().out
    assert f"FOUND by vehicle {fastsim_recording.result['finder']}" in out
    assert "samples" in out and "events" in out


def test_inspect_of_a_missing_path_is_a_user_error(tmp_path, capsys):
    assert main(["inspect", str(tmp_path / "nope.rrd")]) == 2
    assert "no such file" in capsys.readouterr().err
