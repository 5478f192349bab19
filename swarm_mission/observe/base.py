"""The observer protocol: what a simulator or agent reports at each event (Rerun implements it later).

The fast simulator calls these methods in event order, with mission time in seconds. Every
method has a no-op default in ``NullObserver``, so an observer implements only what it needs
(subclass ``NullObserver``). Observers must not change what they are given.

Optional hooks, called only on observers that define them (``getattr``): ``on_model(robot, t, X, y,
hyper)`` after a model-based plan (the data and GP hyperparameters the robot planned with; the
Rerun observer draws the GP from them), and ``on_state`` and ``on_position`` in the agents.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class MissionObserver(Protocol):
    def on_mission_start(self, config: Any, n_robots: int, truth: Any) -> None:
        """Once, before the first event. ``truth`` is the ground-truth field (simulation only) or None."""

    def on_observation(self, robot: int, obs: Any) -> None:
        """A sensor sample taken by ``robot`` (1-based): a ``swarm_mission.types.Observation``."""

    def on_plan(self, robot: int, t: float, position: Any, plan: Any, leg: Any) -> None:
        """``robot`` planned at ``t`` from ``position``: the planner's ``Plan`` and the leg it flies
        (``swarm_mission.mission.legs.Leg``: start, end, t_start, t_end)."""

    def on_message(self, message: Any, receiver: int, t: float, outcome: str) -> None:
        """A broadcast's fate at one receiver: outcome is 'delivered' (at ``t``), 'lost' or
        'out_of_range' (decided at send time ``t``)."""

    def on_found(self, robot: int, t: float, position: Any, heard_at: float | None = None) -> None:
        """``robot`` came within ε of the source at ``t`` (the mission ends). An agent that hears a
        peer's FOUND passes ``t`` as the finder stamped it (the finder's clock) and ``heard_at``,
        its own mission time when it heard it."""

    def on_model(self, robot: int, t: float, X: Any, y: Any, hyper: Any) -> None:
        """After a model-based replan of ``robot`` at ``t``: the data it planned with (``X`` (n, 2),
        ``y`` (n,): read-only views, valid during the call) and the GP hyperparameters it fitted
        (``planning.gp.GPHyper``), so an observer can draw the robot's model without refitting.
        Called outside the planner's timings; an observer that draws it bounds its own cost."""

    def on_mission_end(self, result: Any) -> None:
        """Once, with the mission's result (``swarm_mission.sim.result.MissionResult``)."""

    def on_state(self, robot: int, t: float, phase: str, reason: str) -> None:
        """A mission agent's state machine changed phase (``phase``: the new phase's name) at mission time ``t``."""

    def on_event(self, robot: int, t: float, text: str) -> None:
        """Something worth a line in the event log: a command rejected, a failsafe, a peer expired, ..."""

    def on_position(self, robot: int, t: float, position: Any) -> None:
        """A mission agent's vehicle is at ``position`` (x, y) at mission time ``t``: every position
        fix once its search is over (the return, the landing; while it searches its samples carry
        its positions)."""


class NullObserver:
    """Observes nothing; subclass it and override the events you care about."""

    def on_mission_start(self, config: Any, n_robots: int, truth: Any) -> None:
        pass

    def on_observation(self, robot: int, obs: Any) -> None:
        pass

    def on_plan(self, robot: int, t: float, position: Any, plan: Any, leg: Any) -> None:
        pass

    def on_message(self, message: Any, receiver: int, t: float, outcome: str) -> None:
        pass

    def on_found(self, robot: int, t: float, position: Any, heard_at: float | None = None) -> None:
        pass

    def on_model(self, robot: int, t: float, X: Any, y: Any, hyper: Any) -> None:
        pass

    def on_mission_end(self, result: Any) -> None:
        pass

    def on_state(self, robot: int, t: float, phase: str, reason: str) -> None:
        pass

    def on_event(self, robot: int, t: float, text: str) -> None:
        pass

    def on_position(self, robot: int, t: float, position: Any) -> None:
        pass


class RecordingObserver(NullObserver):
    """Keeps every event as ``(name, args)`` in ``events``: for tests and debugging."""

    def __init__(self):
        self.events: list[tuple[str, tuple]] = []

    def on_mission_start(self, config, n_robots, truth):
        self.events.append(("mission_start", (config, n_robots, truth)))

    def on_observation(self, robot, obs):
        self.events.append(("observation", (robot, obs)))

    def on_plan(self, robot, t, position, plan, leg):
        self.events.append(("plan", (robot, t, position, plan, leg)))

    def on_message(self, message, receiver, t, outcome):
        self.events.append(("message", (message, receiver, t, outcome)))

    def on_found(self, robot, t, position, heard_at=None):
        self.events.append(("found", (robot, t, position) if heard_at is None else (robot, t, position, heard_at)))

    def on_mission_end(self, result):
        self.events.append(("mission_end", (result,)))

    def on_state(self, robot, t, phase, reason):
        self.events.append(("state", (robot, t, phase, reason)))

    def on_event(self, robot, t, text):
        self.events.append(("event", (robot, t, text)))

    def on_position(self, robot, t, position):
        self.events.append(("position", (robot, t, position)))

    def of(self, name: str) -> list[tuple]:
        return [args for kind, args in self.events if kind == name]
