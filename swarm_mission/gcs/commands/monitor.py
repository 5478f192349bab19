"""``swarm-mission monitor``: a live table of every vehicle on a MAVLink link."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import time

DEFAULT_URL = "udpin:0.0.0.0:14550"


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "monitor", help="live table of the vehicles on a MAVLink link",
        description="Listen on a MAVLink link and show every vehicle: ArduCopter mode, armed, position "
                    "(and arena x/y with --config), battery, heartbeat age, the agents' mission state "
                    "(NAMED_VALUE_INT MSTATE, when it reaches the ground) and the latest STATUSTEXT. "
                    "Telemetry streams are requested on this link only (the agents' links keep theirs).")
    parser.add_argument("--connect", default=DEFAULT_URL, metavar="URL",
                        help=f"MAVLink link (pymavlink or MAVSDK URL; default {DEFAULT_URL}; "
                             "udpout:127.0.0.1:PORT to the stub's ground socket works beside QGC)")
    parser.add_argument("--config", metavar="CONFIG", help="mission TOML: adds arena x/y (its [geo] origin)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key (repeatable)")
    parser.add_argument("--once", action="store_true", help="listen for --wait seconds, print the table once, exit")
    parser.add_argument("--wait", type=float, default=3.0, metavar="S", help="listening window of --once (default 3 s)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop the live table after S seconds")
    parser.add_argument("--every", type=float, default=1.0, metavar="S",
                        help="when stdout is not a terminal: print the vehicles as plain lines every S seconds "
                             "(default 1)")
    parser.add_argument("--json", action="store_true", help="with --once: print the vehicles as JSON instead")
    parser.add_argument("--rate", type=float, default=2.0, metavar="HZ",
                        help="position/battery stream rate to request (vehicle clock Hz, default 2)")
    from swarm_mission.gcs.signing_options import add_signing_options

    add_signing_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.live import Live

    from swarm_mission.gcs.errors import UserError
    from swarm_mission.gcs.signing_options import signing_key
    from swarm_mission.protocol.signing import SigningKeyError
    from swarm_mission.gcs.display import fleet_table
    from swarm_mission.gcs.groundlink import Fleet, FleetWatcher, GroundLink

    frame = config = None
    fleet_kw = {}
    if args.config:
        from swarm_mission.config import load_config
        from swarm_mission.geo import arena_frame

        config = load_config(args.config, args.overrides)
        frame = arena_frame(config.geo.origin_lat, config.geo.origin_lon, config.geo.origin_alt)
        fleet_kw = {"signal_name": config.sitl.signal_name, "detector_name": config.sitl.detector_name}
    try:
        key = signing_key(args)
        if key is None and config is not None and config.security.enabled:
            key = config.security.key()  # the mission's own key, when its config is given
        link = GroundLink(args.connect, key=key, accept_unsigned=args.accept_unsigned)
    except (OSError, SigningKeyError) as exc:
        raise UserError(str(exc)) from None
    fleet = Fleet(frame, **fleet_kw)
    watcher = FleetWatcher(link, fleet, args.rate)
    title = f"vehicles on {args.connect}"
    with link:
        if args.once:
            watcher.run_for(args.wait)
            if not fleet.vehicles:
                raise UserError(f"no vehicle heard on {args.connect} within {args.wait:g} s")
            if args.json:
                now = time.monotonic()
                print(json.dumps([v.as_dict(now) for v in fleet.sorted()], indent=1))
            else:
                # piped output gets the whole table, not an 80-column squeeze
                Console(width=None if sys.stdout.isatty() else 200).print(
                    fleet_table(fleet, title, arena=frame is not None))
            return 0
        end = None if args.duration is None else time.monotonic() + args.duration
        with _terminated_raises():
            try:
                if not sys.stdout.isatty():  # a file or a pipe: plain lines, flushed, nothing squeezed
                    return _plain_lines(watcher, fleet, end, args.every, arena=frame is not None)
                with Live(fleet_table(fleet, title, arena=frame is not None), refresh_per_second=4) as live:
                    while end is None or time.monotonic() < end:
                        watcher.run_for(0.25 if end is None else min(0.25, max(0.0, end - time.monotonic())))
                        live.update(fleet_table(fleet, title, arena=frame is not None))
            except _Terminated:
                return EXIT_TERMINATED
    return 0


EXIT_TERMINATED = 143  # 128 + SIGTERM, as a process that signal ends; after a clean stop (output flushed, link closed)


class _Terminated(Exception):
    pass


@contextlib.contextmanager
def _terminated_raises():
    """SIGTERM ends the monitor as its normal stop does (the link closed, what was printed flushed)."""
    def handler(signum, frame):
        raise _Terminated

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: the caller keeps its own handling
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _plain_lines(watcher, fleet, end: float | None, every: float, arena: bool) -> int:
    """Every ``every`` seconds (and once more at ``end``) one line per vehicle, flushed at once."""
    from swarm_mission.gcs.display import fleet_lines

    every = max(0.1, every)
    started = time.monotonic()
    due = started + every
    while True:
        now = time.monotonic()
        stop = end is not None and now >= end
        if now >= due or stop:
            for line in fleet_lines(fleet, now - started, arena=arena, now=now):
                print(line)
            sys.stdout.flush()
            due = max(due + every, now + every / 2)
        if stop:
            return 0
        limit = due if end is None else min(due, end)
        watcher.run_for(min(0.25, max(0.0, limit - time.monotonic())))

