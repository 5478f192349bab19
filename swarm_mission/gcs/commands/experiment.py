"""``swarm-mission experiment {table1,scaling,worlds,perturb}``: the paper's experiments as mission sweeps,
the world suite that judges optimizers (worlds), and how stable one seed's τ is (perturb)."""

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

    worlds = which.add_parser("worlds", help="the world suite: optimizers over random source-search worlds",
                              description="Fly every optimizer over random multi-peak worlds (the source at the "
                                          "field's maximum), robot counts and seeds, plus the paper's cases and the "
                                          "drone case; report found rate, tau, decisions and stalls "
                                          "(docs/experiments.md, 'The world suite').")
    worlds.add_argument("--worlds", type=int, default=40, help="random worlds per scale (default 40)")
    worlds.add_argument("--scales", type=_names(("drone", "case2")), default=["drone"], metavar="LIST",
                        help="comma-separated world scales: drone (240 m), case2 (48 m) (default drone)")
    worlds.add_argument("--robots", type=_sizes, default=[3, 5], metavar="LIST", help="swarm sizes (default 3,5)")
    worlds.add_argument("--optimizers", type=_names(OPTIMIZERS), default=["algorithm1", "robust"], metavar="LIST",
                        help="planner.optimizer values (default algorithm1,robust)")
    worlds.add_argument("--seeds", type=_seed_list, default=[0], metavar="LIST", help="mission seeds (default 0)")
    worlds.add_argument("--named", type=_names(("case1", "case2", "case2-drone", "none")),
                        default=["case1", "case2", "case2-drone"], metavar="LIST",
                        help="named members flown as their configs are (default case1,case2,case2-drone; none)")
    worlds.add_argument("--suite-seed", type=int, default=0, help="the seed the worlds are drawn from (default 0)")
    worlds.add_argument("--abandon-after", type=int, default=30, metavar="K",
                        help="end a mission as not found once every robot has been in a stall or cycle for K "
                             "decisions (default 30; 0: fly to T_max)")
    worlds.add_argument("--workers", type=int, default=1, help="processes in the local pool (default 1: in-process)")
    worlds.add_argument("--dask", metavar="ADDRESS", help="run the missions on this Dask scheduler (default: none)")
    worlds.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key in every mission (repeatable)")
    worlds.add_argument("--json", metavar="PATH", help="write the record here")
    worlds.add_argument("--quiet", action="store_true", help="no progress bar")
    worlds.set_defaults(func=run_worlds)

    perturb = which.add_parser("perturb", help="how far each seed's tau moves when the starts move by sigma",
                               description="Fly each seed again with every start moved by N(0, sigma^2) per axis "
                                           "(the fast simulator): the floor under a per-seed comparison of two ways "
                                           "to fly (docs/performance.md, 'case2-drone, 3 vehicles').")
    perturb.add_argument("config", help="mission TOML")
    perturb.add_argument("--seeds", type=_seed_list, default=[0, 1, 2], metavar="LIST", help="e.g. 0-2 (default 0-2)")
    perturb.add_argument("--robots", type=int, default=None, metavar="N", help="swarm size (default mission.robots)")
    perturb.add_argument("--sigmas", type=_floats, default=[0.01, 0.3, 1.0], metavar="LIST",
                         help="start moves' standard deviation per axis, m (default 0.01,0.3,1)")
    perturb.add_argument("--draws", type=_draws, default=6, help="missions per seed and sigma, the first unmoved (default 6)")
    perturb.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                         help="override a config key in every mission (repeatable)")
    perturb.add_argument("--decision", type=_decision, default=None, metavar="ROBOT:K",
                         help="instead: take robot ROBOT's decision K (1 = the first after the fan) of the first "
                              "seed again with its samples moved (--shifts along its last leg, and --sigmas as "
                              "jitter, --draws each)")
    perturb.add_argument("--shifts", type=_signed_floats, default=[-0.5, -0.2, -0.1, -0.05, -0.02, 0.02, 0.05, 0.1],
                         metavar="LIST", help="with --decision: moves along the last leg, m (default -0.5..0.1)")
    perturb.add_argument("--against", metavar="RUN_DIR", default=None,
                         help="with --decision: a `swarm-mission sim --out` directory of the same mission, to "
                              "compare its decision and its samples' positions")
    perturb.add_argument("--json", metavar="PATH", help="also write the report here")
    perturb.add_argument("--quiet", action="store_true", help="no line per mission")
    perturb.set_defaults(func=run_perturb)


