"""``swarm-mission inspect``: what happened in a recorded mission, read back from its ``.rrd``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "inspect", help="report what happened in a recorded mission (.rrd)",
        description="Read mission recordings back with the Rerun SDK and report the vehicles, the duration, "
                    "whether and by whom the source was found, samples and decisions per vehicle and the "
                    "event log. PATH: an .rrd file, or a run folder with mission.rrd (else its *.rrd files, "
                    "else its agents' agents/*/agent.rrd, read together) and optionally summary.json. "
                    "Several PATHs: files of one recording id are one mission, each other recording is "
                    "reported after it. A damaged file (a killed run's: cut off, not closed) is read as far "
                    "as it goes, with one line on stderr saying what was lost.")
    parser.add_argument("paths", nargs="+", metavar="PATH", help="an .rrd file or a run folder (one or more)")
    parser.add_argument("--json", action="store_true",
                        help="print the report as JSON (a list of reports when there are several recordings)")
    parser.add_argument("--events", type=int, default=40, metavar="N",
                        help="show at most the last N events in the table (default 40; --json has all)")
    parser.add_argument("--png", metavar="OUT", help="also draw the mission (field, paths, samples, source) to OUT "
                                                     "(several recordings: OUT, then OUT-2, OUT-3, ...)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarm_mission.gcs.errors import UserError
    from swarm_mission.observe.rrd_reader import mission_report, read_recordings

    try:
        targets = [(Path(p), resolve(p)) for p in args.paths]
    except (FileNotFoundError, ValueError) as exc:
        raise UserError(str(exc)) from None
    read = read_recordings([f for _, (files, _) in targets for f in files])
    for folder, (files, fallback) in targets:  # a run folder whose mission.rrd is unreadable: its agents' files
        if fallback and all(str(f) in read.unreadable for f in files):
            note = read.unreadable.pop(str(files[0]))
            print(f"inspect: {note}; reading the agents' files instead", file=sys.stderr)
            more = read_recordings(fallback)
            read.recordings += more.recordings
            read.unreadable.update(more.unreadable)
    reasons = list(read.unreadable.values())
    if not read.recordings:  # nothing to report: the last reason is the error line
        for why in reasons[:-1]:
            print(f"inspect: {why}", file=sys.stderr)
        raise UserError(reasons[-1] if reasons else "no recording files given")
    for why in reasons:
        print(f"inspect: {why}", file=sys.stderr)
    reports = []
    for recording in read.recordings:
        for path, lost in recording.lost.items():
            print(f"inspect: warning: {path}: damaged, read as far as it goes: {lost}", file=sys.stderr)
        data = mission_report(recording).to_dict()
        summary = summary_of(recording.paths, [folder for folder, _ in targets if folder.is_dir()])
        if summary is not None:
            data["summary"] = summary
        reports.append((recording, data))
    if args.png:
        from swarm_mission.observe.snapshot import render_mission

        for i, (recording, _) in enumerate(reports):
            out = Path(args.png) if i == 0 else Path(args.png).with_stem(f"{Path(args.png).stem}-{i + 1}")
            print(f"wrote {render_mission(recording, out)}", file=sys.stderr)
    if args.json:
        json.dump(reports[0][1] if len(reports) == 1 else [data for _, data in reports], sys.stdout, indent=1)
        print()
        return 0
    for i, (_, data) in enumerate(reports):
        if i:
            print()
        print_report(data, max_events=args.events)
    return 0


def resolve(path: str) -> tuple[list[Path], list[Path]]:
    """(files to read, fallback): a run folder's mission.rrd comes with its agents' files to read
    if it is unreadable (a merge that never finished)."""
    from swarm_mission.observe.rrd_reader import agent_files, recording_files

    files = recording_files(path)
    folder = Path(path)
    fallback = agent_files(folder) if folder.is_dir() and files == [folder / "mission.rrd"] else []
    return files, fallback


def summary_of(files, folders: list[Path]) -> dict | None:
    """The summary.json of the run folder (given as a PATH) that holds ``files``, if any."""
    for folder in folders:
        summary = folder / "summary.json"
        if summary.is_file() and all(folder.resolve() in Path(f).resolve().parents for f in files):
            try:
                return json.loads(summary.read_text())
            except (OSError, ValueError):
                print(f"inspect: {summary}: not readable JSON; left out", file=sys.stderr)
    return None


def print_report(data: dict, *, max_events: int = 40) -> None:
    from rich.console import Console
    from rich.table import Table

    from swarm_mission.observe.rerun_layout import T_FOUND_DEFINITION

    class PipeConsole(Console):
        def on_broken_pipe(self) -> None:  # the CLI's quiet exit for a closed pipe (gcs.cli), not rich's
            raise BrokenPipeError

    console = PipeConsole()
    mission = data.get("mission") or {}
    name = mission.get("config", "mission")
    title = f"{name}: {len(data['vehicles'])} vehicles"
    if mission.get("variant"):
        title += f", {mission['variant']}" + (f", seed {mission['seed']}" if mission.get("seed") is not None else "")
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
        by = f" by vehicle {data['finder']}" if data.get("finder") is not None else ""
        when = f" at t={data['t_found']:.2f} s" if data.get("t_found") is not None else ""
        console.print(f"[green]FOUND[/green]{by}{when}{at}")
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
    from swarm_mission.gcs.planning_hover import hover_lines

    for line in hover_lines(data.get("summary")):  # without lockstep: what planning cost in flight time
        console.print(line)

    table = Table(title="vehicles")
    # the last position the recording holds: an agent logs its own through the return and landing;
    # sim's mission.rrd goes on with the ground's fixes after an agent's last (one that stopped early)
    for column in ("vehicle", "samples", "decisions", "GP images", "path points", "last logged position"):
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
