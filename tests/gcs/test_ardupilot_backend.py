"""``swarm-mission sim --autopilot ardupilot`` end to end, with sitl-stub standing in for the SITL
binary (tests/gcs/data/fake_arducopter.sh: the binary's command line, TCP 5760+10*I, no payload
sensor, no lockstep, a 3 s EKF start-up), and the backend's pure parts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs_helpers import ROOT
from test_sim import recorded_pids
from sitl_stub.payload import PayloadSensor
from swarm_mission.config import load_config
from swarm_mission.agent.journal import journal_path
from swarm_mission.gcs.ardupilot_backend import AUTOPILOT_PREFIX, binary_argv, home_args, mission_params, parm_text
from swarm_mission.gcs.ardupilot_params import DefaultsError, frame_for_model, resolve_defaults
from sitl_stub.instance import parse_defaults
from swarm_mission.gcs.journal_tail import JournalTail
from swarm_mission.gcs.orchestrator import CLI
from swarm_mission.geo import arena_frame

FAKE_BIN = Path(__file__).parent / "data" / "fake_arducopter.sh"


def test_binary_command_line_and_homes():
    config = load_config(ROOT / "configs" / "case1.toml", ["sitl.home_spread_m=3"])
    homes = home_args(config, 3)  # the stub's homes (case1 itself puts every vehicle at the start)
    assert len(set(homes)) == 3 and all(h.endswith(",0") and h.startswith("-35.") for h in homes)
    argv = binary_argv(config, "/bin/arducopter", 2, 1, homes[1], 5.0, ["a.parm", "b.parm"])
    assert argv == ["/bin/arducopter", "--model", "quad", "-I", "1", "--sysid", "2", "--home", homes[1],
                    "--speedup", "5", "--defaults", "a.parm,b.parm"]
    assert mission_params(config)["WPNAV_SPEED"] == pytest.approx(config.mission.speed * 100)


def source_tree(root: Path, frames: dict[str, str]) -> Path:
    """An ArduPilot source tree as the launcher sees it: the binary at build/sitl/bin/arducopter and
    Tools/autotest/default_params/<name>.parm with the given texts; returns the binary's path."""
    binary = root / "build" / "sitl" / "bin" / "arducopter"
    binary.parent.mkdir(parents=True)
    binary.write_text("#!/bin/sh\n")
    params = root / "Tools" / "autotest" / "default_params"
    params.mkdir(parents=True)
    for name, text in frames.items():
        (params / f"{name}.parm").write_text(text)
    return binary


def test_defaults_are_found_as_the_launcher_finds_them(tmp_path):
    """The binary's source tree's copter.parm (and the frame's own file for other models), as
    ArduPilot's launcher passes them; mission.parm then adds no frame of its own."""
    binary = source_tree(tmp_path, {"copter": "FRAME_CLASS 1\nFRAME_TYPE 0\nRC1_MIN 1000\n",
                                    "copter-hexa": "FRAME_CLASS 2\n"})
    quad = resolve_defaults(binary, "quad", "")
    assert quad.files == [tmp_path / "Tools/autotest/default_params/copter.parm"] and quad.frame == (1, 0)
    assert not quad.arming_params and "copter.parm" in quad.describe() and "source tree" in quad.describe()
    hexa = resolve_defaults(binary, "hexa", "")
    assert [f.name for f in hexa.files] == ["copter.parm", "copter-hexa.parm"] and hexa.frame == (2, 0)
    config = load_config(ROOT / "configs" / "case1.toml")
    assert "FRAME_CLASS" not in parse_defaults(parm_text(config, quad))


