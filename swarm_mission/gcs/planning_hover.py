"""The planning hover of a full-stack run without lockstep: what planning cost in flight time.

With lockstep the stub's clock holds while an agent decides, so planning takes no simulated time.
Without it (``--no-lockstep``, and always with the ArduPilot SITL backend: the binary has no
lockstep) the clock runs at ``speedup`` × the wall while the agent plans, and its vehicle hovers
at the waypoint it reached: each decision costs (planning wall time × speedup) of simulated time.

Per vehicle (``vehicle_hover``): the hover per decision in simulated seconds (each decision's
planning wall time × the run's speedup) and its share of the vehicle's **leg time**, the
simulated time from one decision to the next (the leg flown plus the hover that ends it; from
the journal's ``plan`` records), as mean hover / mean leg time. The hover grows with the speedup
and the leg's flight does not, so the speedup that keeps the share at ``HOVER_SHARE_LIMIT`` is
``flight / (planning wall time × (1 / limit − 1))``; the run warns, in one line, when a vehicle's
share passes the limit (``hover_warning``). Pure: lists in, dicts and strings out.
"""

from __future__ import annotations

from swarm_mission.sim.metrics import median

HOVER_SHARE_LIMIT = 0.05


def vehicle_hover(planning_ms: list[float], plan_times: list[float], speedup: float,
                  limit: float = HOVER_SHARE_LIMIT) -> dict | None:
    """One vehicle's hover (module docstring); None when it made no timed decision."""
    if not planning_ms or speedup <= 0:
        return None
    hover = [float(ms) / 1000.0 * speedup for ms in planning_ms]
    legs = [b - a for a, b in zip(plan_times, plan_times[1:]) if b > a]
    mean_hover = sum(hover) / len(hover)
    leg = sum(legs) / len(legs) if legs else None
    share = mean_hover / leg if leg else None
    flight = None if leg is None else leg - mean_hover
    wall = mean_hover / speedup  # mean planning wall time, s
    keeps = (flight * limit / ((1.0 - limit) * wall)) if flight and flight > 0 and wall > 0 else None
    return {"decisions": len(hover), "hover_sim_s_median": median(hover), "hover_sim_s_mean": mean_hover,
            "hover_sim_s_max": max(hover), "legs_timed": len(legs), "leg_time_sim_s_mean": leg,
            "share_of_leg_time": share, "speedup_for_limit": keeps}


def swarm_hover(vehicles: dict[int, dict | None], speedup: float, lockstep: bool,
                limit: float = HOVER_SHARE_LIMIT) -> dict:
    """summary.json's ``planning_hover``: the worst vehicle's share, the speedup that would keep
    every vehicle under the limit, and the warning line when one passes it."""
    if lockstep:
        return {"lockstep": True, "note": "the clock holds while an agent decides: planning takes no simulated time"}
    shares = {s: h for s, h in vehicles.items() if h and h.get("share_of_leg_time") is not None}
    worst = max(shares, key=lambda s: shares[s]["share_of_leg_time"]) if shares else None
    keeps = [h["speedup_for_limit"] for h in shares.values() if h["speedup_for_limit"] is not None]
    out = {"lockstep": False, "speedup": speedup, "limit_share": limit, "worst_vehicle": worst,
           "share_max": shares[worst]["share_of_leg_time"] if worst is not None else None,
           "speedup_for_limit": min(keeps) if keeps else None, "warning": None}
    out["warning"] = hover_warning(out, shares.get(worst))
    return out


def hover_warning(swarm: dict, worst: dict | None) -> str | None:
    """One line when the worst vehicle's hover passes the limit, with the speedup that would keep it under."""
    share, limit = swarm.get("share_max"), swarm.get("limit_share", HOVER_SHARE_LIMIT)
    if share is None or worst is None or share <= limit:
        return None
    keeps = swarm.get("speedup_for_limit")
    fix = (f"a speedup of {keeps:.2g} or less would keep it under {limit:.0%}" if keeps is not None and keeps >= 1.0
           else f"even 1x would not keep it under {limit:.0%}" if keeps is not None
           else f"no leg was timed to say which speedup would keep it under {limit:.0%}")
    return (f"planning hover: vehicle {swarm['worst_vehicle']} hovered {worst['hover_sim_s_mean']:.2f} s of sim time per "
            f"decision, {share:.1%} of its leg time (over {limit:.0%}; no lockstep, speedup {swarm['speedup']:g}): {fix}")


def hover_lines(summary: dict | None) -> list[str]:
    """``inspect``'s lines for a run's summary.json: each vehicle's hover, and the warning."""
    swarm = (summary or {}).get("planning_hover") or {}
    if not swarm or swarm.get("lockstep"):
        return []
    lines = []
    for v in (summary or {}).get("per_vehicle") or []:
        h = v.get("planning_hover")
        if not h:
            continue
        share = h.get("share_of_leg_time")
        lines.append(f"vehicle {v['sysid']}: planning hover {h['hover_sim_s_mean']:.2f} s of sim time per decision "
                     f"(median {h['hover_sim_s_median']:.2f} s, {h['decisions']} decisions)"
                     + (f", {share:.1%} of its leg time ({h['leg_time_sim_s_mean']:.1f} s)" if share is not None else ""))
    if swarm.get("warning"):
        lines.append(f"warning: {swarm['warning']}")
    return lines
