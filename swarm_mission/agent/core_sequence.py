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

from swarm_mission.agent.core_events import DECIDING_PHASES, Plan, SendTurn, TurnHoldDue, TurnHoldTimer
from swarm_mission.agent import state_machine as sm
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


class SequenceRules:
    """``AgentCore``'s sequence handlers (state: ``decision_s``, ``next_s``, ``peer_next_s``, ``turn``)."""

    def _init_sequence(self) -> None:
        self.sequencing = self.agent_cfg.decide_in_sequence and self.config.mission.robots > 1
        self.decision_s: float | None = None  # the open decision's nominal instant (None: no decision open)
        self.next_s: float | None = None  # our next decision's nominal instant, from our last plan
        self.arrived_on_schedule = False  # the open decision ends a leg (it is on the nominal clock)
        self.plan_position = None  # where the last plan was made: its leg's planned start
        self.peer_next_s: dict[int, float] = {}  # peer sysid -> its next decision's nominal instant
        self.peer_arrived_ms: dict[int, int] = {}  # peer sysid -> the decision it last said it arrived for (SWTURN, ms)
        self.turn: TurnWait | None = None
        self.turn_hold_serial = 0
        self.sequence = SequenceCounts(enabled=self.sequencing)

    # ===================================================================== our decision

    def _begin_plan(self, request_id: int, first: bool) -> None:
        """The state machine's StartPlanning: plan now, or once the peers ahead have planned."""
        new = self.decision_s is None  # else a retry of a failed plan: it keeps its instant
        if new:
            self.decision_s = self._nominal_instant(first)
        plan = Plan(request_id, first)
        if not self.sequencing or first:  # the first decision is the fan: it reads no peer's plan
            return self._out.append(plan)
        if new:
            self._out.append(SendTurn(turn_stamp_ms(self.decision_s)))  # at our waypoint: peers waiting may hold
        now = self.tracker.mission_time()
        live = {p: due for p, due in self.peer_next_s.items()
                if self.peers.is_alive(p, now) and self.peers.peers[p].found is None}
        ahead = peers_ahead(self.decision_s, self.sysid, live, self.config.mission.horizon)
        if not ahead:
            return self._out.append(plan)
        self.turn = TurnWait(request_id, now, now + self.agent_cfg.sequence_wait_s, set(ahead))
        self.sequence.waits += 1
        for peer in ahead:
            self.sequence.waited_for[peer] = self.sequence.waited_for.get(peer, 0) + 1
        self._update_hold()

    def _nominal_instant(self, first: bool) -> float:
        if first:
            return 0.0  # the mission start: every first decision is at nominal 0
        if self.arrived_on_schedule and self.next_s is not None:
            self.arrived_on_schedule = False
            self.sequence.decisions_on_schedule += 1
            return self.next_s
        self.sequence.decisions_off_schedule += 1
        return self.tracker.mission_time()

    def _schedule_next(self, waypoint) -> float | None:
        """At our waypoint's send: the decision is over; the next one's nominal instant (broadcast)."""
        decision_s, self.decision_s = self.decision_s, None
        if decision_s is None or self.plan_position is None:
            self.next_s = None
            return None
        m = self.config.mission
        self.next_s = next_decision_time(decision_s, self.plan_position, waypoint, m.speed, m.sensor_rate)
        return self.next_s

    # ===================================================================== holding the clock

    def _on_turn_announced(self, sender: int, decision_ms: int) -> None:
        """A peer's SWTURN: it is at its waypoint for its decision due at ``decision_ms``."""
        self.peer_arrived_ms[sender] = int(decision_ms)
        self._update_hold()

    def _update_hold(self) -> None:
        """Hold (count as inside a decision) while every peer ahead we still wait for has arrived."""
        t = self.turn
        if t is None:
            return
        want = not t.hold_expired and all(
            p in self.peer_next_s and self.peer_arrived_ms.get(p) == turn_stamp_ms(self.peer_next_s[p])
            for p in t.waiting)
        if want == t.holding:
            return
        t.holding = want
        if want:
            self.sequence.holds += 1
            self._start_hold_timer()
        self._announce_decision()

    def _start_hold_timer(self) -> None:
        """The hold's wall allowance starts (again): a TurnHoldDue of an older serial is ignored."""
        self.turn_hold_serial += 1
        self._out.append(TurnHoldTimer(self.turn_hold_serial, self.agent_cfg.sequence_hold_s))

    def _on_turn_hold_due(self, e: TurnHoldDue) -> None:
        t = self.turn
        if t is None or not t.holding or e.serial != self.turn_hold_serial:
            return
        self.sequence.holds_expired += 1
        t.hold_expired = True
        self._update_hold()

    # ===================================================================== peers' plans, the clock

    def _peer_plan_in(self, sender: int, batch: int, next_s: float | None) -> None:
        """A peer's newest plan (the peer table kept it): its next decision; our wait may be over."""
        if next_s is None:
            self.peer_next_s.pop(sender, None)
        else:
            self.peer_next_s[sender] = next_s
        t = self.turn
        if t is None or sender not in t.waiting:
            return
        if next_s is not None and turn(next_s, sender) < turn(self.decision_s, self.sysid):
            return  # a plan from before its turn (late, reordered): still ahead of us
        t.waiting.discard(sender)
        t.batches[sender] = (batch, self.tracker.mission_time() + BATCH_GRACE_S)
        if t.holding:  # progress: the hold's wall allowance counts from here (a slow planner ahead is no loss)
            self._start_hold_timer()
        self._sequence_check()
        self._update_hold()  # the peers left may all have arrived

    def _peer_batch_complete(self, sender: int, batch: int) -> None:
        t = self.turn
        if t is not None and t.batches.get(sender, (None,))[0] == batch:
            del t.batches[sender]
            self._sequence_check()

    def _sequence_tick(self, now: float) -> None:
        """At each fix: the wait's deadline, the batches' grace."""
        t = self.turn
        if t is None:
            return
        if now >= t.deadline_s:
            self.sequence.timeouts += 1
            who = sorted(t.waiting | set(t.batches))
            self._note(f"sequence: no plan from peer(s) {who} within {self.agent_cfg.sequence_wait_s:g} s: "
                       "deciding without it")
            t.waiting.clear()
            t.batches.clear()
        for peer, (_, grace_end) in list(t.batches.items()):
            if now >= grace_end:
                self.sequence.batch_grace_used += 1
                del t.batches[peer]
        self._sequence_check()

    def _sequence_check(self) -> None:
        """Our turn, once nobody ahead is left: plan (DECIDING from here on)."""
        t = self.turn
        if t is None or t.waiting or t.batches:
            return
        self._end_turn_wait()
        if t.request_id == self.state.plan_request and self.state.phase is sm.Phase.PLANNING and not self.finished:
            self._out.append(Plan(t.request_id, False))
        self._announce_decision()  # (already DECIDING if the wait held the clock)

    def _sequence_upkeep(self) -> None:
        """After every transition: a wait whose decision is gone (the mission ending, a re-plan) ends."""
        t = self.turn
        if t is not None and (self.finished or self.state.phase is not sm.Phase.PLANNING
                              or self.state.plan_request != t.request_id):
            self._end_turn_wait()
        if self.state.phase not in DECIDING_PHASES:  # the decision is over (sent, or cut short)
            self.decision_s = None

    def _end_turn_wait(self) -> None:
        t, self.turn = self.turn, None
        if t is None:
            return
        waited = max(0.0, self.tracker.mission_time() - t.since_s)
        self.sequence.waited_s += waited
        self.sequence.longest_s = max(self.sequence.longest_s, waited)
