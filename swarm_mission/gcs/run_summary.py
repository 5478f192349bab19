"""``summary.json`` of a full-stack mission: the fast simulator's fields, per vehicle what its agent
reported, and δ of every agent's final model against ground truth.

The agents never see ground truth; the orchestrator may (architecture.md): δ is computed here, by
refitting ``planning.planner.fit_model`` on each agent's journalled observations (own and peers')
and scoring it over the same 100×100 grid as the fast simulator (``sim.metrics.mapping_error``).
t_found and τ are mission time — the autopilot (sim) clock, from the first agent's mission start
(the swarm's t = 0; each agent's own clock starts at its own takeoff) — never wall time.

One mission clock across vehicles (the firmware's clocks): every autopilot has its own boot clock
(``time_boot_ms``), so raw stamps of different vehicles do not compare. Each vehicle's stamps are
mapped onto one reference (``clock_reference``): SYSTEM_TIME — the autopilot's unix time, which
its agent pairs with its boot time (``clock.unix_offset_s``) — when every agent has it; else the
stub's sim clock, from the vehicles' boot offsets its control interface reports; else the raw
stamps (one shared boot clock assumed, the old behaviour).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from swarm_mission.observe.rerun_layout import T_FOUND_DEFINITION
from swarm_mission.sim.metrics import mapping_error, median, percentile, relative_completion_time

from .planning_hover import swarm_hover, vehicle_hover

GRID_SIZE = 100  # the fast simulator's δ grid (sim.engine.GRID_SIZE)

# the fast simulator's flat fields, in its order (sim.result.MissionResult.SUMMARY_KEYS)
SIM_FIELDS = ("found", "t_found", "tau", "mapping_rmse", "decisions", "planning_ms_median", "planning_ms_p95",
              "max_samples", "robots", "variant", "optimizer", "seed")


def agent_dir(run_dir: Path, sysid: int) -> Path:
    return Path(run_dir) / "agents" / str(sysid)


def read_agent_summary(directory: Path) -> dict | None:
    """The agent's own ``summary.json`` (written at exit), or None if it wrote none."""
    path = Path(directory) / "summary.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def journal_observations(directory: Path, sysid: int):
    """(X (n, 2), y (n,), JournalState) from the agent's journal; empty arrays when there is none."""
    from swarm_mission.agent.journal import journal_path, replay

    state = replay(journal_path(directory, sysid))
    if not state.observations:
        return np.zeros((0, 2)), np.zeros(0), state
    X = np.array([(o.x, o.y) for o in state.observations], dtype=float)
    y = np.array([o.value for o in state.observations], dtype=float)
    return X, y, state


def model_rmse(X: np.ndarray, y: np.ndarray, config, grid, truth) -> float | None:
    """δ of the GP the agent would fit on (X, y); None with fewer than two samples."""
    if len(y) < 2:
        return None
    from swarm_mission.planning.params import params_from_config
    from swarm_mission.planning.planner import fit_model

    model = fit_model(X, y, params_from_config(config))
    return float(mapping_error(model.predict, grid, truth))


def vehicle_entry(sysid: int, summary: dict | None, state, n_obs: int, rmse: float | None, exit_code,
                  crashed: bool) -> dict:
    """One per_vehicle row: the agent's summary (``agent.summary.AgentSummary``) as it reported it,
    plus what the orchestrator knows (its exit status, δ of its final model)."""
    s = summary or {}
    tunnel = s.get("tunnel") or {}
    commands = s.get("commands") or {}
    planning = (s.get("planning") or {}).get("times_ms") or []
    cpu = [c for c in (s.get("planning") or {}).get("cpu_ms") or [] if c is not None]
    end = (state.end or {}) if state is not None else {}
    return {
        "sysid": sysid,
        "final_state": s.get("final_phase") or end.get("phase"),
        "success": s.get("success"),
        "reason": s.get("reason") or end.get("reason"),
        "error": s.get("error") or None,
        "found": bool(s.get("found", False)),
        "found_by": s.get("found_by"),
        "t_found": s.get("t_found"),
        "commands_rejected": commands.get("rejected"),
        "commands_timed_out": commands.get("timed_out"),
        "rejections": commands.get("rejections", []),
        "tunnel_frames_sent": tunnel.get("frames_sent"),
        "tunnel_frames_received": tunnel.get("frames_received"),
        "tunnel_frames_dropped": tunnel.get("dropped_malformed"),
        "tunnel_duplicates": tunnel.get("duplicates"),
        "decisions": s.get("decisions", state.decisions if state is not None else None),
        "escapes": s.get("escapes"),  # planner.optimizer = "algorithm1-escape": stalled solves handed to "global"
        "peak_legs": s.get("peak_legs"),  # planner.optimizer = "robust": legs straight at the model's peak in reach
        "planning_ms": [float(v) for v in planning],
        "planning_ms_median": median(planning),
        "planning_ms_p95": percentile(planning, 95.0),
        # the planning thread's CPU time: the planner's own cost (wall − CPU: waiting for a core)
        "planning_cpu_ms": [float(v) for v in cpu],
        "planning_cpu_ms_median": median(cpu),
        "planning_samples": (s.get("planning") or {}).get("samples") or [],
        "observations": s.get("observations_total", n_obs),
        "observations_own": s.get("observations_own"),
        "observations_journalled": n_obs,
        "mapping_rmse": rmse,
        "t_end": s.get("t_end"),
        "wall_s": s.get("wall_s"),
        "exit_code": exit_code,
        "crashed": crashed,
        "agent_summary": summary is not None,
    }


