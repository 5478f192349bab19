"""One observer that forwards every event to several (a Rerun file per agent, a journal, a test recorder)."""

from __future__ import annotations

from typing import Any

from .base import NullObserver


class FanOutObserver(NullObserver):
    """Calls each observer in order; optional hooks (``on_model``, ``on_state``, ...) only on those that have them."""

    def __init__(self, *observers: Any):
        self.observers = [o for o in observers if o is not None]

    def _forward(self, name: str, *args, **kwargs) -> None:
        for observer in self.observers:
            method = getattr(observer, name, None)
            if method is not None:
                method(*args, **kwargs)

    def on_mission_start(self, config, n_robots, truth):
        self._forward("on_mission_start", config, n_robots, truth)

    def on_observation(self, robot, obs):
        self._forward("on_observation", robot, obs)

    def on_plan(self, robot, t, position, plan, leg):
        self._forward("on_plan", robot, t, position, plan, leg)

    def on_model(self, robot, t, X, y, hyper):
        self._forward("on_model", robot, t, X, y, hyper)

    def on_message(self, message, receiver, t, outcome):
        self._forward("on_message", message, receiver, t, outcome)

    def on_found(self, robot, t, position, heard_at=None):
        self._forward("on_found", robot, t, position, *(() if heard_at is None else (heard_at,)))

    def on_state(self, robot, t, phase, reason):
        self._forward("on_state", robot, t, phase, reason)

    def on_event(self, robot, t, text, **kwargs):
        self._forward("on_event", robot, t, text, **kwargs)

    def on_position(self, robot, t, position):
        self._forward("on_position", robot, t, position)

    def on_mission_end(self, result):
        self._forward("on_mission_end", result)
