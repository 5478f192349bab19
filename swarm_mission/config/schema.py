"""The mission file's sections, as frozen dataclasses (documented key by key in docs/config.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Literal

from .agent import AgentSection
from .loader import ConfigError, apply_overrides, blame_override, build, read_toml
from .security import SecuritySection
from .sitl import SitlSection

Point = tuple[float, float]
VARIANTS = ("bayes-swarm", "sync", "explorative", "no-penalty", "exhaustive")
Variant = Literal["bayes-swarm", "sync", "explorative", "no-penalty", "exhaustive"]
# "algorithm1-escape": Algorithm 1's solve, and the global search for a decision whose leg would be
# shorter than one sample spacing (the literal solve's stall; docs/algorithm.md, "The optimizer")
OPTIMIZERS = ("algorithm1", "global", "algorithm1-escape", "robust")
Optimizer = Literal["algorithm1", "global", "algorithm1-escape", "robust"]
# σ_n² ≥ 1e-4 on unit-variance targets is σ_n ≥ 1e-2·std(y): MATLAB fitrgp's default SigmaLowerBound
# (the paper's GP ran in MATLAB R2017b); the evidence and the measured sensitivity: docs/algorithm.md.
NOISE_FLOOR_DEFAULT = 1e-6


@dataclass(frozen=True)
class Peak:
    """One isotropic Gaussian peak: amplitude * exp(-||x - center||^2 / width)."""

    center: Point
    amplitude: float
    width: float

    def _check(self):
        if self.width <= 0:
            yield "width", "must be > 0"


@dataclass(frozen=True)
class WorldConfig:
    """The simulated world both simulators read (ground truth: only sim/ and sitl_stub/ use it)."""

    arena: tuple[Point, Point]
    source: Point
    detection_radius: float
    peaks: tuple[Peak, ...]
    start: Point | None = None
    starts: tuple[Point, ...] | None = None
    sensor_noise: float = 0.0
    start_jitter_m: float = 0.0  # each robot starts within this radius of its start, drawn from mission.seed

    def _check(self):
        (x0, x1), (y0, y1) = self.arena
        if not (x0 < x1 and y0 < y1):
            yield "arena", "must be [[x_min, x_max], [y_min, y_max]] with min < max"
        if self.detection_radius <= 0:
            yield "detection_radius", "must be > 0"
        if self.sensor_noise < 0:
            yield "sensor_noise", "must be >= 0"
        if not 0 <= self.start_jitter_m < math.inf:
            yield "start_jitter_m", "must be a finite number >= 0"
        if not self.peaks:
            yield "peaks", "at least one [[world.peaks]] table is needed"
        if self.start is None and self.starts is None:
            yield "start", "give start = [x, y] or starts = [[x, y], ...]"
        if not self.contains(self.source):
            yield "source", "must lie inside the arena"
        for i, p in enumerate(self.starts or ()):
            if not self.contains(p):
                yield f"starts[{i}]", "must lie inside the arena"
        if self.start is not None and not self.contains(self.start):
            yield "start", "must lie inside the arena"

    def contains(self, p: Point) -> bool:
        (x0, x1), (y0, y1) = self.arena
        return x0 <= p[0] <= x1 and y0 <= p[1] <= y1

    def start_of(self, robot_index: int) -> Point:
        """Start of robot ``robot_index`` (0-based); ``starts`` wins over ``start``."""
        if self.starts is not None:
            return self.starts[robot_index % len(self.starts)]
        assert self.start is not None
        return self.start

    def jittered_start(self, robot_index: int, seed: int) -> Point:
        """Where robot ``robot_index`` (0-based) of a mission with ``seed`` starts: ``start_of`` moved by
        a point drawn uniformly from the disk of radius ``start_jitter_m`` (then kept in the arena).

        The one rule both simulators follow (the fast simulator's starts, the stub's vehicle homes):
        the draw comes from ``mission.streams.start_stream`` (its own family of the mission's one
        spawn-key rule), so the jitter is the same whichever simulator runs the mission and does not
        shift other draws.
        """
        sx, sy = self.start_of(robot_index)
        if self.start_jitter_m <= 0:
            return sx, sy
        from swarm_mission.mission.streams import start_stream  # numpy: only when a mission is built

        rng = start_stream(seed, robot_index + 1)
        radius = self.start_jitter_m * math.sqrt(rng.uniform())
        angle = rng.uniform(0.0, 2.0 * math.pi)
        (x0, x1), (y0, y1) = self.arena
        return (min(max(sx + radius * math.cos(angle), x0), x1), min(max(sy + radius * math.sin(angle), y0), y1))


@dataclass(frozen=True)
class MissionSection:
    """Motion, sensing and timing of the search (the paper's V, T, T_max, sensor rate, Δθ)."""

    speed: float  # V, m/s
    horizon: float  # T, s: a leg is at most V*T
    t_max: float  # T_max, s
    robots: int = 5
    sensor_rate: float = 1.0  # Hz, samples per second of travel
    first_fan_deg: float = 360.0  # Δθ of takeFirstDecision
    seed: int = 0

    def _check(self):
        for name in ("speed", "horizon", "t_max", "sensor_rate"):
            if not getattr(self, name) > 0 or math.isinf(getattr(self, name)):
                yield name, "must be a finite number > 0"
        if self.robots < 1:
            yield "robots", "must be >= 1"
        if not 0 < self.first_fan_deg <= 360:
            yield "first_fan_deg", "must be in (0, 360]"


@dataclass(frozen=True)
class PlannerSection:
    """Acquisition parameters (L, M, β, N_max), the variant, and optimizer effort."""

    lipschitz: float | Literal["estimate"]  # L of Eq. localPenalizer; "estimate": max ‖∇μ‖ over the arena
    max_signal: float = 1.0  # M of Eq. localPenalizer
    beta: float = 50.0  # β of Eq. mainObjectiveFunc
    n_max: int = 1000  # N_max of Algorithm 1
    variant: Variant = "bayes-swarm"
    optimizer_starts: int = 4  # local refinements after the dense candidate scan
    optimizer_candidates: int = 400  # candidates scanned in the reachable disk
    sigma_grid: int = 25  # σ grid per axis over the reachable disk (spline-interpolated)
    hyper_maxiter: int = 30  # L-BFGS-B iterations per hyperparameter refit
    hyper_fit_points: int = 250  # likelihood maximized on an evenly thinned subset this big (0: all)
    pending_merge: float = 0.125  # merge a leg's pending samples closer than this many length scales (0: exact)
    # acquisition search: "robust" (the default for flying: line 8 out of its stalls), "algorithm1" (line 8 read
    # literally, the paper's reading and Table 1's rows), "global", or "algorithm1-escape" (docs/algorithm.md)
    optimizer: Optimizer = "robust"
    noise_floor: float = NOISE_FLOOR_DEFAULT  # lower bound of the GP's σ_n² (normalized targets), docs/algorithm.md

    def _check(self):
        if not 0 < self.noise_floor < 10:
            yield "noise_floor", "must be in (0, 10) (σ_n² of the unit-variance targets)"
        if isinstance(self.lipschitz, str):
            pass  # "estimate" (the loader admits no other string)
        elif self.lipschitz <= 0:
            yield "lipschitz", "must be > 0"
        if self.beta < 0:
            yield "beta", "must be >= 0"
        if self.n_max < 2:
            yield "n_max", "must be >= 2"
        if self.optimizer_starts < 1:
            yield "optimizer_starts", "must be >= 1"
        if self.optimizer_candidates < 8:
            yield "optimizer_candidates", "must be >= 8"
        if self.sigma_grid < 5:
            yield "sigma_grid", "must be >= 5"
        if not 0 <= self.pending_merge <= 1:
            yield "pending_merge", "must be in [0, 1] (a fraction of the length scale)"


@dataclass(frozen=True)
class RadioSection:
    """The swarm radio: range (true positions), loss probability, latency."""

    range_m: float = math.inf
    loss: float = 0.0
    latency_s: float = 0.0

    def _check(self):
        if self.range_m <= 0:
            yield "range_m", "must be > 0"
        if not 0 <= self.loss <= 1:
            yield "loss", "must be a probability in [0, 1]"
        if self.latency_s < 0:
            yield "latency_s", "must be >= 0"


@dataclass(frozen=True)
class FaultSpec:
    """A fault injected by sitl_stub: kill, freeze, drop, deny_arm."""

    kind: Literal["kill", "freeze", "drop", "deny_arm"]
    vehicle: int  # sysid
    at: float | None = None  # sim seconds from the stub's start (default 0)
    at_mission: float | None = None  # seconds after the swarm's mission start (instead of ``at``)
    duration: float | None = None
    fraction: float | None = None

    def _check(self):
        if self.vehicle < 1 or self.vehicle > 255:
            yield "vehicle", "must be a sysid in 1..255"
        if self.at is not None and self.at < 0:
            yield "at", "must be >= 0"
        if self.at_mission is not None and self.at_mission < 0:
            yield "at_mission", "must be >= 0"
        if self.at is not None and self.at_mission is not None:
            yield "at_mission", "give at (stub seconds) or at_mission (mission seconds), not both"
        if self.kind == "freeze" and self.duration is None:
            yield "duration", "a freeze needs a duration"
        if self.kind == "drop" and self.fraction is None:
            yield "fraction", "a drop needs a fraction"
        if self.fraction is not None and not 0 <= self.fraction <= 1:
            yield "fraction", "must be in [0, 1]"
        if self.duration is not None and self.duration <= 0:
            yield "duration", "must be > 0"


@dataclass(frozen=True)
class GeoSection:
    """The arena origin on Earth: the arena frame is a local tangent plane there (x east, y north)."""

    origin_lat: float = -35.363261  # ArduPilot SITL's default site
    origin_lon: float = 149.165230
    origin_alt: float = 584.0  # m AMSL

    def _check(self):
        if not -90 <= self.origin_lat <= 90:
            yield "origin_lat", "must be in [-90, 90]"
        if not -180 <= self.origin_lon <= 180:
            yield "origin_lon", "must be in [-180, 180]"


@dataclass(frozen=True)
class MissionConfig:
    world: WorldConfig
    mission: MissionSection
    planner: PlannerSection
    radio: RadioSection = field(default_factory=RadioSection)
    geo: GeoSection = field(default_factory=GeoSection)
    sitl: SitlSection = field(default_factory=SitlSection)
    agent: AgentSection = field(default_factory=AgentSection)
    security: SecuritySection = field(default_factory=SecuritySection)
    faults: tuple[FaultSpec, ...] = ()
    name: str = ""
    source_path: str = ""

    def _check(self):
        if self.world.starts is not None and len(self.world.starts) < self.mission.robots:
            yield "world.starts", f"has {len(self.world.starts)} entries for {self.mission.robots} robots"

    @property
    def t_idealized(self) -> float:
        """Straight-line time from the (first) start to the source at V (scenarios.md)."""
        sx, sy = self.world.start_of(0)
        return math.hypot(self.world.source[0] - sx, self.world.source[1] - sy) / self.mission.speed


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> MissionConfig:
    """Load and validate a mission TOML file, applying ``dotted.key=VALUE`` overrides."""
    path = Path(path)
    table = read_toml(path)
    overrides = list(overrides)
    if overrides:
        table = apply_overrides(table, overrides)
    table.setdefault("name", path.stem)
    table["source_path"] = str(path)
    try:
        return build(MissionConfig, table, source=str(path))
    except ConfigError as exc:
        raise blame_override(exc, overrides) from None
