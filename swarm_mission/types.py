"""Plain data shared across the layers (pure: no I/O)."""

from __future__ import annotations

from dataclasses import dataclass

Point = tuple[float, float]


@dataclass(frozen=True)
class Observation:
    """One signal-sensor sample: where (arena frame, m), what, when (mission s), by whom.

    ``(vehicle, seq)`` identifies a sample across the swarm, so duplicates can be dropped.
    """

    x: float
    y: float
    value: float
    t: float
    vehicle: int
    seq: int = 0


@dataclass(frozen=True)
class PeerPlan:
    """A peer's latest announced leg: from ``leg_start`` to its planned ``waypoint``.

    The samples it will take along that leg are the pending inputs of Eq. knowledgeGain
    (X̄_{-r}); its waypoint is the centre of its local penalty (Eq. localPenalizer).
    """

    vehicle: int
    leg_start: Point
    waypoint: Point
    t_planned: float = 0.0


@dataclass(frozen=True)
class VehicleState:
    """A vehicle's filtered state in the arena frame."""

    vehicle: int
    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    t: float = 0.0
