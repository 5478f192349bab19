"""The mission's Rerun recording: one id for all agents, their files merged into ``mission.rrd``.

Each agent writes ``agents/<sysid>/agent.rrd`` under the run's shared recording id (in-process
agents through ``observe.rerun_observer.RerunObserver``; agent processes when their command
takes ``--rrd``); afterwards ``observe.rrd_merge.merge_recordings`` combines them, moves each
agent's rows onto the swarm's mission clock (summary.json's per-vehicle mission starts on its
``clock_reference``) and adds the ground truth, which only the orchestrator may know.
"""

from __future__ import annotations

from pathlib import Path

from .run_summary import agent_dir

AGENT_RRD = "agent.rrd"


def agent_rrd(run_dir: Path, sysid: int) -> Path:
    return agent_dir(run_dir, sysid) / AGENT_RRD


def new_recording_id(name: str) -> str:
    from swarm_mission.observe.rerun_observer import new_recording_id as make

    return make(name)


def agent_command_options() -> set[str]:
    """The long options ``swarm-mission agent`` takes (so the orchestrator passes only those)."""
    from swarm_mission.gcs.cli import build_parser

    parser = build_parser()
    for action in parser._subparsers._group_actions:  # argparse keeps subparsers here
        agent = action.choices.get("agent")
        if agent is not None:
            return {opt for a in agent._actions for opt in a.option_strings}
    return set()


def merge_agent_recordings(run_dir: Path, sysids, config=None, events=(), summary: dict | None = None,
                           positions=None) -> tuple[Path | None, str]:
    """Merge whatever agent recordings exist into ``run_dir/mission.rrd``: (path or None, a note).
    ``events``: (mission time, text, vehicle) the ground station adds to the event log.
    ``positions``: {vehicle: [(mission time, x, y)]} the ground heard: each vehicle's positions
    go on past the last one its agent logged (the return and the landing).
    ``summary``: summary.json's content: the swarm's figures, its clock reference and each agent's
    mission start on it (the offsets the merge adds to each agent's rows)."""
    paths = [p for p in (agent_rrd(run_dir, s) for s in sysids) if p.exists() and p.stat().st_size > 0]
    if not paths:
        return None, "no agent wrote a recording (none had got as far as recording when the run ended)"
    try:
        from swarm_mission.observe.rrd_merge import merge_recordings
    except ImportError as exc:  # pragma: no cover - part of the project
        return None, f"cannot merge recordings: {exc}"
    truth = None
    if config is not None:
        from swarm_mission.world import SignalField

        truth = SignalField(config.world)
    out = Path(run_dir) / "mission.rrd"
    try:
        merged = merge_recordings(paths, out, truth=truth, events=events, clock_offsets=clock_offsets(summary),
                                  clock_reference=(summary or {}).get("clock_reference"), result=summary,
                                  skip_unreadable=True, positions=positions)
    except (ValueError, OSError) as exc:
        return None, f"merging {len(paths)} recordings failed: {exc}"
    missing = len(list(sysids)) - len(paths)
    note = f"merged {merged.inputs} agent recordings ({merged.chunks} chunks)"
    if merged.lost:  # files a killed agent left: merged as far as they read
        damaged = [f"{_relative(p, run_dir)} ({why})" for p, why in merged.lost.items()]
        more = f"; and {len(damaged) - 2} more" if len(damaged) > 3 else ""
        note += f"; {len(damaged)} damaged, merged as far as they read: " + "; ".join(damaged[:2] if more else damaged) + more
    return out, note + (f"; {missing} agent(s) left none" if missing else "")


def _relative(path, run_dir: Path) -> str:
    path = Path(path)
    return str(path.relative_to(run_dir)) if path.is_relative_to(run_dir) else str(path)


def clock_offsets(summary: dict | None) -> dict[int, float]:
    """{sysid: s from the agent's own mission clock to the swarm's}, from summary.json's starts."""
    if not summary or summary.get("mission_start_sim_s") is None:
        return {}
    start = summary["mission_start_sim_s"]
    return {v["sysid"]: v["mission_start_sim_s"] - start for v in summary.get("per_vehicle", [])
            if v.get("mission_start_sim_s") is not None}
