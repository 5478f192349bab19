"""The signal field and the source: the scenario's ground truth (only the simulators, and the ground
station where it scores a run, know it)."""

from __future__ import annotations

import numpy as np

from swarm_mission.config import WorldConfig
from swarm_mission.world.detection import within_detection
from swarm_mission.world.sensing import sensor_reading


class SignalField:
    """f(x) = Σ_i a_i · exp(−‖x − c_i‖² / w_i), vectorized over points of shape (..., 2)."""

    def __init__(self, world: WorldConfig):
        self.world = world
        self.centers = np.array([p.center for p in world.peaks], dtype=float)
        self.amplitudes = np.array([p.amplitude for p in world.peaks], dtype=float)
        self.widths = np.array([p.width for p in world.peaks], dtype=float)

    def __call__(self, points) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        d2 = ((pts[..., None, :] - self.centers) ** 2).sum(-1)
        return (self.amplitudes * np.exp(-d2 / self.widths)).sum(-1)

    def grid(self, n: int = 100) -> tuple[np.ndarray, np.ndarray]:
        """A uniform n×n grid of the arena (cell centres) and the field there: (points (n*n, 2), values)."""
        (x0, x1), (y0, y1) = self.world.arena
        xs = x0 + (np.arange(n) + 0.5) * (x1 - x0) / n
        ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        return pts, self(pts)

    def sample(self, point, rng: np.random.Generator) -> float:
        """A noisy sensor reading at ``point`` (noise std = world.sensor_noise)."""
        return sensor_reading(float(self(point)), self.world.sensor_noise, rng)  # the mission core's sensor model

    def within_detection(self, point) -> bool:
        """Within ε of the source: the mission core's rule (a touch at exactly ε counts)."""
        return within_detection(point, self.world.source, self.world.detection_radius)
