"""``swarm-mission experiment perturb`` (sim/sensitivity.py): the same seed with its starts moved."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from swarm_mission.config import load_config
from swarm_mission.gcs.orchestrator import CLI
from swarm_mission.world.starts import robot_starts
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


def test_one_decision_taken_again_is_the_decision_flown_and_moves_only_where_the_samples_move():
    from swarm_mission.observe.base import NullObserver
    from swarm_mission.sim.engine import simulate
    from swarm_mission.sim.sensitivity import decision_markdown, decision_sensitivity

    report = decision_sensitivity(CASE1, 0, 3, 2, 1, [0.0, -0.01], [0.0, 0.002], 2,
                                  ["mission.t_max=12", "mission.robots=3"])

    class Plans(NullObserver):
        def __init__(self):
            self.waypoints = []

        def on_plan(self, r, t, position, plan, leg):
            if r == 2:
                self.waypoints.append(list(leg.end))

    observer = Plans()
    simulate(load_config(CASE1, ["mission.seed=0", "mission.robots=3", "mission.t_max=12"]), observer=observer,
             mapping="none")
    assert np.allclose(report["waypoint"], observer.waypoints[1], atol=1e-3)  # robot 2's decision 1, as flown
    assert report["last_leg_samples"] >= 1 and report["samples"] > report["last_leg_samples"]
    unmoved = [v for v in report["variants"] if v["m"] == 0.0]
    assert len(unmoved) == 3 and all(v["waypoint"] == report["waypoint"] and v["turned_deg"] == 0 for v in unmoved)
    assert [v["kind"] for v in report["variants"]].count("jitter") == 4
    assert "| along the last leg | -0.01 |" in decision_markdown(report)


def test_the_decision_option_on_the_command_line(tmp_path):
    out = tmp_path / "decision.json"
    proc = subprocess.run([sys.executable, *CLI, "experiment", "perturb", CASE1, "--robots", "3", "--seeds", "0",
                           "--decision", "1:1", "--shifts", "-0.01", "--sigmas", "0.001", "--draws", "2",
                           "--set", "mission.t_max=12", "--json", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["robot"] == 1 and report["decision"] == 1 and len(report["variants"]) == 3
    bad = subprocess.run([sys.executable, *CLI, "experiment", "perturb", CASE1, "--decision", "9:1"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and bad.stderr.count("\n") == 1, bad.stderr


def test_the_full_stack_side_of_a_decision_from_its_journal(tmp_path):
    from swarm_mission.mission.legs import make_leg
    from swarm_mission.sim.sensitivity import full_stack_decision

    rows = [{"k": "plan", "batch": 0, "n": 0, "wp": [10.0, 0.0], "ls": [0.0, 0.0], "t": 0.0, "peers": []}]
    rows += [{"k": "obs", "x": k - 0.15, "y": 0.01, "v": 0.1, "t": k + 0.1, "veh": 1, "seq": k} for k in range(1, 10)]
    rows += [{"k": "obs", "x": 5.0, "y": 5.0, "v": 0.1, "t": 5.0, "veh": 2, "seq": 0},  # a peer's: not ours
             {"k": "plan", "batch": 1, "n": 1, "wp": [0.0, 10.0], "ls": [9.9, 0.0], "t": 10.0, "peers": []}]
    leg = make_leg((0.0, 0.0), (10.0, 0.0), 0.0, 1.0)
    fast = [(float(k), 0.0) for k in range(1, 11)]
    full = full_stack_decision(str(tmp_path), rows, 1, 1, leg, np.array([1.0, 0.0]), fast, 0.0)
    assert full["median_offset_m"] == -0.15 and len(full["along_track_offset_m"]) == 9
    assert full["waypoint"] == [0.0, 10.0] and 134.0 < full["turned_deg"] < 136.0
