"""Constrained maximization of the acquisition within reach (Eq. constraint).

Feasible set: ‖x − x_r‖ ≤ V·T (asynchronous) or = V·T (Sync), and inside the arena box.
Two searches (``planner.optimizer``, docs/algorithm.md "The optimizer"):

* ``algorithm1`` — Algorithm 1 line 8 as written: one gradient-based solve from x̂₀ (SLSQP in the
  disk, ``local_max_in_disk``; L-BFGS-B in the angle on the circle, ``local_max_on_circle``).
* ``global`` — an enhancement: a dense scan of candidates spread evenly over the feasible set,
  then SLSQP (disk) or a bounded 1-D search on the angle (circle) from the best few
  (``maximize_in_disk``, ``maximize_on_circle``).

``algorithm1-escape`` uses both: the first, and the second for a decision the first stalls in
(the rule is ``planner.decide``'s).

The answer is always re-projected and re-evaluated, so an optimizer excursion can never return
an infeasible waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import minimize, minimize_scalar

Objective = Callable[..., np.ndarray]  # f(points (m, 2)) -> (m,), or with grad=True -> ((m,), (m, 2))
_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


@dataclass(frozen=True)
class Maximum:
    point: np.ndarray
    value: float
    evaluations: int
    clipped: bool  # Sync only: no point of the circle lies in the arena, the leg was shortened


def clip_to_box(x: np.ndarray, box) -> np.ndarray:
    (x0, x1), (y0, y1) = box
    return np.column_stack([np.clip(x[:, 0], x0, x1), np.clip(x[:, 1], y0, y1)])


def project_into_disk(x: np.ndarray, position: np.ndarray, reach: float, box) -> np.ndarray:
    """Nearest-ish feasible point: onto the disk, then into the box.

    The box contains x_r, so clipping moves each coordinate toward x_r's and never leaves
    the disk: the result satisfies both constraints.
    """
    x = np.array(x, dtype=float).reshape(-1, 2)
    bad = ~np.all(np.isfinite(x), axis=1)
    x[bad] = position
    d = x - position
    norm = np.linalg.norm(d, axis=1)
    over = norm > reach
    x[over] = position + d[over] * (reach / norm[over])[:, None]
    return clip_to_box(x, box)


def in_box(x: np.ndarray, box, tol: float = 1e-9) -> np.ndarray:
    (x0, x1), (y0, y1) = box
    return (x[:, 0] >= x0 - tol) & (x[:, 0] <= x1 + tol) & (x[:, 1] >= y0 - tol) & (x[:, 1] <= y1 + tol)


def disk_candidates(position: np.ndarray, reach: float, count: int, rotation: float = 0.0) -> np.ndarray:
    """Vogel's sunflower over the disk plus an even ring on its boundary (where long legs end),
    the whole pattern turned by ``rotation`` radians."""
    i = np.arange(count)
    r = reach * np.sqrt((i + 0.5) / count)
    theta = i * _GOLDEN_ANGLE + rotation
    inner = position + np.column_stack([r * np.cos(theta), r * np.sin(theta)])
    ring_n = max(16, count // 4)
    phi = np.linspace(0.0, 2.0 * math.pi, ring_n, endpoint=False) + rotation
    ring = position + reach * np.column_stack([np.cos(phi), np.sin(phi)])
    return np.vstack([inner, ring, position[None, :]])


def _distinct_best(points: np.ndarray, values: np.ndarray, k: int, min_sep: float) -> list[int]:
    order = np.argsort(-values)
    chosen: list[int] = []
    for idx in order:
        if all(np.linalg.norm(points[idx] - points[j]) > min_sep for j in chosen):
            chosen.append(int(idx))
        if len(chosen) == k:
            break
    return chosen


def maximize_in_disk(f: Objective, position, reach: float, box, candidates: int = 400, starts: int = 6,
                     seeds: np.ndarray | None = None, rng: np.random.Generator | None = None) -> Maximum:
    """max f(x) s.t. ‖x − x_r‖ ≤ reach, x in box (asynchronous Bayes-Swarm).

    With ``rng`` the candidate pattern is turned by a random angle (random multi-start)."""
    x_r = np.asarray(position, dtype=float)
    rotation = float(rng.uniform(0.0, 2.0 * math.pi)) if rng is not None else 0.0
    pool = disk_candidates(x_r, reach, candidates, rotation)
    if seeds is not None and len(seeds):
        pool = np.vstack([pool, np.asarray(seeds, dtype=float).reshape(-1, 2)])
    pool = project_into_disk(pool, x_r, reach, box)
    values = f(pool)
    evaluations = pool.shape[0]
    best_i = int(np.argmax(values))
    best_x, best_v = pool[best_i].copy(), float(values[best_i])
    (bx0, bx1), (by0, by1) = box
    r2 = reach * reach
    constraint = {
        "type": "ineq",
        "fun": lambda x: np.array([r2 - float((x - x_r) @ (x - x_r))]),
        "jac": lambda x: (-2.0 * (x - x_r)).reshape(1, 2),
    }

    def negative(x):
        v, g = f(x.reshape(1, 2), grad=True)
        return -float(v[0]), -g[0]

    # SLSQP's ftol is absolute: ask for 1e-6 of the scale of the objective.
    ftol = 1e-6 * max(abs(best_v), 1e-300)
    for idx in _distinct_best(pool, values, starts, reach / 20.0):
        result = minimize(negative, pool[idx], jac=True, method="SLSQP", bounds=[(bx0, bx1), (by0, by1)],
                          constraints=[constraint], options={"maxiter": 30, "ftol": ftol})
        evaluations += int(result.nfev)
        x = project_into_disk(result.x, x_r, reach, box)
        v = float(f(x)[0])
        evaluations += 1
        if v > best_v:
            best_x, best_v = x[0], v
    return Maximum(best_x, best_v, evaluations, False)


def maximize_on_circle(f: Objective, position, reach: float, box, candidates: int = 400,
                       starts: int = 6, rng: np.random.Generator | None = None) -> Maximum:
    """max f(x) s.t. ‖x − x_r‖ = reach, x in box (Bayes-Swarm-Sync).

    If no point of the circle lies in the arena (an arena smaller than a leg), the circle
    is clipped into the box and the leg is shorter: ``clipped`` reports it.
    """
    x_r = np.asarray(position, dtype=float)
    rotation = float(rng.uniform(0.0, 2.0 * math.pi)) if rng is not None else 0.0
    phi = np.linspace(0.0, 2.0 * math.pi, candidates, endpoint=False) + rotation

    def on_circle(angles):
        angles = np.atleast_1d(angles)
        return x_r + reach * np.column_stack([np.cos(angles), np.sin(angles)])

    pool = on_circle(phi)
    feasible = in_box(pool, box)
    if not feasible.any():
        clipped = clip_to_box(pool, box)
        values = f(clipped)
        i = int(np.argmax(values))
        return Maximum(clipped[i], float(values[i]), len(clipped), True)
    values = np.where(feasible, f(pool), -np.inf)
    evaluations = pool.shape[0]
    best_i = int(np.argmax(values))
    best_x, best_v = pool[best_i].copy(), float(values[best_i])
    step = 2.0 * math.pi / candidates

    def negative(angle):
        x = on_circle(angle)
        if not in_box(x, box)[0]:
            return 1e30
        return -float(f(x)[0])

    for idx in _distinct_best(pool, values, starts, reach / 20.0):
        if not np.isfinite(values[idx]):
            continue
        result = minimize_scalar(negative, bounds=(phi[idx] - step, phi[idx] + step), method="bounded",
                                 options={"xatol": 1e-9})
        evaluations += int(result.nfev)
        x = on_circle(result.x)
        if in_box(x, box, tol=0.0)[0]:
            v = float(f(x)[0])
            if v > best_v:
                best_x, best_v = x[0], v
    return Maximum(best_x, best_v, evaluations, False)


# --- Algorithm 1, line 8 as written: one gradient-based solve from x̂₀ ---------------------------

def local_max_in_disk(f: Objective, position, reach: float, box, start) -> Maximum:
    """max f(x) s.t. ‖x − x_r‖ ≤ reach, x in box, by one SLSQP solve from ``start`` (x̂₀).

    Algorithm 1 line 8: "location maximizing the acquisition function ... by a gradient-based
    solver w/ initial x̂₀". ``start`` is projected into the feasible set first (x̂₀ is usually out
    of reach); no scan, no other start. The answer is re-projected, and the start is kept if the
    solver ends below it (a failed line search must not make the decision worse than its start).
    """
    x_r = np.asarray(position, dtype=float)
    x0 = project_into_disk(np.asarray(start, dtype=float), x_r, reach, box)
    start_value = float(f(x0)[0])
    (bx0, bx1), (by0, by1) = box
    r2 = reach * reach
    constraint = {
        "type": "ineq",
        "fun": lambda x: np.array([r2 - float((x - x_r) @ (x - x_r))]),
        "jac": lambda x: (-2.0 * (x - x_r)).reshape(1, 2),
    }

    def negative(x):
        v, g = f(x.reshape(1, 2), grad=True)
        return -float(v[0]), -g[0]

    ftol = 1e-6 * max(abs(start_value), 1e-300)  # SLSQP's ftol is absolute
    result = minimize(negative, x0[0], jac=True, method="SLSQP", bounds=[(bx0, bx1), (by0, by1)],
                      constraints=[constraint], options={"maxiter": 100, "ftol": ftol})
    x = project_into_disk(result.x, x_r, reach, box)
    value = float(f(x)[0])
    evaluations = 1 + int(result.nfev) + 1
    if value >= start_value:
        return Maximum(x[0], value, evaluations, False)
    return Maximum(x0[0], start_value, evaluations, False)


def feasible_arc(position: np.ndarray, reach: float, box, angle: float, resolution: int = 4096
                 ) -> tuple[float, float] | None:
    """The arc [lo, hi] (radians, lo ≤ angle' ≤ hi) of the circle ‖x − x_r‖ = reach inside the box
    that holds ``angle``, or the nearest such arc; None if no point of the circle is in the box.

    Found on a grid of ``resolution`` angles (feasibility only, the objective is not evaluated);
    the ends are grid points inside the box, so the arc is strictly feasible."""
    step = 2.0 * math.pi / resolution
    phi = angle + step * np.arange(-(resolution // 2), resolution - resolution // 2)
    inside = in_box(position + reach * np.column_stack([np.cos(phi), np.sin(phi)]), box, tol=0.0)
    if not inside.any():
        return None
    centre = resolution // 2
    offsets = np.flatnonzero(inside) - centre
    nearest = centre + int(offsets[np.argmin(np.abs(offsets))])
    lo = hi = nearest
    while lo - 1 >= 0 and inside[lo - 1]:
        lo -= 1
    while hi + 1 < resolution and inside[hi + 1]:
        hi += 1
    return float(phi[lo]), float(phi[hi])


def local_max_on_circle(f: Objective, position, reach: float, box, toward) -> Maximum:
    """max f(x) s.t. ‖x − x_r‖ = reach, x in box (Sync), by one gradient-based solve in the angle.

    The start is the point of the circle in the direction of ``toward`` (x̂₀); the solve is
    L-BFGS-B on φ with ∂f/∂φ = ∇f · reach (−sin φ, cos φ), bounded to the arc of the circle inside
    the arena that holds the start (or the nearest one). If x̂₀ is the robot's own position the
    direction is undefined and the solve starts at φ = 0 (east). No point of the circle in the
    arena: the circle is clipped into the box as in ``maximize_on_circle``.
    """
    x_r = np.asarray(position, dtype=float)
    d = np.asarray(toward, dtype=float).reshape(2) - x_r
    angle = math.atan2(d[1], d[0]) if float(np.hypot(*d)) > 1e-12 * max(reach, 1.0) else 0.0
    arc = feasible_arc(x_r, reach, box, angle)
    if arc is None:
        return maximize_on_circle(f, position, reach, box)
    lo, hi = arc
    phi0 = min(max(angle, lo), hi)

    def point(phi: float) -> np.ndarray:
        return x_r + reach * np.array([[math.cos(phi), math.sin(phi)]])

    def negative(phi):
        p = float(phi[0])
        v, g = f(point(p), grad=True)
        tangent = reach * np.array([-math.sin(p), math.cos(p)])
        return -float(v[0]), np.array([-float(g[0] @ tangent)])

    start_value = float(f(point(phi0))[0])
    result = minimize(negative, np.array([phi0]), jac=True, method="L-BFGS-B", bounds=[(lo, hi)],
                      options={"maxiter": 100})
    phi = min(max(float(result.x[0]), lo), hi)
    value = float(f(point(phi))[0])
    evaluations = 2 + int(result.nfev)
    if value >= start_value:
        return Maximum(point(phi)[0], value, evaluations, False)
    return Maximum(point(phi0)[0], start_value, evaluations, False)
