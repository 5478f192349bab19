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

import math
import statistics
from typing import Callable, Iterable

import numpy as np

from swarm_mission.config import load_config
from swarm_mission.world.starts import robot_starts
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


# ============================================================================ one decision

class _Captured(Exception):
    """Raised by the capturing planner: the mission stops at the decision asked for."""


def captured_decision(config, robot: int, decision: int):
    """The planner's arguments at robot ``robot``'s decision ``decision`` (its k_r: 0 the fan, 1 the
    first after it) in the fast simulator, and that robot's last leg: ``(args, kwargs, leg, samples)``
    with ``samples`` the positions it took on that leg."""
    from swarm_mission.observe.base import NullObserver
    from swarm_mission.planning.planner import plan_next_waypoint

    captured = {}

    class LastLeg(NullObserver):
        def __init__(self):
            self.leg, self.taken = None, []

        def on_plan(self, r, t, position, plan, leg):
            if r == robot:
                self.leg, self.taken = leg, []

        def on_observation(self, r, obs):
            if r == robot and self.leg is not None and obs.t >= self.leg.t_start:
                self.taken.append((obs.x, obs.y))

    def planner(*args, **kwargs):
        if kwargs.get("robot_index") == robot and kwargs.get("decision_index") == decision:
            captured["call"] = (args, dict(kwargs))
            raise _Captured
        return plan_next_waypoint(*args, **kwargs)

    observer = LastLeg()
    try:
        simulate(config, planner=planner, observer=observer, mapping="none")
    except _Captured:
        return (*captured["call"], observer.leg, np.asarray(observer.taken, dtype=float).reshape(-1, 2))
    raise ValueError(f"robot {robot} took no decision {decision} before the mission ended")


def decision_sensitivity(config_path: str, seed: int, robots: int, robot: int, decision: int,
                         shifts_m: Iterable[float], jitters_m: Iterable[float], draws: int,
                         overrides: Iterable[str] = (), against: tuple[str, list[dict]] | None = None) -> dict:
    """One decision of the fast simulator, taken again on slightly different samples.

    The decision's own inputs (the robot's and its peers' samples, the peers' plans, the time), then:
    every sample of the robot's last leg moved along that leg by d (``shifts_m``; < 0: back, the lag
    of a copter that accelerates from rest; > 0: ahead), and every sample's position moved by
    N(0, σ²) per axis (``jitters_m``, ``draws`` draws each, generator
    ``default_rng([seed, robot, decision, draw, round(σ·1e6)])``). The planner's random stream is the
    same copy for every variant, so only the samples differ.

    ``against``: a full-stack run of the same mission, ``(name, the robot's journal records)``; the
    report then also gives that vehicle's decision and how far along the leg its samples of the
    last leg were from the fast simulator's (``full_stack``).
    """
    import copy

    from swarm_mission.planning.planner import plan_next_waypoint

    config = load_config(config_path, [f"mission.seed={seed}", f"mission.robots={robots}", *overrides])
    args, kwargs, leg, taken = captured_decision(config, robot, decision)
    position, X, y, peer_plans, params, t, rng = args
    own = np.zeros(len(X), dtype=bool)
    for p in taken:
        own |= np.all(np.abs(X - p) <= 1e-9, axis=1)
    direction = np.subtract(leg.end, leg.start)
    direction = direction / max(float(np.hypot(*direction)), 1e-12)

    def decide(samples: np.ndarray) -> list[float]:
        plan = plan_next_waypoint(position, samples, y, peer_plans, params, t, copy.deepcopy(rng), **kwargs)
        return [round(float(plan.waypoint[0]), 3), round(float(plan.waypoint[1]), 3)]

    unchanged = decide(X)
    variants = []
    for d in shifts_m:
        moved = X.copy()
        moved[own] += d * direction
        variants.append({"kind": "along the last leg", "m": d, "waypoint": decide(moved)})
    for sigma in jitters_m:
        for draw in range(draws):
            r = np.random.default_rng([seed, robot, decision, draw, int(round(sigma * 1e6))])
            variants.append({"kind": "jitter", "m": sigma, "draw": draw,
                             "waypoint": decide(X + r.normal(0.0, sigma, X.shape))})
    heading = _heading(position, unchanged)
    for v in variants:  # the leg's direction: a flipped decision turns by tens of degrees, a moved one by a few
        v["heading_deg"] = round(_heading(position, v["waypoint"]), 1)
        v["turned_deg"] = round(_turned(v["heading_deg"], heading), 1)
    report = {"experiment": "decision", "config": str(config_path), "seed": seed, "robots": robots, "robot": robot,
              "decision": decision, "mission_time_s": t, "position": [float(position[0]), float(position[1])],
              "samples": int(len(y)), "last_leg_samples": int(own.sum()), "waypoint": unchanged,
              "heading_deg": round(heading, 1),
              "overrides": list(overrides), "variants": variants}
    if against is not None:
        report["full_stack"] = full_stack_decision(*against, robot, decision, leg, direction, taken, heading)
    return report