def test_with_only_the_binary_the_generated_defaults_carry_the_models_frame(tmp_path):
    binary = tmp_path / "arducopter"  # not in a build tree: nothing to find
    binary.write_text("#!/bin/sh\n")
    plan = resolve_defaults(binary, "quad", "")
    assert plan.files == [] and plan.frame == (1, 0) and "no copter.parm beside the binary" in plan.describe()
    config = load_config(ROOT / "configs" / "case1.toml")
    params = parse_defaults(parm_text(config, plan))
    assert params["FRAME_CLASS"] == 1 and params["FRAME_TYPE"] == 0 and params["WPNAV_SPEED"] > 0
    assert params["INS_ACCOFFS_X"] != 0 and params["COMPASS_OFS_Y"] != 0  # the simulated sensors count as calibrated
    assert frame_for_model("X") == (1, 1) and frame_for_model("hexa") == (2, 0) and frame_for_model("octa")[0] == 3
    assert frame_for_model("quad:custom.json") == (1, 0) and frame_for_model("heli") is None
    with pytest.raises(DefaultsError, match="sitl.ardupilot_model = 'heli'"):
        resolve_defaults(binary, "heli", "")
    # an empty tree file (no frame) falls back to the model's frame, generated
    tree = source_tree(tmp_path / "src", {"copter": "RC1_MIN 1000\n"})
    fallback = resolve_defaults(tree, "x", "")
    assert fallback.files and fallback.arming_params["FRAME_TYPE"] == 1


def test_given_defaults_are_used_as_they_are_and_must_set_a_frame(tmp_path):
    binary = source_tree(tmp_path, {"copter": "FRAME_CLASS 1\nFRAME_TYPE 0\n"})
    mine = tmp_path / "mine.parm"
    mine.write_text("FRAME_CLASS 1\nFRAME_TYPE 1\n")
    plan = resolve_defaults(binary, "quad", str(mine))
    assert plan.files == [mine.resolve()] and plan.frame == (1, 1) and "sitl.ardupilot_defaults" in plan.describe()
    for text in ("RC1_MIN 1000\n", "FRAME_CLASS 0\nFRAME_TYPE 1\n"):
        mine.write_text(text)
        with pytest.raises(DefaultsError, match="sets no FRAME_CLASS"):
            resolve_defaults(binary, "quad", str(mine))
    with pytest.raises(DefaultsError, match="sitl.ardupilot_defaults: .*missing.parm"):
        resolve_defaults(binary, "quad", str(tmp_path / "missing.parm"))


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_defaults_without_a_frame_stop_the_run_in_one_line_before_any_launch(tmp_path):
    out = tmp_path / "run"
    parm = tmp_path / "no-frame.parm"
    parm.write_text("WPNAV_SPEED 100\n")
    argv = [sys.executable, *CLI, "sim", "configs/case1.toml", "--vehicles", "2", "--out", str(out), "--ground", "",
            "--no-display", "--autopilot", "ardupilot", "--ardupilot-bin", str(FAKE_BIN),
            "--set", f"sitl.ardupilot_defaults={parm}"]
    proc = subprocess.run(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=50)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    errors = proc.stderr.strip().splitlines()
    assert len(errors) == 1 and "sets no FRAME_CLASS" in errors[0] and "Traceback" not in proc.stderr, proc.stderr
    assert not (out / "ardupilot").exists() and not (out / "logs").exists()  # nothing was launched


def test_payload_sensor_reads_the_field_and_detects_an_entry_between_reports():
    config = load_config(ROOT / "configs" / "case1.toml", ["world.sensor_noise=0"])
    geo, world = config.geo, config.world
    frame = arena_frame(geo.origin_lat, geo.origin_lon, geo.origin_alt)
    sensor = PayloadSensor(config, np.random.default_rng(0))
    sx, sy = world.source
    far = frame.arena_to_geo(sx - 1.0, sy, 5.0)
    beyond = frame.arena_to_geo(sx + 1.0, sy, 5.0)  # the straight path in between crosses the source
    first = sensor.position(10.0, far.lat, far.lon, far.alt)
    assert [r.name for r in first] == [config.sitl.signal_name, config.sitl.detector_name]
    assert first[0].value == pytest.approx(float(sensor.field((sx - 1.0, sy))), rel=1e-6)
    assert first[1].value == 0
    crossing = sensor.position(10.5, beyond.lat, beyond.lon, beyond.alt)  # before the next reading is due
    assert [(r.name, r.value) for r in crossing] == [(config.sitl.detector_name, 1)]
    assert 10.0 < crossing[0].boot_s < 10.5
    assert len(sensor.position(11.0, beyond.lat, beyond.lon, beyond.alt)) == 2  # 1 Hz: the next reading


