"""``swarm-mission experiment {table1,scaling}``: the paper's experiments as mission sweeps."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from swarm_mission.config import VARIANTS
from swarm_mission.config.schema import OPTIMIZERS


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError("sizes must be integers >= 1")
    return sizes


def _size_seeds(text: str) -> dict[int, int]:
    """``100=2,50=3``: seeds per swarm size where it differs from --seeds."""
    result = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        size, sep, count = part.partition("=")
        try:
            if not sep:
                raise ValueError
            result[int(size)] = int(count)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected SIZE=SEEDS[,SIZE=SEEDS...], got {text!r}") from None
        if result[int(size)] < 1:
            raise argparse.ArgumentTypeError("seeds must be >= 1")
    return result


def _names(allowed):
    def parse(text: str) -> list[str]:
        names = [part.strip() for part in text.split(",") if part.strip()]
        bad = [n for n in names if n not in allowed]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"unknown {', '.join(bad) or 'empty list'} (known: {', '.join(allowed)})")
        return names
    return parse


def _row_names(text: str) -> list[str]:
    from swarm_mission.sim.experiments import ROW_NAMES  # only when asked: the simulator is a slow import

    return _names(ROW_NAMES)(text)


def _common(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument("--seeds", type=int, default=10, help="seeds per cell (default 10)")
    parser.add_argument("--out", default=default_out, help=f"output folder (default {default_out})")
    parser.add_argument("--workers", type=int, default=1, help="processes in the local pool (default 1: in-process)")
    parser.add_argument("--dask", metavar="ADDRESS",
                        help="run the missions on this Dask scheduler, e.g. tcp://127.0.0.1:8786 (default: none)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key in every mission (repeatable)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures (default: draw them)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar (default: a progress bar)")


def register(subparsers) -> None:
    parser = subparsers.add_parser("experiment", help="reproduce the paper's experiments (sweeps)",
                                   description="Reproduce the paper's experiments over many seeds.")
    which = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)

    table1 = which.add_parser("table1", help="Table 1: both cases x the five variants, 5 robots")
    _common(table1, "runs/table1")
    table1.add_argument("--configs", default="configs",
                        help="folder holding case1.toml and case2.toml (default configs)")
    table1.add_argument("--robots", type=int, default=5, metavar="N", help="swarm size (default 5, the paper's)")
    table1.add_argument("--cases", type=_names(("case1", "case2")), default=["case1", "case2"], metavar="LIST",
                        help="comma-separated cases (default case1,case2)")
    table1.add_argument("--variants", type=_names(VARIANTS), default=list(VARIANTS), metavar="LIST",
                        help=f"comma-separated planner variants (default all: {','.join(VARIANTS)})")
    table1.add_argument("--no-sensitivity", action="store_true",
                        help="only the paper's variants (no global-optimizer, escape, noise-floor and estimated-L rows)")
    table1.add_argument("--rows", type=_row_names, metavar="LIST",
                        help="only these rows, by name (e.g. bayes-swarm,bayes-swarm/algorithm1-escape; "
                             "default: as --variants and --no-sensitivity say)")
    table1.set_defaults(func=run_table1)

    scaling = which.add_parser("scaling", help="Case 2: tau, delta and planning time vs swarm size")
    _common(scaling, "runs/scaling")
    scaling.add_argument("--sizes", type=_sizes, default=[2, 5, 10, 20, 50, 100], metavar="LIST",
                         help="comma-separated swarm sizes (default 2,5,10,20,50,100)")
    scaling.add_argument("--config", default="configs/case2.toml", help="mission TOML (default configs/case2.toml)")
    scaling.add_argument("--mapping-robots", type=int, default=10,
                         help="score this many robots' models for the swarm δ (evenly spread; default 10)")
    scaling.add_argument("--optimizers", type=_names(OPTIMIZERS), default=["algorithm1", "global"],
                         help="one curve per planner.optimizer (default: algorithm1,global)")
    scaling.add_argument("--seeds-at", type=_size_seeds, default={}, metavar="SIZE=K,...",
                         help="seeds for some sizes instead of --seeds (e.g. 100=2)")
    scaling.set_defaults(func=run_scaling)


def _command_line() -> str:
    return "swarm-mission " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _provenance() -> dict:
    """The commit (with "+changes" for a dirty tree) and the UTC date the results record."""
    from datetime import datetime, timezone

    from swarm_mission.bench.consistency_bench import _commit

    return {"commit": _commit(), "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def run_table1(args) -> int:
    from swarm_mission.sim.experiments import run_table1 as table1
    from swarm_mission.sim.sweep import make_executor

    with make_executor(args.workers, args.dask) as executor:
        cells = table1(executor, out=Path(args.out), seeds=args.seeds, config_dir=args.configs, robots=args.robots,
                       cases=args.cases, variants=args.variants, overrides=args.overrides,
                       progress=not args.quiet, plots=not args.no_plots, command=_command_line(),
                       sensitivity=not args.no_sensitivity, row_names=args.rows, **_provenance())
    print((Path(args.out) / "table1.md").read_text())
    print(f"wrote {args.out}/results.csv, table1.md, table1.json{'' if args.no_plots else ' and PNG plots'} "
          f"({len(cells)} cells)")
    return 0


def run_scaling(args) -> int:
    from swarm_mission.sim.experiments import run_scaling as scaling
    from swarm_mission.sim.sweep import make_executor

    with make_executor(args.workers, args.dask) as executor:
        scaling(executor, out=Path(args.out), sizes=args.sizes, seeds=args.seeds, config_path=args.config,
                overrides=args.overrides, mapping_robots=args.mapping_robots, progress=not args.quiet,
                plots=not args.no_plots, command=_command_line(), optimizers=args.optimizers,
                seeds_at=args.seeds_at, **_provenance())
    print((Path(args.out) / "scaling.md").read_text())
    print(f"wrote {args.out}/scaling.csv, scaling.md, scaling.json{'' if args.no_plots else ', scaling_*.png'}")
    return 0
