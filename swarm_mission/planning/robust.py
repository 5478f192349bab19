"""The ``robust`` optimizer's rule (pure): line 8 while it makes progress, the explorative decision
when it stops (docs/algorithm.md, "The optimizer", ``robust``).

Algorithm 1's line 8 — one gradient solve from x̂₀, the best sample the robot knows — is a hill
climb around the swarm's best sample: fast where the first bump the swarm finds leads to the
source, and a trap where it is a local peak (every robot solves from the same x̂₀ and stays there).
The rule keeps line 8 for every decision that is not in a trap (but for the peak leg, which is not a
trap's rule and needs no memory: ``planner.peak_in_reach``) and, for one that is, takes the
paper's Bayes-Swarm-Explorative decision instead (α = 0 in Eq. mainObjectiveFunc: Σ·Γ, the
uncertainty along the leg with the peers' plans pending, maximized by the global search): it flies
the robot to where the swarm knows least, which is where an unseen source can be.

A decision is in a trap when line 8's waypoint is

* a **stall** — closer to the robot than one sample spacing (the literal solve returned its start), or
* a **return** — within one sample spacing of one of the robot's last ``RECENT`` decision positions
  (the two-leg cycle back to x̂₀).

Once a robot is in a trap it keeps exploring until the best sample the swarm knows improves (a
new x̂₀: somewhere better to climb from); line 8 then takes over again. Without that memory the
next literal solve, started at the same x̂₀, flies straight back into the trap.

The memory is a small frozen value the planner hands back in its Plan and gets again at the
robot's next decision (as the GP's hyperparameters are): no state lives here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_mission.types import Point

RECENT = 4  # decision positions remembered for the return test
IMPROVEMENT = 1e-9  # of the known samples' range: a rise of the best sample by more is an improvement


@dataclass(frozen=True)
class SearchMemory:
    """What the robust optimizer remembers between one robot's decisions."""

    best_value: float = -math.inf  # the best sample value known at the last decision
    exploring: bool = False  # in a trap since the best sample last improved
    recent: tuple[Point, ...] = ()  # the robot's last decision positions, oldest first
    goal: Point | None = None  # where a far exploration is flying (planner.least_known_point), until reached

    def after(self, y: np.ndarray) -> "SearchMemory":
        """The memory as this decision sees it, with the samples ``y`` now known: a better best
        sample ends the exploring."""
        y = np.asarray(y, dtype=float)
        if y.size == 0:
            return self
        best = float(y.max())
        if best > self.best_value + IMPROVEMENT * float(best - y.min()):
            return SearchMemory(best, False, self.recent)  # out of the trap: no goal either
        return self

    def trapped(self, goal: Point | None = None) -> "SearchMemory":
        """In a trap, flying to ``goal`` (a far exploration's target) or to none."""
        point = None if goal is None else (float(goal[0]), float(goal[1]))
        return SearchMemory(self.best_value, True, self.recent, point)

    def remember(self, position: Point) -> "SearchMemory":
        """After the decision: ``position`` joins the recent decision positions."""
        point = (float(position[0]), float(position[1]))
        return SearchMemory(self.best_value, self.exploring, (*self.recent, point)[-RECENT:], self.goal)


def leaves_no_trap(waypoint: Point, position: Point, memory: SearchMemory, spacing: float) -> bool:
    """Line 8's waypoint is neither a stall nor a return to a recent decision position."""
    if math.dist(waypoint, position) < spacing:
        return False
    return all(math.dist(waypoint, p) >= spacing for p in memory.recent)
