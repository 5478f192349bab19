"""The agent's journal: what it learned, appended to disk as it happens (JSON lines).

One file per vehicle, ``agent-<sysid>.jsonl`` in the journal directory. Every record is one line,
written and flushed at once (a killed process loses nothing it wrote); ``sync()`` also fsyncs
(called at each waypoint: the power-loss bound). ``replay`` reads a journal back into a
``JournalState``; a torn last line (the process died mid-write) is counted and skipped, and
``Journal`` cuts it off before appending so the next record starts on a line of its own.

Records (``k`` is the kind):
- ``start``: ``ms`` — the mission start on the autopilot clock (time_boot_ms, unwrapped)
- ``obs``: ``x y v t veh seq`` — an observation (own or a peer's)
- ``peer``: ``veh ls wp ts rx`` — a peer's plan (leg start, waypoint, its stamp, our receive time)
- ``plan``: ``n wp ls t batch peers`` — our decision number n, its waypoint and leg start, mission time,
  batch id, the peers whose plans the decision took into account (their sysids)
- ``sent``: ``batch seq`` — our own samples up to ``seq`` went out in ``batch``
- ``ending``: ``reason why by pos`` — the mission is ending: ``why`` an ``EndingReason`` value (replay
  matches it, never the words in ``reason``), found by ``by`` at ``pos``
- ``end``: ``success reason phase`` — the agent finished
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from swarm_mission.types import Observation, PeerPlan


def journal_path(directory: str | Path, sysid: int) -> Path:
    return Path(directory) / f"agent-{sysid}.jsonl"


@dataclass
class JournalState:
    """What a journal says, replayed in order."""

    mission_start_ms: int | None = None
    observations: list[Observation] = field(default_factory=list)
    peer_plans: dict[int, tuple[PeerPlan, float]] = field(default_factory=dict)  # vehicle -> (plan, received)
    decisions: int = 0  # plans made (the next decision index)
    plan_times: list[float] = field(default_factory=list)  # mission time of each plan, s (journal order)
    last_waypoint: tuple[float, float] | None = None
    last_batch: int | None = None
    sent_through_seq: int = -1  # own samples up to this seq were broadcast
    ending: dict | None = None
    end: dict | None = None
    records: int = 0
    torn: int = 0  # unreadable lines skipped (a torn last line, or damage)

    @property
    def empty(self) -> bool:
        return self.records == 0


def replay(path: str | Path) -> JournalState:
    """Read a journal back (a missing file is an empty journal)."""
    state = JournalState()
    path = Path(path)
    if not path.exists():
        return state
    with path.open("rb") as handle:
        for raw in handle:
            try:
                record = json.loads(raw)
                _apply(state, record)
            except (ValueError, TypeError, KeyError):
                state.torn += 1
                continue
            state.records += 1
    return state


def _point(value) -> tuple[float, float]:
    x, y = value
    return float(x), float(y)


def _apply(state: JournalState, r: dict) -> None:
    kind = r["k"]
    if kind == "start":
        state.mission_start_ms = int(r["ms"])
    elif kind == "obs":
        state.observations.append(Observation(float(r["x"]), float(r["y"]), float(r["v"]), float(r["t"]),
                                              int(r["veh"]), int(r["seq"])))
    elif kind == "peer":
        plan = PeerPlan(int(r["veh"]), _point(r["ls"]), _point(r["wp"]), float(r["ts"]))
        state.peer_plans[plan.vehicle] = (plan, float(r["rx"]))
    elif kind == "plan":
        state.decisions = max(state.decisions, int(r["n"]) + 1)
        if r.get("t") is not None:
            state.plan_times.append(float(r["t"]))
        state.last_waypoint = _point(r["wp"])
        state.last_batch = int(r["batch"])
    elif kind == "sent":
        state.sent_through_seq = max(state.sent_through_seq, int(r["seq"]))
        state.last_batch = int(r["batch"])
    elif kind == "ending":
        state.ending = dict(r)
    elif kind == "end":
        state.end = dict(r)
    else:
        raise ValueError(f"unknown record kind {kind!r}")


def _finite(value):
    """JSON has no NaN/inf: such a record would not read back. Keep them out."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError("non-finite value in a journal record")
    if isinstance(value, (list, tuple)):
        for v in value:
            _finite(v)
    return value


class Journal:
    """Appends records to ``path`` (created with its directory)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _cut_torn_tail(self.path)
        self._file = self.path.open("ab")
        self.written = 0
        self.errors = 0

    def append(self, kind: str, **fields) -> bool:
        try:
            for v in fields.values():
                _finite(v)
            line = json.dumps({"k": kind, **fields}, separators=(",", ":")).encode() + b"\n"
            self._file.write(line)
            self._file.flush()  # into the OS: survives the process being killed
        except (OSError, ValueError, TypeError):
            self.errors += 1
            return False
        self.written += 1
        return True

    def observation(self, o: Observation) -> bool:
        return self.append("obs", x=o.x, y=o.y, v=o.value, t=o.t, veh=o.vehicle, seq=o.seq)

    def peer_plan(self, plan: PeerPlan, received: float) -> bool:
        return self.append("peer", veh=plan.vehicle, ls=list(plan.leg_start), wp=list(plan.waypoint),
                           ts=plan.t_planned, rx=received)

    def sync(self) -> None:
        """Flush and fsync (at each waypoint)."""
        try:
            self._file.flush()
            os.fsync(self._file.fileno())
        except (OSError, ValueError):
            self.errors += 1

    def close(self) -> None:
        if not self._file.closed:
            self.sync()
            self._file.close()


def _cut_torn_tail(path: Path) -> None:
    """Truncate a last line that has no newline (the writer died mid-line)."""
    if not path.exists():
        return
    with path.open("rb+") as handle:
        handle.seek(0, os.SEEK_END)
        size = handle.tell()
        if size == 0:
            return
        handle.seek(size - 1)
        if handle.read(1) == b"\n":
            return
        # Walk back to the last newline (journals are small; read in blocks from the end).
        pos, block = size, 4096
        while pos > 0:
            start = max(0, pos - block)
            handle.seek(start)
            chunk = handle.read(pos - start)
            i = chunk.rfind(b"\n")
            if i >= 0:
                handle.truncate(start + i + 1)
                return
            pos = start
        handle.truncate(0)