def clock_offsets(agent_summaries: dict, boot_offsets: dict | None) -> tuple[str, dict]:
    """(reference name, {sysid: s to add to its boot seconds}) for the vehicles that started."""
    unix = {s: (a.get("clock") or {}).get("unix_offset_s") for s, a in agent_summaries.items()}
    if unix and all(v is not None for v in unix.values()):
        return "SYSTEM_TIME", {s: float(v) for s, v in unix.items()}
    if boot_offsets and all(s in boot_offsets for s in agent_summaries):
        return "stub sim time", {s: -float(boot_offsets[s]) for s in agent_summaries}
    return "raw time_boot_ms", {s: 0.0 for s in agent_summaries}


def sequence_summary(vehicles: list[dict]) -> dict | None:
    """The swarm's decision-sequence counts (agent.decide_in_sequence, agent/core_sequence.py)."""
    entries = [v["sequence"] for v in vehicles if v.get("sequence")]
    if not entries:
        return None
    keys = ("waits", "timeouts", "holds", "holds_expired", "batch_grace_used", "decisions_on_schedule",
            "decisions_off_schedule")
    total = {k: int(sum(int(e.get(k) or 0) for e in entries)) for k in keys}
    total["waited_s"] = round(sum(float(e.get("waited_s") or 0.0) for e in entries), 3)
    total["enabled"] = any(e.get("enabled") for e in entries)
    return total


def leg_speed_summary(config, vehicles: list[dict]) -> dict:
    """The legs' flown speed (each leg's highest ground speed) of all vehicles against V."""
    vmax = [v for entry in vehicles for v in ((entry.get("leg_speed") or {}).get("vmax_m_s") or [])]
    off = sum(int((entry.get("leg_speed") or {}).get("off_speed_legs") or 0) for entry in vehicles)
    v = config.mission.speed
    med = median(vmax)
    return {"v_m_s": v, "legs_judged": len(vmax), "median_m_s": med, "max_m_s": max(vmax) if vmax else None,
            "median_vs_v": None if med is None or v <= 0 else med / v, "off_speed_legs": off}


