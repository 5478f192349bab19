"""The σ field of Eq. knowledgeGain: the GP conditioned on peers' pending samples.

Peers' planned legs give pending sample locations X̄_{-r} (one per sample a peer takes on
its leg). With 99 peers that is ~2000 points, and conditioning exactly on all of them
would cost far more than the data factorization itself. Two reductions keep it exact to a
stated tolerance (docs/algorithm.md, docs/performance.md):

1. **Relevance**: a pending point whose prior correlation with every point of the
   reachable disk is below ρ_min = 1e-4 (distance > ℓ√(2 ln 1/ρ_min) ≈ 4.3ℓ from the
   disk) changes σ² there by at most ~ρ_min² σ_f²; it is dropped.
2. **Redundancy**: pending samples 1/f s apart along a leg are nearly collinear copies of
   each other at the kernel's length scale. A greedy pivoted Cholesky of the prior kernel
   keeps points until every dropped one is predicted by the kept ones with relative
   residual variance below ``pending_tolerance``.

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
from .gp import GaussianProcess, PendingConditioned, se_kernel

RELEVANCE_CORRELATION = 1e-4


def pending_samples(peer_plans: Sequence[PeerPlan], speed: float, sensor_rate: float) -> np.ndarray:
    """Where each peer's samples will fall along its announced leg (u_j = j/n, j = 1..n)."""
    chunks = []
    for plan in peer_plans:
        a = np.asarray(plan.leg_start, dtype=float)
        b = np.asarray(plan.waypoint, dtype=float)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            continue
        n = int(quadrature_count(np.linalg.norm(b - a), speed, sensor_rate))
        u = np.arange(1, n + 1)[:, None] / n
        chunks.append(u * b + (1.0 - u) * a)
    return np.vstack(chunks) if chunks else np.zeros((0, 2))


def relevant_pending(pending: np.ndarray, position, reach: float, length_scale: float) -> np.ndarray:
    """Pending points within ℓ√(2 ln 1/ρ_min) of the reachable disk."""
    if pending.shape[0] == 0:
        return pending
    cutoff = reach + length_scale * math.sqrt(2.0 * math.log(1.0 / RELEVANCE_CORRELATION))
    dist = np.linalg.norm(pending - np.asarray(position, dtype=float), axis=1)
    return pending[dist <= cutoff]


def thin_pending(pending: np.ndarray, signal_var: float, length_scale: float, tolerance: float) -> np.ndarray:
    """Greedy pivoted Cholesky of the prior kernel: keep points until every other point's
    relative residual variance is below ``tolerance`` (0 keeps every distinct point)."""
    n = pending.shape[0]
    if n <= 1 or tolerance <= 0:
        return pending
    sq = (pending * pending).sum(1)
    scale = -0.5 / (length_scale * length_scale)
    residual = np.full(n, signal_var)
    factor = np.empty((min(n, 512), n))  # row k: the k-th pivot's column of the incomplete factor
    chosen: list[int] = []
    threshold = tolerance * signal_var
    for k in range(factor.shape[0]):
        i = int(np.argmax(residual))
        if residual[i] <= threshold:
            break
        chosen.append(i)
        d2 = np.maximum(sq + sq[i] - 2.0 * (pending @ pending[i]), 0.0)
        col = signal_var * np.exp(scale * d2)
        if k:
            col -= factor[:k, i] @ factor[:k]
        col *= 1.0 / math.sqrt(residual[i])
        factor[k] = col
        residual -= col * col
        residual[i] = 0.0
    return pending[np.sort(chosen)]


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
                      speed: float, sensor_rate: float, tolerance: float) -> tuple[PendingConditioned, int, int]:
    """The pending-conditioned model for σ; returns it, pending points used, pending points known."""
    h = gp.hyper_
    every = pending_samples(peer_plans, speed, sensor_rate)
    relevant = relevant_pending(every, position, reach, h.length_scale)
    kept = thin_pending(relevant, h.signal_var, h.length_scale, tolerance)
    return PendingConditioned(gp, kept), kept.shape[0], every.shape[0]


def sigma_grid_size(box, length_scale: float, minimum: int, maximum: int = 97) -> int:
    """Nodes per axis: at least ``minimum``, and fine enough that spacing ≤ ℓ/4."""
    (x0, x1), (y0, y1) = box
    span = max(x1 - x0, y1 - y0)
    needed = int(math.ceil(span / (length_scale / 4.0))) + 1
    return int(min(maximum, max(minimum, needed)))
