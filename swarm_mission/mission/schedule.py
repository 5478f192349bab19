"""The decision schedule (pure; one rule for both ways to fly): when a robot decides next, on the
mission's *nominal* clock, and which of several decisions due at one instant goes first.

The paper's simulation has "communication occurring only at waypoints and in a sequence among
robots" (docs/algorithm.md, choice 11). The fast simulator is that schedule: a robot decides at
mission start, then each time it ends a leg — the leg lasting ``legs.leg_duration`` — and decisions
due at one instant go in robot-index (= sysid) order, each robot knowing the earlier ones' samples
and new plans (sim/engine.py: the heap's key is (time, ARRIVE, robot), times on this module's
nanosecond grid).

Agents fly real legs (the copter accelerates, a leg ends inside the acceptance radius, fixes come
at 10 Hz with their own phase per vehicle), so the instant an agent *sees* its arrival is not a
tie-breaker: two arrivals 17 ms apart on the fixes are one instant in the fast simulator. The
nominal clock is the fast simulator's own: decision 0 at 0, and each next one the planned leg's
duration later — from the position the plan was made at to its (fenced) waypoint, at V, at least
one sensor period — on the same nanosecond grid with the same arithmetic, so that a robot of the
fast simulator that never waits decides exactly at its nominal instants, and legs of the same
planned length give the same nominal instant in both ways to fly: a tie is a tie, and goes by
sysid. The nominal clock only orders decisions; every stamp, sample and T_max stays on the
autopilot's clock.

An agent's plan broadcast carries its next decision's nominal instant (protocol.tunnel, PLAN), and
an agent about to decide waits for every peer whose next decision comes before its own in this
order (``peers_ahead``) — the agent core's sequence rules (agent/core_sequence.py), and the fast
simulator's own with ``agent.decide_in_sequence``.
"""

from __future__ import annotations

from typing import Mapping

from .legs import Point, leg_duration, min_leg_duration

TIME_DECIMALS = 9  # the schedule's grid (s): the fast simulator's event times are on it too


def on_grid(t: float) -> float:
    """``t`` on the schedule's nanosecond grid: legs of equal length end at one instant, not 1e-15 s
    apart in an order set by rounding."""
    return round(t, TIME_DECIMALS)


def next_decision_time(decision_s: float, plan_position: Point, waypoint: Point, speed: float,
                       sensor_rate: float) -> float:
    """The nominal instant of the decision after one at ``decision_s`` that planned a leg from
    ``plan_position`` to ``waypoint``: the leg's duration later (``legs.leg_duration``)."""
    return on_grid(decision_s + leg_duration(plan_position, waypoint, speed, min_leg_duration(sensor_rate)))


def turn(decision_s: float, sysid: int) -> tuple[float, int]:
    """A decision's place in the sequence: its nominal instant, then the sysid (the fast
    simulator's robot index, which goes first among robots arriving at one instant)."""
    return float(decision_s), int(sysid)


def turn_stamp_ms(decision_s: float) -> int:
    """A nominal instant in whole ms (the SWTURN announcement's int32 value): equal instants, equal stamps."""
    return int(round(1000.0 * decision_s))


def peers_ahead(own_s: float, own_sysid: int, next_by_peer: Mapping[int, float], horizon_s: float) -> set[int]:
    """The peers whose next decision comes before ours (at ``own_s``) in the sequence.

    ``next_by_peer``: each live peer's next decision, from its latest plan. A peer whose next
    decision is due a horizon T or more before ours has a plan we never heard (a leg lasts at most
    T, so that decision's own plan would be due by ours): it is not waited for — the decision was
    taken long ago, or never will be.
    """
    own = turn(own_s, own_sysid)
    return {peer for peer, due_s in next_by_peer.items()
            if peer != own_sysid and turn(due_s, peer) < own and own_s - due_s < horizon_s}
