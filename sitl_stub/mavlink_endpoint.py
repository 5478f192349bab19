"""MAVLink 2 over UDP: pymavlink as the codec only (no mavutil connections), one codec per link.

- ``Encoder``: a ``MAVLink(file=sink, srcSystem, srcComponent)`` whose sends are collected as bytes,
  with its own sequence numbers (one per link, like ArduPilot's channels).
- ``FrameParser``: splits one UDP datagram into messages with ``parse_buffer`` in robust mode;
  garbage, bad CRCs and truncated frames are counted and dropped, the parser never raises and
  never carries half a frame into the next datagram.
- ``Channel``: one vehicle's view of one link (its autopilot link or the ground endpoint):
  where to send, its message intervals (SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM) and counters.
  With ``enable_signing`` (``security.sign_autopilot_link``, docs/security.md) the channel signs
  what it sends and ``admit`` judges each inbound frame with a ``SignatureVerifier``, like
  ArduPilot with a signing key: unsigned or badly signed frames are ignored (and counted), except
  an unsigned RADIO_STATUS (from a telemetry radio, which cannot sign).
"""

from __future__ import annotations

import math
import socket

from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.protocol.framing import drop_partial_frame
from swarm_mission.protocol.signing import (ACCEPTING, SignatureVerifier, advance_timestamp, configure_codec,
                                            frame_is_signed, start_signing, verifier_summary)


class _Sink:
    __slots__ = ("data",)

    def __init__(self):
        self.data = b""

    def write(self, buf) -> None:
        self.data = bytes(buf)


class Encoder:
    def __init__(self, sysid: int, compid: int = 1):
        self._sink = _Sink()
        self.mav = mav.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)

    def __getattr__(self, name):  # xxx_encode helpers of the codec
        return getattr(self.mav, name)

    def enable_signing(self, key: bytes, link_id: int, timestamp: int) -> None:
        configure_codec(self.mav, key, link_id, timestamp)

    def pack(self, msg, timestamp: int = 0) -> bytes:
        """The frame of ``msg``; signed (when signing) with a time stamp at least ``timestamp``."""
        if self.mav.signing.sign_outgoing and timestamp:
            advance_timestamp(self.mav, timestamp)
        self.mav.send(msg)
        return self._sink.data


class FrameParser:
    def __init__(self):
        self.mav = mav.MAVLink(None)
        self.mav.robust_parsing = True
        self.bad_bytes = 0
        self.bad_frames = 0
        self.frames = 0

    def _decode(self, data: bytes) -> list:
        out = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # robust mode should not raise; a codec bug must not kill the stub
            msgs = []
            self.bad_frames += 1
        for m in msgs:
            if isinstance(m, mav.MAVLink_bad_data):
                self.bad_frames += 1
                self.bad_bytes += len(m.data)
            else:
                out.append(m)
        return out

    def parse(self, data: bytes) -> list:
        """Decode every complete, valid frame in ``data`` (one datagram); count and skip the rest."""
        out = self._decode(data)
        left = drop_partial_frame(self.mav)
        if left:
            self.bad_bytes += left
            self.bad_frames += 1
        self.frames += len(out)
        return out


class StreamParser(FrameParser):
    """FrameParser for a byte stream (TCP): a frame split across reads is kept for the next one."""

    def parse(self, data: bytes) -> list:
        out = self._decode(data)
        self.frames += len(out)
        return out


