"""The swarm link: our PeerUpdates out as TUNNEL frames, peers' frames in as tunnel events.

A second MAVLink connection (in simulation: the stub's swarm-radio port for this vehicle,
``udpout:127.0.0.1:PORT``; in the field: a mesh radio or UDP broadcast). Frames are broadcast
(``target_system = 0``) with the payload type from ``agent.tunnel_payload_type``. Decoding,
deduplication and reordering are the sans-IO codec's (``swarm_mission.protocol.tunnel``); this
module only moves bytes and counts. Garbage never raises: it is counted and dropped.

We also send a HEARTBEAT now and then: a UDP radio port only learns where to deliver our
peers' frames once we have said something, and a peer's heartbeat is not evidence of anything
we use (liveness is judged from valid tunnel frames).

With a swarm key (``security.key_file`` / ``passphrase``) every frame we send is signed with our
own link id (``swarm_link_id(sysid)``), and every frame we receive must carry a valid signature
with a newer time stamp than the last from its (link id, system, component) stream, or it is
dropped and counted before the codec sees it (``MavlinkConnection.enable_signing``).
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass
from typing import Callable

from swarm_mission.protocol import tunnel
from swarm_mission.protocol.signing import swarm_link_id

from .link import MavlinkConnection, mav

log = logging.getLogger("swarm_mission.agent.swarm_link")


@dataclass
class SwarmCounters:
    updates_sent: int = 0
    frames_sent: int = 0
    frames_received: int = 0  # TUNNEL messages that reached the codec
    unencodable: int = 0  # updates the codec refused (logged)
    samples_unrepresentable: int = 0  # own samples left out (outside the position box)
    send_errors: int = 0


class SwarmLink:
    def __init__(self, url: str, sysid: int, compid: int, arena, payload_type: int,
                 on_event: Callable[[object], None], key: bytes | None = None, accept_unsigned: bool = False):
        self.sysid = sysid
        self.arena = arena
        self.payload_type = payload_type
        self.link = MavlinkConnection(url, sysid, compid, name=f"swarm {sysid}")
        if key is not None:
            self.link.enable_signing(key, swarm_link_id(sysid), accept_unsigned)
        self.link.accept = lambda msg: msg.get_srcSystem() != sysid  # our own echo, if the medium loops back
        self.receiver = tunnel.TunnelReceiver(arena, payload_type=payload_type, own_sysid=sysid)
        self.counters = SwarmCounters()
        self._on_event = on_event
        self.link.on("TUNNEL", self._on_tunnel)

    def start(self) -> None:
        self.link.start()

    def close(self) -> None:
        self.link.close()

    def _on_tunnel(self, msg) -> None:
        self.counters.frames_received += 1
        try:
            payload, payload_type = tunnel.tunnel_payload(msg)
        except tunnel.TunnelDecodeError:
            self.receiver.feed(b"")  # counted as malformed by the receiver
            return
        for event in self.receiver.feed(payload, payload_type):
            self._on_event(event)

    def send_heartbeat(self) -> None:
        self.link.send(self.link.mav.heartbeat_encode(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                                                      0, 0, mav.MAV_STATE_ACTIVE))

    def send_named_int(self, name: str, value: int, stamp_ms: int) -> None:
        """NAMED_VALUE_INT to the peers (SWREADY, SWTURN), stamped ``stamp_ms``."""
        self.link.send(self.link.mav.named_value_int_encode(stamp_ms, name.encode(), int(value)))

    def encode(self, message) -> list[bytes]:
        """Payloads for ``message`` (a PeerUpdate or FoundReport); [] if the codec refuses it."""
        if isinstance(message, tunnel.PeerUpdate):
            kept = tunnel.representable(message, self.arena)
            self.counters.samples_unrepresentable += len(message.observations) - len(kept.observations)
            message = kept
            if not message.observations and message.waypoint is None:
                return []
        try:
            return tunnel.encode_update(message, self.arena, self.payload_type)
        except ValueError as exc:
            self.counters.unencodable += 1
            log.warning("vehicle %d: cannot encode %s: %s", self.sysid, type(message).__name__, exc)
            return []

    async def send(self, message) -> int:
        """Broadcast one message; the number of frames sent. Yields between frames."""
        payloads = self.encode(message)
        sent = 0
        for payload in payloads:
            if self.link.send(tunnel.tunnel_message(payload, self.payload_type, 0, 0)):
                sent += 1
            else:
                self.counters.send_errors += 1
            await asyncio.sleep(0)
        if payloads:
            self.counters.updates_sent += 1
        self.counters.frames_sent += sent
        return sent

    def summary(self) -> dict:
        rc = self.receiver.counters
        return {**vars(self.counters), "frames_ok": rc.frames_ok, "duplicates": rc.duplicates,
                "dropped_malformed": rc.dropped_malformed, "ignored_other_type": rc.ignored_other_type,
                "ignored_own": rc.ignored_own,
                "link": self.link.counters.as_dict()}
