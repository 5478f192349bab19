"""Ctrl-C and SIGTERM while a big swarm is being started stop it as they stop a flying one, and a
swarm larger than the host can start is warned about, or refused unless forced.

A Python signal handler runs where the main thread is; while ``subprocess`` forks a child that may
be inside an at-fork hook, where its KeyboardInterrupt was printed as "Exception ignored" and
dropped: the children kept coming and the swarm flew on.
"""

from __future__ import annotations

import json
import signal
import time

import psutil
import pytest

from gcs_helpers import wait_for
from test_sim import assert_nothing_left, start_sim
from swarm_mission.gcs.cli import main
from swarm_mission.gcs.host_capacity import LIMIT_PER_CORE, WARN_PER_CORE, capacity_check

STOP_WITHIN_S = 10.0  # the promise: a stop signal during the start ends the run this soon


def agents_recorded(out) -> int:
    try:
        return sum(1 for name in json.loads((out / "pids.json").read_text()) if name.startswith("agent-"))
    except (OSError, ValueError):
        return 0


def left_running(out) -> list[int]:
    """Processes whose command line names the run folder (an agent spawned but never recorded too)."""
    found = []
    for p in psutil.process_iter(["pid", "cmdline", "status"]):
        try:
            if p.info["status"] != psutil.STATUS_ZOMBIE and str(out) in " ".join(p.info["cmdline"] or []):
                found.append(p.info["pid"])
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return found


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_while_forty_agents_start_stops_everything_soon(tmp_path, sig):
    out = tmp_path / "run"
    proc = start_sim(out, "--vehicles", "40", "--speedup", "5")
    try:
        # while the agents are being spawned: some recorded, not all
        assert wait_for(lambda: agents_recorded(out) >= 3 or proc.poll() is not None, 60, step=0.02), \
            "no agent was started"
        assert proc.poll() is None, proc.stdout.read()
        proc.send_signal(sig)
        sent = time.monotonic()
        try:
            text, _ = proc.communicate(timeout=STOP_WITHIN_S)
        except Exception:
            pytest.fail(f"still running {STOP_WITHIN_S:g} s after {sig.name} during the start "
                        f"({agents_recorded(out)} agents started by then)")
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, text
    assert took < STOP_WITHIN_S
    assert "Exception ignored" not in text and "Traceback" not in text, text
    s = json.loads((out / "summary.json").read_text())  # what was recorded is kept
    assert s["interrupted"] and s["ended_by"] == "interrupted"
    assert_nothing_left(out)
    assert wait_for(lambda: not left_running(out), 5), left_running(out)


def test_the_host_limit_warns_then_refuses_with_what_would_work():
    assert capacity_check(2 * WARN_PER_CORE, False, 5.0, cores=2) is None
    level, line = capacity_check(2 * WARN_PER_CORE + 1, False, 5.0, cores=2)
    assert level == "warn" and "--in-process" in line and "--speedup" in line
    level, line = capacity_check(2 * LIMIT_PER_CORE + 1, False, 5.0, cores=2)
    assert level == "refuse" and "--in-process" in line and "--force" in line and str(LIMIT_PER_CORE) in line
    assert capacity_check(250, True, 5.0, cores=2) is None  # one process for every agent


def test_sim_refuses_a_swarm_past_the_limit_before_starting_anything(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("swarm_mission.gcs.host_capacity.host_cores", lambda: 2)
    out = tmp_path / "run"
    rc = main(["sim", "configs/case1.toml", "-n", str(2 * LIMIT_PER_CORE + 1), "--out", str(out), "--ground", ""])
    err = capsys.readouterr().err
    assert rc == 2 and "--force" in err and "--in-process" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
