"""MAVLink 2 message signing: keys, link ids, time stamps, and a verifier (sans-IO).

The MAVLink 2 signing spec (mavlink.io/en/guide/message_signing.html): a signed frame ends in a
13-byte block — link id (1), time stamp (6, units of 10 µs since 2015-01-01 UTC), signature
(6) = the first 6 bytes of SHA-256(secret key ‖ the frame up to and including the time stamp).
A receiver keeps, per stream (link id, system id, component id), the last time stamp it
accepted, and rejects one that does not increase (a replay); a stream it has not seen yet is
accepted only if its time stamp is no more than a minute behind the receiver's own.

pymavlink implements this, but updates the stream's time stamp *before* comparing the
signature, so one forged frame with a far-future time stamp — signed with any key — blocks the
real sender's stream until its clock catches up. ``SignatureVerifier`` does the checks in the
spec's order (signature first, then the time stamp is recorded) and counts each kind of
rejection; the link shells run every inbound frame through it. Outgoing frames are signed by
pymavlink's own ``MAVLink.setup_signing`` (``sign_outgoing=True``).
"""

from __future__ import annotations

import hashlib
import hmac
from collections import OrderedDict
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

SIGNATURE_BLOCK = 13  # link id (1) + time stamp (6) + signature (6)
IFLAG_SIGNED = 0x01
EPOCH_2015_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
TICKS_PER_SECOND = 100_000  # the time stamp counts 10 µs
NEW_STREAM_TOLERANCE = 60 * TICKS_PER_SECOND  # a new stream may be at most a minute behind us
KEY_BYTES = 32


class SigningKeyError(ValueError):
    """A signing key that cannot be used (wrong size, unreadable file)."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key MAVProxy derives from a passphrase (``signing setup``): SHA-256."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key(path: str | Path) -> bytes:
    """A key file: 32 raw bytes, or 64 hexadecimal characters (whitespace ignored)."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key file {path}: {exc.strerror}") from None
    if len(data) == KEY_BYTES:
        return data
    text = data.decode("ascii", errors="replace").strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    raise SigningKeyError(f"signing key file {path} must hold 32 raw bytes or 64 hex digits (found {len(data)} bytes)")


def signing_timestamp(unix_seconds: float) -> int:
    """Wall-clock time as a MAVLink signing time stamp (10 µs since 2015-01-01 UTC)."""
    return max(0, int((unix_seconds - EPOCH_2015_UNIX_S) * TICKS_PER_SECOND))


def swarm_link_id(sysid: int) -> int:
    """Each agent signs its swarm-link frames with its own link id (its sysid, 1..255)."""
    return sysid & 0xFF


AUTOPILOT_LINK_ID = 0  # the autopilot link is point to point: one link id suffices


def frame_is_signed(frame: bytes | bytearray) -> bool:
    return len(frame) > 2 and frame[0] == 0xFD and bool(frame[2] & IFLAG_SIGNED)


def frame_source(frame: bytes | bytearray) -> tuple[int, int]:
    """(system id, component id) of a MAVLink 2 frame."""
    return frame[5], frame[6]


class Verdict(Enum):
    ACCEPTED = "accepted"
    ACCEPTED_UNSIGNED = "accepted_unsigned"  # only when unsigned frames are explicitly allowed
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAY = "replay"  # time stamp not newer than the stream's last one
    STALE_STREAM = "stale_stream"  # a new stream more than a minute behind our clock
    MALFORMED = "malformed"


@dataclass
class SigningCounters:
    accepted: int = 0
    accepted_unsigned: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replay: int = 0
    stale_stream: int = 0
    malformed: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replay + self.stale_stream + self.malformed


