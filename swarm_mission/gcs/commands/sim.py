"""``swarm-mission sim``: a full-stack mission — sitl_stub vehicles + radio, N agents, the ground watching."""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
from pathlib import Path

from swarm_mission.config import DEFAULT_CONFIG
from swarm_mission.config.help import config_default


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "sim", help="full-stack simulated mission (sitl_stub + agents over MAVLink/UDP)",
        description="Start sitl_stub vehicles and radio, one mission agent per vehicle, watch the mission "
                    "from the ground link with a live table, stop everything at the end (also on Ctrl-C "
                    "or a crash) and write OUT/summary.json (the fast simulator's fields plus per-vehicle "
                    "agent reports) and OUT/mission.rrd when the agents recorded. With no arguments: "
                    "Case 1, 5 vehicles, into ./runs/<timestamp>/.")
    parser.add_argument("config", nargs="?", default=str(DEFAULT_CONFIG),
                        help=f"mission TOML (default {DEFAULT_CONFIG.relative_to(DEFAULT_CONFIG.parents[1])})")
    parser.add_argument("--vehicles", "-n", type=int, metavar="N", help=f"swarm size (default: the config's sitl.vehicles if > 0, else its "
                             f"{config_default('mission.robots')})")
    parser.add_argument("--speedup", type=float, metavar="X", help=f"sim time per wall second (default: {config_default('sitl.speedup')})")
    parser.add_argument("--out", metavar="DIR", help="run folder (default ./runs/<timestamp>)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key for the stub and every agent (repeatable)")
    parser.add_argument("--in-process", action="store_true",
                        help="run the agents as tasks of one process (big swarms) instead of one process each")
    parser.add_argument("--force", action="store_true",
                        help="start a swarm past this host's limit of agent processes per core anyway "
                             "(docs/cli.md, 'How big a swarm this host can start')")
    parser.add_argument("--base-port", type=int, metavar="P",
                        help=f"the stub's first port (default: {config_default('sitl.base_port')}; "
                             "another range is reserved if it is busy)")
    parser.add_argument("--ground", metavar="HOST:PORT",
                        help=f"where the stub also sends ground traffic, e.g. a QGC (default: "
                             f"{config_default('sitl.ground_url')}; the next free one, printed, while another "
                             "sim run holds it; '' none)")
    parser.add_argument("--timeout", type=float, metavar="S", help="wall-clock limit (default from T_max and speedup)")
    parser.add_argument("--no-display", action="store_true", help="no live table, a line per event instead")
    parser.add_argument("--rerun", metavar="spawn|connect[=URL]",
                        help="also stream the agents' recordings live to a Rerun viewer (the entities and blueprint "
                             "of OUT/mission.rrd, which is still written): spawn one, or connect to one on "
                             "127.0.0.1 (default URL rerun+http://127.0.0.1:9876/proxy)")
    parser.add_argument("--lockstep", action=argparse.BooleanOptionalAction, default=None,
                        help="hold the sim clock while an agent decides, so planning takes no simulated time "
                             f"(default: {config_default('sitl.lockstep')}); --no-lockstep: the planning "
                             "hover shows, as on real "
                             "hardware, and grows with the speedup and the host's load")
    parser.add_argument("--autopilot", choices=("stub", "ardupilot"),
                        help="the vehicles: sitl-stub, or N ArduPilot SITL instances behind payload relays "
                             f"(default: {config_default('sitl.autopilot')}; docs/sitl.md)")
    parser.add_argument("--ardupilot-bin", metavar="PATH",
                        help=f"the ArduCopter SITL binary for --autopilot ardupilot (default: {config_default('sitl.ardupilot_bin')})")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarm_mission.gcs.errors import UserError
    from swarm_mission.gcs.commands.fastsim import live_viewer_url
    from swarm_mission.gcs.orchestrator import Mission, MissionError, SimRequest

    if args.vehicles is not None and not 1 <= args.vehicles <= 250:
        raise UserError("--vehicles must be in 1..250")
    if args.speedup is not None and not (math.isfinite(args.speedup) and args.speedup > 0):
        raise UserError(f"--speedup {args.speedup:g}: must be a finite number > 0")
    overrides = list(args.overrides)
    if args.lockstep is not None:
        overrides.append(f"sitl.lockstep={'true' if args.lockstep else 'false'}")
    if args.autopilot is not None:
        overrides.append(f"sitl.autopilot={args.autopilot}")
    if args.ardupilot_bin is not None:
        overrides.append(f"sitl.ardupilot_bin={args.ardupilot_bin}")
    request = SimRequest(config_path=Path(args.config), overrides=overrides, vehicles=args.vehicles,
                         speedup=args.speedup, out_dir=Path(args.out) if args.out else None,
                         in_process=args.in_process, base_port=args.base_port, ground_url=args.ground,
                         wall_timeout_s=args.timeout)
    mission = Mission(request)
    _check_host(mission, args.force)
    request.live_url = live_viewer_url(args.rerun)  # a viewer is spawned only for a run that starts
    if mission.config.sitl.autopilot == "ardupilot":
        check_ardupilot_binary(mission.config.sitl.ardupilot_bin,
                               "--ardupilot-bin" if args.ardupilot_bin is not None else "sitl.ardupilot_bin")
    fresh_run_dir = not mission.run_dir.exists()
    live = not args.no_display and sys.stdout.isatty()
    ardupilot = mission.config.sitl.autopilot == "ardupilot"
    pace = "ArduPilot SITL, no lockstep" if ardupilot else ("lockstep" if mission.config.sitl.lockstep else "no lockstep")
    try:
        mission.claim_ground()
    except ValueError as exc:
        raise UserError(f"--ground: {exc}") from None
    print(f"sim: {mission.config.name}, {mission.config.planner.variant} (optimizer "
          f"{mission.config.planner.optimizer}), {mission.vehicles} vehicles, speedup {mission.speedup:g} ({pace}), "
          f"{'agents in one process' if args.in_process else 'one process per agent'} -> {mission.run_dir}",
          flush=True)
    where = mission.ground.url or "nowhere (--ground '')"
    moved = f" -- {mission.notes[-1]}" if mission.ground.moved else ""
    print(f"sim: ground traffic (vehicles 1..{mission.vehicles}) to {where}{moved}", flush=True)
    if request.live_url:
        print(f"sim: streaming the recording live to {request.live_url}", flush=True)
    try:
        summary = _run_live(mission) if live else mission.run(on_tick=_EventLines())
    except MissionError as exc:
        if fresh_run_dir:
            remove_if_empty(mission.run_dir)  # a start that failed before anything was written leaves nothing
        raise UserError(str(exc)) from None
    _report(summary, mission)
    from swarm_mission.gcs.sim_report import exit_status

    return exit_status(summary)  # docs/cli.md: 1 for a failure, an agent crashed, unsuccessful or unreported


