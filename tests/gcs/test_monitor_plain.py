"""``monitor`` into a file or a pipe: plain lines, flushed as they come, every value in full; SIGTERM
ends it cleanly (what it printed is there, exit 143, no traceback)."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest

from gcs_helpers import ROOT, wait_for
from udp_helpers import free_udp_port
from swarm_mission.gcs.orchestrator import CLI

pytestmark = [pytest.mark.integration]

LINE = re.compile(r"^\[\s*\d+\.\d s\] vehicle (\d+): (\w+), (ARMED|disarmed), lat (-?\d+\.\d{7}), "
                  r"lon (-?\d+\.\d{7}), alt -?\d+\.\d\d m, x -?\d+\.\d\d m, y -?\d+\.\d\d m, battery ")


def monitor(port: int, out, *args: str) -> subprocess.Popen:
    argv = [sys.executable, *CLI, "monitor", "--connect", f"udpin:127.0.0.1:{port}",
            "--config", "configs/case1.toml", *args]
    return subprocess.Popen(argv, cwd=ROOT, stdout=out, stderr=subprocess.PIPE, text=True)


def vehicle_lines(text: str) -> list[re.Match]:
    return [m for m in map(LINE.match, text.splitlines()) if m]


@pytest.mark.timeout(60)
def test_monitor_into_a_file_prints_lines_as_it_goes_and_sigterm_ends_it(make_stub, tmp_path):
    port = free_udp_port()
    make_stub(vehicles=2, speedup=5.0, ground_port=port)
    path = tmp_path / "monitor.txt"
    with open(path, "w") as out:
        proc = monitor(port, out, "--every", "0.5")
        try:
            # lines reach the file while it runs, not at its end
            assert wait_for(lambda: {m[1] for m in vehicle_lines(path.read_text())} == {"1", "2"}, 30, step=0.2), \
                path.read_text()
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    lines = vehicle_lines(path.read_text())
    assert {m[2] for m in lines} == {"STABILIZE"} and {m[3] for m in lines} == {"disarmed"}


@pytest.mark.timeout(60)
def test_monitor_duration_into_a_pipe_is_plain_lines_with_full_values(make_stub):
    port = free_udp_port()
    make_stub(vehicles=3, speedup=5.0, ground_port=port)
    started = time.monotonic()
    proc = monitor(port, subprocess.PIPE, "--duration", "3")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert time.monotonic() - started < 25
    assert "…" not in out and "┃" not in out and "│" not in out  # no table, nothing cut
    lines = vehicle_lines(out)
    assert {m[1] for m in lines} == {"1", "2", "3"}, out
    assert all(m[2] == "STABILIZE" for m in lines)
    assert all(float(m[4]) < -35.0 for m in lines)  # Case 1's arena near Canberra, the latitude whole
