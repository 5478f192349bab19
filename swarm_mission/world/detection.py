"""Detection along a path (pure): when a straight segment, or a piecewise-linear path, first
comes within the detection radius ε of the source. One root finder for the fast simulator (a
leg's exact detection instant), sitl_stub (the detector watching each physics step's sub-step
trace) and the ground-truth model (``SignalField.within_detection``).
"""

from __future__ import annotations

import math
from typing import Iterable

from swarm_mission.mission.legs import Leg, Point

# Detection counts a touch at exactly ε: floating-point rounding must not let a lane laid
# out exactly ε from the source (the lawnmower's worst case) slip past it.
DETECTION_TOLERANCE = 1e-9


def _radius2(radius: float) -> float:
    return radius * radius * (1.0 + DETECTION_TOLERANCE)


def within_detection(point, center: Point, radius: float) -> bool:
    """Is ``point`` (horizontal) within ε of the source (a touch at exactly ε counts)?"""
    dx, dy = float(point[0]) - center[0], float(point[1]) - center[1]
    return dx * dx + dy * dy <= _radius2(radius)


def first_entry(start: Point, end: Point, center: Point, radius: float) -> float | None:
    """The smallest s in [0, 1] with ‖start + s·(end − start) − center‖ ≤ radius, or None.

    Solves |w + s·d|² = r² (w = start − center, d = end − start): A s² + B s + C = 0 with
    A = d·d, B = 2 w·d, C = w·w − r². C ≤ 0 means the leg starts inside the disk (s = 0);
    otherwise both roots have the sign of −B, and the first entry is the smaller root.
    """
    r2 = _radius2(radius)
    wx, wy = start[0] - center[0], start[1] - center[1]
    dx, dy = end[0] - start[0], end[1] - start[1]
    c = wx * wx + wy * wy - r2
    if c <= 0.0:
        return 0.0
    a = dx * dx + dy * dy
    if a == 0.0:
        return None
    b = 2.0 * (wx * dx + wy * dy)
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return None
    # The numerically stable form of the smaller root when b < 0 (the only case it can be ≥ 0).
    if b >= 0.0:
        return None
    s = (2.0 * c) / (-b + math.sqrt(disc))
    return s if s <= 1.0 else None


def detection_time(leg: Leg, center: Point, radius: float) -> float | None:
    """The mission time at which ``leg`` first comes within ``radius`` of ``center``, or None."""
    s = first_entry(leg.start, leg.end, center, radius)
    if s is None:
        return None
    return leg.t_start + s * leg.length / leg.speed


def path_entry_time(trace: Iterable[tuple[float, float, float]], center: Point, radius: float) -> float | None:
    """The first instant the piecewise-linear path ``trace`` ((t, x, y), ...) comes within ``radius``
    of ``center``, or None: ``first_entry`` on each segment in turn."""
    points = iter(trace)
    try:
        t0, x0, y0 = next(points)
    except StopIteration:
        return None
    if within_detection((x0, y0), center, radius):
        return t0
    for t1, x1, y1 in points:
        s = first_entry((x0, y0), (x1, y1), center, radius)
        if s is not None:
            return t0 + s * (t1 - t0)
        t0, x0, y0 = t1, x1, y1
    return None
