"""Random source-search worlds (pure): the world suite's members, drawn from a seed.

A world is K isotropic Gaussian peaks (``[[world.peaks]]``: random centres, amplitudes and widths)
over a base mission's arena, with the source at the field's true maximum (found numerically: the
best node of a fine grid, refined by L-BFGS-B on the field) at least ``MIN_SOURCE_DISTANCE`` of the
arena's half-side from the start. The base mission (its arena, speed, legs, T_max, ε, L) is one
of the shipped configs, so a world is a set of ``--set`` overrides on it: the same world flies in
the fast simulator and in ``swarm-mission sim``.

Scales: ``case2`` (the paper's Case 2 mission, a 48 m arena) and ``drone`` (configs/case2-drone.toml,
the same mission ×5 in space and speed: 240 m at 1 m/s). Peak widths are drawn in Case 2's units
and scaled by the square of the scale, so the two scales draw the same shapes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from types import SimpleNamespace

import numpy as np
from scipy.optimize import minimize

from swarm_mission.world import SignalField
from swarm_mission.config.schema import Peak

SCALES = {"case2": ("configs/case2.toml", 1.0), "drone": ("configs/case2-drone.toml", 5.0)}
PEAKS = (4, 8)  # K, inclusive
AMPLITUDE = (0.3, 1.0)
WIDTH_CASE2 = (30.0, 150.0)  # m² at Case 2's scale (Case 2's own peaks: 40 and 130)
MIN_SOURCE_DISTANCE = 0.6  # of the arena's half-side
CENTRE_MARGIN = 0.1  # peaks' centres stay this fraction of the half-side inside the arena
GRID = 241  # nodes per axis of the grid the field's maximum is searched on


@dataclass(frozen=True)
class World:
    """One random world: its peaks ((x, y), amplitude, width) and its source (the field's maximum)."""

    name: str
    scale: str
    peaks: tuple[tuple[tuple[float, float], float, float], ...]
    source: tuple[float, float]

    @property
    def config_path(self) -> str:
        return SCALES[self.scale][0]

    def overrides(self) -> tuple[str, ...]:
        """The ``--set`` overrides that turn the base mission into this world."""
        tables = ",".join(f"{{center=[{x!r},{y!r}],amplitude={a!r},width={w!r}}}" for (x, y), a, w in self.peaks)
        return (f"world.peaks=[{tables}]", f"world.source=[{self.source[0]!r},{self.source[1]!r}]")


def signal(peaks) -> SignalField:
    """The ground-truth field of these peaks ((x, y), amplitude, width): the simulators' own model."""
    return SignalField(SimpleNamespace(peaks=[Peak(c, a, w) for c, a, w in peaks]))


def field_maximum(peaks, half: float) -> tuple[float, float]:
    """The field's maximum over the square arena [−half, half]²: grid, then L-BFGS-B (bounded)."""
    f = signal(peaks)
    axis = np.linspace(-half, half, GRID)
    gx, gy = np.meshgrid(axis, axis)
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    best = nodes[int(np.argmax(f(nodes)))]
    result = minimize(lambda p: -float(f(p)), best, method="L-BFGS-B", bounds=[(-half, half)] * 2)
    point = result.x if -result.fun >= float(f(best)) else best
    return float(point[0]), float(point[1])


def random_world(index: int, scale: str = "drone", suite_seed: int = 0, start=(0.0, 0.0)) -> World:
    """World ``index`` of the suite drawn from ``suite_seed`` (the same index, seed and scale: the same world).

    Worlds whose maximum lies closer to ``start`` than MIN_SOURCE_DISTANCE of the half-side are drawn again."""
    if scale not in SCALES:
        raise ValueError(f"unknown scale {scale!r} (known: {', '.join(SCALES)})")
    factor = SCALES[scale][1]
    half = 24.0 * factor
    rng = np.random.default_rng(np.random.SeedSequence([suite_seed, index]))
    while True:
        k = int(rng.integers(PEAKS[0], PEAKS[1] + 1))
        centres = rng.uniform(-(1 - CENTRE_MARGIN) * half, (1 - CENTRE_MARGIN) * half, (k, 2))
        amplitudes = rng.uniform(*AMPLITUDE, k)
        widths = rng.uniform(*WIDTH_CASE2, k) * factor * factor
        # rounded as the overrides write them, so the source is the maximum of the field that is flown
        peaks = tuple(((round(float(c[0]), 4), round(float(c[1]), 4)), round(float(a), 4), round(float(w), 3))
                      for c, a, w in zip(centres, amplitudes, widths))
        source = field_maximum(peaks, half)
        if math.dist(source, start) >= MIN_SOURCE_DISTANCE * half:
            return World(f"{scale}-w{index}", scale, peaks, source)
