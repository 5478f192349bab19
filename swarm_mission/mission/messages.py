"""What a vehicle tells its peers (pure data): one ``PeerUpdate`` type for both ways to fly.

The fast simulator delivers it in-process; the full stack encodes it into TUNNEL frames
(``protocol.tunnel.encode_update``, which also carries ``batch``, its per-sender id on the wire).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from swarm_mission.types import Observation, PeerPlan, Point


@dataclass(frozen=True)
class PeerUpdate:
    """A vehicle's broadcast after planning: its last leg's samples and its next leg.

    ``observations`` must all be the sender's own (``vehicle == sender``). ``leg_start`` and
    ``waypoint`` go together (both or neither: a final broadcast carries samples only).
    ``stamp`` is the sender's mission time in seconds. ``next_decision_s``: when the sender
    decides next on the nominal clock (``mission.schedule``; None: it keeps no schedule).
    """

    sender: int
    batch: int
    stamp: float
    observations: tuple[Observation, ...] = ()
    leg_start: Point | None = None
    waypoint: Point | None = None
    next_decision_s: float | None = None

    @property
    def plan(self) -> PeerPlan | None:
        if self.leg_start is None or self.waypoint is None:
            return None
        return PeerPlan(self.sender, self.leg_start, self.waypoint, self.stamp)

    @cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(X k×2, y k) of the samples (computed once: every receiver reads the same)."""
        if not self.observations:
            return np.empty((0, 2)), np.empty(0)
        X = np.array([(o.x, o.y) for o in self.observations], dtype=float)
        y = np.array([o.value for o in self.observations], dtype=float)
        return X, y
