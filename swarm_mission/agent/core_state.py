"""The agent core's state in narrow pieces, and the one way out of a rule (pure).

``AgentCore`` (agent/core.py) composes its rules by phase — ``StartUpRules`` (core_startup.py),
``TransitRules`` and ``TargetSender`` (core_transit.py), ``SharingRules`` (core_sharing.py),
``SequenceRules`` (core_sequence.py) — and hands each, in its constructor, only the pieces below
that it reads or writes. Every piece has one owner that writes it (named in its docstring); the
others that are handed it only read it, or write the fields their own docstring names.

``Effects`` is what a rule may do besides changing its own state: emit actions (in order), feed
the state machine (the core's ``_step``), and report (summary events, observer calls, journal
records). Nothing here keeps a clock or does I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.core_events import Journal, Note, Observe

RECORDING_PHASES = frozenset({sm.Phase.FIRST_DECISION, sm.Phase.TRANSIT, sm.Phase.PLANNING,
                              sm.Phase.OPERATOR_CONTROL})


@dataclass(frozen=True)
class Settings:
    """What every rule may read and none changes: the config and what follows from it."""

    config: Any  # MissionConfig
    sysid: int
    rules: sm.MissionRules
    acceptance_m: float  # arrival radius
    max_abs_value: float  # a peer's sample beyond this is implausible

    @property
    def agent(self):
        return self.config.agent

    @property
    def mission(self):
        return self.config.mission


@dataclass
class MissionStatus:
    """The state machine's state and whether the mission is over. Written by the core alone
    (``AgentCore._step`` / ``_finish``); every rule may read it."""

    state: sm.MissionState
    finished: bool = False

    def recording(self, started: bool) -> bool:
        """Samples count from the mission start until the mission starts ending."""
        return started and not self.state.ending and self.state.phase in RECORDING_PHASES


@dataclass
class AutopilotState:
    """The autopilot as its heartbeats showed it. Written by ``StartUpRules``; read by the core
    (a command's effect), ``StartUpRules``' takeoff (armed) and the shell (``connected``, ``link_lost``)."""

    connected: bool = False
    link_lost: bool = False
    last_mode: str | None = None
    last_armed: bool | None = None


@dataclass
class ClimbState:
    """The takeoff under way: the relative altitude aimed at and its deadline (autopilot ms).
    Written by ``StartUpRules``."""

    rel_alt: float | None = None
    deadline_ms: int | None = None


@dataclass
class BarrierState:
    """The start barrier. Written by ``StartUpRules``; ``peers_ready`` also by ``SharingRules``
    (a peer that talks on the tunnel is past its start)."""

    peers_ready: set[int] = field(default_factory=set)  # peers heard at their layer (READY) or searching
    since_ms: int | None = None
    since_wall: float | None = None
    ready_sent_ms: int | None = None


@dataclass
class TargetState:
    """The position target (arena x, y, alt above the origin) and the last one sent (the fence's
    fallback for a NaN target). Written by ``TargetSender`` and by the core's journal restore."""

    target: tuple[float, float, float] | None = None
    last_sent: tuple[float, float, float] | None = None


@dataclass
class TransitState:
    """Legs and plans. Written by ``TransitRules`` (``decisions`` also by the journal restore);
    the core reads it for the planner's inputs."""

    decisions: int = 0
    progress: Any = None  # tracking.TargetProgress of the leg flown
    last_plan: Any = None
    last_plan_peers: list[int] = field(default_factory=list)
    warm_start: Any = None  # the last plan's hyperparameters
    planner_memory: Any = None  # the planner's memory between decisions (a restart begins afresh)


@dataclass
class SharingState:
    """What we broadcast. Written by ``SharingRules`` (``batch`` also by the journal restore)."""

    batch: int = 0
    detected: bool = False
    final_broadcast_sent: bool = False


@dataclass
class ResumeState:
    """What a replayed journal said. Written by the core's ``restore``; read by ``StartUpRules``
    (an ending under way is ended again once connected)."""

    resumed: bool = False
    replayed_ending: dict | None = None


class Effects:
    """The actions a rule emits (in order) and its reports; ``step`` feeds the state machine."""

    def __init__(self, sysid: int, tracker, summary, step: Callable[[Any], None]):
        self.sysid, self.tracker, self.summary = sysid, tracker, summary
        self.step = step
        self.out: list = []
        self.journaling = False

    def emit(self, action) -> None:
        self.out.append(action)

    def journal(self, method: str, *args, **kwargs) -> None:
        if self.journaling:
            self.out.append(Journal(method, args, tuple(kwargs.items())))

    def note(self, text: str) -> None:
        self.summary.events.append(text)
        self.out.append(Note(text))
        self.observe("on_event", self.sysid, self.tracker.mission_time(), text)

    def observe(self, method: str, *args) -> None:
        self.out.append(Observe(method, args))

    def capture(self, rule, *args) -> list:
        """The actions ``rule(*args)`` emits, apart from those of the event being handled."""
        saved, self.out = self.out, []
        try:
            rule(*args)
            return self.out
        finally:
            self.out = saved
