"""The agent's observation log and the pairing of sensor readings with filtered positions (pure).

``ObservationLog`` holds every sample the agent knows — its own and its peers' — keyed by
``(vehicle, seq)``, so a duplicate (a radio echo, a replayed journal line, a late fragment the
tunnel receiver could no longer recognize) is dropped wherever it comes from. It also tracks
which of the agent's own samples have not been broadcast yet.

``tag_reading`` makes an ``Observation`` of one signal reading: the vehicle's filtered position
*at the reading's own stamp* (``VehicleKalmanFilter.state_at``), not at whenever the message was
processed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm_mission.protocol.tunnel import QUANT_MARGIN
from swarm_mission.types import Observation


@dataclass
class ObservationLog:
    own_vehicle: int
    _by_key: dict[tuple[int, int], Observation] = field(default_factory=dict)
    _order: list[Observation] = field(default_factory=list)
    _unsent: list[Observation] = field(default_factory=list)
    next_seq: int = 0  # seq of our next own sample
    duplicates: int = 0
    rejected: int = 0  # non-finite samples

    def add(self, obs: Observation) -> bool:
        """Add one sample; False if it was a duplicate or unusable. Own samples are queued to send."""
        if not all(math.isfinite(v) for v in (obs.x, obs.y, obs.value, obs.t)):
            self.rejected += 1
            return False
        key = (obs.vehicle, obs.seq)
        if key in self._by_key:
            self.duplicates += 1
            return False
        self._by_key[key] = obs
        self._order.append(obs)
        if obs.vehicle == self.own_vehicle:
            self.next_seq = max(self.next_seq, obs.seq + 1)
            self._unsent.append(obs)
        return True

    def new_own(self, x: float, y: float, value: float, t: float) -> Observation | None:
        """Record one of our own samples under the next seq; None if unusable."""
        obs = Observation(float(x), float(y), float(value), float(t), self.own_vehicle, self.next_seq)
        return obs if self.add(obs) else None

    def take_unsent(self) -> list[Observation]:
        """Our own samples not broadcast yet (and forget that they were pending)."""
        out, self._unsent = self._unsent, []
        return out

    def mark_sent_through(self, seq: int) -> None:
        """Our own samples up to ``seq`` were broadcast already (journal replay)."""
        self._unsent = [o for o in self._unsent if o.seq > seq]

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, key: tuple[int, int]) -> bool:
        return key in self._by_key

    def keys(self) -> set[tuple[int, int]]:
        return set(self._by_key)

    def get(self, key: tuple[int, int]) -> Observation | None:
        return self._by_key.get(key)

    def all(self) -> list[Observation]:
        return list(self._order)

    def own_count(self) -> int:
        return sum(1 for o in self._order if o.vehicle == self.own_vehicle)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(X n×2, y n) of everything known, in arrival order: the planner's input."""
        if not self._order:
            return np.zeros((0, 2)), np.zeros(0)
        X = np.array([(o.x, o.y) for o in self._order], dtype=float)
        y = np.array([o.value for o in self._order], dtype=float)
        return X, y


def plausible(obs: Observation, arena, max_abs_value: float) -> bool:
    """A peer's sample we are willing to fit: inside the arena (with the tunnel codec's margin, for
    GPS noise at the edges) and with a value no signal of this mission could have. A peer that lies
    beyond these bounds is counted and dropped; within them nothing can tell a lie from a reading."""
    (x0, x1), (y0, y1) = arena
    mx, my = QUANT_MARGIN * (x1 - x0), QUANT_MARGIN * (y1 - y0)
    return (x0 - mx <= obs.x <= x1 + mx and y0 - my <= obs.y <= y1 + my and math.isfinite(obs.value)
            and abs(obs.value) <= max_abs_value)


def tag_reading(kf, time_boot_ms: int, value: float) -> tuple[float, float, float] | None:
    """(x, y, mission time) of a reading stamped ``time_boot_ms``, from the filter; None before its first fix."""
    if not kf.initialized or not math.isfinite(value):
        return None
    state = kf.state_at(time_boot_ms)
    return state.x, state.y, state.t
