"""``swarm-mission bench planner``'s options; the benchmark (numpy, scipy) is imported only to run it,
so that ``swarm-mission --help`` stays fast."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from swarm_mission.config.schema import OPTIMIZERS

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "case2.toml"


def register(sub) -> None:
    parser = sub.add_parser("planner", help="time plan_next_waypoint on a Case-2-like problem",
                            description="Time the planner's decisions on a Case-2-like problem (N observations "
                                        "along realistic legs, M peers' planned legs): a line per optimizer on stderr, "
                                        "the figures as one JSON document on stdout (a list for several optimizers).")
    parser.add_argument("--samples", type=int, default=1000,
                        help="observations N the planner sees (default 1000)")
    parser.add_argument("--peers", type=int, default=99,
                        help="peers M, each with a planned leg of V*T (default 99)")
    parser.add_argument("--decisions", type=int, default=10, help="decisions timed (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic legs (default 0)")
    parser.add_argument("--variant", default=None, help="planner variant (default: the config's planner.variant)")
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                        help=f"mission TOML (default configs/{DEFAULT_CONFIG.name})")
    parser.add_argument("--optimizer", choices=OPTIMIZERS, action="append",
                        help="planner.optimizer to measure (repeatable; default: every one, each on the same problem, "
                             "their decisions interleaved)")
    parser.add_argument("--no-gap", action="store_true", help="skip the brute-force optimality check")
    parser.add_argument("--json", type=Path, help="write the figures here as JSON")
    parser.set_defaults(func=main)


def main(args) -> int:
    from .planner_bench import run_interleaved

    optimizers = args.optimizer or list(OPTIMIZERS)
    results = run_interleaved(optimizers, args.samples, args.peers, args.decisions, args.seed, config_path=args.config,
                              gap=not args.no_gap, variant=args.variant)
    for optimizer, result in zip(optimizers, results):
        gap = ("gap not checked (--no-gap)" if result["optimality_gap_median"] is None else
               f"gap median {result['optimality_gap_median']} max {result['optimality_gap_max']}")
        print(f"planner N={result['samples']} M={result['peers']} optimizer={optimizer}: median "
              f"{result['median_ms']:.1f} ms, p95 {result['p95_ms']:.1f} ms, cholesky {result['cholesky_ms']:.2f} ms, "
              f"ratio {result['ratio_to_cholesky']:.1f}, {gap}", file=sys.stderr, flush=True)
    document = json.dumps(results[0] if len(results) == 1 else results, indent=2) + "\n"
    sys.stdout.write(document)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(document)
    return 0
