"""Exhaustive-search baseline: boustrophedon (lawnmower) coverage, the arena split among the robots.

Pure geometry, no I/O. Definitions (scenarios.md, "Exhaustive search"):

* Lanes run parallel to x, edge to edge of their region, ``2·ε`` apart (at most), so every
  point of the region lies within ε of some lane: lane ``j`` of ``n = ceil(h / 2ε)`` covers the
  band ``[y0 + 2εj, y0 + 2ε(j+1)]``; the last lane is pulled in to ``y1 − ε`` so it never
  leaves the region (lanes are spread evenly, spacing ``(h − 2ε)/(n − 1) ≤ 2ε``).
* The split generalises the paper's Case-2 split ("2 robots in one quarter, the other 3 in a
  quarter each"): with N ≥ 4 robots the arena is cut into quarters about its centre, listed
  row-major from the minimum corner (SW, SE, NW, NE), and the robots are dealt out so the
  first ``N mod 4`` quarters get one robot more (N = 5: SW is shared by two). A quarter shared
  by k robots is split into k contiguous blocks of whole lanes (``numpy.array_split``). With
  N < 4 the whole arena's lanes are split into N blocks. The order never looks at the source:
  the baseline must not know where the target is.
* Each robot flies from its start to the nearest end of its block (first or last lane, left
  or right end) and sweeps the block lane by lane, alternating direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Box = tuple[tuple[float, float], tuple[float, float]]  # ((x_min, x_max), (y_min, y_max))
Point = tuple[float, float]


@dataclass(frozen=True)
class LaneBlock:
    """A robot's share of the arena: horizontal lanes at ``lane_ys`` spanning ``x_range``."""

    x_range: tuple[float, float]
    lane_ys: tuple[float, ...]
    region: Box  # the quarter (or the arena) the lanes were laid out in

    @property
    def empty(self) -> bool:
        return not self.lane_ys


def lane_offsets(lo: float, hi: float, radius: float) -> np.ndarray:
    """Lane coordinates covering [lo, hi] so that every coordinate lies within ``radius`` of one."""
    if radius <= 0:
        raise ValueError("radius must be > 0")
    width = hi - lo
    if width <= 2 * radius:
        return np.array([(lo + hi) / 2])
    n = math.ceil(width / (2 * radius))
    return np.linspace(lo + radius, hi - radius, n)


def quarters(arena: Box) -> list[Box]:
    """The arena's four quarters about its centre, row-major from the minimum corner: SW, SE, NW, NE."""
    (x0, x1), (y0, y1) = arena
    xm, ym = (x0 + x1) / 2, (y0 + y1) / 2
    return [((x0, xm), (y0, ym)), ((xm, x1), (y0, ym)), ((x0, xm), (ym, y1)), ((xm, x1), (ym, y1))]


def robots_per_region(n_robots: int, n_regions: int) -> list[int]:
    """Deal ``n_robots`` out over ``n_regions``: the first ``n_robots mod n_regions`` get one more."""
    base, extra = divmod(n_robots, n_regions)
    return [base + (1 if i < extra else 0) for i in range(n_regions)]


def split_among_robots(arena: Box, n_robots: int, detection_radius: float) -> list[LaneBlock]:
    """One LaneBlock per robot (robot i gets blocks[i]); blocks may be empty if lanes run out."""
    if n_robots < 1:
        raise ValueError("n_robots must be >= 1")
    regions = quarters(arena) if n_robots >= 4 else [arena]
    counts = robots_per_region(n_robots, len(regions))
    blocks: list[LaneBlock] = []
    for region, count in zip(regions, counts):
        (rx0, rx1), (ry0, ry1) = region
        lanes = lane_offsets(ry0, ry1, detection_radius)
        for share in np.array_split(lanes, count):
            blocks.append(LaneBlock((rx0, rx1), tuple(float(v) for v in share), region))
    return blocks


def boustrophedon(block: LaneBlock, start: Point) -> list[Point]:
    """Waypoints sweeping ``block`` lane by lane, beginning at the lane end nearest ``start``."""
    if block.empty:
        return []
    xa, xb = block.x_range
    ys = list(block.lane_ys)
    corners = [(ys[0], xa), (ys[0], xb), (ys[-1], xa), (ys[-1], xb)]
    first_y, first_x = min(corners, key=lambda c: (c[1] - start[0]) ** 2 + (c[0] - start[1]) ** 2)
    if first_y != ys[0]:
        ys.reverse()
    left_to_right = first_x == xa
    path: list[Point] = []
    for y in ys:
        ends = (xa, xb) if left_to_right else (xb, xa)
        path.extend([(ends[0], y), (ends[1], y)])
        left_to_right = not left_to_right
    return _drop_repeats(path, start)


def exhaustive_paths(arena: Box, starts: list[Point], detection_radius: float) -> list[list[Point]]:
    """The baseline's waypoint list for each robot (``starts[i]`` is robot i's start)."""
    blocks = split_among_robots(arena, len(starts), detection_radius)
    return [boustrophedon(block, start) for block, start in zip(blocks, starts)]


def path_length(start: Point, path: list[Point]) -> float:
    points = np.array([start, *path], dtype=float)
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def _drop_repeats(path: list[Point], start: Point) -> list[Point]:
    # Zero-length legs would make the robot hover a sample period for nothing.
    kept: list[Point] = []
    previous = start
    for p in path:
        if math.hypot(p[0] - previous[0], p[1] - previous[1]) > 1e-12:
            kept.append(p)
            previous = p
    return kept
