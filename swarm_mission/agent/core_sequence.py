"""The agent core's decision sequence (pure; a part of ``AgentCore``, agent/core.py): decisions due
at one instant go one after another, each knowing the earlier ones' samples and new plans — the
paper's "communication occurring only at waypoints and in a sequence among robots", which the fast
simulator is (docs/algorithm.md, choice 11; docs/agent.md, "Deciding in a sequence").

The order is the fast simulator's schedule (``mission.schedule``): every decision has a nominal
instant — 0 for the first, then the planned leg's duration after the one before — and decisions go
by (nominal instant, sysid). Each plan broadcast carries the sender's next nominal instant
(``PeerUpdate.next_decision_s``), so an agent that arrives at its waypoint knows which peers
decide before it: those whose next decision comes first in that order. It waits for each of them
until that peer's new plan has come in together with the rest of its batch (the samples of its
last leg: ``tunnel.BatchComplete``, or ``BATCH_GRACE_S`` after the plan fragment when a fragment
was lost), or ``agent.sequence_wait_s`` of mission time has passed (a plan lost, a peer dead).

While it waits for a peer still flying to its waypoint, the agent is not "inside a decision" (no
DECIDING = 1): the vehicle holds at its waypoint and, under a lockstep simulator, the clock runs, so
the peers ahead can fly on. Each agent at its waypoint says so on the swarm link (NAMED_VALUE_INT
``SWTURN``, value: the decision's nominal instant), so a waiting agent knows when every peer ahead
of it has arrived; then it does count as inside a decision (DECIDING = 1), so a lockstep clock
stays held from the peers' decisions through its own, as the fast simulator's one instant. This
is deadlock-free: the peers ahead of a peer ahead are ahead of us too (the order is total), so
when all of ours have arrived the first of them decides. A hold lasts at most
``agent.sequence_hold_s`` of wall (a plan lost, or a radio latency a held clock cannot deliver
through) without a plan from a peer ahead coming in; after it the clock runs and the wait goes on,
on the mission clock. A lost ``SWTURN``
costs only that hold: the clock runs on between a peer's decision and ours, a short hover.

Only decisions at the end of a leg are on the schedule. A decision out of it (a re-plan after the
link came back, GUIDED again, a resumed agent) takes its nominal instant from the mission clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from swarm_mission.agent.core_events import DECIDING_PHASES, Plan, SendTurn, TurnHoldDue, TurnHoldTimer
from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.core_state import Effects, MissionStatus, Settings
from swarm_mission.mission.schedule import next_decision_time, peers_ahead, turn, turn_stamp_ms

BATCH_GRACE_S = 0.25  # mission s a peer's batch may take to complete after its plan fragment (one burst)


@dataclass
class TurnWait:
    """A decision held back for the peers ahead of it."""

    request_id: int
    since_s: float  # mission time the wait began
    deadline_s: float
    waiting: set[int]  # peers ahead whose new plan has not come in
    batches: dict[int, tuple[int, float]] = field(default_factory=dict)  # peer -> (its plan's batch, grace end)
    holding: bool = False  # every peer ahead has arrived: we count as inside a decision (DECIDING = 1)
    hold_expired: bool = False  # agent.sequence_hold_s of wall ran out: no more holding for this decision


@dataclass
class SequenceCounts:
    """What the sequence cost this agent (the summary's ``sequence``)."""

    enabled: bool = False
    decisions_on_schedule: int = 0  # decisions at the end of a leg, on the nominal clock
    decisions_off_schedule: int = 0  # re-plans and resumes: their nominal instant is the mission clock's
    waits: int = 0  # decisions that waited for a peer ahead
    waited_s: float = 0.0  # mission s spent waiting, all decisions
    longest_s: float = 0.0
    timeouts: int = 0  # waits ended by agent.sequence_wait_s, not by the peers' plans
    batch_grace_used: int = 0  # a peer's plan came, some of its samples did not (BATCH_GRACE_S)
    holds: int = 0  # waits that held the clock (every peer ahead had arrived)
    holds_expired: int = 0  # holds ended by agent.sequence_hold_s of wall
    waited_for: dict = field(default_factory=dict)  # peer sysid -> waits for it

    def as_dict(self) -> dict:
        return {**vars(self), "waited_s": round(self.waited_s, 3), "longest_s": round(self.longest_s, 3),
                "waited_for": {str(k): v for k, v in sorted(self.waited_for.items())}}


@dataclass
class SequenceState:
    """The sequence's bookkeeping. Written by ``SequenceRules``."""

    decision_s: float | None = None  # the open decision's nominal instant (None: no decision open)
    next_s: float | None = None  # our next decision's nominal instant, from our last plan
    arrived_on_schedule: bool = False  # the open decision ends a leg (it is on the nominal clock)
    plan_position: Any = None  # where the last plan was made: its leg's planned start
    peer_next_s: dict[int, float] = field(default_factory=dict)  # peer sysid -> its next decision's nominal instant
    peer_arrived_ms: dict[int, int] = field(default_factory=dict)  # peer sysid -> the decision it last said it arrived for (SWTURN, ms)
    turn: TurnWait | None = None
    turn_hold_serial: int = 0


class SequenceRules:
    """The waits for the peers ahead, SWTURN, holding the clock.

    Reads ``settings``, ``mission`` (the plan request, the phase, the end), ``tracker`` (mission
    time), ``peers`` (who is alive, who found). Writes ``seq`` and ``counts`` (the summary's
    ``sequence``). Emits through ``fx``; ``announce`` is the core's DECIDING rule, asked again
    whenever a hold begins or ends."""

    READS = ("settings", "mission", "tracker", "peers")
    WRITES = ("seq",)  # and its own counts (the summary's ``sequence``)
    CALLS = ("fx", "announce")

    def __init__(self, settings: Settings, mission: MissionStatus, tracker, peers, seq: SequenceState,
                 fx: Effects, announce):
        self.settings, self.mission, self.tracker, self.peers = settings, mission, tracker, peers
        self.seq, self.fx, self.announce = seq, fx, announce
        self.sequencing = settings.agent.decide_in_sequence and settings.mission.robots > 1
        self.counts = SequenceCounts(enabled=self.sequencing)

    # ===================================================================== our decision

    def begin_plan(self, request_id: int, first: bool) -> None:
        """The state machine's StartPlanning: plan now, or once the peers ahead have planned."""
        q, counts = self.seq, self.counts
        new = q.decision_s is None  # else a retry of a failed plan: it keeps its instant
        if new:
            q.decision_s = self._nominal_instant(first)
        plan = Plan(request_id, first)
        if not self.sequencing or first:  # the first decision is the fan: it reads no peer's plan
            return self.fx.emit(plan)
        if new:
            self.fx.emit(SendTurn(turn_stamp_ms(q.decision_s)))  # at our waypoint: peers waiting may hold
        now = self.tracker.mission_time()
        live = {p: due for p, due in q.peer_next_s.items()
                if self.peers.is_alive(p, now) and self.peers.peers[p].found is None}
        ahead = peers_ahead(q.decision_s, self.settings.sysid, live, self.settings.mission.horizon)
        if not ahead:
            return self.fx.emit(plan)
        q.turn = TurnWait(request_id, now, now + self.settings.agent.sequence_wait_s, set(ahead))
        counts.waits += 1
        for peer in ahead:
            counts.waited_for[peer] = counts.waited_for.get(peer, 0) + 1
        self._update_hold()

    def _nominal_instant(self, first: bool) -> float:
        q = self.seq
        if first:
            return 0.0  # the mission start: every first decision is at nominal 0
        if q.arrived_on_schedule and q.next_s is not None:
            q.arrived_on_schedule = False
            self.counts.decisions_on_schedule += 1
            return q.next_s
        self.counts.decisions_off_schedule += 1
        return self.tracker.mission_time()

    def leg_arrived(self) -> None:
        """The vehicle arrived at its waypoint: the decision it opens is on the nominal clock."""
        self.seq.arrived_on_schedule = True

    def plan_made(self, position) -> None:
        """A plan came back, made at ``position``: its leg's planned start (the schedule's duration)."""
        self.seq.plan_position = position

    def schedule_next(self, waypoint) -> float | None:
        """At our waypoint's send: the decision is over; the next one's nominal instant (broadcast)."""
        q = self.seq
        decision_s, q.decision_s = q.decision_s, None
        if decision_s is None or q.plan_position is None:
            q.next_s = None
            return None
        m = self.settings.mission
        q.next_s = next_decision_time(decision_s, q.plan_position, waypoint, m.speed, m.sensor_rate)
        return q.next_s

    # ===================================================================== holding the clock

    def on_turn_announced(self, sender: int, decision_ms: int) -> None:
        """A peer's SWTURN: it is at its waypoint for its decision due at ``decision_ms``."""
        self.seq.peer_arrived_ms[sender] = int(decision_ms)
        self._update_hold()

    def _update_hold(self) -> None:
        """Hold (count as inside a decision) while every peer ahead we still wait for has arrived."""
        q = self.seq
        t = q.turn
        if t is None:
            return
        want = not t.hold_expired and all(
            p in q.peer_next_s and q.peer_arrived_ms.get(p) == turn_stamp_ms(q.peer_next_s[p])
            for p in t.waiting)
        if want == t.holding:
            return
        t.holding = want
        if want:
            self.counts.holds += 1
            self._start_hold_timer()
        self.announce()

    def _start_hold_timer(self) -> None:
        """The hold's wall allowance starts (again): a TurnHoldDue of an older serial is ignored."""
        self.seq.turn_hold_serial += 1
        self.fx.emit(TurnHoldTimer(self.seq.turn_hold_serial, self.settings.agent.sequence_hold_s))

    def on_turn_hold_due(self, e: TurnHoldDue) -> None:
        t = self.seq.turn
        if t is None or not t.holding or e.serial != self.seq.turn_hold_serial:
            return
        self.counts.holds_expired += 1
        t.hold_expired = True
        self._update_hold()

    # ===================================================================== peers' plans, the clock

    def peer_plan_in(self, sender: int, batch: int, next_s: float | None) -> None:
        """A peer's newest plan (the peer table kept it): its next decision; our wait may be over."""
        q = self.seq
        if next_s is None:
            q.peer_next_s.pop(sender, None)
        else:
            q.peer_next_s[sender] = next_s
        t = q.turn
        if t is None or sender not in t.waiting:
            return
        if next_s is not None and turn(next_s, sender) < turn(q.decision_s, self.settings.sysid):
            return  # a plan from before its turn (late, reordered): still ahead of us
        t.waiting.discard(sender)
        t.batches[sender] = (batch, self.tracker.mission_time() + BATCH_GRACE_S)
        if t.holding:  # progress: the hold's wall allowance counts from here (a slow planner ahead is no loss)
            self._start_hold_timer()
        self._check()
        self._update_hold()  # the peers left may all have arrived

    def peer_batch_complete(self, sender: int, batch: int) -> None:
        t = self.seq.turn
        if t is not None and t.batches.get(sender, (None,))[0] == batch:
            del t.batches[sender]
            self._check()

    def tick(self, now: float) -> None:
        """At each fix: the wait's deadline, the batches' grace."""
        t = self.seq.turn
        if t is None:
            return
        if now >= t.deadline_s:
            self.counts.timeouts += 1
            who = sorted(t.waiting | set(t.batches))
            self.fx.note(f"sequence: no plan from peer(s) {who} within {self.settings.agent.sequence_wait_s:g} s: "
                         "deciding without it")
            t.waiting.clear()
            t.batches.clear()
        for peer, (_, grace_end) in list(t.batches.items()):
            if now >= grace_end:
                self.counts.batch_grace_used += 1
                del t.batches[peer]
        self._check()

    def _check(self) -> None:
        """Our turn, once nobody ahead is left: plan (DECIDING from here on)."""
        t = self.seq.turn
        if t is None or t.waiting or t.batches:
            return
        self._end_turn_wait()
        state = self.mission.state
        if t.request_id == state.plan_request and state.phase is sm.Phase.PLANNING and not self.mission.finished:
            self.fx.emit(Plan(t.request_id, False))
        self.announce()  # (already DECIDING if the wait held the clock)

    def upkeep(self) -> None:
        """After every transition: a wait whose decision is gone (the mission ending, a re-plan) ends."""
        t, state = self.seq.turn, self.mission.state
        if t is not None and (self.mission.finished or state.phase is not sm.Phase.PLANNING
                              or state.plan_request != t.request_id):
            self._end_turn_wait()
        if state.phase not in DECIDING_PHASES:  # the decision is over (sent, or cut short)
            self.seq.decision_s = None

    def _end_turn_wait(self) -> None:
        t, self.seq.turn = self.seq.turn, None
        if t is None:
            return
        waited = max(0.0, self.tracker.mission_time() - t.since_s)
        self.counts.waited_s += waited
        self.counts.longest_s = max(self.counts.longest_s, waited)
