"""``swarm-mission experiment perturb`` (sim/sensitivity.py): the same seed with its starts moved."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from swarm_mission.config import load_config
from swarm_mission.gcs.orchestrator import CLI
from swarm_mission.mission.starts import robot_starts
from swarm_mission.sim.sensitivity import markdown, moved_homes, perturbation_rows

ROOT = Path(__file__).resolve().parents[2]
CASE1 = str(ROOT / "configs" / "case1.toml")


def test_draw_zero_is_the_mission_itself_and_the_moves_are_reproducible_and_of_size_sigma():
    cfg = load_config(CASE1, ["mission.seed=4"])
    assert moved_homes(cfg, 5, 0.3, 4, 0) == [list(p) for p in robot_starts(cfg, 5)]
    a = np.array(moved_homes(cfg, 5, 0.3, 4, 1))
    assert np.array_equal(a, np.array(moved_homes(cfg, 5, 0.3, 4, 1)))
    assert not np.array_equal(a, np.array(moved_homes(cfg, 5, 0.3, 4, 2)))
    moves = np.concatenate([np.array(moved_homes(cfg, 5, 0.3, 4, d)) - np.array(robot_starts(cfg, 5))
                            for d in range(1, 40)])
    assert 0.25 < moves.std() < 0.35


def test_a_row_per_sigma_with_every_seed_and_draw():
    report = perturbation_rows(CASE1, [0, 1], 2, [0.0, 0.05], 2, ["mission.t_max=6"])
    assert [r["sigma_m"] for r in report["rows"]] == [0.0, 0.05]
    unmoved = report["rows"][0]
    # σ = 0: every draw is the unmoved mission, so every draw's median is the same
    assert len(set(map(str, unmoved["median_tau_per_draw"]))) == 1 and unmoved["draws_within_tolerance"] == "1/1"
    moved = report["rows"][1]["seeds"]["1"]
    assert moved[0]["homes"] != moved[1]["homes"]
    assert "| 0.05 | seed 0: " in markdown(report)


def test_the_command_writes_its_json(tmp_path):
    out = tmp_path / "p.json"
    proc = subprocess.run([sys.executable, *CLI, "experiment", "perturb", CASE1,
                           "--seeds", "0", "--robots", "2", "--sigmas", "0.1", "--draws", "2", "--quiet",
                           "--set", "mission.t_max=6", "--json", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(out.read_text())
    assert report["command"].startswith("swarm-mission experiment perturb") and report["rows"][0]["sigma_m"] == 0.1
