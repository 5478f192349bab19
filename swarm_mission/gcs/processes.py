"""Child processes the orchestrator owns: each in its own session, recorded, and always reaped.

Every child is started with ``start_new_session=True``: it leads a process group of its own, so
a terminal's Ctrl-C reaches only the orchestrator (which then stops the children in order), and
``killpg`` takes down anything a child spawned too. ``stop_all`` is idempotent and runs from a
``finally``: SIGTERM to each group, a grace period, then SIGKILL, then ``wait`` (no zombies).
The PIDs go to ``pids.json`` in the run folder, so a test (or a person) can check afterwards that
none is left.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen
    log_path: Path
    started_wall: float
    stop_requested: bool = False  # we asked it to stop: its exit status is not a crash

    @property
    def pid(self) -> int:
        return self.proc.pid

    def returncode(self) -> int | None:
        return self.proc.poll()

    def tail(self, lines: int = 5) -> str:
        """The end of its log (for a crash report)."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.strip().splitlines()[-lines:])


class ProcessSet:
    """Starts, watches and stops the children of one run; ``pids_path`` records them as they start."""

    def __init__(self, log_dir: Path, pids_path: Path, spawning=None):
        self.log_dir = Path(log_dir)
        self.pids_path = Path(pids_path)
        self.children: dict[str, Child] = {}
        # a context manager around each start (stop_signals.StopSignals.spawning): a stop signal
        # waits until the child is started and recorded, so the shutdown reaps it too
        self._spawning = spawning or contextlib.nullcontext

    def start(self, name: str, argv: list[str], env: dict | None = None, cwd: str | None = None,
              preexec=None, pass_fds=()) -> Child:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        with self._spawning():
            with open(log_path, "ab") as log:
                proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                        start_new_session=True, env=env, cwd=cwd, preexec_fn=preexec,
                                        pass_fds=tuple(pass_fds))
            child = Child(name, list(argv), proc, log_path, time.monotonic())
            self.children[name] = child
            self._record()
        return child

    def _record(self) -> None:
        data = {name: {"pid": c.pid, "argv": c.argv} for name, c in self.children.items()}
        self.pids_path.parent.mkdir(parents=True, exist_ok=True)
        self.pids_path.write_text(json.dumps(data, indent=1))

    def alive(self, names=None) -> list[str]:
        names = self.children if names is None else names
        return [n for n in names if self.children[n].returncode() is None]

    def signal(self, names, sig: int) -> None:
        for name in names:
            child = self.children[name]
            if child.returncode() is None:
                child.stop_requested = True
                _killpg(child.pid, sig)

    def stop(self, names, grace_s: float) -> None:
        """SIGTERM the named children's groups, wait up to ``grace_s``, SIGKILL what is left, reap."""
        names = list(names)
        self.signal(names, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        while self.alive(names) and time.monotonic() < deadline:
            time.sleep(0.05)
        for name in names:
            child = self.children[name]
            _killpg(child.pid, signal.SIGKILL)  # the whole group: a grandchild may outlive its parent
            try:
                child.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL does not fail
                pass

    def stop_all(self, order, grace_s: float = 5.0) -> None:
        """Stop groups of children one after the other (agents before the autopilots they fly)."""
        for names in order:
            names = [n for n in names if n in self.children]
            if names:
                self.stop(names, grace_s)
        rest = [n for n in self.children if self.children[n].returncode() is None]
        if rest:
            self.stop(rest, grace_s)


def _killpg(pid: int, sig: int) -> None:
    """Signal the process group led by ``pid`` (its own session); gone already is fine."""
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def pid_alive(pid: int) -> bool:
    """True while a process with this PID exists (and is not a zombie we could not reap)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie still answers kill(0); /proc tells (Linux)
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        return state != "Z"
    except (OSError, IndexError):
        return True
