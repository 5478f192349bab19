"""Recordings a killed run leaves (cut off, empty, never merged) are read as far as they go."""

from __future__ import annotations

import json
import shutil

import pytest
from rerun.chunk import RrdReader

from swarm_mission.gcs.cli import main
from swarm_mission.observe.rrd_files import read_rrd, scan_frames
from swarm_mission.observe.rrd_merge import merge_recordings


def cut(src, dst, size: int):
    dst.write_bytes(src.read_bytes()[:size])
    return dst


def run_inspect(capsys, *paths, json_out: bool = True):
    capsys.readouterr()
    rc = main(["inspect", *map(str, paths), *(["--json"] if json_out else [])])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if json_out and rc == 0 else out), err


def test_a_whole_file_reads_as_the_sdk_reads_it(fastsim_recording):
    content = read_rrd(fastsim_recording.rrd)
    assert content.lost is None
    assert len(content.chunks) == len(RrdReader(fastsim_recording.rrd).stream().to_chunks())
    assert scan_frames(fastsim_recording.rrd).closed


def test_inspect_reads_a_half_truncated_recording_and_says_in_one_line_what_was_lost(fastsim_recording, tmp_path,
                                                                                        capsys):
    whole = fastsim_recording.rrd
    half = cut(whole, tmp_path / "mission.rrd", whole.stat().st_size // 2)
    rc, data, err = run_inspect(capsys, half)
    assert rc == 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(half) in lines[0] and "damaged" in lines[0] and "unreadable" in lines[0]
    assert "reaches mission time" in lines[0]
    assert data["vehicles"] == [1, 2, 3] and list(data["lost"]) == [str(half)]
    assert data["per_vehicle"] and data["duration_s"] > 0


@pytest.mark.parametrize("fraction", [0.0, 0.00001, 0.0001, 0.01, 0.3, 0.7, 0.999])
def test_a_file_cut_anywhere_gives_a_report_or_one_line_never_a_traceback(fastsim_recording, tmp_path, capsys,
                                                                           fraction):
    whole = fastsim_recording.rrd
    part = cut(whole, tmp_path / "part.rrd", int(whole.stat().st_size * fraction))
    rc, _, err = run_inspect(capsys, part, json_out=False)
    assert rc in (0, 2) and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1  # the report (rc 0) or the reason (rc 2): one line on stderr
    if rc == 2:
        assert str(part) in err


def test_a_recording_ending_at_a_message_boundary_says_it_was_not_closed(fastsim_recording, tmp_path):
    whole = fastsim_recording.rrd
    frames = scan_frames(whole)
    content = read_rrd(cut(whole, tmp_path / "open.rrd", frames.ends[len(frames.ends) // 2]))
    assert content.chunks and "not closed" in content.lost


def test_a_zero_byte_file_beside_good_ones_is_named_and_skipped(per_agent, tmp_path, capsys):
    _, paths, recording_id, _ = per_agent
    for p in paths:
        shutil.copy(p, tmp_path / p.name)
    (tmp_path / "agent9.rrd").write_bytes(b"")
    rc, data, err = run_inspect(capsys, tmp_path)
    assert rc == 0 and data["vehicles"] == [1, 2, 3] and data["recording_id"] == recording_id
    assert err.strip().splitlines() == [f"inspect: {tmp_path / 'agent9.rrd'}: empty file (0 bytes): "
                                        "nothing was recorded in it"]


def test_a_lone_zero_byte_file_is_one_line_and_exit_2(tmp_path, capsys):
    empty = tmp_path / "mission.rrd"
    empty.write_bytes(b"")
    rc, _, err = run_inspect(capsys, empty)
    assert rc == 2 and err.strip().splitlines() == [f"swarm-mission: {empty}: empty file (0 bytes): "
                                                    "nothing was recorded in it"]


def agents_folder(tmp_path, paths):
    """A full-stack run folder as a killed orchestrator leaves it: agents/<sysid>/agent.rrd only."""
    for v, p in enumerate(paths, start=1):
        (tmp_path / "agents" / str(v)).mkdir(parents=True)
        shutil.copy(p, tmp_path / "agents" / str(v) / "agent.rrd")
    return tmp_path


@pytest.mark.outcome
def test_a_run_folder_without_a_top_level_recording_reads_its_agents_files(per_agent, tmp_path, capsys):
    _, paths, _, result = per_agent
    run = agents_folder(tmp_path, paths)
    rc, data, err = run_inspect(capsys, run)
    assert rc == 0 and err == ""
    assert data["vehicles"] == [1, 2, 3] and data["files"] == [str(run / "agents" / str(v) / "agent.rrd")
                                                              for v in (1, 2, 3)]
    assert data["found"] is True and data["finder"] == result.finder


def test_an_empty_mission_rrd_falls_back_to_the_agents_files(per_agent, tmp_path, capsys):
    _, paths, _, _ = per_agent
    run = agents_folder(tmp_path, paths)
    (run / "mission.rrd").write_bytes(b"")
    rc, data, err = run_inspect(capsys, run)
    assert rc == 0 and data["vehicles"] == [1, 2, 3]
    (line,) = err.strip().splitlines()
    assert "mission.rrd: empty file" in line and "agents' files instead" in line


def test_several_paths_one_mission_per_recording_id(per_agent, fastsim_recording, capsys):
    _, paths, recording_id, _ = per_agent
    rc, data, _ = run_inspect(capsys, *paths)
    assert rc == 0 and data["vehicles"] == [1, 2, 3] and data["recording_id"] == recording_id
    rc, data, _ = run_inspect(capsys, paths[0], fastsim_recording.rrd)
    assert rc == 0 and isinstance(data, list) and len(data) == 2
    assert data[0]["recording_id"] == recording_id and data[0]["vehicles"] == [1]
    assert data[1]["files"] == [str(fastsim_recording.rrd)]


def test_several_paths_print_one_report_each(per_agent, fastsim_recording, capsys):
    _, paths, _, _ = per_agent
    rc, out, _ = run_inspect(capsys, paths[0], fastsim_recording.rrd, json_out=False)
    assert rc == 0 and out.count("(recording ") == 2


def test_the_merge_takes_a_killed_agents_file_as_far_as_it_goes(per_agent, tmp_path):
    _, paths, _, _ = per_agent
    damaged = cut(paths[1], tmp_path / "agent2.rrd", paths[1].stat().st_size // 2)
    empty = tmp_path / "agent3.rrd"
    empty.write_bytes(b"x")
    merged = merge_recordings([paths[0], damaged, empty], tmp_path / "mission.rrd", skip_unreadable=True)
    assert merged.vehicles == [1, 2] and merged.inputs == 2
    assert set(merged.lost) == {str(damaged), str(empty)}
    with pytest.raises(ValueError, match="agent3.rrd"):
        merge_recordings([paths[0], empty], tmp_path / "again.rrd")


def test_the_run_merge_takes_killed_agents_files_quietly_and_says_so_in_its_note(per_agent, tmp_path):
    """An interrupted swarm leaves agent files without their end: merged, one note, no warning per file."""
    import warnings

    from swarm_mission.gcs.recording import merge_agent_recordings

    _, paths, _, _ = per_agent
    run = agents_folder(tmp_path, paths)
    for v in (2, 3):
        frames = scan_frames(run / "agents" / str(v) / "agent.rrd")
        cut(paths[v - 1], run / "agents" / str(v) / "agent.rrd", frames.ends[-1])  # not closed
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out, note = merge_agent_recordings(run, [1, 2, 3])
    assert out == run / "mission.rrd" and not [w for w in caught if "footer" in str(w.message)]
    assert "merged 3 agent recordings" in note and "2 damaged" in note and "agents/2/agent.rrd (not closed" in note
