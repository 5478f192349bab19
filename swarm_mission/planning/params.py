"""The planner's parameters (pure data), built from the typed mission config."""

from __future__ import annotations

from dataclasses import dataclass

from swarm_mission.config import MissionConfig

Box = tuple[tuple[float, float], tuple[float, float]]
PLANNER_VARIANTS = ("bayes-swarm", "sync", "explorative", "no-penalty")


@dataclass(frozen=True)
class PlannerParams:
    arena: Box  # [[x_min, x_max], [y_min, y_max]], m
    speed: float  # V, m/s
    horizon: float  # T, s
    t_max: float  # T_max, s (Eq. alpha-adapt)
    sensor_rate: float  # samples per second of travel
    lipschitz: float  # L (Eq. localPenalizer)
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

    def __post_init__(self):
        if self.variant not in PLANNER_VARIANTS:
            raise ValueError(f"unknown planner variant {self.variant!r} (known: {', '.join(PLANNER_VARIANTS)})")

    @property
    def reach(self) -> float:
        """V·T: the longest leg (Eq. constraint)."""
        return self.speed * self.horizon


def params_from_config(config: MissionConfig, variant: str | None = None) -> PlannerParams:
    m, p = config.mission, config.planner
    return PlannerParams(
        arena=config.world.arena,
        speed=m.speed,
        horizon=m.horizon,
        t_max=m.t_max,
        sensor_rate=m.sensor_rate,
        lipschitz=p.lipschitz,
        max_signal=p.max_signal,
        beta=p.beta,
        n_max=p.n_max,
        variant=variant or p.variant,
        first_fan_deg=m.first_fan_deg,
        optimizer_starts=p.optimizer_starts,
        optimizer_candidates=p.optimizer_candidates,
        sigma_grid=p.sigma_grid,
        hyper_maxiter=p.hyper_maxiter,
        hyper_fit_points=p.hyper_fit_points,
        pending_merge=p.pending_merge,
    )
