"""The world suite: optimizers judged over many random worlds, robot counts and seeds
(``swarm-mission experiment worlds``; docs/experiments.md, "The world suite").

Each mission is a ``MissionSpec`` on a base config with a random world's overrides (sim/worlds.py),
run on the sweep's executor (a process pool or Dask). Per optimizer and robot count the report
gives the found rate, τ's median and 90th percentile over the missions found, the decisions, and
the **traps** measured on each robot's successive decision positions (``metrics.longest_traps``):
a stall (waypoints within one sample spacing of each other) and a two-leg cycle (back within one
spacing of the position before last), each as its longest run in decisions. A mission in which
every robot has been trapped for ``abandon_after`` decisions in a row is ended there and counted
as not found (``abandoned``): it bounds the cost of the literal optimizer's stalls, which otherwise
fly to T_max (minutes of wall each). The paper's two cases and the drone case join as named
members, flown as their configs are.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

from swarm_mission.config import load_config

from .metrics import longest_traps, percentile
from .sweep import MissionSpec
from .worlds import SCALES, random_world

NAMED = {"case1": "configs/case1.toml", "case2": "configs/case2.toml", "case2-drone": "configs/case2-drone.toml"}
TRAP_LIMIT = 5  # a stall or cycle of this many decisions is a failure of the planner (the acceptance's bound)


@dataclass(frozen=True)
class SuiteSpec:
    worlds: int = 40
    scales: tuple[str, ...] = ("drone",)
    robots: tuple[int, ...] = (3, 5)
    optimizers: tuple[str, ...] = ("algorithm1", "robust")
    seeds: tuple[int, ...] = (0,)
    named: tuple[str, ...] = tuple(NAMED)
    suite_seed: int = 0
    abandon_after: int = 30
    overrides: tuple[str, ...] = ()


def mission_specs(suite: SuiteSpec) -> list[MissionSpec]:
    specs = []
    members = [(random_world(i, scale, suite.suite_seed), scale) for scale in suite.scales for i in range(suite.worlds)]
    for world, scale in members:
        for robots in suite.robots:
            for optimizer in suite.optimizers:
                for seed in suite.seeds:
                    specs.append(MissionSpec(world.config_path, "bayes-swarm", seed, robots,
                                             (*world.overrides(), *suite.overrides, f"planner.optimizer={optimizer}"),
                                             mapping="none", label=world.name, row=optimizer,
                                             abandon_after_trap=suite.abandon_after))
    for name in suite.named:
        for robots in suite.robots:
            for optimizer in suite.optimizers:
                for seed in suite.seeds:
                    specs.append(MissionSpec(NAMED[name], "bayes-swarm", seed, robots,
                                             (*suite.overrides, f"planner.optimizer={optimizer}"), mapping="none",
                                             label=name, row=optimizer, abandon_after_trap=suite.abandon_after))
    return specs


def mission_record(spec: MissionSpec, result: dict) -> dict:
    """One mission's line of the suite's JSON (paths reduced to trap lengths)."""
    config = load_config(spec.config_path, spec.all_overrides())
    spacing = config.mission.speed / config.mission.sensor_rate
    stalls, cycles = [], []
    for robot in result["per_robot"]:
        points = [(x, y) for _, x, y in robot.get("path", [])[:-1]]  # decision positions (the last entry: the end)
        stall, cycle = longest_traps(points, spacing)
        stalls.append(stall)
        cycles.append(cycle)
    return {"world": spec.label, "robots": spec.robots, "seed": spec.seed, "optimizer": spec.row,
            "found": result["found"], "tau": result["tau"], "decisions": result["decisions"],
            "explored": result["escapes"], "peak_legs": result.get("peak_legs", 0), "abandoned": result.get("abandoned", False),
            "longest_stall": max(stalls, default=0), "longest_cycle": max(cycles, default=0),
            "planning_ms_median": result["planning_ms_median"], "t_end": result["t_end"]}


def _median(values):
    return statistics.median(values) if values else None


def summarize(records: list[dict], optimizers, robots, named=False) -> list[dict]:
    """Per robot count and optimizer: the suite's figures (random worlds, or the named members)."""
    rows = []
    pool = [r for r in records if (r["world"] in NAMED) == named]
    for n in robots:
        missions = [r for r in pool if r["robots"] == n]
        keys = {(r["world"], r["seed"]) for r in missions}
        both = [k for k in keys if all(any(r["found"] for r in missions if (r["world"], r["seed"]) == k
                                           and r["optimizer"] == o) for o in optimizers)]
        for optimizer in optimizers:
            own = [r for r in missions if r["optimizer"] == optimizer]
            taus = [r["tau"] for r in own if r["found"]]
            common = [r["tau"] for r in own if (r["world"], r["seed"]) in both]
            rows.append({
                "robots": n, "optimizer": optimizer, "missions": len(own), "found": len(taus),
                "tau_median": _median(taus), "tau_p90": percentile(taus, 90.0) if taus else None,
                "tau_median_all_found": _median(common), "all_found_missions": len(common),
                "decisions_median": _median([r["decisions"] for r in own]),
                "stalled_missions": sum(r["longest_stall"] >= TRAP_LIMIT for r in own),
                "cycling_missions": sum(r["longest_cycle"] >= TRAP_LIMIT for r in own),
                "longest_stall": max((r["longest_stall"] for r in own), default=0),
                "longest_cycle": max((r["longest_cycle"] for r in own), default=0),
                "abandoned": sum(r["abandoned"] for r in own),
                "planning_ms_median": _median([r["planning_ms_median"] for r in own
                                               if r["planning_ms_median"] is not None]),
            })
    return rows


