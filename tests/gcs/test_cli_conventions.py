"""Command-line conventions: pipes, JSON on stdout and words on stderr, one line and exit 2 that
names the option the user typed, no run folder left by a start that failed before it began."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from swarm_mission.gcs.cli import EXIT_CLOSED_PIPE, main

ROOT = Path(__file__).resolve().parents[2]
CASE1 = str(ROOT / "configs" / "case1.toml")


def test_a_closed_pipe_is_a_quiet_exit():
    """`swarm-mission fastsim ... | head -1`: the reader went away before the report was written."""
    proc = subprocess.Popen([sys.executable, "-m", "swarm_mission.gcs.cli", "fastsim", CASE1,
                             "--set", "mission.robots=2", "--mapping", "none"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    proc.stdout.close()  # nobody reads: the first line written meets a closed pipe
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == EXIT_CLOSED_PIPE and b"Traceback" not in err and b"BrokenPipe" not in err


def test_bench_planner_prints_json_alone_on_stdout_and_its_words_on_stderr(capsys):
    assert main(["bench", "planner", "--samples", "30", "--peers", "1", "--decisions", "1", "--no-gap",
                 "--optimizer", "algorithm1"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["samples"] == 30 and result["optimizer"] == "algorithm1"
    assert "planner N=30 M=1 optimizer=algorithm1" in err and "gap not checked" in err and "None" not in err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_an_ardupilot_binary_that_cannot_run_is_one_line_and_leaves_no_run_folder(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["sim", CASE1, "--autopilot", "ardupilot", "--ardupilot-bin", "/etc/passwd", "--out", str(run)]) == 2
    assert one_line(capsys.readouterr().err) == ("swarm-mission: --ardupilot-bin /etc/passwd: not executable "
                                                 "(the ArduCopter SITL binary, e.g. build/sitl/bin/arducopter)")
    assert not run.exists()
    assert main(["sim", CASE1, "--autopilot", "ardupilot", "--ardupilot-bin", str(tmp_path / "nope"),
                 "--out", str(run)]) == 2
    assert "--ardupilot-bin" in one_line(capsys.readouterr().err) and not run.exists()


def test_an_ardupilot_start_that_fails_before_launching_leaves_no_run_folder(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["sim", CASE1, "--autopilot", "ardupilot", "--out", str(run)]) == 2  # no binary named
    assert "needs the binary" in capsys.readouterr().err and not run.exists()


def test_fastsim_robots_0_is_blamed_on_robots(capsys):
    assert main(["fastsim", CASE1, "--robots", "0"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "--robots 0: mission.robots: must be >= 1" in line and "--set" not in line


def test_sim_speedup_nan_is_blamed_on_speedup(tmp_path, capsys):
    assert main(["sim", CASE1, "--speedup", "nan", "--out", str(tmp_path / "run")]) == 2
    line = one_line(capsys.readouterr().err)
    assert line == "swarm-mission: --speedup nan: must be a finite number > 0" and not (tmp_path / "run").exists()