@dataclass
class SignatureVerifier:
    """Checks inbound MAVLink 2 frames against one secret key, per the signing spec.

    ``now`` (a signing time stamp) is passed in by the caller: time is a parameter. Memory is
    bounded: at most ``max_streams`` streams are remembered (least recently seen dropped).
    """

    key: bytes
    accept_unsigned: bool = False
    max_streams: int = 1024
    counters: SigningCounters = field(default_factory=SigningCounters)

    def __post_init__(self):
        if len(self.key) != KEY_BYTES:
            raise SigningKeyError("a MAVLink signing key has 32 bytes")
        self._streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self.timestamp = 0  # the latest time stamp we know of (ours or a verified peer's)

    def check(self, frame: bytes | bytearray, now: int = 0) -> Verdict:
        verdict = self._check(bytes(frame), now)
        setattr(self.counters, verdict.value, getattr(self.counters, verdict.value) + 1)
        return verdict

    def accepts(self, frame: bytes | bytearray, now: int = 0) -> bool:
        return self.check(frame, now) in (Verdict.ACCEPTED, Verdict.ACCEPTED_UNSIGNED)

    def _check(self, frame: bytes, now: int) -> Verdict:
        self.timestamp = max(self.timestamp, now)
        if len(frame) < 8 or frame[0] not in (0xFD, 0xFE) or (frame[0] == 0xFD and len(frame) < 12):
            return Verdict.MALFORMED  # shorter than the smallest MAVLink 1 / 2 frame
        if not frame_is_signed(frame):  # MAVLink 1 cannot be signed at all
            return Verdict.ACCEPTED_UNSIGNED if self.accept_unsigned else Verdict.UNSIGNED
        if len(frame) < 12 + SIGNATURE_BLOCK or len(frame) != 12 + frame[1] + SIGNATURE_BLOCK:
            return Verdict.MALFORMED
        body, signature = frame[:-6], frame[-6:]
        expected = hashlib.sha256(self.key + body).digest()[:6]
        if not hmac.compare_digest(expected, signature):
            return Verdict.BAD_SIGNATURE
        link_id = frame[-SIGNATURE_BLOCK]
        stamp = int.from_bytes(frame[-12:-6], "little")
        system, component = frame_source(frame)
        stream = (link_id, system, component)
        last = self._streams.get(stream)
        if last is not None:
            if stamp <= last:
                return Verdict.REPLAY
        elif stamp + NEW_STREAM_TOLERANCE < self.timestamp:
            return Verdict.STALE_STREAM
        # Only a verified frame may move the stream's clock (and ours).
        self._streams[stream] = stamp
        self._streams.move_to_end(stream)
        while len(self._streams) > self.max_streams:
            self._streams.popitem(last=False)
        self.timestamp = max(self.timestamp, stamp)
        return Verdict.ACCEPTED


ACCEPTING = frozenset({Verdict.ACCEPTED, Verdict.ACCEPTED_UNSIGNED})


class _Forgetful(dict):
    """A stream table that remembers nothing (pymavlink's own, which the verifier replaces)."""

    def __setitem__(self, key, value) -> None:
        pass


def configure_codec(mav, key: bytes, link_id: int, timestamp: int) -> None:
    """Make a pymavlink ``MAVLink`` codec sign what it sends, and leave inbound checks to us.

    pymavlink would otherwise also check inbound signatures itself (with the flaw described
    above) and raise on the frames it rejects; its callback is set to let every frame through
    so that ``SignatureVerifier`` — run by the link shell on each frame — is the one judge.
    pymavlink's own stream table is made to remember nothing: it would grow by one entry per
    (link id, system, component) any sender ever claims, and nothing reads it any more.
    """
    mav.signing.secret_key = key
    mav.signing.link_id = link_id & 0xFF
    mav.signing.timestamp = max(int(timestamp), int(mav.signing.timestamp))
    mav.signing.sign_outgoing = True
    mav.signing.allow_unsigned_callback = lambda _mav, _msgid: True
    mav.signing.stream_timestamps = _Forgetful()


def start_signing(mav, key: bytes, link_id: int, timestamp: int, accept_unsigned: bool = False) -> SignatureVerifier:
    """A link's signing, both ways: ``mav`` signs what it sends as ``link_id`` (``configure_codec``)
    and the returned verifier, with the same key, judges what arrives. The agent's links, the
    ground station's and sitl_stub's channels all start signing here."""
    configure_codec(mav, key, link_id, timestamp)
    return SignatureVerifier(key, accept_unsigned=accept_unsigned)


def advance_timestamp(mav, timestamp: int) -> None:
    """Before a send: our time stamp follows the clock (pymavlink only adds 1 per frame), never
    going back. Without this a long-running sender falls behind real time, and a receiver that
    meets it for the first time (a restarted peer) would reject it as more than a minute old."""
    if timestamp > mav.signing.timestamp:
        mav.signing.timestamp = int(timestamp)


def counters_dict(counters: SigningCounters) -> dict:
    """The counters as the summaries report them (plus ``rejected``, their sum of drops)."""
    return {**vars(counters), "rejected": counters.rejected}


def verifier_summary(verifier: SignatureVerifier | None) -> dict | None:
    """A link's signing counters for its summary (``counters_dict``); None when it does not sign."""
    return None if verifier is None else counters_dict(verifier.counters)