def _seed_list(text: str) -> list[int]:
    from swarm_mission.bench.consistency_bench import parse_seeds  # the bench's "0-4" / "0,2,5"

    try:
        return parse_seeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _draws(text: str) -> int:
    try:
        draws = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if draws < 2:
        raise argparse.ArgumentTypeError("must be >= 2 (draw 0 is the unmoved mission)")
    return draws


def _decision(text: str) -> tuple[int, int]:
    robot, sep, k = text.partition(":")
    try:
        if not sep:
            raise ValueError
        value = (int(robot), int(k))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROBOT:K (e.g. 1:1), got {text!r}") from None
    if value[0] < 1 or value[1] < 1:
        raise argparse.ArgumentTypeError("ROBOT and K must be >= 1")
    return value


def _signed_floats(text: str) -> list[float]:
    try:
        return [float(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _floats(text: str) -> list[float]:
    values = _signed_floats(text)
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError("values must be numbers >= 0")
    return values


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


def run_worlds(args) -> int:
    import json

    from swarm_mission.sim.sweep import make_executor, run_sweep
    from swarm_mission.sim.world_suite import SuiteSpec, build_record, markdown_rows, mission_specs, named_rows

    if args.worlds < 0 or args.abandon_after < 0:
        print("swarm-mission experiment worlds: --worlds and --abandon-after must be >= 0", file=sys.stderr)
        return 2
    named = tuple(n for n in args.named if n != "none")
    suite = SuiteSpec(args.worlds, tuple(args.scales), tuple(args.robots), tuple(args.optimizers), tuple(args.seeds),
                      named, args.suite_seed, args.abandon_after, tuple(args.overrides))
    specs = mission_specs(suite)
    with make_executor(args.workers, args.dask) as executor:
        results = run_sweep(specs, executor, description="worlds", progress=not args.quiet)
    record = build_record(suite, specs, results, {"command": _command_line(), **_provenance()})
    print("\n".join(markdown_rows(record)))
    if named:
        print()
        print("\n".join(named_rows(record)))
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def run_perturb(args) -> int:
    from threadpoolctl import threadpool_limits

    from swarm_mission.config import load_config
    from swarm_mission.sim.sensitivity import markdown, perturbation_rows

    robots = args.robots or load_config(args.config, args.overrides).mission.robots
    if args.decision is not None:
        return _perturb_decision(args, robots)
    with threadpool_limits(1):  # as every swarm-mission process: the literal optimizer is rounding-sensitive
        report = perturbation_rows(args.config, args.seeds, robots, args.sigmas, args.draws, args.overrides,
                                   progress=None if args.quiet else print)
    return _report(args, report, markdown)


def _report(args, report: dict, render) -> int:
    """Print a perturb report (with its command and provenance), and write it to --json."""
    import json

    report.update(command=_command_line(), **_provenance())
    print(render(report))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def _perturb_decision(args, robots: int) -> int:
    from threadpoolctl import threadpool_limits

    from swarm_mission.sim.sensitivity import decision_markdown, decision_sensitivity

    robot, k = args.decision
    if robot > robots:
        print(f"swarm-mission experiment perturb: --decision robot {robot} > the swarm's {robots} robots",
              file=sys.stderr)
        return 2
    with threadpool_limits(1):
        try:
            against = None if args.against is None else (args.against, _journal_records(args.against, robot))
            report = decision_sensitivity(args.config, args.seeds[0], robots, robot, k, args.shifts, args.sigmas,
                                          args.draws, args.overrides, against=against)
        except (ValueError, OSError) as exc:
            print(f"swarm-mission experiment perturb: {exc}", file=sys.stderr)
            return 2
    return _report(args, report, decision_markdown)


def _journal_records(run_dir: str, sysid: int) -> list[dict]:
    """A full-stack run's agent journal, its records in order (a torn line skipped, as a replay does)."""
    import json

    from swarm_mission.agent.journal import journal_path
    from swarm_mission.gcs.run_summary import agent_dir

    rows = []
    for line in journal_path(agent_dir(Path(run_dir), sysid), sysid).read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue
    return rows
