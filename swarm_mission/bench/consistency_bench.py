"""``swarm-mission bench consistency``: the full stack against the fast simulator, seed by seed and
as distributions.

For each seed, the fast simulator (``sim.engine.simulate``) and ``swarm-mission sim`` (sitl_stub +
one agent per vehicle over UDP) on the same config, at each speedup asked for, optionally with
CPU-bound processes running beside it (``--load N``: N × ``python -c "while True: pass"``). Prints
one JSON document: per speedup the found rate, τ per seed, the median τ and its distance from
the fast simulator's, and what lockstep did (held wall time, achieved real-time factor, how late
the agents' announcements reached the stub). The per-seed tolerance (docs/performance.md): the same
found rate and the median τ within 0.15 — meaningful only where a mission is stable under
decimetres of sample position.

The distributions (``distribution`` per speedup, ``bench.distribution``): each seed flown
``--runs`` times by the full stack, against the fast simulator over the same seeds with every start
moved by the copter's measured lag (``--lag-sigma``, 0.15 m: its samples lie that far behind an
ideal robot's) in ``--draws`` draws (``sim.sensitivity``, draw 0 unmoved); found rates, τ
quartiles, Fisher's and the Mann–Whitney test.
"""

from __future__ import annotations

import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = ROOT / "configs" / "case1.toml"
TAU_TOLERANCE = 0.15
# How far behind the fast simulator's ideal robot the full stack's copter samples (median over a
# leg's 20 samples, accelerating from rest at WPNAV_ACCEL): docs/performance.md, "The first decision".
COPTER_LAG_M = 0.15
# Only the wall time of a run: RTL climbs to RTL_ALT (15 m) in a 2.4 m arena before flying home at
# 0.1 m/s; nothing measured here happens after the source is found.
DEFAULT_SETS = ("sitl.rtl_alt_m=3",)


def parse_seeds(text: str) -> list[int]:
    seeds: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-", 1)
            seeds += list(range(int(a), int(b) + 1))
        elif part.strip():
            seeds.append(int(part))
    return seeds


def fast_results(config_path: Path, seeds, vehicles: int | None, sets) -> list[dict]:
    from swarm_mission.config import load_config
    from swarm_mission.sim.engine import simulate

    rows = []
    for seed in seeds:
        extra = [f"mission.robots={vehicles}"] if vehicles else []
        r = simulate(load_config(config_path, [*sets, *extra, f"mission.seed={seed}"]), mapping="none")
        rows.append({"seed": seed, "found": r.found, "tau": r.tau, "t_found": r.t_found,
                     "decisions": sum(p.decisions for p in r.per_robot)})
    return rows


def full_stack(config_path: Path, seed: int, speedup: float, vehicles: int | None, sets, out: Path,
               lockstep: bool, in_process: bool, timeout_s: float) -> dict:
    from swarm_mission.gcs.orchestrator import CLI

    base = random.randrange(20000, 59000, 100)
    argv = [sys.executable, *CLI, "sim", str(config_path), "--out", str(out), "--ground", "", "--no-display",
            "--base-port", str(base), "--speedup", str(speedup), "--set", f"mission.seed={seed}",
            "--set", f"sitl.seed={seed}", "--lockstep" if lockstep else "--no-lockstep"]
    if vehicles:
        argv += ["--vehicles", str(vehicles)]
    if in_process:
        argv.append("--in-process")
    for s in sets:
        argv += ["--set", s]
    started = time.monotonic()
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    wall = time.monotonic() - started
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return {"seed": seed, "error": (proc.stdout + proc.stderr)[-500:], "rc": proc.returncode}
    ls = s.get("lockstep") or {}
    per = s.get("per_vehicle") or []
    planning = [t for v in per for t in v.get("planning_ms") or []]
    return {"seed": seed, "rc": proc.returncode, "found": s["found"], "tau": s["tau"], "t_found": s["t_found"],
            "decisions": s["decisions"], "wall_s": round(wall, 2), "real_time_factor": s.get("real_time_factor"),
            "held_wall_s": ls.get("held_wall_s"), "held_fraction": ls.get("held_fraction"),
            "late_sim_s_mean": ls.get("late_sim_s_mean"), "late_sim_s_max": ls.get("late_sim_s_max"),
            "released_silent": ls.get("released_silent"), "released_vehicle_dead": ls.get("released_vehicle_dead"),
            "planning_ms_median": statistics.median(planning) if planning else None,
            "mission_start_spread_s": s.get("mission_start_spread_s"), "crashed_agents": s.get("crashed_agents"),
            "ended_by": s.get("ended_by"),
            # the legs flown at V (ArduCopter's WPNAV_SPEED is 10 m/s; the agents command V)
            "leg_speed_median_vs_v": (s.get("leg_speed") or {}).get("median_vs_v"),
            "clock_reference": s.get("clock_reference")}


