"""What one simulated mission produced: the metrics, and enough of the paths to draw them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field


@dataclass
class RobotSummary:
    robot: int  # 1-based
    distance_m: float  # flown, up to the mission's end
    decisions: int  # planning instances (the first decision included)
    samples_taken: int  # own sensor samples
    samples_known: int  # own + received, at the mission's end
    mapping_rmse: float | None  # δ of this robot's model at the mission's end (None: not computed)
    path: list[tuple[float, float, float]] = field(default_factory=list)  # (t, x, y) at each leg start, then the end
    escapes: int = 0  # decisions "algorithm1-escape" handed to the global search (Plan.escaped)
    peak_legs: int = 0  # decisions "robust" flew straight at x̄*, the model's peak in reach (Plan.optimizer "peak")


@dataclass
class MissionResult:
    config: str  # config name (file stem)
    variant: str
    seed: int
    robots: int
    found: bool
    t_found: float | None  # s of mission time; None if not found
    tau: float | None  # relative completion time; None if not found
    t_idealized: float
    t_end: float  # when the mission stopped (t_found, T_max, or the last robot's last waypoint)
    finder: int | None  # the robot that came within ε
    finder_position: tuple[float, float] | None
    mapping_rmse: float | None  # the swarm's δ: the mean over robots of each robot's δ
    mapping_rmse_finder: float | None  # δ of the finder's model
    mapping_robots: int  # how many robots' models the swarm δ averages
    decisions: int  # planning instances, all robots
    planning_ms_median: float | None  # over model-based decisions (first decisions excluded)
    planning_ms_p95: float | None
    max_samples: int  # most samples any planning instance saw
    distance_m_mean: float
    messages_sent: int
    messages_delivered: int
    messages_lost: int  # by the loss draw
    messages_out_of_range: int
    events: int
    per_robot: list[RobotSummary] = field(default_factory=list)
    planning_ms: list[float] = field(default_factory=list)  # one per model-based decision
    samples_seen: list[int] = field(default_factory=list)  # per model-based decision, same order
    wall_s: float | None = None  # filled in by the shell that ran it
    optimizer: str = ""  # planner.optimizer ("algorithm1", "global", "algorithm1-escape"), "lawnmower" for the baseline
    escapes: int = 0  # all robots: decisions whose stalled line-8 solve was replaced by the global search
    peak_legs: int = 0  # all robots: the robust optimizer's legs straight at x̄* (planner.peak_in_reach)
    abandoned: bool = False  # ended early: every robot in a stall or cycle (simulate's abandon_after_trap)

    SUMMARY_KEYS = (
        "config", "variant", "optimizer", "seed", "robots", "found", "t_found", "tau", "t_idealized", "t_end", "finder",
        "mapping_rmse", "mapping_rmse_finder", "mapping_robots", "decisions", "escapes", "peak_legs", "planning_ms_median",
        "planning_ms_p95", "max_samples", "distance_m_mean", "messages_sent", "messages_delivered",
        "messages_lost", "messages_out_of_range", "events", "wall_s", "abandoned",
    )

    def summary(self) -> dict:
        """The flat metrics (one CSV row)."""
        return {key: _plain(getattr(self, key)) for key in self.SUMMARY_KEYS}

    def to_dict(self, with_paths: bool = True) -> dict:
        data = self.summary()
        data["finder_position"] = list(self.finder_position) if self.finder_position else None
        robots = []
        for r in self.per_robot:
            entry = asdict(r)
            if not with_paths:
                entry.pop("path")
            robots.append(_plain(entry))
        data["per_robot"] = robots
        data["distance_m"] = [r.distance_m for r in self.per_robot]
        data["planning_ms"] = self.planning_ms
        data["samples_seen"] = self.samples_seen
        return data

    def one_line(self) -> str:
        where = f"found by robot {self.finder} at t={self.t_found:.1f} s (tau={self.tau:.3f})" if self.found else f"NOT found by t={self.t_end:.1f} s"
        delta = f"{self.mapping_rmse:.4f}" if self.mapping_rmse is not None else "-"
        plan = f"{self.planning_ms_median:.1f}/{self.planning_ms_p95:.1f} ms" if self.planning_ms_median is not None else "-"
        return (f"{self.config} {self.variant} optimizer={self.optimizer} robots={self.robots} seed={self.seed}: {where}; "
                f"delta={delta}; decisions={self.decisions}; escapes={self.escapes}; peak_legs={self.peak_legs}; planning median/p95={plan}; max_samples={self.max_samples}")


def _plain(value):
    """JSON-safe: no NaN/inf floats, tuples as lists."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value
