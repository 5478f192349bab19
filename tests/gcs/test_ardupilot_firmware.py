"""The real-firmware tier: ``swarm-mission sim --autopilot ardupilot`` against the ArduCopter SITL
binary named by ``ARDUPILOT_BIN``, with nothing else given (no defaults file: the backend finds
the binary's copter.parm, or writes the frame itself).

Marked ``ardupilot`` and skipped, with the reason, when ``ARDUPILOT_BIN`` is not set, so CI
(``python -m pytest -q``) never runs them. docs/sitl.md ("Real-firmware tests") says how to run
them; each flies ``configs/case2-drone.toml`` with 3 vehicles at 5× (minutes of wall each).
``ARDUPILOT_BIN=tests/gcs/data/fake_arducopter.sh FAKE_ARDUCOPTER_CONFIG=configs/case2-drone.toml``
runs the tier against the stand-in instead (a check of the tests themselves, not of the firmware).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_helpers import ROOT, wait_for
from swarm_mission.gcs.orchestrator import CLI
from test_sim import assert_nothing_left, recorded_pids

BINARY = os.environ.get("ARDUPILOT_BIN", "")
pytestmark = [
    pytest.mark.ardupilot,
    pytest.mark.integration,
    pytest.mark.skipif(not BINARY, reason="ARDUPILOT_BIN is not set: the path of an ArduCopter SITL binary "
                                          "(build/sitl/bin/arducopter) runs these (docs/sitl.md, real-firmware tests)"),
]
CONFIG = "configs/case2-drone.toml"
VEHICLES, SPEEDUP = 3, 5.0
SHORT_T_MAX = 300.0  # mission s: enough legs to judge the speed, a third of case2-drone's T_max


@pytest.fixture(scope="module")
def binary() -> Path:
    path = Path(BINARY).expanduser()
    if not path.is_file():
        pytest.fail(f"ARDUPILOT_BIN={BINARY}: no such file")
    return path.resolve()


def sim_argv(out: Path, binary: Path, *sets: str) -> list[str]:
    argv = [sys.executable, *CLI, "sim", CONFIG, "--vehicles", str(VEHICLES), "--speedup", f"{SPEEDUP:g}",
            "--out", str(out), "--ground", "", "--no-display", "--autopilot", "ardupilot", "--ardupilot-bin", str(binary)]
    for s in sets:
        argv += ["--set", s]
    return argv


def run_sim(out: Path, binary: Path, *sets: str, timeout_s: float = 900.0) -> tuple[subprocess.CompletedProcess, dict]:
    proc = subprocess.run(sim_argv(out, binary, *sets), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=timeout_s)
    return proc, json.loads((out / "summary.json").read_text())


def assert_armed_from_a_cold_boot(s: dict, sysids) -> None:
    """Each vehicle armed (its mission started) without the frame refusal, from a fresh working dir."""
    for v in s["per_vehicle"]:
        if v["sysid"] not in sysids:
            continue
        reasons = (v["arming"] or {}).get("reasons", [])
        assert v["mission_start_raw_ms"] is not None and v["decisions"] > 0, v
        assert not [r for r in reasons if "Motors" in r], reasons


@pytest.mark.timeout(900)
def test_with_only_the_binary_three_vehicles_arm_from_a_cold_boot_fly_legs_at_v_and_land(tmp_path, binary):
    out = tmp_path / "run"
    proc, s = run_sim(out, binary, f"mission.t_max={SHORT_T_MAX:g}")
    assert s["ended_by"] == "every agent finished" and not s["crashed_agents"], proc.stdout
    assert any(n.startswith("ArduPilot defaults:") for n in s["notes"]), s["notes"]  # which defaults flew
    assert_armed_from_a_cold_boot(s, range(1, VEHICLES + 1))
    legs = s["leg_speed"]
    assert legs["legs_judged"] >= VEHICLES and legs["median_vs_v"] == pytest.approx(1.0, abs=0.1), legs
    for v in s["per_vehicle"]:  # T_max -> RTL -> landed and disarmed: the agent's own ending
        assert v["exit_code"] in (0, 1) and v["final_state"] == "done" and not v["crashed"], v
    assert s["planning_hover"]["lockstep"] is False and all(v["planning_hover"] for v in s["per_vehicle"])
    assert_nothing_left(out)


@pytest.mark.timeout(900)
def test_a_killed_instance_is_reported_and_the_others_fly_on(tmp_path, binary):
    out = tmp_path / "run"
    proc = subprocess.Popen(sim_argv(out, binary, f"mission.t_max={SHORT_T_MAX:g}"), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        journal = out / "agents" / "2" / "agent-2.jsonl"
        # vehicle 2 has made a decision: it armed from its cold boot and is flying legs
        assert wait_for(lambda: journal.is_file() and '"k":"plan"' in journal.read_text(), 300, step=0.5), \
            "vehicle 2 never decided"
        os.killpg(recorded_pids(out)["ardupilot-2"], signal.SIGKILL)
        stdout, _ = proc.communicate(timeout=800)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(60)
    s = json.loads((out / "summary.json").read_text())
    assert s["ended_by"] == "every agent finished" and not s["crashed_agents"], stdout
    assert list(s["autopilot_exits"]) == ["2"], s["autopilot_exits"]
    assert any("vehicle 2's ArduPilot SITL exited" in n for n in s["notes"]), s["notes"]
    by = {v["sysid"]: v for v in s["per_vehicle"]}
    assert by[2]["exit_code"] == 1 and not by[2]["success"] and "stop" in by[2]["reason"], by[2]
    assert_armed_from_a_cold_boot(s, (1, 3))
    for sysid in (1, 3):
        assert by[sysid]["decisions"] > by[2]["decisions"], by
    assert_nothing_left(out)


FOUND_SEEDS = (0, 1, 2)  # the full stack with the global search found 2/3 and 3/3 of these under lockstep


@pytest.mark.outcome
@pytest.mark.timeout(2000)
def test_the_global_optimizer_finds_the_source_on_the_firmware(tmp_path, binary):
    """The robust configuration (planner.optimizer = "global") finds the source within case2-drone's
    T_max on three real-firmware vehicles (seed 0 found at τ 2.59 when first tried). One mission's
    outcome flips on centimetres (docs/performance.md), so the seeds are flown in turn until one
    finds it: the test fails only when none of them does (the fast simulator finds all three)."""
    tries = []
    for seed in FOUND_SEEDS:
        out = tmp_path / f"seed-{seed}"
        proc, s = run_sim(out, binary, 'planner.optimizer="global"', f"mission.seed={seed}", timeout_s=600.0)
        assert not s["crashed_agents"] and s["leg_speed"]["median_vs_v"] == pytest.approx(1.0, abs=0.1), proc.stdout
        assert_nothing_left(out)
        tries.append((seed, s["found"], s["tau"], s["decisions"]))
        if s["found"] and s["t_found"] is not None:
            assert s["tau"] < 6.0 and s["finder"] in range(1, VEHICLES + 1), s
            return
    pytest.fail(f"not found on any of seeds {FOUND_SEEDS}: (seed, found, tau, decisions) {tries}")