def summarize(rows: list[dict], fast: list[dict]) -> dict:
    found = [r for r in rows if r.get("found")]
    taus = [r["tau"] for r in found if r.get("tau") is not None]
    fast_taus = [r["tau"] for r in fast if r["found"]]
    median = statistics.median(taus) if taus else None
    fast_median = statistics.median(fast_taus) if fast_taus else None
    same_found = [bool(r.get("found")) for r in rows] == [r["found"] for r in fast]
    delta = None if median is None or fast_median is None else median - fast_median
    return {"found": f"{len(found)}/{len(rows)}", "same_found_as_fast": same_found,
            "tau": [None if r.get("tau") is None else round(r["tau"], 4) for r in rows],
            "tau_median": median, "tau_median_minus_fast": delta,
            # the same outcome per seed, and the medians within the tolerance where anything was found
            # (neither found any: the missions agree, both ran to T_max)
            "within_tolerance": bool(same_found and (abs(delta) <= TAU_TOLERANCE if delta is not None
                                                     else median is None and fast_median is None)),
            "real_time_factor_median": _median(r.get("real_time_factor") for r in rows),
            "held_fraction_median": _median(r.get("held_fraction") for r in rows),
            "late_sim_s_mean_median": _median(r.get("late_sim_s_mean") for r in rows),
            "planning_ms_median": _median(r.get("planning_ms_median") for r in rows),
            "runs": rows}


def markdown_rows(report: dict) -> list[str]:
    """The rows docs/performance.md quotes (tests/test_docs.py checks they match the committed results)."""
    rows = []
    pace = "lockstep" if report.get("lockstep", True) else "no lockstep"
    load = f", {report['cpu_hogs']} CPU hogs" if report.get("cpu_hogs") else ", idle"
    for key, v in report.items():
        if not (isinstance(v, dict) and "runs" in v):
            continue
        taus = ", ".join("—" if t is None else f"{t:.3f}" for t in v["tau"])
        late = v.get("late_sim_s_mean_median")
        held = v.get("held_fraction_median")
        rows.append(f"| {key} {pace}{load} | {v['found']} | {taus} | **{_fmt(v['tau_median'])}** | "
                    f"{_signed(v['tau_median_minus_fast'])} | {_fmt(v['real_time_factor_median'], 1)}× | "
                    f"{'—' if held is None else f'{100 * held:.0f} %'} | {'—' if late is None else f'{late:.3f}'} |")
    return rows


def distribution_rows(report: dict) -> list[str]:
    """docs/performance.md's distribution rows for a report made with ``--runs``/``--draws``."""
    from swarm_mission.bench.distribution import markdown_row

    name = Path(report["config"]).stem
    vehicles = report.get("vehicles") or "config's"
    seeds = report["seeds"]
    span = f"{seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else ",".join(map(str, seeds))
    rows = []
    for key, v in report.items():
        if isinstance(v, dict) and "distribution" in v:
            label = (f"{name}, {vehicles} vehicles, seeds {span} × {report.get('runs', 1)} runs, {key} "
                     f"vs fast × {report['fast_moved']['draws']} draws (σ {report['fast_moved']['lag_sigma_m']:g} m)")
            rows.append(markdown_row(label, v["distribution"]))
    return rows


