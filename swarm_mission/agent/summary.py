"""One agent's final, JSON-able summary (for the orchestrator's summary.json)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field


@dataclass
class PlanningTimes:
    """Planning times (ms) of every decision: wall, and CPU time of the planning thread (the part
    that is the planner's own cost; wall − CPU is waiting for a core or the GIL), with the number
    of samples each decision's GP used (to compare with ``bench planner`` at the same N)."""

    times_ms: list = field(default_factory=list)
    cpu_ms: list = field(default_factory=list)
    samples: list = field(default_factory=list)
    first_decisions: int = 0

    def add(self, total_ms: float, first: bool, cpu_ms: float = math.nan, samples: int | None = None) -> None:
        if math.isfinite(total_ms):
            self.times_ms.append(float(total_ms))
            self.cpu_ms.append(round(float(cpu_ms), 2) if math.isfinite(cpu_ms) else None)
            self.samples.append(samples)
        self.first_decisions += int(first)

    def as_dict(self) -> dict:
        t = sorted(self.times_ms)
        if not t:
            return {"count": 0, "first_decisions": self.first_decisions}
        cpu = sorted(c for c in self.cpu_ms if c is not None)
        return {"count": len(t), "first_decisions": self.first_decisions, "mean_ms": sum(t) / len(t),
                "median_ms": t[len(t) // 2], "max_ms": t[-1], "total_ms": sum(t),
                "cpu_median_ms": cpu[len(cpu) // 2] if cpu else None,
                "times_ms": [round(v, 2) for v in self.times_ms], "cpu_ms": list(self.cpu_ms),
                "samples": list(self.samples)}


@dataclass
class AgentSummary:
    sysid: int
    final_phase: str | None = None
    success: bool = False
    reason: str = ""
    error: str = ""  # set when the agent could not run (unreachable vehicle, a crash)
    found: bool = False  # this agent's mission ended with the source found (by itself or a peer)
    found_by: int | None = None
    t_found: float | None = None  # mission s (the finder's clock when a peer found it)
    found_position: tuple | None = None
    mission_start_ms: int | None = None  # autopilot time_boot_ms of the mission start
    t_end: float = 0.0  # mission s when the agent stopped
    decisions: int = 0
    escapes: int = 0  # this run's decisions whose stalled line-8 solve took the global search (Plan.escaped)
    peak_legs: int = 0  # this run's legs the robust optimizer flew straight at x̄* (Plan.optimizer "peak")
    waypoints: int = 0
    targets_sent: int = 0  # SET_POSITION_TARGET_GLOBAL_INT messages (waypoints, re-sends, climbs)
    waypoint_resends: int = 0
    geofence_adjusted: int = 0
    observations_total: int = 0
    observations_own: int = 0
    observations_duplicate: int = 0
    peer_samples_implausible: int = 0  # peers' samples dropped as impossible (outside the arena, absurd values)
    link_losses: int = 0
    resumed: bool = False  # started from a non-empty journal
    transitions: int = 0
    stream_request: str = ""  # "interval" (SET_MESSAGE_INTERVAL) or "data_stream" (the fallback)
    planning: dict = field(default_factory=dict)
    sequence: dict = field(default_factory=dict)  # the decision sequence's waits (agent/core_sequence.py)
    commands: dict = field(default_factory=dict)
    tunnel: dict = field(default_factory=dict)
    autopilot_link: dict = field(default_factory=dict)
    # MAVLink 2 signing, per link ("swarm", "autopilot" when signed): the verifier's counters
    # (accepted, accepted_unsigned, unsigned, bad_signature, replay, stale_stream, malformed, rejected)
    signing: dict = field(default_factory=dict)
    kalman: dict = field(default_factory=dict)
    peers: dict = field(default_factory=dict)
    journal: dict | None = None
    errors: int = 0  # exceptions caught while carrying out actions
    observer_errors: int = 0
    events: list = field(default_factory=list)
    wall_s: float = 0.0
    # --- the firmware's start-up, speed and clocks ---
    arming: dict = field(default_factory=dict)  # refused ARMs while waiting for the EKF, their reasons
    leg_speed: dict = field(default_factory=dict)  # agent.speed.LegSpeeds.summary(): flown vmax per leg vs V
    # the mission start on a reference common to all vehicles: SYSTEM_TIME's unix time (None without it)
    clock: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)

    def one_line(self) -> str:
        if self.error:
            return f"agent {self.sysid}: ERROR {self.error}"
        found = (f"found by {self.found_by} at t={self.t_found:.1f} s" if self.found and self.t_found is not None
                 else "not found")
        return (f"agent {self.sysid}: {self.final_phase} ({'ok' if self.success else 'FAILED'}: {self.reason}); "
                f"{found}; {self.decisions} decisions, {self.observations_own}/{self.observations_total} observations "
                f"(own/all); wall {self.wall_s:.1f} s")


def add_link_counters(s: AgentSummary, link, swarm, journal) -> AgentSummary:
    """The links' and the journal's own counters (the shell's I/O objects; any may be None)."""
    if link is not None:
        st = link.stats
        s.commands = {"sent": st.sent, "accepted": st.accepted, "rejected": st.rejected,
                      "timed_out": st.timed_out, "retries": st.retries, "rejections": list(st.rejections)}
        s.autopilot_link = link.link.counters.as_dict()
        # the mission start on a clock common to all vehicles (SYSTEM_TIME's unix time)
        offset, start = link.unix_offset_s, s.mission_start_ms
        s.clock = {"reference": "SYSTEM_TIME" if offset is not None else None, "unix_offset_s": offset,
                   "mission_start_ref_s": None if offset is None or start is None else start / 1000.0 + offset,
                   "timesync_answered": link.timesync_answered}
    if swarm is not None:
        s.tunnel = swarm.summary()
    signing = {name: x.link.signing_summary() for name, x in (("swarm", swarm), ("autopilot", link))
               if x is not None and x.link.verifier is not None}
    if signing:
        s.signing = signing
    if journal is not None:
        s.journal = {**(s.journal or {}), "written": journal.written, "errors": journal.errors}
    return s
