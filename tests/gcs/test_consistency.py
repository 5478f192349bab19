"""The full stack and the fast simulator agree on Case 1 (issue 6).

Same config, same seeds: ``swarm-mission sim`` (sitl_stub + 5 agents over UDP, in lockstep at 20x)
and ``sim.engine.simulate``. Tolerance (docs/performance.md, "Full stack vs fast simulator"): the same
found rate, and median τ within 0.15 of the fast simulator's (4.5 s of Case 1's 29.8 s ideal time,
about one leg). Lockstep holds the stub's clock while an agent decides, so the planning hover that
used to grow with the speedup and the host's load is gone; what is left is the announcement's trip
(a few ms of wall × the achieved speed per decision). Three seeds keep it near a minute.

The fast simulator runs here with one BLAS thread, as every ``swarm-mission`` process does
(``gcs.cli.limit_blas_threads``): with the literal Algorithm 1 optimizer a mission is sensitive to
floating-point rounding, and a multithreaded BLAS changes it (Case 1 seeds 0–2: τ 0.174 / 0.259 /
0.074 on one thread, 0.178 / 0.057 / 0.061 on two; docs/experiments.md, "Seeds").
"""

from __future__ import annotations

import json
import random
import statistics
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
TAU_TOLERANCE = 0.15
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
def test_case1_full_stack_matches_the_fast_simulator(tmp_path):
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
    assert [s["found"] for s in full] == [r.found for r in fast], [s["tau"] for s in full]
    tau_fast = statistics.median(r.tau for r in fast)
    tau_full = statistics.median(s["tau"] for s in full)
    report = f"fast τ {[round(r.tau, 3) for r in fast]}, full stack τ {[round(s['tau'], 3) for s in full]}"
    assert abs(tau_full - tau_fast) <= TAU_TOLERANCE, report
    # no agent re-plans at the telemetry rate: decisions stay within a few of the fast simulator's
    for r, s in zip(fast, full):
        per_fast = max(p.decisions for p in r.per_robot)
        assert max(v["decisions"] for v in s["per_vehicle"]) <= 2 * per_fast + 2, (per_fast, s["per_vehicle"])
