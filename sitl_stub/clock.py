"""The sim clock: sim seconds since start run ``speedup`` times faster than the wall.

Pure: the server loop reads the wall clock and hands it in; nothing here calls time.*.
"""

from __future__ import annotations


class SimClock:
    """Maps wall-clock readings (seconds, any monotonic origin) to sim seconds since start.

    The mapping is one tuple (sim0, wall0, speedup), replaced whole by ``set_speedup``: a reader
    on another thread (the control interface, tests) sees the old mapping or the new one, never
    a mix of the two (which would be a jump in sim time)."""

    def __init__(self, speedup: float, wall_start: float):
        if speedup <= 0:
            raise ValueError("speedup must be > 0")
        self._map = (0.0, float(wall_start), float(speedup))

    @property
    def speedup(self) -> float:
        return self._map[2]

    def sim_at(self, wall: float) -> float:
        sim0, wall0, speedup = self._map
        return sim0 + (wall - wall0) * speedup

    def wall_at(self, sim: float) -> float:
        """The wall reading at which sim time ``sim`` is reached (for sleeping until an event)."""
        sim0, wall0, speedup = self._map
        return wall0 + (sim - sim0) / speedup

    def set_speedup(self, speedup: float, wall: float) -> None:
        """Change speed without a jump in sim time."""
        if speedup <= 0:
            raise ValueError("speedup must be > 0")
        self._map = (self.sim_at(wall), float(wall), float(speedup))


def time_boot_ms(sim: float) -> int:
    """MAVLink time_boot_ms (uint32, wraps after 49.7 days)."""
    return int(sim * 1000.0) & 0xFFFFFFFF
