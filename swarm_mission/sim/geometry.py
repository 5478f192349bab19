"""Straight legs at constant speed, and when a leg first enters the source's ε-disk."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Point = tuple[float, float]

# Detection counts a touch at exactly ε: floating-point rounding must not let a lane laid
# out exactly ε from the source (the lawnmower's worst case) slip past it.
DETECTION_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Leg:
    """A straight flight from ``start`` (at ``t_start``) to ``end`` at ``speed``.

    ``t_end`` may be later than the arrival (``t_start + length / speed``): the robot then
    holds at ``end`` until ``t_end`` (see ``min_duration`` in ``make_leg``).
    """

    start: Point
    end: Point
    t_start: float
    t_end: float
    speed: float

    @property
    def length(self) -> float:
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    @property
    def t_arrive(self) -> float:
        return self.t_start + self.length / self.speed

    def position_at(self, t: float) -> Point:
        """Where the robot is at ``t`` (clamped to the leg's ends)."""
        length = self.length
        if length == 0.0:
            return self.start
        s = min(max((t - self.t_start) * self.speed / length, 0.0), 1.0)
        return (self.start[0] + s * (self.end[0] - self.start[0]), self.start[1] + s * (self.end[1] - self.start[1]))

    def positions_at(self, times: np.ndarray) -> np.ndarray:
        length = self.length
        a = np.asarray(self.start, dtype=float)
        if length == 0.0:
            return np.tile(a, (len(times), 1))
        s = np.clip((np.asarray(times, dtype=float) - self.t_start) * self.speed / length, 0.0, 1.0)
        return a + s[:, None] * (np.asarray(self.end, dtype=float) - a)

    def distance_flown_by(self, t: float) -> float:
        return min(max(t - self.t_start, 0.0) * self.speed, self.length)


def make_leg(start: Point, end: Point, t_start: float, speed: float, min_duration: float = 0.0) -> Leg:
    """A leg that lasts at least ``min_duration`` (a shorter flight ends with a hold at ``end``)."""
    length = math.hypot(end[0] - start[0], end[1] - start[1])
    return Leg(tuple(map(float, start)), tuple(map(float, end)), t_start, t_start + max(length / speed, min_duration), speed)


def first_entry(start: Point, end: Point, center: Point, radius: float) -> float | None:
    """The smallest s in [0, 1] with ‖start + s·(end − start) − center‖ ≤ radius, or None.

    Solves |w + s·d|² = r² (w = start − center, d = end − start): A s² + B s + C = 0 with
    A = d·d, B = 2 w·d, C = w·w − r². C ≤ 0 means the leg starts inside the disk (s = 0);
    otherwise both roots have the sign of −B, and the first entry is the smaller root.
    """
    r2 = radius * radius * (1.0 + DETECTION_TOLERANCE)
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