def _check_host(mission, force: bool) -> None:
    """A swarm larger than this host can start: one line before anything starts, refused past the limit unless forced."""
    from swarm_mission.gcs.errors import UserError
    from swarm_mission.gcs.host_capacity import capacity_check

    verdict = capacity_check(mission.vehicles, mission.req.in_process, mission.speedup)
    if verdict is None:
        return
    level, line = verdict
    if level == "refuse" and not force:
        raise UserError(line)
    print(f"sim: {line}", file=sys.stderr, flush=True)


def check_ardupilot_binary(binary: str, option: str) -> None:
    """The ArduCopter SITL binary must be a file this user may run; one line naming ``option`` if not."""
    from swarm_mission.gcs.errors import UserError

    if not binary:
        return  # the backend says what to give
    path = Path(binary).expanduser()
    if not path.exists():
        raise UserError(f"{option} {binary}: no such file")
    if not path.is_file():
        raise UserError(f"{option} {binary}: not a file (the ArduCopter SITL binary, e.g. build/sitl/bin/arducopter)")
    if not os.access(path, os.X_OK):
        raise UserError(f"{option} {binary}: not executable (the ArduCopter SITL binary, e.g. build/sitl/bin/arducopter)")


def remove_if_empty(folder: Path) -> None:
    """Remove ``folder`` if it holds no file at all (empty subfolders included)."""
    if folder.is_dir() and not any(p.is_file() for p in folder.rglob("*")):
        shutil.rmtree(folder, ignore_errors=True)


def _run_live(mission) -> dict:
    from rich.console import Group
    from rich.live import Live
    from rich.text import Text

    from swarm_mission.gcs.display import mission_table

    def render():
        t = mission.mission_time()
        rows = mission.vehicle_rows()
        shared = sum(r["samples_peer"] for r in rows)
        own = sum(r["samples_own"] for r in rows)
        found = mission.fleet.first_detection
        head = (f"mission time {'-' if t is None else f'{t:.1f}'} s (T_max {mission.config.mission.t_max:g} s)   "
                f"sim {mission.sim_time:.1f} s at {mission.speedup:g}x   samples taken {own}, shared {shared}   "
                + (f"source found by vehicle {found[0]}" if found else "searching"))
        notes = "\n".join(mission.notes[-3:])
        return Group(Text(head), mission_table(rows, f"{mission.config.name}: {mission.vehicles} vehicles"),
                     Text(notes, style="red"))

    with Live(render(), refresh_per_second=4, transient=False) as live:
        return mission.run(on_tick=lambda m: live.update(render()))


class _EventLines:
    """Without a terminal: one line when a vehicle's state changes, a crash, the first detection.

    Each line is stamped with when it happened (the vehicle's clock of the message that showed it,
    the detector's own reading), not when it was polled, and the lines of one poll are printed in
    that order: the detection comes before the RTL it causes.
    """

    def __init__(self):
        self.seen: dict[int, str] = {}
        self.notes = 0
        self.found = False

    def __call__(self, mission) -> None:
        events = []  # (sim s or None, text)
        for r in mission.vehicle_rows():
            state = f"{r['state']} / {r['mode']}{' armed' if r['armed'] else ''}"
            if self.seen.get(r["sysid"]) != state:
                self.seen[r["sysid"]] = state
                events.append((r["sim_s"], f"vehicle {r['sysid']}: {state}"))
        if mission.fleet.first_detection and not self.found:
            self.found = True
            sysid, at = mission.fleet.first_detection
            events.append((mission.sim_of(sysid, at), f"vehicle {sysid}'s detector sees the source"))
        for note in mission.notes[self.notes:]:
            events.append((mission.sim_time, note))
        self.notes = len(mission.notes)
        for at, text in sorted(events, key=lambda e: mission.sim_time if e[0] is None else e[0]):
            print(f"{event_stamp(mission, at)} {text}", flush=True)


def event_stamp(mission, sim_s: float | None) -> str:
    """Each stamp names its clock: ``[mission   12.3 s]`` from the swarm's start (as t_found), the
    sim clock ``[sim   4.1 s]`` before it."""
    sim_s = mission.sim_time if sim_s is None else sim_s
    t = mission.mission_time_at(sim_s)
    return f"[sim {sim_s:7.1f} s]" if t is None or t < 0 else f"[mission {t:7.1f} s]"


def _report(s: dict, mission) -> None:
    from swarm_mission.gcs.sim_report import report_lines

    for line in report_lines(s, mission.run_dir / "summary.json"):
        print(line)
