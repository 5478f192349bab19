"""The full stack flies the fast simulator's Case 1 mission: same outcome, same mechanics.

Same config, same seeds: ``swarm-mission sim`` (sitl_stub + 5 agents over UDP, in lockstep at 20x)
and ``sim.engine.simulate``. Both find the source on every seed, every decision held the stub's
clock, the detector's instant is the agents' t_found, the agents leave together, the legs fly at V,
and no agent re-plans at the telemetry rate.

τ is not compared seed by seed. The full stack's copter accelerates from rest and samples about
0.15 m behind the fast simulator's ideal robot, and the mission's first decisions turn on 5 cm of
sample position (docs/performance.md, "The first decision"), so from there the two fly different
missions: fresh-clone runs gave full-stack τ 0.343 / 0.452 / 0.158 against the fast simulator's
0.174 / 0.178 / 0.111, and 0.337 / 0.082 / 0.344 against 0.174 / 0.259 / 0.074, each a three-seed
median outside the old 0.15 per-seed tolerance by chance. The two ways to fly are compared as
distributions over seeds × runs by ``swarm-mission bench consistency --runs`` (docs/performance.md,
"The two ways to fly as distributions"), a benchmark, not a test.

The fast simulator runs here with one BLAS thread, as every ``swarm-mission`` process does
(``gcs.cli.limit_blas_threads``): a mission is sensitive to floating-point rounding, and a
multithreaded BLAS changes it (docs/experiments.md, "Seeds").
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

from gcs_helpers import ROOT
from swarm_mission.config import load_config
from swarm_mission.gcs.orchestrator import CLI
from swarm_mission.sim.engine import simulate

pytestmark = [pytest.mark.integration]

CASE1 = ROOT / "configs" / "case1.toml"
SEEDS = (0, 1, 2)
SPEEDUP = 20.0


def full_stack(out: Path, seed: int, base_port: int) -> dict:
    argv = [sys.executable, *CLI, "sim", str(CASE1), "--out", str(out), "--ground", "", "--no-display",
            "--base-port", str(base_port), "--set", f"mission.seed={seed}", "--set", f"sitl.seed={seed}",
            "--speedup", f"{SPEEDUP:g}", "--lockstep",
            "--set", "sitl.rtl_alt_m=3"]  # a short RTL after the mission: wall time, not τ
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=200)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return json.loads((out / "summary.json").read_text())


@pytest.mark.outcome
@pytest.mark.slow
@pytest.mark.timeout(480)
def test_case1_full_stack_has_the_fast_simulators_outcome_and_mechanics(tmp_path):
    fast, full = [], []
    base = random.randrange(30000, 50000, 100)
    for seed in SEEDS:
        with threadpool_limits(1):  # the agents' and fastsim's numerics (see the docstring)
            fast.append(simulate(load_config(CASE1, [f"mission.seed={seed}"]), mapping="none"))
        s = full_stack(tmp_path / f"s{seed}", seed, base + 100 * seed)
        assert s["robots"] == 5 and s["seed"] == seed and not s["crashed_agents"]
        ls = s["lockstep"]  # every decision held the clock, none had to be released for silence
        assert ls["enabled"] and ls["decisions_held"] >= s["decisions"] and ls["released_silent"] == 0, ls
        # the agents' t_found is the vehicles' own detector instant on the common clock
        assert s["detector_first"] and abs(s["detector_first"]["mission_time_s"] - s["t_found"]) < 0.2
        assert s["mission_start_spread_s"] < 1.0  # the start barrier: every agent leaves together
        # WPNAV_SPEED is ArduCopter's 10 m/s: the legs fly at V only because the agents command it
        assert abs(s["leg_speed"]["median_vs_v"] - 1.0) <= 0.1, s["leg_speed"]
        assert s["clock_reference"] == "SYSTEM_TIME"
        full.append(s)
    assert [r.found for r in fast] == [True] * len(SEEDS)
    report = f"fast τ {[round(r.tau, 3) for r in fast]}, full stack τ {[s['tau'] for s in full]}"
    assert [s["found"] for s in full] == [r.found for r in fast], report
    # a find is a real one: a vehicle's detector fired, inside the mission (τ > -ε/ideal is the disk's edge)
    t_max = load_config(CASE1).mission.t_max
    assert all(s["tau"] is not None and -0.1 < s["tau"] and s["t_found"] < t_max for s in full), report
    assert all(s["ended_by"] == "every agent finished" for s in full), [s["ended_by"] for s in full]
    # no agent re-plans at the telemetry rate: decisions stay within a few of the fast simulator's
    for r, s in zip(fast, full):
        per_fast = max(p.decisions for p in r.per_robot)
        assert max(v["decisions"] for v in s["per_vehicle"]) <= 2 * per_fast + 2, (per_fast, s["per_vehicle"])