def _fmt(x, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _signed(x) -> str:
    return "—" if x is None else f"{x:+.3f}"


def _median(values):
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def _commit() -> str | None:
    """The checkout's commit (and "+changes" when the tree differs from it), for the record."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return (head + ("+changes" if dirty else "")) or None


def start_load(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def stop_load(procs) -> None:
    for p in procs:
        p.kill()
    for p in procs:
        p.wait()


def fast_distribution(config_path: Path, seeds, vehicles: int | None, sets, lag_sigma_m: float,
                      draws: int, progress=None) -> tuple[list[dict], list[dict]]:
    """The fast simulator's missions per seed with the starts moved by the copter's lag: (the
    unmoved missions, one per seed as ``fast_results`` gives them; every draw's mission)."""
    from swarm_mission.config import load_config
    from swarm_mission.sim.sensitivity import perturbation_rows

    robots = vehicles or load_config(config_path, list(sets)).mission.robots
    record = perturbation_rows(str(config_path), seeds, robots, [lag_sigma_m], draws, overrides=sets,
                               progress=progress)
    per_seed = record["rows"][0]["seeds"]
    unmoved = [{"seed": s, "found": per_seed[str(s)][0]["found"], "tau": per_seed[str(s)][0]["tau"],
                "decisions": per_seed[str(s)][0]["decisions"]} for s in seeds]
    every = [{"seed": s, **run} for s in seeds for run in per_seed[str(s)]]
    return unmoved, every


def run(args) -> dict:
    from swarm_mission.bench.distribution import compare

    seeds = parse_seeds(args.seeds)
    speedups = [float(s) for s in args.speedups.split(",")]
    sets = [*DEFAULT_SETS, *args.overrides]
    runs = max(1, args.runs)
    if runs > 1 or args.draws:
        draws = args.draws or max(2, runs + 1)
        fast, fast_moved = fast_distribution(args.config, seeds, args.vehicles, sets, args.lag_sigma, draws)
    else:
        draws, fast, fast_moved = 0, fast_results(args.config, seeds, args.vehicles, sets), None
    load = start_load(args.load)
    report = {"commit": _commit(), "config": str(args.config), "seeds": seeds, "vehicles": args.vehicles, "lockstep": args.lockstep,
              "in_process": args.in_process, "cpu_hogs": args.load, "sets": sets, "cpus": os.cpu_count(),
              "loadavg_start": os.getloadavg()[0], "tolerance": TAU_TOLERANCE, "runs": runs,
              "fast": {"tau": [r["tau"] for r in fast], "found": [r["found"] for r in fast],
                       "tau_median": _median(r["tau"] for r in fast if r["found"])}}
    if fast_moved is not None:
        report["fast_moved"] = {"lag_sigma_m": args.lag_sigma, "draws": draws,
                                "missions": [{k: m[k] for k in ("seed", "draw", "found", "tau", "decisions")}
                                             for m in fast_moved]}
    try:
        with tempfile.TemporaryDirectory(prefix="consistency-") as tmp:
            for speedup in speedups:
                rows = []
                for repeat in range(runs):
                    for seed in seeds:
                        out = Path(tmp) / f"x{speedup:g}-s{seed}-r{repeat}"
                        row = full_stack(args.config, seed, speedup, args.vehicles, sets, out, args.lockstep,
                                         args.in_process, args.run_timeout)
                        rows.append({"run": repeat, **row})
                        print(f"  {speedup:g}x seed {seed} run {repeat}: {json.dumps(rows[-1])[:200]}",
                              file=sys.stderr, flush=True)
                key = f"{speedup:g}x"
                report[key] = summarize([r for r in rows if r["run"] == 0], fast)
                if runs > 1:
                    report[key]["runs"] = rows  # every run; the per-seed figures above are run 0's
                if fast_moved is not None:
                    report[key]["distribution"] = compare(rows, fast_moved)
    finally:
        stop_load(load)
    report["loadavg_end"] = os.getloadavg()[0]
    return report


def register(sub) -> None:
    parser = sub.add_parser("consistency", help="full stack vs fast simulator over seeds and speedups (JSON)")
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                        help="mission TOML (default configs/case1.toml)")
    parser.add_argument("--seeds", default="0-4", help="e.g. 0-4 or 0,2,5 (default 0-4)")
    parser.add_argument("--speedups", default="5,20,50", help="comma-separated (default 5,20,50)")
    parser.add_argument("--vehicles", "-n", type=int, default=None, help="default: mission.robots")
    parser.add_argument("--load", type=int, default=0, metavar="N", help="CPU-bound processes running beside it")
    parser.add_argument("--lockstep", action=argparse_bool(), default=True, help="the stub's lockstep (default on)")
    parser.add_argument("--in-process", action="store_true", help="agents as tasks of one process")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key in every run (repeatable)")
    parser.add_argument("--runs", type=int, default=1, metavar="R",
                        help="fly each seed R times in the full stack and compare distributions (default 1)")
    parser.add_argument("--draws", type=int, default=None, metavar="D",
                        help="fast-simulator missions per seed for the distribution, starts moved by the "
                             "copter's lag, draw 0 unmoved (default R + 1, at least 2)")
    parser.add_argument("--lag-sigma", type=float, default=COPTER_LAG_M, metavar="M",
                        help=f"the start moves' standard deviation per axis, m (default {COPTER_LAG_M:g}: the "
                             "copter's measured sampling lag)")
    parser.add_argument("--run-timeout", type=float, default=600.0, help="wall s per full-stack run (default 600)")
    parser.add_argument("--json", type=Path, help="also write the report here")
    parser.add_argument("--markdown", type=Path, metavar="REPORT.json",
                        help="print docs/performance.md's table rows for a saved report, and run nothing")
    parser.set_defaults(func=main)


def argparse_bool():
    import argparse

    return argparse.BooleanOptionalAction


def main(args) -> int:
    if args.markdown:
        report = json.loads(args.markdown.read_text())
        print("\n".join(markdown_rows(report) + distribution_rows(report)))
        return 0
    report = run(args)
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    return 0
