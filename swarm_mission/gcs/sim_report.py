"""``swarm-mission sim``'s closing report and exit status, from summary.json's content alone.

Pure: a summary dict in, lines (and a status) out. Nothing unknown is shown as ``None``: a figure
nobody reported is ``-`` or said in words, and counts that measure different things say so
(lockstep holds are begun per decision; a decision cut short by the mission's end holds the
clock but is not among the decisions completed).
"""

from __future__ import annotations


def known(value, fmt: str = "", unknown: str = "-") -> str:
    """``value`` formatted, or ``unknown`` when nobody reported it."""
    return unknown if value is None else format(value, fmt)


def outcome(s: dict) -> str:
    if s.get("interrupted") and not s.get("found"):
        return "interrupted"
    if not s.get("found"):
        return "NOT found"
    finder, t_found = s.get("finder"), s.get("t_found")
    if finder is not None and t_found is not None:
        tau = f" (tau={s['tau']:.3f})" if s.get("tau") is not None else ""
        return f"found by vehicle {finder} at t_found={t_found:.1f} s{tau}"
    seen = (s.get("detector_first") or {})
    if seen.get("sysid") is not None:
        at = f" at {seen['mission_time_s']:.1f} s" if seen.get("mission_time_s") is not None else ""
        return f"found (by vehicle {seen['sysid']}'s detector{at}; no agent reported the find)"
    return "found (no agent reported by whom or when)"


def lockstep_text(s: dict) -> str:
    ls = s.get("lockstep") or {}
    if not ls.get("enabled"):
        return " (no lockstep)"
    holds = ls.get("decisions_held") or 0
    decisions = s.get("decisions")
    if not holds and not ls.get("held_wall_s") and decisions:
        return " (lockstep: the stub's hold figures were not collected)"
    text = f" (lockstep: clock held {ls.get('held_wall_s') or 0.0:.1f} s of wall in {holds} holds, one per decision begun"
    if decisions is not None and holds != decisions:
        text += f"; {decisions} completed"
    return text + ")"


def vehicle_line(v: dict, interrupted: bool) -> str:
    crash = " CRASHED" if v.get("crashed") else ""
    exit_code = known(v.get("exit_code"), unknown="unknown")
    if not v.get("agent_summary"):
        if v.get("mission_start_sim_s") is None and not v.get("crashed"):
            why = "interrupted before its agent connected and took off" if interrupted else "its agent never reported"
            return f"  vehicle {v['sysid']}: {why} (exit {exit_code})"
        state = f"{v['final_state']}{crash}" if v.get("final_state") else (crash.strip() or "ended")
        return (f"  vehicle {v['sysid']}: {state} (exit {exit_code}), no summary from its agent: "
                f"{known(v.get('decisions'))} decisions and {known(v.get('observations'))} observations "
                "from its journal, its tunnel and command counts unknown")
    state = v.get("final_state") or "state not reported"
    why = f": {v['reason']}" if v.get("success") is False and v.get("reason") else ""
    return (f"  vehicle {v['sysid']}: {state}{crash} (exit {exit_code}){why}; "
            f"{known(v.get('decisions'))} decisions, {known(v.get('observations'))} observations, "
            f"tunnel {known(v.get('tunnel_frames_sent'))}/{known(v.get('tunnel_frames_received'))}/"
            f"{known(v.get('tunnel_frames_dropped'))} sent/received/dropped, "
            f"{known(v.get('commands_rejected'))} commands rejected")


def report_lines(s: dict, summary_path) -> list[str]:
    rmse = known(s.get("mapping_rmse"), ".4f")
    rtf = f"{s['real_time_factor']:.1f}x" if s.get("real_time_factor") else "-"
    lines = [f"sim: {outcome(s)}; delta={rmse}; decisions={known(s.get('decisions'))}; wall {s['wall_s']:.1f} s, "
             f"real-time factor {rtf} of {s['speedup']:g}x{lockstep_text(s)}; ended: {s.get('ended_by') or '-'}"]
    hover = (s.get("planning_hover") or {}).get("warning")
    if hover:
        lines.append(f"sim: warning: {hover}")
    ls = s.get("lockstep") or {}
    forced = (ls.get("released_vehicle_dead") or 0) + (ls.get("released_silent") or 0)
    if forced:
        lines.append(f"  lockstep: {forced} holds released without the agent's word "
                     f"({ls.get('released_vehicle_dead') or 0} vehicle dead, {ls.get('released_silent') or 0} agent silent)")
    if s.get("found") and s.get("t_found") is not None:
        seen = (s.get("detector_first") or {}).get("mission_time_s")
        lines.append("  t_found: mission time, sim s since the swarm's start (the first agent's mission start at its "
                     "altitude layer), as in summary.json, per_vehicle[] and inspect"
                     + (f"; the detector's first reading was at {seen:.1f} s" if seen is not None else ""))
    lines += [vehicle_line(v, bool(s.get("interrupted"))) for v in s.get("per_vehicle") or []]
    lines += [f"  note: {note}" for note in s.get("notes") or []]
    lines.append(f"  rrd: {s.get('rrd') or 'none'} ({s.get('rrd_note') or 'no note'})")
    lines.append(f"sim: wrote {summary_path}")
    return lines


def unreported(s: dict) -> list[int]:
    """Vehicles whose agent left no summary (killed, or it never got that far)."""
    return [v["sysid"] for v in s.get("per_vehicle") or [] if not v.get("agent_summary")]


def exit_status(s: dict) -> int:
    """130 interrupted; 1 when the outcome is a failure — an agent that crashed, ended unsuccessfully
    or never reported (a run whose agents were killed is not a success), or the stub exited; else 0."""
    if s.get("interrupted"):
        return 130
    failed = [v["sysid"] for v in s.get("per_vehicle") or [] if v.get("success") is False]
    if s.get("crashed_agents") or failed or unreported(s) or s.get("ended_by") == "the stub exited":
        return 1
    return 0
