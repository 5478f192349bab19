"""StopSignals: a stop signal that arrives while a child is forked is raised once the child is
recorded (so it is reaped with the rest), never inside the fork hooks where it was dropped; while
the run closes, signals are counted, not raised."""

from __future__ import annotations

import os
import signal
import sys

import pytest

from swarm_mission.gcs.processes import ProcessSet
from swarm_mission.gcs.stop_signals import StopSignals

SLEEPER = [sys.executable, "-c", "import time; time.sleep(30)"]
_fire_in_fork_hook: list[int] = []


def _hook() -> None:  # registered once per test process: a no-op unless a test arms it
    if _fire_in_fork_hook:
        os.kill(os.getpid(), _fire_in_fork_hook.pop())


os.register_at_fork(after_in_parent=_hook)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_in_the_fork_hook_is_raised_once_the_child_is_recorded(tmp_path, sig):
    stop = StopSignals().install()
    procs = ProcessSet(tmp_path / "logs", tmp_path / "pids.json", spawning=stop.spawning)
    try:
        _fire_in_fork_hook.append(sig)  # the signal lands in logging's place: the parent's at-fork hook
        with pytest.raises(KeyboardInterrupt):
            procs.start("child", SLEEPER, preexec=lambda: None)  # a preexec: subprocess forks, hooks run
        assert stop.signum == sig and stop.count == 1
        assert procs.alive(["child"]) == ["child"] and '"child"' in (tmp_path / "pids.json").read_text()
    finally:
        _fire_in_fork_hook.clear()
        stop.closing()
        procs.stop_all([list(procs.children)], 2.0)
        stop.restore()
    assert procs.alive() == []


def test_after_the_first_or_while_closing_signals_are_counted_not_raised():
    stop = StopSignals().install()
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler runs between bytecodes
                pass
        os.kill(os.getpid(), signal.SIGINT)  # a second one: the shutdown it began is not cut short
        for _ in range(1000):
            pass
        stop.check()
        assert stop.signum == signal.SIGTERM and stop.count == 2
    finally:
        stop.restore()

    quiet = StopSignals().install()
    try:
        quiet.closing()  # the summary is being written: nothing raises
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):
            pass
        assert quiet.signum == signal.SIGTERM and quiet.count == 1
    finally:
        quiet.restore()
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
