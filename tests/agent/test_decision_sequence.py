"""Decisions due at one instant go in a sequence (agent/core_sequence.py, mission/schedule.py),
without a socket: cores past their first decision, their PeerUpdates routed between them through the
real tunnel codec, their plans computed by the real planner."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from swarm_mission.agent import core as ac
from swarm_mission.agent import state_machine as sm
from swarm_mission.mission.decision import take_decision
from swarm_mission.mission.messages import PeerUpdate
from swarm_mission.mission.schedule import next_decision_time, peers_ahead, turn, turn_stamp_ms
from swarm_mission.planning.planner import plan_next_waypoint
from swarm_mission.protocol import tunnel

from test_agent_core import Drive, config, of

P = sm.Phase


class Swarm:
    """``n`` cores past their first decision (their first plans delivered to each other)."""

    def __init__(self, n: int, *sets: str):
        cfg = config(f"mission.robots={n}", "agent.start_barrier_s=0", "agent.decide_in_sequence=true", *sets)
        self.cfg = cfg
        self.d = {s: Drive(cfg, s) for s in range(1, n + 1)}
        self.rx = {s: tunnel.TunnelReceiver(cfg.world.arena, payload_type=cfg.agent.tunnel_payload_type, own_sysid=s)
                   for s in self.d}
        self.sent_targets: list[int] = []  # sysids in the order their decisions' waypoints were sent
        self.inputs: dict[int, object] = {}
        for s, d in self.d.items():
            d.searching()
        for s, d in self.d.items():
            self.route(s, d.actions)

    def arrive(self, sysid: int) -> list:
        """Fixes at the target until the arrival, a sample at each: the actions of the fix that made it."""
        d = self.d[sysid]
        x, y, alt = d.core.target
        for k in range(100):
            out = d.fix(x, y, alt)
            if d.core.state.phase is P.TRANSIT:
                d.feed(ac.NamedFloat(d.core.agent_cfg.signal_name, d.ms, 0.1 * k))
            if d.core.state.phase is P.PLANNING:
                return out
        raise AssertionError("never arrived")

    def plan(self, sysid: int, request: ac.Plan) -> list:
        d = self.d[sysid]
        inputs = d.core.plan_inputs(request.request_id, request.first)
        self.inputs[sysid] = inputs
        decision = take_decision(plan_next_waypoint, inputs, d.core.params, d.core.rng)
        out = d.feed(ac.PlanComputed(request.request_id, decision, 1.0, inputs))
        if of(out, ac.SendTarget):
            self.sent_targets.append(sysid)
        return out

    def route(self, sender: int, actions, drop=lambda index: False) -> None:
        """Deliver ``sender``'s SWTURN and PeerUpdates to every other core (``drop``: lose these fragments)."""
        for a in actions:
            if isinstance(a, ac.SendTurn):
                for s, d in self.d.items():
                    if s != sender:
                        d.feed(ac.SwarmNamedInt(ac.TURN_NAME, sender, a.decision_ms))
            if isinstance(a, ac.Broadcast) and isinstance(a.message, PeerUpdate):
                payloads = tunnel.encode_update(a.message, self.cfg.world.arena, self.cfg.agent.tunnel_payload_type)
                for index, payload in enumerate(payloads):
                    if drop(index):
                        continue
                    for s, d in self.d.items():
                        if s != sender:
                            for event in self.rx[s].feed(payload, self.cfg.agent.tunnel_payload_type):
                                d.feed(ac.TunnelReceived(event))


def plans(actions) -> list:
    return of(actions, ac.Plan)


def deciding(actions) -> list:
    return [a.value for a in of(actions, ac.SendDecision)]


def test_first_plans_carry_the_nominal_schedule_and_ties_are_exact():
    sw = Swarm(3)
    speed, rate = sw.cfg.mission.speed, sw.cfg.mission.sensor_rate
    for s, d in sw.d.items():
        update = next(a.message for a in d.actions if isinstance(a, ac.Broadcast) and isinstance(a.message, PeerUpdate)
                      and a.message.waypoint is not None)
        assert update.next_decision_s == next_decision_time(0.0, d.core.plan_position, update.waypoint, speed, rate)
    # the fan's legs are all V·T long: one nominal instant for the three second decisions
    assert {d.core.next_s for d in sw.d.values()} == {sw.cfg.mission.horizon}
    assert sw.d[3].core.peer_next_s == {1: sw.d[1].core.next_s, 2: sw.d[2].core.next_s}


