"""The scenario's ground truth (pure): what the world is, not what a robot knows of it.

``field`` (``SignalField``: the signal field f(x), the source and the grid the mapping error is
scored on), ``detection`` (when a leg or a flown path first comes within ε of the source: the
detector's truth), ``sensing`` (a reading is the true value plus the sensor's noise: the sensor's
truth), ``starts`` (where each simulated robot stands at the start).

Imported by the two simulators (``sim/``, ``sitl_stub/`` and its ArduPilot relay) and by the ground
station only where it scores a run against the truth (``gcs/run_summary.py``, ``gcs/recording.py``,
the orchestrator's truth for the recording). The agent side (``agent/``, ``planning/``,
``estimation/``, ``protocol/``, ``mission/``, ``observe/``) never imports it
(tests/test_architecture.py).
"""

from .field import SignalField

__all__ = ["SignalField"]
