"""The terms of the Bayes-Swarm acquisition, one function each, vectorized over candidates.

Eq. mainObjectiveFunc:  A(x) = (α Ω(x) + (1 − α) β Σ(x)) Γ(x)
Eq. alpha-adapt:        α(t) = 1 / (1 + exp(−10 (t / T_max − 1/3)))
Eq. sourceSeeking:      Ω(x) = 1 / (1 + ‖x − x̄*‖²)
Eq. knowledgeGain:      Σ(x) = ∫₀¹ σ_r(s(u)) du,  s(u) = u x + (1 − u) x_r
Eq. localPenalizer:     γ(x, x̂_p) = ½ erfc(−(L‖x − x̂_p‖ − M + μ(x̂_p)) / √(2σ²(x̂_p))),  Γ = Π_p γ

Each function returns values for candidates of shape (m, 2), and with ``grad=True`` also
∂/∂x of shape (m, 2), for the gradient-based refinement.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from scipy.special import log_ndtr

SigmaField = Callable[..., np.ndarray]  # sigma(points (k, 2)) -> (k,), optionally with grad=True -> (k,), (k, 2)

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def exploitation_weight(t: float, t_max: float) -> float:
    """α of Eq. alpha-adapt: ≈0.04 at t = 0, 0.5 at T_max/3, ≈0.97 at 0.7 T_max."""
    # the logistic written so that it cannot overflow for any t (exp of a non-positive number)
    z = 10.0 * (t / t_max - 1.0 / 3.0)
    return 1.0 / (1.0 + math.exp(-z)) if z >= 0 else math.exp(z) / (1.0 + math.exp(z))


def source_seeking(x: np.ndarray, x_star, grad: bool = False):
    """Ω of Eq. sourceSeeking: closeness to the model's argmax x̄*."""
    diff = np.asarray(x, dtype=float).reshape(-1, 2) - np.asarray(x_star, dtype=float)
    omega = 1.0 / (1.0 + (diff * diff).sum(1))
    if not grad:
        return omega
    return omega, -2.0 * diff * (omega * omega)[:, None]


def quadrature_count(leg_length: np.ndarray, speed: float, sensor_rate: float) -> np.ndarray:
    """Samples the robot takes on a leg: sensor rate × travel time (at least one node)."""
    samples = np.asarray(leg_length, dtype=float) * (sensor_rate / speed)
    return np.maximum(1, np.ceil(samples - 1e-9)).astype(int)


def knowledge_gain(x: np.ndarray, position, sigma: SigmaField, speed: float, sensor_rate: float,
                   grad: bool = False):
    """Σ of Eq. knowledgeGain: σ of the pending-conditioned model averaged over the leg.

    The integral over u ∈ [0, 1] uses one node per sample the robot would take on the leg
    (u_j = j / n, j = 1..n: where the samples fall if the sensor clock starts at the leg
    start), so Σ is the mean σ over the samples the leg would collect.
    """
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    x_r = np.asarray(position, dtype=float)
    counts = quadrature_count(np.linalg.norm(x - x_r, axis=1), speed, sensor_rate)
    width = int(counts.max())
    j = np.arange(1, width + 1)
    u = j[None, :] / counts[:, None]  # (m, width)
    mask = j[None, :] <= counts[:, None]
    u = np.where(mask, u, 1.0)
    nodes = u[..., None] * x[:, None, :] + (1.0 - u[..., None]) * x_r  # (m, width, 2)
    flat = nodes.reshape(-1, 2)
    if grad:
        s, ds = sigma(flat, grad=True)
        s = s.reshape(u.shape)
        ds = ds.reshape(u.shape + (2,))
    else:
        s = sigma(flat).reshape(u.shape)
    value = (s * mask).sum(1) / counts
    if not grad:
        return value
    # ∂σ(s(u))/∂x = u ∇σ(s(u)); the node count is held fixed (piecewise-constant in x).
    gradient = ((ds * (u * mask)[..., None]).sum(1)) / counts[:, None]
    return value, gradient


def local_penalty(x: np.ndarray, peer_waypoints: np.ndarray, peer_mean: np.ndarray, peer_std: np.ndarray,
                  lipschitz: float, max_signal: float, grad: bool = False):
    """Γ of Eq. localPenalizer: Π_p γ(x, x̂_p), γ = Φ((L‖x − x̂_p‖ − M + μ(x̂_p)) / σ(x̂_p)).

    ½ erfc(−z/√2) = Φ(z); products are taken in log space (log Φ is stable far in the tail).
    μ, σ at the peers' waypoints come from the data-only model, in signal units.
    """
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    W = np.asarray(peer_waypoints, dtype=float).reshape(-1, 2)
    if W.shape[0] == 0:
        ones = np.ones(x.shape[0])
        return (ones, np.zeros_like(x)) if grad else ones
    std = np.maximum(np.asarray(peer_std, dtype=float), 1e-12)
    diff = x[:, None, :] - W[None, :, :]  # (m, p, 2)
    dist = np.sqrt((diff * diff).sum(-1))
    z = (lipschitz * dist - max_signal + np.asarray(peer_mean, dtype=float)) / std
    log_gamma = log_ndtr(z)
    gamma = np.exp(log_gamma.sum(1))
    if not grad:
        return gamma
    # ∇ log Φ(z) = φ(z)/Φ(z) · ∇z,  ∇z = (L/σ) (x − x̂_p)/‖x − x̂_p‖
    ratio = np.exp(-0.5 * z * z - _LOG_SQRT_2PI - log_gamma)
    unit = np.divide(diff, dist[..., None], out=np.zeros_like(diff), where=dist[..., None] > 0)
    dlog = ((ratio * lipschitz / std)[..., None] * unit).sum(1)
    return gamma, gamma[:, None] * dlog


def combine(alpha: float, beta: float, omega, sigma, gamma):
    """Eq. mainObjectiveFunc: (α Ω + (1 − α) β Σ) Γ."""
    return (alpha * omega + (1.0 - alpha) * beta * sigma) * gamma