def tcp_listener(host: str, port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((host, port))
        s.listen(1)
    except OSError:
        s.close()
        raise
    s.setblocking(False)
    return s


def parse_hostport(text: str) -> tuple[str, int] | None:
    if not text:
        return None
    text = text.split("://", 1)[-1]
    host, _, port = text.rpartition(":")
    return (host or "127.0.0.1", int(port))


# Sockets a parent bound for us (``sitl-stub --inherit-sockets``), by port: the parent reserved
# the range by binding it, so there is no check-then-bind race (swarm_mission.gcs.ports).
_INHERITED: dict[int, socket.socket] = {}


def adopt_sockets(spec: str) -> None:
    """Take over ``PORT=FD,...`` (bound UDP sockets inherited from the parent); ``udp_socket``
    returns them instead of binding. ValueError if an fd is not a UDP socket bound to its port."""
    for item in filter(None, spec.split(",")):
        port_text, _, fd_text = item.partition("=")
        port, fd = int(port_text), int(fd_text)
        try:
            sock = socket.socket(fileno=fd)
        except OSError as exc:
            raise ValueError(f"--inherit-sockets: fd {fd} is not a socket ({exc.strerror})") from None
        if sock.type != socket.SOCK_DGRAM or sock.getsockname()[1] != port:
            raise ValueError(f"--inherit-sockets: fd {fd} is not a UDP socket bound to port {port}")
        _INHERITED[port] = sock


def udp_socket(host: str, port: int) -> socket.socket:
    inherited = _INHERITED.pop(port, None)
    if inherited is not None and inherited.getsockname()[0] == host:
        inherited.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        inherited.setblocking(False)
        return inherited
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.bind((host, port))
    except OSError:  # a taken port: don't leak the socket (the caller tries another range)
        s.close()
        raise
    s.setblocking(False)
    return s


def send_to(sock: socket.socket, data: bytes, addr) -> bool:
    try:
        sock.sendto(data, addr)
        return True
    except (BlockingIOError, OSError):  # full buffer, ICMP port-unreachable, ... : UDP may lose it
        return False


class Channel:
    """One link of one vehicle: destinations, stream schedule, codec and counters."""

    def __init__(self, name: str, sysid: int, default_hz: float, streamed=()):
        self.name = name
        self.enc = Encoder(sysid)
        self.intervals: dict[int, float] = {}  # msgid -> sim seconds between messages
        self.next_due: dict[int, float] = {}
        self.default_hz = float(default_hz)
        self.default_streams = tuple(streamed)
        self.tx = 0
        self.rx = 0
        self.verifier: SignatureVerifier | None = None
        if default_hz > 0:
            for msgid in streamed:
                self.intervals[msgid] = 1.0 / default_hz
                self.next_due[msgid] = 0.0

    def enable_signing(self, key: bytes, link_id: int, accept_unsigned: bool, timestamp: int) -> None:
        """Sign this channel's frames (as ``link_id``) and verify what arrives on it."""
        self.verifier = start_signing(self.enc.mav, key, link_id, timestamp, accept_unsigned)

    def admit(self, msg, now_stamp: int) -> bool:
        """May ``msg`` be acted on? Always without signing; else its raw frame must verify."""
        if self.verifier is None:
            return True
        frame = msg.get_msgbuf()
        if msg.get_msgId() == mav.MAVLINK_MSG_ID_RADIO_STATUS and not frame_is_signed(frame):
            return True  # ArduPilot takes an unsigned RADIO_STATUS: the radio cannot sign
        return self.verifier.check(frame, now_stamp) in ACCEPTING

    def signing_summary(self) -> dict | None:
        return verifier_summary(self.verifier)

    def set_interval(self, msgid: int, interval_s: float | None, now: float) -> None:
        """interval None or <= 0: stop; else send every ``interval_s`` sim seconds from now."""
        if interval_s is None or interval_s <= 0 or not math.isfinite(interval_s):
            self.intervals.pop(msgid, None)
            self.next_due.pop(msgid, None)
        else:
            self.intervals[msgid] = max(interval_s, 1e-3)
            self.next_due[msgid] = now

    def default_interval(self, msgid: int) -> float | None:
        """What SET_MESSAGE_INTERVAL with interval 0 restores (the configured default rate)."""
        if self.default_hz > 0 and msgid in self.default_streams:
            return 1.0 / self.default_hz
        return None

    def due(self, now: float) -> list[int]:
        """Message ids whose next send time has come; schedules the following one."""
        out = []
        for msgid, interval in self.intervals.items():
            nd = self.next_due.get(msgid, now)
            if nd <= now + 1e-9:
                out.append(msgid)
                nd += interval
                if nd <= now:  # fell behind (a stall): don't burst, resume from now
                    nd = now + interval
                self.next_due[msgid] = nd
        return out

    def next_time(self) -> float | None:
        return min(self.next_due.values()) if self.next_due else None
