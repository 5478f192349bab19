"""The sim clock: sim seconds since start run ``speedup`` times faster than the wall, unless held.

Pure: the server loop reads the wall clock and hands it in; nothing here calls time.*.
"""

from __future__ import annotations

import math


class SimClock:
    """Maps wall-clock readings (seconds, any monotonic origin) to sim seconds since start.

    The mapping is one tuple (sim0, wall0, speedup, held), replaced whole by ``set_speedup``,
    ``hold`` and ``resume``: a reader on another thread (the control interface, tests) sees the
    old mapping or the new one, never a mix of the two (which would be a jump in sim time).

    While held (lockstep: an agent is inside a decision) sim time stands still at ``sim0``; on
    ``resume`` it carries on from there, so a hold costs wall time and no sim time.

    A cap (``cap_at``) keeps sim time from running ahead of the world's simulation: sim time
    reaches the next physics step and waits there until the loop has computed it. A loop that
    falls behind the wall then slows the clock instead of making it jump (lockstep keeps its step
    size on a busy host); the cap is part of the same atomically replaced mapping."""

    def __init__(self, speedup: float, wall_start: float):
        if speedup <= 0:
            raise ValueError("speedup must be > 0")
        self._map = (0.0, float(wall_start), float(speedup), False, math.inf)

    @property
    def speedup(self) -> float:
        return self._map[2]

    @property
    def held(self) -> bool:
        return self._map[3]

    def sim_at(self, wall: float) -> float:
        sim0, wall0, speedup, held, cap = self._map
        return sim0 if held else min(sim0 + (wall - wall0) * speedup, cap)

    def wall_at(self, sim: float) -> float:
        """The wall reading at which sim time ``sim`` is reached (for sleeping until an event);
        +inf while held or beyond the cap, unless ``sim`` is already reached."""
        sim0, wall0, speedup, held, cap = self._map
        if held or sim > cap:
            return wall0 if sim <= sim0 else math.inf
        return wall0 + (sim - sim0) / speedup

    def set_speedup(self, speedup: float, wall: float) -> None:
        """Change speed without a jump in sim time."""
        if speedup <= 0:
            raise ValueError("speedup must be > 0")
        self._map = (self.sim_at(wall), float(wall), float(speedup), self.held, self._map[4])

    def hold(self, wall: float) -> None:
        """Stop sim time at its value at ``wall`` (no effect if already held)."""
        if not self.held:
            self._map = (self.sim_at(wall), float(wall), self.speedup, True, self._map[4])

    def resume(self, wall: float) -> None:
        """Let sim time run again from where it was held (no effect if not held)."""
        sim0, _wall0, speedup, held, cap = self._map
        if held:
            self._map = (sim0, float(wall), speedup, False, cap)

    def cap_at(self, cap: float, wall: float) -> None:
        """Sim time may run up to ``cap`` (math.inf: no cap). If it had reached the old cap, it
        carries on from there at ``wall`` (no jump: the time it waited is lost to the wall)."""
        sim0, wall0, speedup, held, _old = self._map
        now = self.sim_at(wall)
        self._map = (now, float(wall), speedup, held, max(float(cap), now))


def time_boot_ms(sim: float) -> int:
    """MAVLink time_boot_ms (uint32, wraps after 49.7 days)."""
    return int(sim * 1000.0) & 0xFFFFFFFF