@pytest.mark.integration
@pytest.mark.timeout(150)
def test_sim_with_the_ardupilot_backend_and_the_stub_standing_in(tmp_path):
    out = tmp_path / "run"
    argv = [sys.executable, *CLI, "sim", "configs/case1.toml", "--vehicles", "2", "--speedup", "10",
            "--out", str(out), "--ground", "", "--no-display", "--base-port", "25600",
            "--autopilot", "ardupilot", "--ardupilot-bin", str(FAKE_BIN)]
    proc = subprocess.run(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=140)
    assert proc.returncode in (0, 1), proc.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["ended_by"] == "every agent finished" and not s["crashed_agents"], proc.stdout
    assert s["lockstep"]["enabled"] is False and (out / "mission.rrd").stat().st_size > 0
    for sysid in (1, 2):  # each instance got its own working dir, instance and generated defaults
        parm = parse_defaults((out / "ardupilot" / f"vehicle-{sysid}" / "mission.parm").read_text())
        # no copter.parm beside the stand-in: the model's frame is generated (the stand-in refuses to arm without)
        assert parm["WPNAV_SPEED"] > 0 and parm["FRAME_CLASS"] == 1, parm
    assert any(n.startswith("ArduPilot defaults: mission.parm") for n in s["notes"]), s["notes"]
    assert not [r for v in s["per_vehicle"] for r in (v["arming"] or {}).get("reasons", []) if "Motors" in r]
    # the stand-in has no payload sensor: every observation came from the relay's SIGNAL readings
    assert all(v["observations"] > 0 for v in s["per_vehicle"])
    stats = json.loads((out / "logs" / "relay.log").read_text().split("relay stats: ", 1)[1].splitlines()[0])
    assert all(v["sensor_msgs"] > 0 and v["sensor_readings"] > 0 for v in stats["per_vehicle"].values())
    # the swarm radio carried the agents' observations between them
    assert all(link["delivered"] > 0 for link in s["radio"].values()) and len(s["radio"]) == 2
    # commands pass the relay: the agents' DO_CHANGE_SPEED holds the legs at V; one mission clock
    assert s["leg_speed"]["median_vs_v"] == pytest.approx(1.0, abs=0.1) and s["clock_reference"] == "SYSTEM_TIME"
    # no lockstep: each vehicle's planning hover, in sim seconds (planning wall time x speedup) and as a share
    assert s["planning_hover"]["lockstep"] is False and s["planning_hover"]["speedup"] == 10.0
    for v in s["per_vehicle"]:
        h = v["planning_hover"]
        assert h["decisions"] == len(v["planning_ms"]) and h["legs_timed"] >= 1, h
        assert h["hover_sim_s_mean"] == pytest.approx(np.mean(v["planning_ms"]) / 1000 * 10.0)
        assert 0 < h["share_of_leg_time"] < 1 and h["leg_time_sim_s_mean"] > h["hover_sim_s_mean"]
    if s["found"]:
        assert s["t_found"] > 0 and s["finder"] in (1, 2)


DIES_AT_DECISION = 2  # vehicle 2's binary is killed once its agent has journalled this many decisions
# wall s, safety nets only (the run ends when its agents do): the sim's own limit (--timeout). Its
# default, from T_max and the speedup, is ~120 s of watching; under 4 CPU hogs a run measured 110-204 s
# (start-up and pytest's collection included: past the test's old 150 s timeout), too close
RUN_WALL_S = 360.0


