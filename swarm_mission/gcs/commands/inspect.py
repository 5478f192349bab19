"""``swarm-mission inspect``: what happened in a recorded mission, read back from its ``.rrd``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "inspect", help="report what happened in a recorded mission (.rrd)",
        description="Read a mission recording back with the Rerun SDK and report the vehicles, the duration, "
                    "whether and by whom the source was found, samples and decisions per vehicle and the "
                    "event log. PATH: an .rrd file, or a run folder with mission.rrd (else its per-agent "
                    "*.rrd files are read together) and optionally summary.json.")
    parser.add_argument("path", metavar="PATH", help="an .rrd file or a run folder")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--events", type=int, default=40, metavar="N",
                        help="show at most the last N events in the table (default 40; --json has all)")
    parser.add_argument("--png", metavar="OUT", help="also draw the mission (field, paths, samples, source) to OUT")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarm_mission.gcs.errors import UserError
    from swarm_mission.observe.rrd_reader import Recording, mission_report, recording_files

    try:
        files = recording_files(args.path)
        report = mission_report(Recording(files))
    except (FileNotFoundError, ValueError) as exc:
        raise UserError(str(exc)) from None
    data = report.to_dict()
    if args.png:
        from swarm_mission.observe.snapshot import render_mission

        print(f"wrote {render_mission(files, args.png)}", file=sys.stderr)
    summary = Path(args.path) / "summary.json"
    if summary.is_file():
        data["summary"] = json.loads(summary.read_text())
    if args.json:
        json.dump(data, sys.stdout, indent=1)
        print()
        return 0
    print_report(data, max_events=args.events)
    return 0


def print_report(data: dict, *, max_events: int = 40) -> None:
    from rich.console import Console
    from rich.table import Table

    from swarm_mission.observe.rerun_layout import T_FOUND_DEFINITION

    console = Console()
    mission = data.get("mission") or {}
    name = mission.get("config", "mission")
    title = f"{name}: {len(data['vehicles'])} vehicles"
    if mission.get("variant"):
        title += f", {mission['variant']}, seed {mission.get('seed')}"
    console.print(f"[bold]{title}[/bold]  (recording {data['recording_id']}, {len(data['files'])} file(s))")
    duration = data["duration_s"]
    console.print(f"mission time: {data['t_start']:.1f} → {data['t_end']:.1f} s ({duration:.1f} s)"
                  if duration is not None else "mission time: no timed data")
    clock = data.get("clock") or {}
    if clock:
        console.print(clock_line(clock))
    if data["found"]:
        where = data.get("found_position")
        at = f" at ({where[0]:.3f}, {where[1]:.3f})" if where else ""
        console.print(f"[green]FOUND[/green] by vehicle {data['finder']} at t={data['t_found']:.2f} s{at}")
        console.print(f"({T_FOUND_DEFINITION})")
    elif (data.get("result") or {}).get("interrupted"):
        console.print("[yellow]interrupted[/yellow] before the source was found")
    else:
        console.print("[yellow]source NOT found[/yellow]")
    result = data.get("result") or {}
    metrics = [f"{label} = {result[key]:{fmt}}{unit}" for key, label, fmt, unit in (
        ("tau", "τ", ".3f", ""), ("mapping_rmse", "δ", ".4f", ""), ("decisions", "decisions", "d", ""),
        ("planning_ms_median", "planning median", ".1f", " ms")) if result.get(key) is not None]
    if metrics:
        console.print("; ".join(metrics) + ("  (the swarm's, as summary.json)" if "finder" in result else ""))

    table = Table(title="vehicles")
    for column in ("vehicle", "samples", "decisions", "GP images", "path points", "final position"):
        table.add_column(column, justify="right")
    for v in data["per_vehicle"]:
        final = v["final_position"]
        table.add_row(str(v["vehicle"]), str(v["samples"]), str(v["decisions"]), str(v["gp_images"]),
                      str(v["path_points"]), f"({final[0]:.2f}, {final[1]:.2f})" if final else "-")
    console.print(table)

    events = data["events"]
    shown = events[-max_events:] if max_events > 0 else []
    log = Table(title=f"events ({len(shown)} of {len(events)})")
    for column in ("t (s)", "level", "vehicle", "kind", "text"):
        log.add_column(column)
    for e in shown:
        log.add_row(f"{e['t']:.2f}", e["level"], "-" if e["vehicle"] is None else str(e["vehicle"]),
                    e["kind"] or "-", e["text"])
    console.print(log)
    if not data["has_truth"]:
        console.print("(no ground truth in this recording)")


def clock_line(clock: dict) -> str:
    """What clock the times are on (``rrd_reader.clock_info`` as JSON: offsets keyed by strings)."""
    reference = clock.get("reference") or "reference not recorded"
    pairs = sorted((int(v), s) for v, s in (clock.get("offsets") or {}).items())
    offsets = ", ".join(f"v{v} {s:+.3f} s" for v, s in pairs)
    how = "applied at the merge" if clock.get("applied") else "added when read (an older merge)"
    line = f"clock: the swarm's mission clock via {reference}; offsets {how}: {offsets or 'none'}"
    if clock.get("own_clock"):
        line += f"; on their own clock (no offset known): {', '.join(f'v{v}' for v in clock['own_clock'])}"
    return line