def build_summary(config, run_dir: Path, sysids, exit_codes: dict, crashed: dict, ground: dict,
                  extra: dict) -> dict:
    """Everything ``summary.json`` holds. ``ground``: what the orchestrator saw on the ground link
    (the first source detection by the vehicles' own detector, sim time at the end)."""
    from swarm_mission.world import SignalField

    grid, truth = SignalField(config.world).grid(GRID_SIZE)
    # without lockstep each decision's planning wall time × the speedup is hover (planning_hover.py)
    lockstep = bool((extra.get("lockstep") or {}).get("enabled", config.sitl.lockstep))
    speedup = float(extra.get("speedup") or config.sitl.speedup)
    vehicles, rmses, planning, planning_cpu, finds = [], [], [], [], []
    ref_starts: dict[int, float] = {}  # per vehicle: its mission start on the common reference, s
    read = {}
    for sysid in sysids:
        directory = agent_dir(run_dir, sysid)
        summary = read_agent_summary(directory)
        X, y, state = journal_observations(directory, sysid)
        start_ms = (summary or {}).get("mission_start_ms") or state.mission_start_ms
        read[sysid] = (summary, X, y, state, start_ms)
    reference, to_ref = clock_offsets({s: r[0] or {} for s, r in read.items() if r[4] is not None},
                                      ground.get("boot_offsets"))
    epoch = ground.get("epoch_unix_s") if reference == "SYSTEM_TIME" else 0.0  # reference -> stub sim time
    for sysid in sysids:
        summary, X, y, state, start_ms = read[sysid]
        if start_ms is not None:
            start_ms = start_ms + to_ref[sysid] * 1000.0  # on the common reference from here on
            ref_starts[sysid] = start_ms / 1000.0
        rmse = model_rmse(X, y, config, grid, truth)
        entry = vehicle_entry(sysid, summary, state, len(y), rmse, exit_codes.get(sysid), crashed.get(sysid, False))
        entry["mission_start_raw_ms"] = read[sysid][4]  # its own boot clock
        entry["mission_start_sim_s"] = None if start_ms is None or epoch is None else start_ms / 1000.0 - epoch
        entry["leg_speed"] = (summary or {}).get("leg_speed") or None
        entry["arming"] = (summary or {}).get("arming") or None
        entry["sequence"] = (summary or {}).get("sequence") or None  # the decision sequence's waits
        entry["planning_hover"] = None if lockstep else vehicle_hover(entry["planning_ms"], state.plan_times, speedup)
        if not entry["found"] and state.ending and "found" in str(state.ending.get("reason", "")):
            entry["found"] = True
        vehicles.append(entry)
        if rmse is not None:
            rmses.append(rmse)
        planning += entry["planning_ms"]
        planning_cpu += entry["planning_cpu_ms"]
        # each agent's mission time starts at its own takeoff; the sim clock is common to all
        if entry["found_by"] == sysid and entry["t_found"] is not None and start_ms is not None:
            finds.append((start_ms / 1000.0 + float(entry["t_found"]), sysid))
    mission_starts = list(ref_starts.values())
    swarm_start = min(mission_starts) if mission_starts else None
    for entry in vehicles:  # one t_found everywhere: the swarm's mission time (T_FOUND_DEFINITION)
        own = entry.pop("t_found")
        entry["t_found_own_clock"] = own  # as the agent reported it: the finder's own mission clock
        start = ref_starts.get(entry["found_by"], ref_starts.get(entry["sysid"]))
        entry["t_found"] = (None if own is None or start is None or swarm_start is None
                            else start + float(own) - swarm_start)
    t_found = finder = None
    if finds and swarm_start is not None:
        found_at, finder = min(finds)
        t_found = found_at - swarm_start
    # the ground link's SRC_DET = 1 per vehicle, on its own boot clock: the earliest on the reference
    seen = [(boot_s + to_ref[s], s) for s, boot_s in (ground.get("detections") or {}).items()
            if boot_s is not None and s in to_ref]
    if not seen and ground.get("first_detection") is not None:  # one stamp, no mapping: the raw stamp
        s, boot_s = ground["first_detection"]
        seen = [(boot_s + to_ref.get(s, 0.0), s)]
    detection = min(seen, key=lambda d: d[0])[::-1] if seen else None
    detector_t_found = None if detection is None or swarm_start is None else detection[1] - swarm_start
    found = bool(finds) or any(v["found"] for v in vehicles)
    # the agents do not report samples per decision: the most any agent knew bounds it from above
    samples = [v["observations"] for v in vehicles if v["observations"] is not None]
    decisions = [v["decisions"] for v in vehicles if v["decisions"] is not None]
    result = {
        "found": found,
        "t_found": t_found,
        "t_found_definition": T_FOUND_DEFINITION,
        "tau": relative_completion_time(t_found, config.t_idealized),
        "mapping_rmse": float(np.mean(rmses)) if rmses else None,
        "decisions": int(sum(decisions)) if decisions else None,
        "planning_ms_median": median(planning),
        "planning_ms_p95": percentile(planning, 95.0),
        "planning_cpu_ms_median": median(planning_cpu),
        "max_samples": int(max(samples)) if samples else None,
        "robots": len(list(sysids)),
        "variant": config.planner.variant,
        "optimizer": config.planner.optimizer,
        "seed": config.mission.seed,
        "config": config.name,
        "t_idealized": config.t_idealized,
        "finder": finder,
        "mapping_robots": len(rmses),
        "detector_first": None if detection is None else {
            "sysid": detection[0], "mission_time_s": detector_t_found,
            "sim_time_s": None if epoch is None else detection[1] - epoch},
        "mission_start_sim_s": None if swarm_start is None or epoch is None else swarm_start - epoch,
        "clock_reference": reference,
        "leg_speed": leg_speed_summary(config, vehicles),
        "sequence": sequence_summary(vehicles),
        "planning_hover": swarm_hover({v["sysid"]: v["planning_hover"] for v in vehicles}, speedup, lockstep),
        # how far apart the agents' own mission starts were (0 in the fast simulator; the start
        # barrier, agent.start_barrier_s, keeps it near the radio latency)
        "mission_start_spread_s": (max(mission_starts) - swarm_start) if mission_starts else None,
        **extra,
        "per_vehicle": vehicles,
    }
    return _plain(result)


def _plain(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value
