"""``swarm-mission fastsim``: one mission in the fast (discrete-event, MAVLink-free) simulator."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from swarm_mission.config import VARIANTS, ConfigError, load_config
from swarm_mission.gcs.help_text import METRIC_LEGEND


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "fastsim", help="run one mission in the fast simulator",
        description="Run one Bayes-Swarm (or baseline) mission in the fast simulator; print a one-line summary "
                    "and, once, what its figures mean. " + METRIC_LEGEND + " (docs/experiments.md).")
    parser.add_argument("config", help="mission TOML file (e.g. configs/case1.toml)")
    parser.add_argument("--robots", type=int, help="swarm size (overrides mission.robots)")
    parser.add_argument("--variant", choices=VARIANTS, help="overrides planner.variant")
    parser.add_argument("--seed", type=int, help="overrides mission.seed")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override any config key, VALUE in TOML syntax (repeatable)")
    parser.add_argument("--json", dest="json_path", metavar="PATH", help="write the full result as JSON")
    parser.add_argument("--mapping", choices=("swarm", "finder", "none"), default="swarm",
                        help="whose models to score for δ at the end (default: every robot's)")
    parser.add_argument("--no-paths", action="store_true", help="leave per-robot paths out of the JSON")
    parser.add_argument("--rrd", metavar="PATH",
                        help="record the mission for the Rerun viewer (rerun-sdk 0.41; docs/recordings.md)")
    parser.add_argument("--rerun", metavar="spawn|connect[=URL]",
                        help="with --rrd: also stream the mission live to a Rerun viewer (the same entities and "
                             "blueprint): spawn one, or connect to one on 127.0.0.1 (default URL "
                             "rerun+http://127.0.0.1:9876/proxy)")
    parser.add_argument("--rrd-gp-every", type=int, default=1, metavar="K",
                        help="with --rrd: log each robot's GP mean/std images every K-th replan (default 1)")
    parser.set_defaults(func=run, observer_factory=rerun_observer)


def rerun_observer(args, config):
    """The --rrd observer (rerun is imported only when asked for)."""
    live = getattr(args, "rerun", None)
    if not getattr(args, "rrd", None):
        if live:
            from swarm_mission.gcs.errors import UserError

            raise UserError("--rerun streams beside the recording file: give --rrd PATH too")
        return None
    from swarm_mission.observe.rerun_observer import RerunObserver, new_recording_id

    return RerunObserver(args.rrd, recording_id=new_recording_id(config.name), gp_every=args.rrd_gp_every,
                         log_wall_time=False, live_url=live_viewer_url(live))


def live_viewer_url(spec: str | None) -> str | None:
    """--rerun's gRPC URL (a viewer spawned first for ``spawn``), or None: no --rerun, or no viewer
    to stream to (said in one line on stderr; the mission runs without). A bad value is a user error."""
    if not spec:
        return None
    from swarm_mission.gcs.errors import UserError
    from swarm_mission.observe.live import LiveViewError, parse_live, start_viewer

    try:
        url, why_not = start_viewer(*parse_live(spec))
    except LiveViewError as exc:
        raise UserError(str(exc)) from None
    if why_not:
        print(f"swarm-mission: {why_not}", file=sys.stderr, flush=True)
    return url


def option_overrides(args) -> dict[str, str]:
    """{config override: the option that asked for it}, e.g. {"mission.robots=0": "--robots 0"}."""
    options = {}
    for option, key, value in (("--robots", "mission.robots", args.robots), ("--variant", "planner.variant", args.variant),
                               ("--seed", "mission.seed", args.seed)):
        if value is not None:
            options[f"{key}={value}"] = f"{option} {value}"
    return options


def mission_overrides(args) -> list[str]:
    return list(args.overrides) + list(option_overrides(args))


def load_with_options(path, overrides: list[str], options: dict[str, str]):
    """``load_config``; a value refused that came from a command option is blamed on that option
    (``--robots 0: mission.robots: must be >= 1``), not on the ``--set`` it became."""
    try:
        return load_config(path, overrides)
    except ConfigError as exc:
        option = options.get(exc.source.removeprefix("--set ")) if exc.source.startswith("--set ") else None
        if option is None:
            raise
        raise ConfigError(option, exc.key, exc.message) from None


def run(args: argparse.Namespace) -> int:
    from swarm_mission.sim.engine import simulate

    config = load_with_options(args.config, mission_overrides(args), option_overrides(args))
    # Hook for a later --rrd PATH: a command option that sets observer_factory(args, config).
    observer = args.observer_factory(args, config) if getattr(args, "observer_factory", None) else None
    started = time.perf_counter()
    result = simulate(config, observer=observer, clock=time.perf_counter, mapping=args.mapping)
    result.wall_s = time.perf_counter() - started
    print(f"{result.one_line()}; wall {result.wall_s:.1f} s")
    print(f"  ({METRIC_LEGEND})")
    if args.json_path:
        path = Path(args.json_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result.to_dict(with_paths=not args.no_paths), indent=1))
        print(f"wrote {path}", file=sys.stderr)
    if getattr(args, "rrd", None):
        live = f"; streamed live to {observer.live_url}" if getattr(observer, "live_url", None) else ""
        lost = getattr(getattr(getattr(observer, "stream", None), "live", None), "lost", None)
        live += f" (the live stream stopped: {lost})" if live and lost else ""
        print(f"wrote {args.rrd} (open with: rerun {args.rrd}){live}", file=sys.stderr)
    return 0