def test_an_arrival_seen_first_still_waits_for_the_lower_sysid():
    sw = Swarm(2)
    early = sw.arrive(2)  # vehicle 2 sees its arrival first (its fixes' phase), but the tie is vehicle 1's
    assert sw.d[2].core.state.phase is P.PLANNING and not plans(early)
    assert deciding(early) == []  # waiting is not inside a decision: a lockstep clock runs on
    first = sw.arrive(1)
    assert plans(first) and deciding(first) == [ac.DECIDING]  # nobody ahead: plan at once
    assert of(first, ac.SendTurn) == [ac.SendTurn(turn_stamp_ms(sw.d[1].core.decision_s))]
    before = len(sw.d[2].actions)
    sw.route(1, first)  # vehicle 1 is at its waypoint: vehicle 2 now holds the clock through its decision
    held = sw.d[2].actions[before:]
    assert deciding(held) == [ac.DECIDING] and of(held, ac.TurnHoldTimer) and not plans(held)
    decided = sw.plan(1, plans(first)[0])
    before = len(sw.d[2].actions)
    sw.route(1, decided)
    released = sw.d[2].actions[before:]
    assert plans(released) and deciding(released) == []  # already inside its decision since the hold
    sw.plan(2, plans(released)[0])
    assert sw.sent_targets == [1, 2]
    seen = {p.vehicle: p.waypoint for p in sw.inputs[2].peer_plans}
    assert math.dist(seen[1], sw.d[1].core.progress.target) < 0.01  # knowing vehicle 1's new waypoint (quantized)
    # every sample vehicle 1 took, its last leg's included, was in vehicle 2's decision
    assert len(sw.inputs[2].y) == sw.d[1].core.obs.own_count() + sw.d[2].core.obs.own_count()
    seq = sw.d[2].core.fill_summary(1.0).sequence
    assert seq["waits"] == 1 and seq["waited_for"] == {"1": 1} and seq["timeouts"] == 0
    assert seq["decisions_on_schedule"] == 1 and seq["holds"] == 1 and seq["holds_expired"] == 0
    assert sw.d[1].core.fill_summary(1.0).sequence["waits"] == 0


def test_a_hold_ends_after_sequence_hold_s_of_wall_and_the_wait_goes_on():
    sw = Swarm(2, "agent.sequence_wait_s=3")
    sw.arrive(2)
    first = sw.arrive(1)
    sw.route(1, first)
    d = sw.d[2]
    timer = of(d.actions, ac.TurnHoldTimer)[-1]
    assert timer.wall_s == sw.cfg.agent.sequence_hold_s and d.core.deciding
    out = d.feed(ac.TurnHoldDue(timer.serial))  # vehicle 1's plan is lost, or held up in a radio's latency
    assert not d.core.deciding and of(out, ac.Broadcast)[-1].message is ac.DECISION_DONE and not plans(out)
    decided = sw.plan(1, plans(first)[0])
    before = len(d.actions)
    sw.route(1, decided)  # it comes in later: the decision goes on, without holding again
    released = d.actions[before:]
    assert plans(released) and deciding(released) == [ac.DECIDING]
    seq = d.core.fill_summary(1.0).sequence
    assert seq["holds"] == 1 and seq["holds_expired"] == 1 and seq["timeouts"] == 0


def test_the_plan_alone_does_not_release_until_its_samples_are_in_or_their_grace_ends():
    sw = Swarm(2)
    sw.arrive(2)
    decided = sw.plan(1, plans(sw.arrive(1))[0])
    before = len(sw.d[2].actions)
    sw.route(1, decided, drop=lambda index: index == 1)  # the plan (fragment 0) in, a samples fragment lost
    assert not plans(sw.d[2].actions[before:])
    d = sw.d[2]
    x, y, alt = d.core.target
    out = d.fix(x, y, alt, dt_ms=int(1000 * 0.3))  # past BATCH_GRACE_S of mission time
    assert plans(out)
    assert d.core.fill_summary(1.0).sequence["batch_grace_used"] == 1


