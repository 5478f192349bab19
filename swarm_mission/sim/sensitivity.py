"""How far a seed's τ moves when the robots' starts move a little (``swarm-mission experiment perturb``).

A per-seed comparison of two ways to fly (the consistency check: the same found rate, median τ
within 0.15 over a few seeds) can only be as tight as the mission itself is stable. The full stack
flies real legs — GPS noise, braking, arrival inside an acceptance radius — so its robots are
always a few decimetres from where the fast simulator's are. This experiment asks the fast
simulator alone how much that matters: each seed is flown again with every start moved by a draw of
N(0, σ²) per axis (explicit ``sitl.homes``), and the τ of each draw, and the median over the seeds
per draw (the consistency check's statistic), are reported against the unmoved mission.

Randomness: the moves come from ``numpy.random.default_rng([seed, draw, round(σ·1e6)])``, so a
row is reproducible; draw 0 is the unmoved mission.
"""

from __future__ import annotations

import statistics
from typing import Callable, Iterable

import numpy as np

from swarm_mission.config import load_config
from swarm_mission.mission.starts import robot_starts
from swarm_mission.sim.engine import simulate


def moved_homes(config, robots: int, sigma_m: float, seed: int, draw: int) -> list[list[float]]:
    """The mission's starts, each moved by N(0, σ²) per axis (draw 0: unmoved)."""
    starts = robot_starts(config, robots)
    if draw == 0 or sigma_m == 0:
        return [[float(x), float(y)] for x, y in starts]
    rng = np.random.default_rng([seed, draw, int(round(sigma_m * 1e6))])
    moves = rng.normal(0.0, sigma_m, (robots, 2))
    return [[round(float(x + dx), 6), round(float(y + dy), 6)] for (x, y), (dx, dy) in zip(starts, moves)]


def perturbation_rows(config_path: str, seeds: Iterable[int], robots: int, sigmas: Iterable[float], draws: int,
                      overrides: Iterable[str] = (), tolerance: float = 0.15,
                      progress: Callable[[str], None] | None = None) -> dict:
    """One row per σ: every seed's τ per draw, the per-draw median over the seeds, and how many
    moved draws would pass the consistency check against the unmoved mission (the same number
    found, median τ within ``tolerance``)."""
    seeds, overrides = list(seeds), list(overrides)
    rows = []
    for sigma in sigmas:
        per_seed = {}
        for seed in seeds:
            base = [f"mission.seed={seed}", f"mission.robots={robots}", *overrides]
            config = load_config(config_path, base)
            runs = []
            for draw in range(draws):
                homes = moved_homes(config, robots, sigma, seed, draw)
                result = simulate(load_config(config_path, [*base, f"sitl.homes={homes}"]), mapping="none")
                runs.append({"draw": draw, "homes": homes, "found": result.found,
                             "tau": result.tau if result.found else None, "decisions": result.decisions})
                if progress:
                    progress(f"σ {sigma:g} m, seed {seed}, draw {draw}: "
                             f"τ {'–' if not result.found else f'{result.tau:.3f}'}")
            per_seed[str(seed)] = runs
        medians = [_median_tau([per_seed[str(s)][d] for s in seeds]) for d in range(draws)]
        found = [sum(per_seed[str(s)][d]["found"] for s in seeds) for d in range(draws)]
        # the consistency check against the unmoved mission: the same found count, medians within tolerance
        within = [found[d] == found[0] and (medians[d] is None or abs(medians[d] - medians[0]) <= tolerance)
                  for d in range(1, draws)]
        rows.append({"sigma_m": sigma, "seeds": per_seed, "median_tau_per_draw": medians, "found_per_draw": found,
                     "draws_within_tolerance": f"{sum(within)}/{len(within)}",
                     "median_tau_range": [min(m for m in medians if m is not None),
                                          max(m for m in medians if m is not None)]
                     if any(m is not None for m in medians) else None})
    return {"experiment": "perturb", "config": str(config_path), "robots": robots, "seeds": seeds, "draws": draws,
            "overrides": overrides, "tolerance": tolerance, "rows": rows}


def _median_tau(runs: list[dict]) -> float | None:
    """The consistency check's statistic: the median τ of the found missions (None: none found)."""
    taus = [r["tau"] for r in runs if r["found"]]
    return statistics.median(taus) if taus else None


def markdown(report: dict) -> str:
    seeds = report["seeds"]
    lines = [f"| σ (m) | τ per seed {', '.join(map(str, seeds))} (draw 0 = unmoved; draws 1… moved) | "
             f"median τ per draw | moved draws passing the check (same found, median within ±{report['tolerance']:g}) |",
             "|---|---|---|---|"]
    for row in report["rows"]:
        cells = []
        for s in seeds:
            taus = ["–" if not r["found"] else f"{r['tau']:.3f}" for r in row["seeds"][str(s)]]
            cells.append(f"seed {s}: " + ", ".join(taus))
        medians = ", ".join("–" if m is None else f"{m:.3f}" for m in row["median_tau_per_draw"])
        lines.append(f"| {row['sigma_m']:g} | {'; '.join(cells)} | {medians} | {row['draws_within_tolerance']} |")
    return "\n".join(lines)
