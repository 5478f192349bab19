"""Commands to many vehicles with COMMAND_ACK matching and retries (skybrush-server's habit).

Each vehicle's matcher is armed before the command is sent; an ACK counts only when it comes from
that sysid, answers that command and is addressed to us (or to everyone). A vehicle that did not
answer within ``timeout`` gets the command again (``confirmation`` counts the re-sends, as
MAVLink asks), up to ``retries`` times. MAV_RESULT_IN_PROGRESS is not an answer yet.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .groundlink import MAV_RESULT_NAMES, Fleet, GroundLink, mav


class CommandRejected(Exception):
    """The vehicle answered with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, sysid: int, command: int, result: int):
        self.sysid, self.command, self.result = sysid, command, result
        super().__init__(f"vehicle {sysid}: command {command} {MAV_RESULT_NAMES.get(result, result)}")


class CommandTimeout(Exception):
    """No COMMAND_ACK after every retry."""


@dataclass
class CommandOutcome:
    sysid: int
    command: int
    result: int | None  # MAV_RESULT, None: no ACK at all
    attempts: int
    ack_after_s: float | None  # wall seconds from the first send to the ACK

    @property
    def accepted(self) -> bool:
        return self.result == mav.MAV_RESULT_ACCEPTED

    @property
    def result_name(self) -> str:
        return "NO ACK" if self.result is None else MAV_RESULT_NAMES.get(self.result, str(self.result))

    def raise_for_result(self) -> None:
        if self.result is None:
            raise CommandTimeout(f"vehicle {self.sysid}: no COMMAND_ACK for command {self.command} "
                                 f"after {self.attempts} attempts")
        if not self.accepted:
            raise CommandRejected(self.sysid, self.command, self.result)


def command_all(link: GroundLink, sysids, command: int, *params: float, timeout: float = 1.0,
                retries: int = 2, fleet: Fleet | None = None) -> dict[int, CommandOutcome]:
    """Send COMMAND_LONG ``command`` to every sysid at once and collect one ACK from each.

    Messages read meanwhile are folded into ``fleet`` (if given), so the caller's view of modes
    stays current.
    """
    ours = link.mav.srcSystem
    started = time.monotonic()
    outcomes = {s: CommandOutcome(s, command, None, 0, None) for s in sysids}
    waiting = set(outcomes)
    for attempt in range(retries + 1):
        if not waiting:
            break
        for sysid in sorted(waiting):
            outcomes[sysid].attempts += 1
            link.command_long(sysid, command, *params, confirmation=attempt)
        deadline = time.monotonic() + timeout
        while waiting and time.monotonic() < deadline:
            for msg in link.poll(min(0.05, max(0.0, deadline - time.monotonic()))):
                if fleet is not None:
                    fleet.ingest(msg)
                if msg.get_type() != "COMMAND_ACK":
                    continue
                sysid = msg.get_srcSystem()
                if sysid not in waiting or msg.command != command:
                    continue
                if getattr(msg, "target_system", 0) not in (0, ours):
                    continue
                if msg.result == mav.MAV_RESULT_IN_PROGRESS:
                    continue
                outcomes[sysid].result = msg.result
                outcomes[sysid].ack_after_s = time.monotonic() - started
                waiting.discard(sysid)
    return outcomes


def discover(link: GroundLink, fleet: Fleet, window_s: float, expect: int | None = None) -> list[int]:
    """Listen for ``window_s`` (or until ``expect`` vehicles are known); returns their sysids."""
    deadline = time.monotonic() + window_s
    next_hello = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_hello:  # an udpout: peer answers only once it has heard us
            link.hello()
            next_hello = time.monotonic() + 1.0
        for msg in link.poll(min(0.1, max(0.0, deadline - time.monotonic()))):
            fleet.ingest(msg)
        if expect is not None and len(fleet.vehicles) >= expect:
            break
    return sorted(fleet.vehicles)
