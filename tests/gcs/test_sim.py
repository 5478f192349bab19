"""``swarm-mission sim`` end to end: stub + agents over UDP, summary.json, nothing left running.

Each test runs the command as a child process (as a user would) on a free port range, with no
fixed ground destination, and checks afterwards that every PID the run recorded is gone.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs_helpers import ROOT, wait_for
from swarm_mission.gcs.orchestrator import CLI
from swarm_mission.gcs.processes import pid_alive

pytestmark = [pytest.mark.integration]

SIM_FIELDS = ("found", "t_found", "tau", "mapping_rmse", "decisions", "planning_ms_median", "planning_ms_p95",
              "max_samples", "robots", "variant", "seed")
VEHICLE_FIELDS = ("final_state", "commands_rejected", "tunnel_frames_sent", "tunnel_frames_received",
                  "tunnel_frames_dropped", "planning_ms", "observations", "found", "t_found", "mapping_rmse")


def start_sim(out: Path, *args: str) -> subprocess.Popen:
    argv = [sys.executable, *CLI, "sim", "configs/case1.toml", "--out", str(out),
            "--ground", "", "--no-display", *args]
    return subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def recorded_pids(out: Path) -> dict[str, int]:
    return {name: entry["pid"] for name, entry in json.loads((out / "pids.json").read_text()).items()}


def assert_nothing_left(out: Path) -> None:
    pids = recorded_pids(out)
    assert pids, "no children recorded"
    assert wait_for(lambda: not any(pid_alive(p) for p in pids.values()), 5), \
        {n: p for n, p in pids.items() if pid_alive(p)}


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_sim_three_vehicles_writes_the_summary_and_tells_one_outcome_everywhere(tmp_path):
    """The mission's outcome (FOUND, or T_max) is the planner's and flips on centimetres: this is
    about the command, so it takes either and checks that every output tells the same one."""
    out = tmp_path / "run"
    proc = start_sim(out, "--vehicles", "3", "--speedup", "15", "--base-port", "24600")
    text, _ = proc.communicate(timeout=110)
    assert proc.returncode == 0, text
    s = json.loads((out / "summary.json").read_text())
    for key in SIM_FIELDS:
        assert key in s, key
    assert s["robots"] == 3 and s["variant"] == "bayes-swarm" and s["seed"] == 0
    from swarm_mission.observe.rrd_reader import Recording, mission_report

    report = mission_report(Recording(out / "mission.rrd"))
    assert report.found == s["found"] and report.finder == s["finder"]
    if s["found"]:
        assert 0 < s["t_found"] < 100 and s["tau"] == pytest.approx((s["t_found"] - s["t_idealized"]) / s["t_idealized"])
        # mission time is the sim clock: the agents' t_found agrees with the vehicles' own detector
        assert abs(s["detector_first"]["mission_time_s"] - s["t_found"]) < 1.5
        # one t_found everywhere (issue 13): per_vehicle[], the merged recording (inspect, PNG), the report
        assert s["per_vehicle"][s["finder"] - 1]["t_found"] == pytest.approx(s["t_found"])
        assert report.t_found == pytest.approx(s["t_found"], abs=0.05)
        assert f"t_found={s['t_found']:.1f} s" in text and "t_found: mission time" in text
        assert "found by vehicle" in text
    else:  # every vehicle searched to T_max, and nothing claims a find
        assert [v["reason"] for v in s["per_vehicle"]] == ["T_max reached"] * 3, s["per_vehicle"]
        assert s["t_found"] is None and s["tau"] is None and s["finder"] is None and report.t_found is None
        assert "NOT found" in text and "found by vehicle" not in text
    # issue 14: the merge moved each agent's rows onto the swarm's clock (summary.json's reference),
    # so the reader adds nothing: the t_found above is the recording's own timeline
    starts = {v["sysid"]: v["mission_start_sim_s"] - s["mission_start_sim_s"] for v in s["per_vehicle"]}
    assert report.clock["reference"] == s["clock_reference"] and report.clock["applied"] is True
    assert report.clock["offsets"] == pytest.approx(starts) and report.clock["own_clock"] == []
    assert report.result["decisions"] == s["decisions"]  # the swarm's, not the finder's own
    assert 0 <= s["mapping_rmse"] < 0.2 and s["mapping_robots"] == 3
    assert s["decisions"] >= 3 and s["planning_ms_median"] > 0 and s["max_samples"] > 10
    assert s["ended_by"] == "every agent finished" and not s["crashed_agents"] and not s["interrupted"]
    # lockstep: the speedup is a ceiling (how close the run gets is the host's business, measured in
    # bench consistency, not asserted here); every decision held the clock and said when it was done
    assert s["speedup"] == 15 and 0 < s["real_time_factor"] <= 15 * 1.05
    ls = s["lockstep"]
    assert ls["enabled"] and ls["decisions_held"] >= s["decisions"], ls
    assert ls["released_silent"] == 0 and ls["released_vehicle_dead"] == 0 and ls["holding_at_end"] == [], ls
    assert 0 <= ls["held_wall_s"] <= s["wall_s"] and ls["late_sim_s_max"] < 1.0, ls
    assert "lockstep: clock held" in text
    # the decision sequence is an option (agent.decide_in_sequence, off by default): counted, never waited
    assert s["sequence"]["enabled"] is False and s["sequence"]["waits"] == 0, s["sequence"]
    assert [v["sysid"] for v in s["per_vehicle"]] == [1, 2, 3]
    for v in s["per_vehicle"]:
        for key in VEHICLE_FIELDS:
            assert key in v, key
        assert v["final_state"] == "done" and v["exit_code"] == 0 and v["agent_summary"]
        assert v["tunnel_frames_sent"] > 0 and v["tunnel_frames_received"] > 0
        assert v["observations"] > v["observations_own"]  # peers' samples arrived
    assert_nothing_left(out)


def _wait_mission_started(out: Path, vehicles, timeout=40.0) -> bool:
    def started():
        for s in vehicles:
            path = out / "agents" / str(s) / f"agent-{s}.jsonl"
            if not path.exists() or b'"k":"plan"' not in path.read_bytes():
                return False
        return True
    return wait_for(started, timeout, step=0.1)


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_sigint_mid_mission_stops_every_process(tmp_path):
    out = tmp_path / "run"
    proc = start_sim(out, "--vehicles", "3", "--speedup", "10")
    try:
        assert _wait_mission_started(out, (1, 2, 3)), proc.stdout.read() if proc.poll() is not None else "timeout"
        assert len(recorded_pids(out)) == 4  # stub + 3 agents
        proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=40)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, text
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] and s["ended_by"] == "interrupted" and not s["crashed_agents"]
    assert_nothing_left(out)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_crashed_agent_is_reported_and_the_rest_fly_on_in_process_too(tmp_path):
    """SIGKILL one agent process mid-mission: the others finish, the crash is in the summary, exit 1."""
    out = tmp_path / "run"
    proc = start_sim(out, "--vehicles", "3", "--speedup", "15")
    try:
        assert _wait_mission_started(out, (1, 2, 3))
        os.kill(recorded_pids(out)["agent-2"], signal.SIGKILL)
        text, _ = proc.communicate(timeout=100)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, text
    s = json.loads((out / "summary.json").read_text())
    assert s["crashed_agents"] == [2]
    v2 = s["per_vehicle"][1]
    assert v2["crashed"] and v2["exit_code"] == -signal.SIGKILL and not v2["agent_summary"]
    assert "agent-2 exited (status -9), no summary" in " ".join(s["notes"])
    assert [v["final_state"] for v in s["per_vehicle"] if v["sysid"] != 2] == ["done", "done"]
    assert "CRASHED" in text
    assert_nothing_left(out)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_in_process_agents_fly_the_mission_and_record_it(tmp_path):
    out = tmp_path / "run"
    # about hosting agents in one process, not the optimizer: the mission may end by FOUND or at T_max
    # (the literal Algorithm 1 solve can stall a robot at its best sample; docs/algorithm.md, "Known stall")
    proc = start_sim(out, "--vehicles", "2", "--speedup", "15", "--in-process")
    text, _ = proc.communicate(timeout=110)
    assert proc.returncode == 0, text
    s = json.loads((out / "summary.json").read_text())
    assert s["in_process"] and s["robots"] == 2 and s["ended_by"] == "every agent finished", s["notes"]
    assert sorted(recorded_pids(out)) == ["agents", "stub"]
    for v in s["per_vehicle"]:  # both agents flew (decided, sampled, shared) and ended their search
        assert v["final_state"] == "done" and v["success"] and v["exit_code"] == 0, v
        assert v["decisions"] >= 3 and v["observations"] > v["observations_own"] > 0, v
        assert v["found"] or v["reason"] == "T_max reached", v
    assert s["rrd"] and (out / "mission.rrd").stat().st_size > 0
    assert_nothing_left(out)


@pytest.mark.timeout(120)
def test_the_decision_sequence_over_udp(tmp_path):
    """agent.decide_in_sequence against the stub, 3 agent processes, lockstep: every regular decision
    takes its turn on the nominal schedule, waits end by the peers' plans (a lossless radio: no
    timeouts), and a wait whose peers ahead have arrived holds the clock (docs/agent.md, "Deciding
    in a sequence"). The mission's outcome is not the point (it is measured in docs/performance.md)."""
    out = tmp_path / "run"
    proc = start_sim(out, "--vehicles", "3", "--speedup", "15", "--base-port", "25600",
                     "--set", "agent.decide_in_sequence=true", "--set", "mission.t_max=30")
    text, _ = proc.communicate(timeout=100)
    assert proc.returncode == 0, text
    s = json.loads((out / "summary.json").read_text())
    assert not s["crashed_agents"] and s["lockstep"]["released_silent"] == 0, s["notes"]
    seq = s["sequence"]
    assert seq["enabled"] and seq["decisions_off_schedule"] == 0 and seq["timeouts"] == 0, seq
    assert seq["decisions_on_schedule"] >= max(3, s["decisions"] - 3), seq  # all but the 3 first decisions
    assert seq["holds"] <= seq["waits"], seq
    for v in s["per_vehicle"]:
        assert v["sequence"]["enabled"] and v["final_state"] == "done", v
    assert_nothing_left(out)

