"""The planner's parameters (pure data), built from the typed mission config."""

from __future__ import annotations

from dataclasses import dataclass, fields

from swarm_mission.config import MissionConfig
from swarm_mission.config.schema import NOISE_FLOOR_DEFAULT, OPTIMIZERS  # docs/algorithm.md, "The optimizer"

Box = tuple[tuple[float, float], tuple[float, float]]
PLANNER_VARIANTS = ("bayes-swarm", "sync", "explorative", "no-penalty")

LIPSCHITZ_ESTIMATE = "estimate"  # L = max ‖∇μ‖ over the arena at each decision (González et al. 2016)


@dataclass(frozen=True)
class PlannerParams:
    arena: Box  # [[x_min, x_max], [y_min, y_max]], m
    speed: float  # V, m/s
    horizon: float  # T, s
    t_max: float  # T_max, s (Eq. alpha-adapt)
    sensor_rate: float  # samples per second of travel
    lipschitz: float | str  # L (Eq. localPenalizer), or "estimate"
    max_signal: float = 1.0  # M (Eq. localPenalizer)
    beta: float = 50.0  # β (Eq. mainObjectiveFunc)
    n_max: int = 1000  # N_max (Algorithm 1)
    variant: str = "bayes-swarm"
    first_fan_deg: float = 360.0  # Δθ (takeFirstDecision)
    optimizer_starts: int = 4
    optimizer_candidates: int = 400
    sigma_grid: int = 25
    hyper_maxiter: int = 30
    hyper_fit_points: int = 250
    pending_merge: float = 0.125
    optimizer: str = "algorithm1"  # "algorithm1": Algorithm 1 line 8 as written; "global": scan + multi-start;
    # "algorithm1-escape": line 8, and "global" for a decision whose leg is shorter than sample_spacing
    noise_floor: float = NOISE_FLOOR_DEFAULT  # lower bound of σ_n² (normalized targets), GPBounds.for_arena

    def __post_init__(self):
        if self.variant not in PLANNER_VARIANTS:
            raise ValueError(f"unknown planner variant {self.variant!r} (known: {', '.join(PLANNER_VARIANTS)})")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r} (known: {', '.join(OPTIMIZERS)})")
        if isinstance(self.lipschitz, str) and self.lipschitz != LIPSCHITZ_ESTIMATE:
            raise ValueError(f"lipschitz must be a number or {LIPSCHITZ_ESTIMATE!r}, got {self.lipschitz!r}")

    @property
    def reach(self) -> float:
        """V·T: the longest leg (Eq. constraint)."""
        return self.speed * self.horizon

    @property
    def sample_spacing(self) -> float:
        """V / sensor rate: the distance between two samples along a leg (m)."""
        return self.speed / self.sensor_rate


def params_from_config(config: MissionConfig, variant: str | None = None) -> PlannerParams:
    """The planner's parameters from a mission: motion and timing from ``[mission]``, the
    arena from ``[world]``, and every ``[planner]`` key the planner shares by name."""
    m, p = config.mission, config.planner
    shared = {f.name for f in fields(PlannerParams)} & {f.name for f in fields(p)}
    values = {name: getattr(p, name) for name in shared}
    values["variant"] = variant or p.variant
    return PlannerParams(arena=config.world.arena, speed=m.speed, horizon=m.horizon, t_max=m.t_max,
                         sensor_rate=m.sensor_rate, first_fan_deg=m.first_fan_deg, **values)
