"""Where each robot starts (pure): the one rule both simulators follow.

The fast simulator's robots start, and the stub's (or the ArduPilot backend's) vehicles are homed,
at the same points, so a seed is the same mission whichever simulator flies it:

1. ``sitl.homes`` when given (explicit homes, arena x, y);
2. else each robot's ``world.jittered_start`` (its start, moved by the seed's draw within
   ``world.start_jitter_m``), spread ``sitl.home_spread_m`` apart: real multicopters cannot take off
   from one point, so the vehicles stand on a grid centred on ``world.start`` (or, with
   ``world.starts``, those sharing a start stand in a row along x).

With ``home_spread_m = 0`` (case1, case2: the paper's common start) this is the jittered start
itself. configs/case2-drone.toml spreads its homes 3 m apart; before this rule the fast simulator
ignored the spread, and its 3-robot missions were other missions than the full stack's (the
full-stack-vs-fast-simulator consistency check: docs/performance.md, "case2-drone").
"""

from __future__ import annotations

import math

Point = tuple[float, float]


def robot_starts(config, n: int) -> list[Point]:
    """The start (arena x, y) of robots 1..n (fan positions) of ``config``'s mission."""
    sitl, world = config.sitl, config.world
    if sitl.homes:
        if len(sitl.homes) < n:
            raise ValueError(f"sitl.homes has {len(sitl.homes)} entries for {n} vehicles")
        return [(float(h[0]), float(h[1])) for h in sitl.homes[:n]]
    spread = sitl.home_spread_m
    starts = [world.jittered_start(i, config.mission.seed) for i in range(n)]
    if world.starts:
        k = len(world.starts)
        return [(starts[i][0] + spread * (i // k), starts[i][1]) for i in range(n)]
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    return [(starts[i][0] + spread * (i % cols - (cols - 1) / 2), starts[i][1] + spread * (i // cols - (rows - 1) / 2))
            for i in range(n)]


__all__ = ["robot_starts"]
