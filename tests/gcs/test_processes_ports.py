"""The orchestrator's process and port rules, without a mission."""

from __future__ import annotations

import socket
import sys
import time

from gcs_helpers import wait_for
from udp_helpers import free_udp_port
from swarm_mission.gcs.ports import choose_base_port, stub_ports, udp_ports_free
from swarm_mission.gcs.processes import ProcessSet, pid_alive

STUBBORN = """
import os, signal, subprocess, sys, time
signal.signal(signal.SIGTERM, signal.SIG_IGN)          # ignores the polite request
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
print(child.pid, flush=True)
time.sleep(60)
"""


def test_stop_kills_a_child_that_ignores_sigterm_and_its_grandchild(tmp_path):
    procs = ProcessSet(tmp_path / "logs", tmp_path / "pids.json")
    child = procs.start("stubborn", [sys.executable, "-c", STUBBORN])
    assert wait_for(lambda: child.log_path.read_text().strip(), 10)
    grandchild = int(child.log_path.read_text().split()[0])
    assert pid_alive(child.pid) and pid_alive(grandchild)
    started = time.monotonic()
    procs.stop(["stubborn"], grace_s=0.5)
    assert time.monotonic() - started < 5
    assert child.returncode() == -9  # SIGKILL after the grace period
    assert wait_for(lambda: not pid_alive(grandchild), 5)  # the whole process group went
    assert (tmp_path / "pids.json").read_text().count(str(child.pid)) == 1


def test_stop_all_is_ordered_and_idempotent(tmp_path):
    procs = ProcessSet(tmp_path / "logs", tmp_path / "pids.json")
    for name in ("a1", "a2", "stub"):
        procs.start(name, [sys.executable, "-c", "import time; time.sleep(30)"])
    procs.stop_all([["a1", "a2"], ["stub"]], grace_s=2.0)
    assert procs.alive() == []
    assert all(c.returncode() == -15 for c in procs.children.values())  # SIGTERM was enough
    procs.stop_all([["a1", "a2"], ["stub"]], grace_s=2.0)  # again: nothing to do, no error


def test_busy_default_range_moves_to_a_free_one():
    preferred = (free_udp_port() // 10) * 10
    if preferred < 1100:
        preferred += 10000
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", preferred + 11))  # vehicle 2's swarm port
        except OSError:
            return  # someone else holds it: the point is made either way
        assert not udp_ports_free(stub_ports(preferred, 10, 3))
        base = choose_base_port(preferred, 10, 3)
        assert base != preferred and udp_ports_free(stub_ports(base, 10, 3))
    assert stub_ports(14600, 10, 2) == [14598, 14599, 14600, 14601, 14610, 14611]
