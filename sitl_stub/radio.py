"""The simulated swarm radio: broadcast with range (true positions), loss and latency, seeded.

Pure: frames in with the sim time and the true positions, deliveries out when they fall due.
Frames are opaque bytes (raw MAVLink, signed or not) and are never re-encoded. One UDP
datagram is one radio packet: it is lost or delivered whole, per receiver independently.
"""

from __future__ import annotations

import heapq
import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np


@dataclass
class LinkStats:
    sent: int = 0  # packets offered from sender to this receiver (in range or not)
    out_of_range: int = 0
    lost: int = 0  # lost to radio.loss or to a drop fault
    delivered: int = 0


class Radio:
    """Broadcast medium. ``range_m`` (inf = unlimited), ``loss`` in [0, 1], ``latency_s`` sim seconds."""

    def __init__(self, range_m: float, loss: float, latency_s: float, rng: np.random.Generator):
        self.range_m = float(range_m)
        self.loss = float(loss)
        self.latency_s = float(latency_s)
        self.rng = rng
        self._queue: list[tuple[float, int, int, int, bytes, float]] = []  # (due, seq, receiver, sender, data, t_sent)
        self._seq = 0
        self.stats: dict[tuple[int, int], LinkStats] = defaultdict(LinkStats)

    def transmit(self, sender: int, data: bytes, t: float, positions: dict, receivers, extra_loss=None) -> int:
        """Offer one packet from ``sender`` at sim time ``t`` to each of ``receivers`` (sysids).

        ``positions`` maps sysid -> (x, y, z) true arena position; ``extra_loss(receiver)`` gives a
        further loss probability per receiver (drop faults on either end). Returns how many
        deliveries were scheduled.
        """
        sp = positions[sender]
        scheduled = 0
        for r in sorted(receivers):
            if r == sender:
                continue
            st = self.stats[(sender, r)]
            st.sent += 1
            rp = positions[r]
            if math.dist(sp, rp) > self.range_m:
                st.out_of_range += 1
                continue
            p_loss = self.loss
            if extra_loss is not None:
                p_loss = 1.0 - (1.0 - p_loss) * (1.0 - extra_loss(r))
            if p_loss > 0.0 and self.rng.random() < p_loss:
                st.lost += 1
                continue
            self._seq += 1
            heapq.heappush(self._queue, (t + self.latency_s, self._seq, r, sender, bytes(data), t))
            scheduled += 1
        return scheduled

    def next_due(self) -> float | None:
        return self._queue[0][0] if self._queue else None

    def due(self, t: float) -> list[tuple[int, int, bytes, float]]:
        """Pop every delivery due by ``t``: (receiver, sender, data, t_sent), in due order."""
        out = []
        while self._queue and self._queue[0][0] <= t:
            _, _, r, s, data, t_sent = heapq.heappop(self._queue)
            self.stats[(s, r)].delivered += 1
            out.append((r, s, data, t_sent))
        return out

    def pending(self) -> int:
        return len(self._queue)

    def stats_dict(self) -> dict:
        return {f"{s}->{r}": vars(st).copy() for (s, r), st in sorted(self.stats.items())}