def _fmt(value, digits=3):
    return "–" if value is None else (f"{value:.{digits}f}" if isinstance(value, float) else str(value))


def markdown_rows(record: dict) -> list[str]:
    """The suite's table (docs quote these lines; tests/test_docs.py checks them against the JSON)."""
    lines = ["| robots | optimizer | found | τ median | τ p90 | τ median where all found (n) | decisions median "
             "| missions with a stall ≥ 5 | with a cycle ≥ 5 | longest stall / cycle | abandoned |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in record["summary"]:
        lines.append(
            f"| {row['robots']} | {row['optimizer']} | {row['found']}/{row['missions']} | {_fmt(row['tau_median'])} "
            f"| {_fmt(row['tau_p90'])} | {_fmt(row['tau_median_all_found'])} ({row['all_found_missions']}) "
            f"| {_fmt(row['decisions_median'], 0)} | {row['stalled_missions']} | {row['cycling_missions']} "
            f"| {row['longest_stall']} / {row['longest_cycle']} | {row['abandoned']} |")
    return lines


def named_rows(record: dict) -> list[str]:
    """The named members, one line per mission."""
    lines = ["| member | robots | optimizer | seed | found | τ | decisions | longest stall / cycle |",
             "|---|---|---|---|---|---|---|---|"]
    for r in record["missions"]:
        if r["world"] in NAMED:
            lines.append(f"| {r['world']} | {r['robots']} | {r['optimizer']} | {r['seed']} | {'yes' if r['found'] else 'no'} "
                         f"| {_fmt(r['tau'])} | {r['decisions']} | {r['longest_stall']} / {r['longest_cycle']} |")
    return lines


def build_record(suite: SuiteSpec, specs: list[MissionSpec], results: list[dict], meta: dict) -> dict:
    missions = [mission_record(s, r) for s, r in zip(specs, results)]
    return {**meta, "suite": {"worlds": suite.worlds, "scales": list(suite.scales), "robots": list(suite.robots),
                              "optimizers": list(suite.optimizers), "seeds": list(suite.seeds),
                              "named": list(suite.named), "suite_seed": suite.suite_seed,
                              "abandon_after": suite.abandon_after, "overrides": list(suite.overrides),
                              "scale_configs": {k: v[0] for k, v in SCALES.items()}},
            "summary": summarize(missions, suite.optimizers, suite.robots),
            "named_summary": summarize(missions, suite.optimizers, suite.robots, named=True),
            "missions": missions}
