"""Mission metrics (scenarios.md, "Metric definitions"), as plain functions of numbers and arrays."""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np


def relative_completion_time(t_achieved: float | None, t_idealized: float) -> float | None:
    """τ = (t_achieved − t_idealized) / t_idealized (Eq. completionTime); None for a failed mission
    (and where τ is undefined: a source at the start, t_idealized = 0)."""
    if t_achieved is None or t_idealized <= 0:
        return None
    return (t_achieved - t_idealized) / t_idealized


def rmse(predicted, truth) -> float:
    predicted = np.asarray(predicted, dtype=float).ravel()
    truth = np.asarray(truth, dtype=float).ravel()
    if predicted.shape != truth.shape:
        raise ValueError(f"shape mismatch: {predicted.shape} vs {truth.shape}")
    return float(np.sqrt(np.mean((predicted - truth) ** 2)))


def mapping_error(predict: Callable[[np.ndarray], np.ndarray], grid_points: np.ndarray, truth_values: np.ndarray) -> float:
    """δ: RMSE between a model's mean ``predict(points)`` and the true field over the grid."""
    return rmse(predict(np.asarray(grid_points, dtype=float)), truth_values)


def percentile(values: Sequence[float], q: float) -> float | None:
    """The q-th percentile (linear interpolation, numpy's default); None for no values."""
    values = [v for v in values if v is not None]
    return float(np.percentile(values, q)) if values else None


def median(values: Sequence[float]) -> float | None:
    return percentile(values, 50.0)


def interquartile(values: Sequence[float]) -> tuple[float, float] | None:
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not values:
        return None
    return float(np.percentile(values, 25.0)), float(np.percentile(values, 75.0))


def success_rate(found: Sequence[bool]) -> float | None:
    found = list(found)
    return sum(bool(f) for f in found) / len(found) if found else None


# --- stalls and cycles (the world suite's judge of a planner; independent of the robust optimizer's rule) ---

def trap_step(run: tuple[int, int], before_last, last, new, spacing: float) -> tuple[int, int]:
    """One more decision position ``new`` after ``last`` (and ``before_last``, or None): the current
    (stall, cycle) run lengths in decisions.

    A stall: the leg last → new is shorter than one sample spacing (the waypoints stay within one
    spacing). A two-leg cycle: the leg is long but ``new`` is within one spacing of ``before_last``
    (there and back)."""
    stall, cycle = run
    short = math.dist(last, new) < spacing
    back = (not short) and before_last is not None and math.dist(before_last, new) < spacing
    return (stall + 1 if short else 0, cycle + 1 if back else 0)


def longest_traps(points: Sequence, spacing: float) -> tuple[int, int]:
    """The longest stall and the longest two-leg cycle (in decisions) along one robot's successive
    decision positions ``points`` ((x, y) each)."""
    run, longest = (0, 0), [0, 0]
    for i in range(1, len(points)):
        run = trap_step(run, points[i - 2] if i >= 2 else None, points[i - 1], points[i], spacing)
        longest = [max(longest[0], run[0]), max(longest[1], run[1])]
    return longest[0], longest[1]