def test_a_lost_plan_holds_a_decision_for_sequence_wait_s_of_mission_time():
    sw = Swarm(2, "agent.sequence_wait_s=1.5")
    sw.arrive(2)
    sw.plan(1, plans(sw.arrive(1))[0])  # its broadcast never reaches vehicle 2
    d = sw.d[2]
    x, y, alt = d.core.target
    assert not plans(d.fix(x, y, alt, dt_ms=1000))
    out = d.fix(x, y, alt, dt_ms=600)
    assert plans(out) and deciding(out) == [ac.DECIDING]
    seq = d.core.fill_summary(1.0).sequence
    assert seq["timeouts"] == 1 and 1.5 <= seq["waited_s"] <= 1.8
    assert any("no plan from peer(s) [1]" in e for e in d.core.summary.events)
    # the next decision does not wait for it again: the plan we hold says vehicle 1 decided more
    # than a horizon T before our next decision (we missed the one since)
    sw.plan(2, plans(out)[0])
    assert d.core.next_s - d.core.peer_next_s[1] >= sw.cfg.mission.horizon
    assert plans(sw.arrive(2)) and d.core.fill_summary(1.0).sequence["waits"] == 1


def test_a_peer_already_past_its_turn_does_not_hold_us():
    sw = Swarm(2)
    decided = sw.plan(1, plans(sw.arrive(1))[0])
    sw.route(1, decided)  # vehicle 1's next decision is a leg later than ours
    out = sw.arrive(2)
    assert plans(out) and sw.d[2].core.fill_summary(1.0).sequence["waits"] == 0


def test_without_the_option_agents_decide_at_once():
    sw = Swarm(2, "agent.decide_in_sequence=false")
    assert plans(sw.arrive(2)) and plans(sw.arrive(1))
    assert sw.d[2].core.fill_summary(1.0).sequence["enabled"] is False


@given(st.dictionaries(st.integers(1, 12), st.integers(0, 600).map(lambda k: k / 10), min_size=1, max_size=12))
def test_the_sequence_is_a_total_order_so_its_first_never_waits(next_s):
    """Every robot about to decide at its own next instant: the first in (instant, sysid) has nobody
    ahead, and 'ahead' never runs both ways (no two robots wait for each other)."""
    first = min(next_s, key=lambda s: turn(next_s[s], s))
    assert peers_ahead(next_s[first], first, next_s, 20.0) == set()
    for a in next_s:
        for b in peers_ahead(next_s[a], a, next_s, 20.0):
            assert a not in peers_ahead(next_s[b], b, next_s, 20.0)


def test_a_schedule_tie_goes_by_sysid_and_a_long_missed_plan_is_not_waited_for():
    assert peers_ahead(20.0, 3, {1: 20.0, 2: 20.0, 4: 20.0}, 20.0) == {1, 2}
    assert peers_ahead(20.0, 1, {2: 19.999999999}, 20.0) == {2}
    assert peers_ahead(45.0, 1, {2: 20.0}, 20.0) == set()  # 25 s behind ours: a plan of its we missed


def test_a_plan_coming_in_restarts_the_holds_wall_allowance():
    """Three vehicles, vehicle 3 holding for 1 and 2: 1's plan is progress, so the hold's timer starts
    again (vehicle 2 planning slowly is no reason to let the clock run)."""
    sw = Swarm(3)
    sw.arrive(3)
    first, second = sw.arrive(1), sw.arrive(2)
    sw.route(1, first)
    sw.route(2, second)
    d = sw.d[3]
    assert d.core.deciding
    timers, before = len(of(d.actions, ac.TurnHoldTimer)), len(d.actions)
    sw.route(1, sw.plan(1, plans(first)[0]))
    assert len(of(d.actions, ac.TurnHoldTimer)) == timers + 1 and d.core.deciding
    assert not plans(d.actions[before:])  # still waiting for vehicle 2
    stale = of(d.actions, ac.TurnHoldTimer)[-2]
    d.feed(ac.TurnHoldDue(stale.serial))  # the first timer runs out: it no longer counts
    assert d.core.deciding