def full_stack_decision(run: str, rows: list[dict], robot: int, decision: int, leg, direction, fast_samples,
                        fast_heading) -> dict:
    """The same decision in a full-stack run: from its agent's journal ``rows`` (the records, in
    order), the plan of decision ``decision`` and the samples of the leg before it.

    ``along_track_offset_m``: for each of the vehicle's samples between its previous and this
    decision, the signed distance along the fast simulator's leg to the nearest of the fast
    simulator's samples (< 0: behind); its median is the lag the decision saw.
    """
    plans = {r["n"]: r for r in rows if r.get("k") == "plan"}
    if decision not in plans or decision - 1 not in plans:
        raise ValueError(f"{run}: no plans {decision - 1} and {decision} in vehicle {robot}'s journal")
    t0, t1 = plans[decision - 1]["t"], plans[decision]["t"]
    samples = np.array([(r["x"], r["y"]) for r in rows
                        if r.get("k") == "obs" and r.get("veh") == robot and t0 <= r["t"] <= t1], dtype=float)
    start = np.asarray(leg.start, dtype=float)
    fast_s = np.sort((np.asarray(fast_samples) - start) @ direction)
    offsets = []
    for s_full in (samples - start) @ direction if len(samples) else []:
        nearest = fast_s[np.argmin(np.abs(fast_s - s_full))]
        offsets.append(round(float(s_full - nearest), 3))
    plan = plans[decision]
    heading = _heading(plan["ls"], plan["wp"])
    return {"run": run, "mission_time_s": t1, "position": plan["ls"], "waypoint": plan["wp"],
            "heading_deg": round(heading, 1),
            "turned_deg": round(_turned(heading, fast_heading), 1),
            "along_track_offset_m": offsets,
            "median_offset_m": round(float(np.median(offsets)), 3) if offsets else None}


def _heading(position, waypoint) -> float:
    """The leg's direction, degrees counter-clockwise from east (arena x)."""
    return math.degrees(math.atan2(waypoint[1] - position[1], waypoint[0] - position[0])) % 360.0


def _turned(heading_deg: float, other_deg: float) -> float:
    """The angle between two headings, 0..180°."""
    return abs((heading_deg - other_deg + 180.0) % 360.0 - 180.0)


def decision_markdown(report: dict) -> str:
    lines = [f"Robot {report['robot']}, decision {report['decision']} (t = {report['mission_time_s']:g} s, "
             f"{report['samples']} samples, {report['last_leg_samples']} on its last leg): waypoint "
             f"({report['waypoint'][0]:.2f}, {report['waypoint'][1]:.2f}), heading {report['heading_deg']:g}°, "
             "as flown.", "",
             "| samples moved | by (m) | waypoint | heading (°) | turned by (°) |", "|---|---|---|---|---|"]
    for v in report["variants"]:
        what = v["kind"] + (f", draw {v['draw']}" if "draw" in v else "")
        turned = f"**{v['turned_deg']:g}**" if v["turned_deg"] >= 20.0 else f"{v['turned_deg']:g}"
        lines.append(f"| {what} | {v['m']:+g} | ({v['waypoint'][0]:.2f}, {v['waypoint'][1]:.2f}) | "
                     f"{v['heading_deg']:g} | {turned} |")
    full = report.get("full_stack")
    if full:
        lines += ["", f"The full stack ({full['run']}): at t = {full['mission_time_s']:g} s from "
                      f"({full['position'][0]:.2f}, {full['position'][1]:.2f}) to "
                      f"({full['waypoint'][0]:.2f}, {full['waypoint'][1]:.2f}), heading {full['heading_deg']:g}° "
                      f"(turned by {full['turned_deg']:g}°); its {len(full['along_track_offset_m'])} samples of "
                      f"the last leg {full['median_offset_m']:+.3f} m along it from the fast simulator's (median)."]
    return "\n".join(lines)