def kill_binary_mid_mission(proc: subprocess.Popen, out: Path, sysid: int, decisions: int, log: Path,
                            deadline_s: float) -> dict:
    """Wait for ``sysid``'s agent to journal ``decisions`` decisions with no ending (its vehicle on a
    leg: mid-mission, on the mission's own progress, not the wall), then SIGKILL that vehicle's
    binary (its pid from pids.json); what the journal said then, and the wall it took.

    Killing it a fixed wall time after its start (what the stand-in's ``timeout`` did) raced with
    the load: on a busy host the agents were still importing, connecting or taking off then, and a
    stop request that came before the agent's signal handler was installed ended it at -15 with no
    summary. A decision in the journal means its agent is running its loop (handler installed,
    airborne, on a leg). The wait itself is wall time, bounded by ``deadline_s`` only as a safety
    net: measured for this test (the run started to the kill) 8.6 s at a load average of 3 on the
    2-core host, 49-91 s in 11 runs with 4 CPU hogs beside it and the test under ``nice -n 10``
    (``deadline_s`` = 180 s: twice the worst).
    """
    tail = JournalTail(journal_path(out / "agents" / str(sysid), sysid), sysid)
    start = time.monotonic()
    while time.monotonic() - start < deadline_s:
        if proc.poll() is not None:
            pytest.fail(f"the run ended before vehicle {sysid}'s decision {decisions}: {log.read_text()}")
        tail.poll()
        assert tail.ending is None and tail.end is None, f"vehicle {sysid}'s mission ended first: {tail.ending}"
        if tail.decisions >= decisions:
            pid = recorded_pids(out)[f"{AUTOPILOT_PREFIX}{sysid}"]
            os.kill(pid, signal.SIGKILL)
            return {"decisions": tail.decisions, "wall_s": time.monotonic() - start, "pid": pid}
        time.sleep(0.05)
    pytest.fail(f"vehicle {sysid}'s agent made no {decisions} decisions in {deadline_s:g} s of wall")


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(420)
def test_a_binary_that_dies_mid_mission_is_reported_and_its_agent_is_stopped(tmp_path):
    """Vehicle 2's binary is killed mid-mission (on a leg after its second decision): the run says so
    (a note, ``autopilot_exits``) and asks vehicle 2's agent to stop (it ends without crashing), and
    vehicle 1 flies on to its own ending."""
    out = tmp_path / "run"
    argv = [sys.executable, *CLI, "sim", "configs/case1.toml", "--vehicles", "2", "--speedup", "10",
            "--out", str(out), "--ground", "", "--no-display", "--base-port", "25700",
            "--autopilot", "ardupilot", "--ardupilot-bin", str(FAKE_BIN), "--timeout", str(RUN_WALL_S)]
    env = dict(os.environ, FAKE_ARDUCOPTER_UDP_BASE="31500")
    log = tmp_path / "sim.log"  # a file, not a pipe: nothing reads it while the test waits on the journal
    with log.open("w") as sink:
        proc = subprocess.Popen(argv, cwd=ROOT, stdout=sink, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        killed = kill_binary_mid_mission(proc, out, 2, DIES_AT_DECISION, log, deadline_s=RUN_WALL_S / 2)
        proc.wait(timeout=RUN_WALL_S + 30.0 - killed["wall_s"])  # the run's own limit, then its clean-up
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["ended_by"] == "every agent finished" and not s["crashed_agents"], text
    assert list(s["autopilot_exits"]) == ["2"] and s["autopilot_exits"]["2"]["status"] == -signal.SIGKILL, \
        s["autopilot_exits"]
    assert any("vehicle 2's ArduPilot SITL exited" in n and "asked to stop" in n for n in s["notes"]), s["notes"]
    v1, v2 = sorted(s["per_vehicle"], key=lambda v: v["sysid"])
    # stopped by the run: from link_lost_hold if its watchdog saw the silence first (idle host), else from
    # wherever the stop request found it (a loaded host: the watchdog had not yet fired); never a crash
    assert v2["exit_code"] == 1 and "stop" in v2["reason"] and not v2["success"], v2
    assert v2["decisions"] >= killed["decisions"] and v2["final_state"] != "done", (v2, killed)
    assert v1["exit_code"] == 0 and v1["decisions"] > v2["decisions"] > 0, (v1, v2)
