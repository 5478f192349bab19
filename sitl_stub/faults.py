"""Faults: kill, freeze, drop, deny_arm, each on one vehicle over a sim-time window.

Pure bookkeeping: the server asks, per packet and per arming attempt, what applies now.
Kinds (the meaning of ``[[faults]]`` in the mission file, swarm_mission.config.FaultSpec):

- ``kill``: from ``at`` on the vehicle is dead: it drops out of the sky, all its traffic stops
  (autopilot link, ground endpoint, swarm radio) and never comes back (``duration`` is ignored).
- ``freeze``: every link of the vehicle is silent, both ways, over ``[at, at + duration)``;
  the vehicle keeps flying its last command; what arrives meanwhile is lost, not queued.
- ``drop``: each packet to or from the vehicle (all links) is lost with probability ``fraction``
  over ``[at, at + duration)`` (forever when no duration).
- ``deny_arm``: arming is refused ("PreArm: ...", MAV_RESULT_FAILED) over the window; a forced arm
  (param2 = 2989) bypasses it, as it bypasses ArduPilot's pre-arm checks.

A run-time fault may be limited to some links (``links``: a subset of autopilot, ground, swarm).

When: ``at`` counts sim seconds from the stub's start (which includes the agents' start-up, so the
same ``at`` falls at different mission moments at different speedups); ``at_mission`` counts
seconds from the swarm's mission start — the first decision any agent announces (DECIDING,
``swarm_mission.protocol.decision``), the same instant the agents call t = 0. A mission-time fault
waits, inactive, until that start is known (``start_mission``); with no mission agent it never fires.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

KINDS = ("kill", "freeze", "drop", "deny_arm")
LINKS = ("autopilot", "ground", "swarm")


@dataclass(frozen=True)
class Fault:
    kind: str
    vehicle: int
    at: float
    duration: float | None = None
    fraction: float | None = None
    links: frozenset = field(default_factory=lambda: frozenset(LINKS))
    id: int = 0

    @property
    def end(self) -> float:
        if self.kind == "kill" or self.duration is None:
            return math.inf
        return self.at + self.duration

    def active(self, t: float) -> bool:
        return self.at <= t < self.end

    def as_dict(self) -> dict:
        return {"id": self.id, "kind": self.kind, "vehicle": self.vehicle, "at": self.at,
                "duration": self.duration, "fraction": self.fraction, "links": sorted(self.links)}


def make_fault(kind: str, vehicle: int, at: float, duration: float | None = None, fraction: float | None = None,
               links=None, id: int = 0) -> Fault:
    if kind not in KINDS:
        raise ValueError(f"unknown fault kind {kind!r} (known: {', '.join(KINDS)})")
    if not 1 <= int(vehicle) <= 255:
        raise ValueError("vehicle must be a sysid in 1..255")
    if kind == "freeze" and duration is None:
        raise ValueError("a freeze needs a duration")
    if kind == "drop" and fraction is None:
        raise ValueError("a drop needs a fraction")
    if fraction is not None and not 0.0 <= float(fraction) <= 1.0:
        raise ValueError("fraction must be in [0, 1]")
    if duration is not None and float(duration) <= 0:
        raise ValueError("duration must be > 0")
    chosen = frozenset(LINKS if links is None else links)
    if not chosen or not chosen <= set(LINKS):
        raise ValueError(f"links must be a non-empty subset of {LINKS}")
    return Fault(kind, int(vehicle), float(at), None if duration is None else float(duration),
                 None if fraction is None else float(fraction), chosen, id)


@dataclass(frozen=True)
class _Waiting:
    """A mission-time fault before the mission start is known."""

    at_mission: float
    kind: str
    vehicle: int
    duration: float | None
    fraction: float | None
    links: object
    id: int


class FaultBook:
    """All faults, scheduled and active; queries are by vehicle, link and sim time."""

    def __init__(self, faults=()):
        self._faults: list[Fault] = []
        self._waiting: list[_Waiting] = []  # mission-time faults until the mission starts
        self.mission_start: float | None = None
        self._next_id = 1
        for f in faults:
            at_mission = getattr(f, "at_mission", None)
            if at_mission is not None:
                self.add_at_mission(f.kind, f.vehicle, at_mission, f.duration, f.fraction, getattr(f, "links", None))
            else:
                self.add(f.kind, f.vehicle, f.at or 0.0, f.duration, f.fraction, getattr(f, "links", None))

    def add_at_mission(self, kind, vehicle, at_mission, duration=None, fraction=None, links=None) -> int:
        """A fault ``at_mission`` seconds after the mission start; its id (the fault itself exists
        from the start on: before, ``all()`` lists it as waiting)."""
        if float(at_mission) < 0:
            raise ValueError("at_mission must be >= 0")
        make_fault(kind, vehicle, 0.0, duration, fraction, links)  # the same checks, now
        if self.mission_start is not None:
            return self.add(kind, vehicle, self.mission_start + float(at_mission), duration, fraction, links).id
        fid = self._next_id
        self._next_id += 1
        self._waiting.append(_Waiting(float(at_mission), kind, int(vehicle), duration, fraction, links, fid))
        return fid

    def start_mission(self, t0: float) -> list[Fault]:
        """The mission started at sim time ``t0``: schedule the mission-time faults (once)."""
        if self.mission_start is not None:
            return []
        self.mission_start = float(t0)
        scheduled = []
        for w in self._waiting:
            fault = make_fault(w.kind, w.vehicle, self.mission_start + w.at_mission, w.duration, w.fraction, w.links,
                               id=w.id)
            self._faults.append(fault)
            scheduled.append(fault)
        self._waiting.clear()
        return scheduled

    def add(self, kind, vehicle, at, duration=None, fraction=None, links=None) -> Fault:
        fault = make_fault(kind, vehicle, at, duration, fraction, links, id=self._next_id)
        self._next_id += 1
        self._faults.append(fault)
        return fault

    def clear(self, vehicle: int | None = None, fault_id: int | None = None) -> int:
        """Remove faults (all, one vehicle's, or one by id); a kill already applied stays applied."""
        def matches(v, fid):
            return (vehicle is None or v == vehicle) and (fault_id is None or fid == fault_id)

        before = len(self._faults) + len(self._waiting)
        self._faults = [f for f in self._faults if not matches(f.vehicle, f.id)]
        self._waiting = [w for w in self._waiting if not matches(w.vehicle, w.id)]
        return before - len(self._faults) - len(self._waiting)

    def all(self) -> list[Fault]:
        return list(self._faults)

    def waiting(self) -> list[dict]:
        """Mission-time faults not yet scheduled (the mission has not started)."""
        return [{"id": w.id, "kind": w.kind, "vehicle": w.vehicle, "at_mission": w.at_mission, "duration": w.duration,
                 "fraction": w.fraction} for w in self._waiting]

    def _active(self, vehicle: int, t: float, kind: str, link: str | None = None):
        for f in self._faults:
            if f.vehicle == vehicle and f.kind == kind and f.active(t) and (link is None or link in f.links):
                yield f

    def killed(self, vehicle: int, t: float) -> bool:
        return any(True for _ in self._active(vehicle, t, "kill"))

    def silenced(self, vehicle: int, link: str, t: float) -> bool:
        """True when nothing passes on this link now (kill or freeze)."""
        return any(True for _ in self._active(vehicle, t, "kill", link)) or \
            any(True for _ in self._active(vehicle, t, "freeze", link))

    def drop_fraction(self, vehicle: int, link: str, t: float) -> float:
        """Probability that one packet on this link is lost now (independent drops combine)."""
        keep = 1.0
        for f in self._active(vehicle, t, "drop", link):
            keep *= 1.0 - (f.fraction or 0.0)
        return 1.0 - keep

    def arm_denied(self, vehicle: int, t: float) -> bool:
        return any(True for _ in self._active(vehicle, t, "deny_arm"))
