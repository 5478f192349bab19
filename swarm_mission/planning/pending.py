"""The σ field of Eq. knowledgeGain: the GP conditioned on peers' pending samples.

Peers' planned legs give pending sample locations X̄_{-r} (one per sample a peer takes on
its leg). With 99 peers that is ~2000 points, and conditioning exactly on all of them
costs far more than the data factorization itself (docs/performance.md). Two reductions:

1. **Relevance** (exact to ~ρ_min): a pending point whose prior correlation with every
   point of the reachable disk is below ρ_min = 1e-4 (farther than ℓ√(2 ln 1/ρ_min) ≈ 4.3ℓ
   from the disk) changes σ² there by at most ~ρ_min² σ_f²: it is dropped.
2. **Merging** (an approximation, measured): consecutive samples of a leg closer together
   than ``spacing`` = ``pending_merge``·ℓ are replaced by one pseudo-sample at their
   centroid carrying their count k, observed with noise σ_n²/k — k noisy samples at
   (nearly) one place inform the GP like one sample with k-fold less noise. Dropping the
   copies without lowering the noise would lose exactly that averaging, which matters when
   σ² is near σ_n² (dense, noise-free data). ``pending_merge = 0`` keeps every sample.

The optimizer then reads σ from a bicubic spline over the reachable disk's bounding box
(``SigmaSpline``), exact at its nodes, with analytic gradients.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.interpolate import RectBivariateSpline

from swarm_mission.types import PeerPlan

from .acquisition import quadrature_count
from .gp import GaussianProcess, PendingConditioned

RELEVANCE_CORRELATION = 1e-4


def _legs(peer_plans: Sequence[PeerPlan]):
    for plan in peer_plans:
        a = np.asarray(plan.leg_start, dtype=float)
        b = np.asarray(plan.waypoint, dtype=float)
        if a.shape == (2,) and b.shape == (2,) and np.all(np.isfinite(a)) and np.all(np.isfinite(b)):
            yield a, b


def pending_samples(peer_plans: Sequence[PeerPlan], speed: float, sensor_rate: float) -> np.ndarray:
    """Where each peer's samples will fall along its announced leg (u_j = j/n, j = 1..n)."""
    chunks = []
    for a, b in _legs(peer_plans):
        n = int(quadrature_count(np.linalg.norm(b - a), speed, sensor_rate))
        u = np.arange(1, n + 1)[:, None] / n
        chunks.append(u * b + (1.0 - u) * a)
    return np.vstack(chunks) if chunks else np.zeros((0, 2))


def merged_pending_samples(peer_plans: Sequence[PeerPlan], speed: float, sensor_rate: float,
                           spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Pending samples merged into pseudo-samples at most ``spacing`` apart: (points, counts).

    Each leg's n samples are split into m = min(n, ⌈length / spacing⌉) runs of consecutive
    samples; a run becomes its centroid with its count. spacing ≤ 0 keeps every sample."""
    points, counts = [], []
    for a, b in _legs(peer_plans):
        length = float(np.linalg.norm(b - a))
        n = int(quadrature_count(length, speed, sensor_rate))
        u = np.arange(1, n + 1) / n
        samples = u[:, None] * b + (1.0 - u[:, None]) * a
        m = n if spacing <= 0 else int(min(n, max(1, math.ceil(length / spacing))))
        for run in np.array_split(np.arange(n), m):
            points.append(samples[run].mean(0))
            counts.append(len(run))
    if not points:
        return np.zeros((0, 2)), np.zeros(0)
    return np.array(points), np.array(counts, dtype=float)


def relevant(points: np.ndarray, position, reach: float, length_scale: float) -> np.ndarray:
    """Mask of the points within ℓ√(2 ln 1/ρ_min) of the reachable disk."""
    if points.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    cutoff = reach + length_scale * math.sqrt(2.0 * math.log(1.0 / RELEVANCE_CORRELATION))
    return np.linalg.norm(points - np.asarray(position, dtype=float), axis=1) <= cutoff


class SigmaSpline:
    """Bicubic spline of σ_e over a box, called as σ(points) or σ(points, grad=True)."""

    def __init__(self, conditioned: PendingConditioned, box, grid: int):
        (x0, x1), (y0, y1) = box
        self.xs = np.linspace(x0, x1, grid)
        self.ys = np.linspace(y0, y1, grid)
        gx, gy = np.meshgrid(self.xs, self.ys, indexing="ij")
        values = conditioned.std(np.column_stack([gx.ravel(), gy.ravel()])).reshape(grid, grid)
        self.spline = RectBivariateSpline(self.xs, self.ys, values, kx=3, ky=3)
        self.nodes = grid * grid

    def __call__(self, points: np.ndarray, grad: bool = False):
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        px = np.clip(p[:, 0], self.xs[0], self.xs[-1])
        py = np.clip(p[:, 1], self.ys[0], self.ys[-1])
        value = np.maximum(self.spline.ev(px, py), 0.0)
        if not grad:
            return value
        gradient = np.column_stack([self.spline.ev(px, py, dx=1), self.spline.ev(px, py, dy=1)])
        return value, gradient


class ExactSigma:
    """σ_e evaluated exactly at every point (for checks and the brute-force benchmark)."""

    def __init__(self, conditioned: PendingConditioned):
        self.conditioned = conditioned

    def __call__(self, points: np.ndarray, grad: bool = False):
        if grad:
            raise NotImplementedError("ExactSigma has no gradient; use SigmaSpline in optimizers")
        return self.conditioned.std(points)


def conditioned_model(gp: GaussianProcess, peer_plans: Sequence[PeerPlan], position, reach: float,
                      speed: float, sensor_rate: float, merge: float) -> tuple[PendingConditioned, int, int]:
    """The pending-conditioned model for σ; returns it, pseudo-samples used, pending samples known."""
    h = gp.hyper_
    points, counts = merged_pending_samples(peer_plans, speed, sensor_rate, merge * h.length_scale)
    keep = relevant(points, position, reach, h.length_scale)
    return PendingConditioned(gp, points[keep], counts[keep]), int(keep.sum()), int(counts.sum())


def sigma_grid_size(box, length_scale: float, minimum: int, maximum: int = 97) -> int:
    """Nodes per axis: at least ``minimum``, and fine enough that spacing ≤ ℓ/4."""
    (x0, x1), (y0, y1) = box
    span = max(x1 - x0, y1 - y0)
    needed = int(math.ceil(span / (length_scale / 4.0))) + 1
    return int(min(maximum, max(minimum, needed)))
