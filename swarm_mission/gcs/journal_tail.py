"""Follows an agent's journal while it flies: the orchestrator's live view of each mission agent.

The stub forwards nothing between links, so the agents' MSTATE never reaches the ground in
simulation; their journals (``agent.journal``, JSON lines, flushed per record) say what they
know and decide as it happens. Reads only complete new lines on each ``poll()``.
"""

from __future__ import annotations

import json
from pathlib import Path


class JournalTail:
    def __init__(self, path: Path, sysid: int):
        self.path = Path(path)
        self.sysid = sysid
        self._offset = 0
        self._partial = b""
        self.mission_start_ms: int | None = None
        self.own_samples = 0
        self.peer_samples = 0  # samples that arrived from peers over the swarm link
        self.decisions = 0
        self.last_plan_t: float | None = None
        self.ending: dict | None = None
        self.end: dict | None = None

    def poll(self) -> None:
        try:
            with self.path.open("rb") as handle:
                handle.seek(self._offset)
                data = handle.read()
        except OSError:
            return
        if not data:
            return
        self._offset += len(data)
        lines = (self._partial + data).split(b"\n")
        self._partial = lines.pop()  # an unfinished last line waits for the next poll
        for line in lines:
            try:
                self._apply(json.loads(line))
            except (ValueError, TypeError, KeyError):
                continue

    def _apply(self, r: dict) -> None:
        kind = r.get("k")
        if kind == "obs":
            if int(r["veh"]) == self.sysid:
                self.own_samples += 1
            else:
                self.peer_samples += 1
        elif kind == "start":
            self.mission_start_ms = int(r["ms"])
        elif kind == "plan":
            self.decisions = max(self.decisions, int(r["n"]) + 1)
            self.last_plan_t = float(r["t"])
        elif kind == "ending":
            self.ending = r
        elif kind == "end":
            self.end = r

    def state_label(self) -> str:
        """A short phase description from what the journal says so far."""
        if self.end is not None:
            return str(self.end.get("phase", "ended"))
        if self.ending is not None:
            by = self.ending.get("by")
            return f"returning ({self.ending.get('reason', '')}{f' by {by}' if by else ''})"
        if self.decisions:
            return f"searching (decision {self.decisions})"
        if self.mission_start_ms is not None:
            return "searching"
        return "preflight"
