"""Straight legs at constant speed, and the minimum leg (pure; one rule for both ways to fly).

A leg lasts at least one sensor period (``min_leg_duration``): a waypoint closer than that (the
planner staying put, a clamp at the fence) is held for a sample instead of being "reached" at once
and re-planned at the event rate. The fast simulator builds its legs with ``make_leg(...,
min_duration=min_leg_duration(rate))``; the agent core holds its arrival for the same time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Point = tuple[float, float]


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


def leg_duration(start: Point, end: Point, speed: float, min_duration: float = 0.0) -> float:
    """How long a leg lasts, in mission seconds: its flight at ``speed``, at least ``min_duration``."""
    return max(math.hypot(end[0] - start[0], end[1] - start[1]) / speed, min_duration)


def make_leg(start: Point, end: Point, t_start: float, speed: float, min_duration: float = 0.0) -> Leg:
    """A leg that lasts at least ``min_duration`` (a shorter flight ends with a hold at ``end``)."""
    return Leg(tuple(map(float, start)), tuple(map(float, end)), t_start,
               t_start + leg_duration(start, end, speed, min_duration), speed)


def min_leg_duration(sensor_rate: float) -> float:
    """The shortest leg, in mission seconds: one sensor period (0 without a sensor rate)."""
    return 1.0 / sensor_rate if sensor_rate > 0 else 0.0


def min_leg_ms(sensor_rate: float) -> int:
    """``min_leg_duration`` on the autopilot's millisecond clock (the agent core's unit)."""
    return int(round(1000.0 * min_leg_duration(sensor_rate)))
