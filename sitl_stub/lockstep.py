"""Lockstep bookkeeping: which vehicles' agents are inside a decision, and when a hold must end.

While any agent of the swarm is inside a decision (it announced DECIDING = 1 on its autopilot
link, ``swarm_mission.protocol.decision``) the stub's sim clock stands still, so planning takes no
simulated time, as in the fast simulator and as the paper assumes (its robots plan on arrival and
leave at once). A hold never outlives its agent:

- ``done``: the agent announced DECIDING = 0 (or a new run of it connected and said so);
- ``vehicle dead``: the vehicle was killed (a fault) — its agent's decision no longer matters;
- ``silent``: no DECIDING = 1 refresh for ``timeout_s`` of wall time (the agent died, hung, or its
  link is frozen); the agent refreshes every ``REFRESH_PERIOD_S`` while deciding.

Pure: wall times are handed in by the server loop; nothing here reads a clock or a socket.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from swarm_mission.protocol.decision import REFRESH_PERIOD_S

RELEASE_DONE = "done"
RELEASE_DEAD = "vehicle dead"
RELEASE_SILENT = "silent"
MAX_EVENTS = 200  # forced releases kept for the report (the counters keep counting)


@dataclass
class Hold:
    vehicle: int
    since_wall: float
    refreshed_wall: float
    sim: float  # sim time when the hold began


@dataclass
class LockstepStats:
    decisions: int = 0  # holds begun
    held_wall_s: float = 0.0  # wall time with the clock held (any hold)
    longest_hold_wall_s: float = 0.0
    late_sim_s_total: float = 0.0  # sim time that passed between agents' decisions and their holds
    late_sim_s_max: float = 0.0
    released: dict = field(default_factory=lambda: {RELEASE_DONE: 0, RELEASE_DEAD: 0, RELEASE_SILENT: 0})
    events: list = field(default_factory=list)  # forced releases: {"vehicle", "reason", "sim_time", "held_wall_s"}

    def as_dict(self) -> dict:
        return {"decisions": self.decisions, "held_wall_s": self.held_wall_s,
                "longest_hold_wall_s": self.longest_hold_wall_s, "late_sim_s_total": self.late_sim_s_total,
                "late_sim_s_max": self.late_sim_s_max, "released": dict(self.released), "events": list(self.events)}


class Lockstep:
    """Holds by vehicle; ``held`` says whether the sim clock must stand still."""

    def __init__(self, enabled: bool, timeout_s: float):
        if timeout_s <= REFRESH_PERIOD_S:
            raise ValueError(f"the lockstep timeout must exceed the agents' refresh period ({REFRESH_PERIOD_S:g} s)")
        self.enabled = bool(enabled)
        self.timeout_s = float(timeout_s)
        self.holds: dict[int, Hold] = {}
        self.stats = LockstepStats()
        self.first_decision_sim: float | None = None  # the swarm's mission start, as the stub sees it
        self._held_since: float | None = None

    @property
    def held(self) -> bool:
        return bool(self.holds)

    def announced(self, vehicle: int, deciding: bool, wall: float, sim: float, stamp_sim: float | None) -> None:
        """Vehicle ``vehicle``'s agent says it is inside a decision (or done). ``stamp_sim``: the
        announcement's own autopilot stamp (seconds), if plausible."""
        if deciding and self.first_decision_sim is None:
            self.first_decision_sim = sim if stamp_sim is None else min(sim, stamp_sim)
        if not self.enabled:
            return
        hold = self.holds.get(vehicle)
        if not deciding:
            if hold is not None:
                self._release(vehicle, RELEASE_DONE, wall)
            return
        if hold is not None:
            hold.refreshed_wall = wall
            return
        late = max(0.0, sim - stamp_sim) if stamp_sim is not None else 0.0
        if not self.holds:
            self._held_since = wall
        self.holds[vehicle] = Hold(vehicle, wall, wall, sim)
        self.stats.decisions += 1
        self.stats.late_sim_s_total += late
        self.stats.late_sim_s_max = max(self.stats.late_sim_s_max, late)

    def vehicle_dead(self, vehicle: int, wall: float, sim: float) -> None:
        if vehicle in self.holds:
            self._release(vehicle, RELEASE_DEAD, wall, sim)

    def expire(self, wall: float, sim: float) -> list[int]:
        """Release the holds of agents silent for ``timeout_s``; the vehicles released."""
        silent = [v for v, h in self.holds.items() if wall - h.refreshed_wall > self.timeout_s]
        for v in silent:
            self._release(v, RELEASE_SILENT, wall, sim)
        return silent

    def held_wall_s(self, wall: float) -> float:
        """Total wall time held so far, the hold in progress included."""
        running = wall - self._held_since if self._held_since is not None else 0.0
        return self.stats.held_wall_s + max(0.0, running)

    def _release(self, vehicle: int, reason: str, wall: float, sim: float | None = None) -> None:
        hold = self.holds.pop(vehicle)
        lasted = max(0.0, wall - hold.since_wall)
        self.stats.longest_hold_wall_s = max(self.stats.longest_hold_wall_s, lasted)
        self.stats.released[reason] = self.stats.released.get(reason, 0) + 1
        if reason != RELEASE_DONE and len(self.stats.events) < MAX_EVENTS:
            self.stats.events.append({"vehicle": vehicle, "reason": reason,
                                      "sim_time": hold.sim if sim is None else sim, "held_wall_s": lasted})
        if not self.holds and self._held_since is not None:
            self.stats.held_wall_s += max(0.0, wall - self._held_since)
            self._held_since = None
