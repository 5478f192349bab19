"""Decision announcements: what a mission agent tells its own autopilot about its decisions.

The message (docs/protocol.md, "Decision announcements"): NAMED_VALUE_INT on the autopilot link,
sent by the agent (system = the vehicle's sysid, component ``agent.compid``), broadcast (the
message has no target fields):

- ``name`` = ``DECIDING``; ``value`` = 1 while the agent is inside a decision (from the moment it
  takes its arrival at a waypoint, or the mission start, as the cue to plan, until the new target
  has been sent and the plan broadcast to the swarm), 0 once it is done;
- ``time_boot_ms`` = the autopilot's own stamp of the latest fix the agent holds (its "now" on the
  autopilot clock), so a listener can tell how late the announcement reached it;
- while a decision lasts, value 1 is sent again every ``REFRESH_PERIOD_S`` of wall time (with the
  agent's heartbeat): a listener can tell a long decision from an agent that died inside one;
- an agent sends value 0 once when it connects: a decision left open by an earlier run of the agent
  on the same vehicle is over.

A real autopilot does not act on it (ArduPilot routes a companion's broadcast NAMED_VALUE_INT to
its other links, like the agent's MSTATE; PX4 ignores it). sitl_stub's lockstep holds its clock
while any vehicle's agent is inside a decision (docs/sitl.md, "Lockstep"). The agent knows
nothing of who listens.

Pure: names and values only; the links send and parse.
"""

from __future__ import annotations

DECIDING_NAME = "DECIDING"
DECIDING = 1
DONE = 0
REFRESH_PERIOD_S = 1.0  # wall seconds between repeats of value 1 while a decision lasts


def announced_state(name: str | bytes, value: int) -> bool | None:
    """True (inside a decision) / False (done) for a DECIDING announcement, None for any other name."""
    if isinstance(name, bytes):
        name = name.decode("ascii", "replace")
    if name.rstrip("\x00") != DECIDING_NAME:
        return None
    return int(value) != DONE
