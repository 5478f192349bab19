"""The sim clock: sim seconds since start run ``speedup`` times faster than the wall.

Pure: the server loop reads the wall clock and hands it in; nothing here calls time.*.
"""

from __future__ import annotations


class SimClock:
    """Maps wall-clock readings (seconds, any monotonic origin) to sim seconds since start."""

    def __init__(self, speedup: float, wall_start: float):
        if speedup <= 0:
            raise ValueError("speedup must be > 0")
        self.speedup = float(speedup)
        self._wall0 = float(wall_start)
        self._sim0 = 0.0

    def sim_at(self, wall: float) -> float:
        return self._sim0 + (wall - self._wall0) * self.speedup

    def wall_at(self, sim: float) -> float:
        """The wall reading at which sim time ``sim`` is reached (for sleeping until an event)."""
        return self._wall0 + (sim - self._sim0) / self.speedup

    def set_speedup(self, speedup: float, wall: float) -> None:
        """Change speed without a jump in sim time."""
        if speedup <= 0:
            raise ValueError("speedup must be > 0")
        self._sim0 = self.sim_at(wall)
        self._wall0 = wall
        self.speedup = float(speedup)


def time_boot_ms(sim: float) -> int:
    """MAVLink time_boot_ms (uint32, wraps after 49.7 days)."""
    return int(sim * 1000.0) & 0xFFFFFFFF
