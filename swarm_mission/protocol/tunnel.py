"""The swarm-link codec: peer updates ⇄ self-contained MAVLink TUNNEL payloads (sans-IO).

Built the way h11 is: no sockets, no clocks. ``encode_update`` turns a message into payloads
of at most 128 bytes; ``TunnelReceiver.feed`` turns payloads back into events. Bytes that do
not form a valid fragment raise ``TunnelDecodeError`` from ``decode_fragment`` (and nothing
else); the receiver counts and drops them. The byte layout and its error bounds are in
docs/protocol.md — keep the two in step, and bump ``VERSION`` on any layout change.

Every fragment carries its own header (sender, batch, index/count, stamp), so losing one loses
only its own samples; duplicates and reordering are expected on a broadcast radio.
"""

from __future__ import annotations

import binascii
import dataclasses
import math
import struct
from collections import OrderedDict
from dataclasses import dataclass
from enum import IntEnum
from typing import Iterable, Sequence, Union

from pymavlink.dialects.v20.ardupilotmega import MAVLINK_MSG_ID_TUNNEL, MAVLink_tunnel_message

from swarm_mission.mission.messages import PeerUpdate
from swarm_mission.types import Observation, PeerPlan, Point

Box = tuple[tuple[float, float], tuple[float, float]]

MAGIC = 0xB5
VERSION = 2  # 2: PLAN carries the sender's next decision on the nominal clock (mission.schedule)
MAX_PAYLOAD = 128  # TUNNEL.payload is uint8_t[128]
DEFAULT_PAYLOAD_TYPE = 33000
RESERVED_PAYLOAD_TYPES = (32769, 32770)  # used by ArduPilot
QUANT_MARGIN = 0.125  # the position box is the arena grown by this fraction of its extent per side
QUANT_STEPS = 0xFFFF

# Layout (little-endian, like MAVLink). See docs/protocol.md.
_HEADER = struct.Struct("<BBBBHBBi")  # magic, version, kind, sender, batch, index, count, stamp_ms
_OBS_BASE = struct.Struct("<iI")  # t_base_ms, seq_base
_SAMPLE = struct.Struct("<HHfHB")  # qx, qy, value, dt_ms, dseq
_POINT = struct.Struct("<HH")
_NEXT_DECISION = struct.Struct("<d")  # PLAN: the next decision's nominal instant, s (mission.schedule); NaN: none
_CRC = struct.Struct("<H")
OBS_OVERHEAD = _HEADER.size + _OBS_BASE.size + _CRC.size  # 22
SAMPLES_PER_FRAGMENT = (MAX_PAYLOAD - OBS_OVERHEAD) // _SAMPLE.size  # 9
MAX_FRAGMENTS = 255
_MAX_DT_MS = 0xFFFF
_MAX_DSEQ = 0xFF
_INT32 = (-(2**31), 2**31 - 1)


class Kind(IntEnum):
    OBSERVATIONS = 1
    PLAN = 2
    FOUND = 3


class TunnelDecodeError(ValueError):
    """The one error the decoder raises: these bytes are not a valid fragment of this swarm."""


# --- messages (what the encoder takes) ------------------------------------------------------


# PeerUpdate (a vehicle's broadcast after planning) is the mission core's type, encoded here.


@dataclass(frozen=True)
class FoundReport:
    """The sender's detector confirmed the source; ``position`` is where the sender was."""

    sender: int
    batch: int
    stamp: float
    position: Point


TunnelMessage = Union[PeerUpdate, FoundReport]


# --- events (what the receiver emits) -------------------------------------------------------


@dataclass(frozen=True)
class ObservationsReceived:
    sender: int
    batch: int
    stamp: float
    fragment: int
    fragment_count: int
    observations: tuple[Observation, ...]


@dataclass(frozen=True)
class PlanReceived:
    sender: int
    batch: int
    stamp: float
    leg_start: Point
    waypoint: Point
    next_decision_s: float | None = None  # the sender's next decision on the nominal clock (mission.schedule)

    def as_peer_plan(self) -> PeerPlan:
        return PeerPlan(vehicle=self.sender, leg_start=self.leg_start, waypoint=self.waypoint, t_planned=self.stamp)


@dataclass(frozen=True)
class FoundReceived:
    sender: int
    batch: int
    stamp: float
    position: Point


@dataclass(frozen=True)
class BatchComplete:
    """Every fragment of a batch has now arrived (a bookkeeping event; the data came before)."""

    sender: int
    batch: int
    stamp: float
    fragment_count: int


TunnelEvent = Union[ObservationsReceived, PlanReceived, FoundReceived, BatchComplete]


@dataclass(frozen=True)
class Fragment:
    """One decoded payload (the decoder's output, before deduplication)."""

    kind: Kind
    sender: int
    batch: int
    index: int
    count: int
    stamp_ms: int
    observations: tuple[Observation, ...] = ()
    points: tuple[Point, ...] = ()  # PLAN: (leg_start, waypoint); FOUND: (position,)
    next_decision_s: float | None = None  # PLAN: the sender's next decision (mission.schedule), if it keeps one


@dataclass(frozen=True)
class TunnelCounters:
    frames_ok: int = 0  # decoded and new
    duplicates: int = 0  # decoded, already seen (sender, batch, fragment)
    dropped_malformed: int = 0  # TunnelDecodeError: garbage, wrong arena/version, bad CRC
    ignored_other_type: int = 0  # another application's payload_type
    ignored_own: int = 0  # our own broadcast, echoed back
    evicted_batches: int = 0  # batch records dropped to bound memory


# --- quantization ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Quantizer:
    """uint16 positions over the arena box grown by ``QUANT_MARGIN`` per side.

    Error bound for a point inside the box: ``step / 2`` per axis, step = extent / 65535.
    """

    x_lo: float
    x_hi: float
    y_lo: float
    y_hi: float

    @classmethod
    def for_arena(cls, arena: Box) -> "Quantizer":
        (x0, x1), (y0, y1) = arena
        if not all(math.isfinite(v) for v in (x0, x1, y0, y1)) or not (x0 < x1 and y0 < y1):
            raise ValueError(f"arena must be finite [[x_min, x_max], [y_min, y_max]] with min < max, got {arena!r}")
        mx, my = QUANT_MARGIN * (x1 - x0), QUANT_MARGIN * (y1 - y0)
        return cls(x0 - mx, x1 + mx, y0 - my, y1 + my)

    @property
    def step(self) -> tuple[float, float]:
        return (self.x_hi - self.x_lo) / QUANT_STEPS, (self.y_hi - self.y_lo) / QUANT_STEPS

    @property
    def max_error(self) -> tuple[float, float]:
        sx, sy = self.step
        return sx / 2, sy / 2

    def contains(self, x: float, y: float) -> bool:
        return self.x_lo <= x <= self.x_hi and self.y_lo <= y <= self.y_hi

    def encode(self, x: float, y: float) -> tuple[int, int]:
        """Quantize; points outside the box are clamped to its edge (NaN is the caller's bug)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"cannot encode a non-finite position ({x!r}, {y!r})")
        return _q(x, self.x_lo, self.x_hi), _q(y, self.y_lo, self.y_hi)

    def decode(self, qx: int, qy: int) -> Point:
        sx, sy = self.step
        return self.x_lo + qx * sx, self.y_lo + qy * sy


def _q(v: float, lo: float, hi: float) -> int:
    return min(QUANT_STEPS, max(0, round((v - lo) / (hi - lo) * QUANT_STEPS)))


def crc_seed(arena: Box, payload_type: int = DEFAULT_PAYLOAD_TYPE) -> int:
    """The CRC's initial value binds a frame to its version, payload type and arena box.

    The same trick as MAVLink's CRC_EXTRA: a peer configured with another arena (whose
    positions would decode to the wrong place) or another layout fails the CRC.
    """
    (x0, x1), (y0, y1) = arena
    return binascii.crc_hqx(struct.pack("<BHdddd", VERSION, payload_type, x0, x1, y0, y1), 0xFFFF)


def check_payload_type(payload_type: int) -> int:
    if not (32768 <= payload_type <= 65535) or payload_type in RESERVED_PAYLOAD_TYPES:
        raise ValueError(f"payload_type {payload_type} must be in 32768..65535 and not 32769/32770")
    return payload_type


def to_ms(seconds: float) -> int:
    if not math.isfinite(seconds):
        raise ValueError(f"time stamp must be finite, got {seconds!r}")
    ms = round(seconds * 1000.0)
    if not _INT32[0] <= ms <= _INT32[1]:
        raise ValueError(f"time stamp {seconds!r} s does not fit the int32 millisecond field")
    return ms


# --- encoding -------------------------------------------------------------------------------


def next_batch_id(batch: int) -> int:
    """Batch ids are uint16 and wrap."""
    return (batch + 1) & 0xFFFF


def representable(update: PeerUpdate, arena: Box) -> PeerUpdate:
    """A copy without the samples the wire cannot carry (non-finite, or outside the position box).

    The encoder refuses such samples rather than silently moving them; a shell that would
    rather drop them (a filter glitch far outside the arena) calls this first.
    """
    quant = Quantizer.for_arena(arena)
    kept = tuple(o for o in update.observations
                 if math.isfinite(o.value) and abs(o.value) <= _FLOAT32_MAX
                 and math.isfinite(o.x) and math.isfinite(o.y) and quant.contains(o.x, o.y))
    return dataclasses.replace(update, observations=kept)


_FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]


def encode_update(update: TunnelMessage, arena: Box, payload_type: int = DEFAULT_PAYLOAD_TYPE) -> list[bytes]:
    """Encode a message as self-contained payloads, each ≤ 128 bytes.

    PLAN comes first (index 0), then OBSERVATIONS fragments in seq order. Raises ValueError
    for input the wire cannot carry: sender outside 1..255, batch outside 0..65535, non-finite
    values or positions, observations of another vehicle or outside the position box, seq
    outside uint32, or more than 255 fragments (downsample first).
    """
    check_payload_type(payload_type)
    quant = Quantizer.for_arena(arena)
    seed = crc_seed(arena, payload_type)
    if not 1 <= update.sender <= 255:
        raise ValueError(f"sender sysid {update.sender} must be in 1..255")
    if not 0 <= update.batch <= 0xFFFF:
        raise ValueError(f"batch id {update.batch} must be in 0..65535")
    stamp_ms = to_ms(update.stamp)

    bodies: list[tuple[Kind, bytes]] = []
    if isinstance(update, FoundReport):
        bodies.append((Kind.FOUND, _POINT.pack(*quant.encode(*update.position))))
    else:
        if (update.leg_start is None) != (update.waypoint is None):
            raise ValueError("leg_start and waypoint go together: give both or neither")
        if update.waypoint is not None:
            bodies.append((Kind.PLAN, _POINT.pack(*quant.encode(*update.leg_start)) + _POINT.pack(*quant.encode(*update.waypoint))
                           + _NEXT_DECISION.pack(_next_decision_field(update.next_decision_s))))
        bodies.extend((Kind.OBSERVATIONS, body) for body in _observation_bodies(update, quant))
    if not bodies:
        raise ValueError("nothing to send: no plan and no observations")
    if len(bodies) > MAX_FRAGMENTS:
        raise ValueError(f"{len(bodies)} fragments exceed {MAX_FRAGMENTS}: downsample the observations first")

    count = len(bodies)
    frames = []
    for index, (kind, body) in enumerate(bodies):
        frame = _HEADER.pack(MAGIC, VERSION, kind, update.sender, update.batch, index, count, stamp_ms) + body
        frames.append(frame + _CRC.pack(binascii.crc_hqx(frame, seed)))
    return frames


def _next_decision_field(next_s: float | None) -> float:
    if next_s is None:
        return math.nan
    if not (math.isfinite(next_s) and next_s >= 0):
        raise ValueError(f"next decision at {next_s!r} s: must be finite and >= 0")
    return float(next_s)


def _observation_bodies(update: PeerUpdate, quant: Quantizer) -> Iterable[bytes]:
    """Greedy packing: a fragment takes samples while its time span fits uint16 ms and its seq
    span fits uint8 (both relative to the fragment's own minimum, so order within is free)."""
    samples = []
    for o in update.observations:
        if o.vehicle != update.sender:
            raise ValueError(f"observation of vehicle {o.vehicle} in an update from {update.sender}")
        if not (math.isfinite(o.value) and abs(o.value) <= _FLOAT32_MAX):
            raise ValueError(f"observation value {o.value!r} is not a finite float32")
        if not (math.isfinite(o.x) and math.isfinite(o.y)) or not quant.contains(o.x, o.y):
            raise ValueError(f"observation at ({o.x!r}, {o.y!r}) is outside the position box; see representable()")
        if not 0 <= o.seq <= 0xFFFFFFFF:
            raise ValueError(f"observation seq {o.seq} must be a uint32")
        samples.append((o.seq, to_ms(o.t), o))
    samples.sort(key=lambda s: (s[0], s[1]))

    group: list[tuple[int, int, Observation]] = []
    for sample in samples:
        trial = group + [sample]
        seqs, times = [s[0] for s in trial], [s[1] for s in trial]
        fits = (len(trial) <= SAMPLES_PER_FRAGMENT and max(seqs) - min(seqs) <= _MAX_DSEQ
                and max(times) - min(times) <= _MAX_DT_MS)
        if fits:
            group = trial
        else:
            yield _pack_observations(group, quant)
            group = [sample]
    if group:
        yield _pack_observations(group, quant)


def _pack_observations(group: list[tuple[int, int, Observation]], quant: Quantizer) -> bytes:
    seq_base = min(s[0] for s in group)
    t_base = min(s[1] for s in group)
    parts = [_OBS_BASE.pack(t_base, seq_base)]
    for seq, t_ms, o in group:
        qx, qy = quant.encode(o.x, o.y)
        parts.append(_SAMPLE.pack(qx, qy, o.value, t_ms - t_base, seq - seq_base))
    return b"".join(parts)


# --- decoding -------------------------------------------------------------------------------


def decode_fragment(payload: bytes | bytearray | memoryview | Sequence[int], arena: Box,
                    payload_type: int = DEFAULT_PAYLOAD_TYPE) -> Fragment:
    """Decode one payload, or raise TunnelDecodeError (never anything else) if it is not valid."""
    try:
        if isinstance(payload, (int, str)):  # bytes(5) would be five zeros; a str is not bytes
            raise TypeError(type(payload).__name__)
        data = bytes(payload)
    except (TypeError, ValueError) as exc:
        raise TunnelDecodeError(f"payload is not bytes: {exc}") from None
    if len(data) > MAX_PAYLOAD:
        raise TunnelDecodeError(f"payload of {len(data)} bytes exceeds {MAX_PAYLOAD}")
    if len(data) < _HEADER.size + _CRC.size:
        raise TunnelDecodeError(f"payload of {len(data)} bytes is shorter than a header")
    magic, version, kind, sender, batch, index, count, stamp_ms = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise TunnelDecodeError(f"bad magic 0x{magic:02x}")
    if version != VERSION:
        raise TunnelDecodeError(f"unsupported version {version} (this codec speaks {VERSION})")
    (crc,) = _CRC.unpack_from(data, len(data) - _CRC.size)
    if crc != binascii.crc_hqx(data[:-_CRC.size], crc_seed(arena, payload_type)):
        raise TunnelDecodeError("CRC mismatch (corrupt, or a peer with another arena or payload type)")
    if kind not in Kind._value2member_map_:
        raise TunnelDecodeError(f"unknown kind {kind}")
    if sender == 0:
        raise TunnelDecodeError("sender sysid 0 is the broadcast address")
    if not 0 <= index < count:
        raise TunnelDecodeError(f"fragment index {index} not below count {count}")
    quant = Quantizer.for_arena(arena)
    body = data[_HEADER.size:-_CRC.size]
    kind = Kind(kind)
    if kind is Kind.OBSERVATIONS:
        observations = _unpack_observations(body, sender, quant)
        return Fragment(kind, sender, batch, index, count, stamp_ms, observations=observations)
    expected = 2 if kind is Kind.PLAN else 1
    size = expected * _POINT.size + (_NEXT_DECISION.size if kind is Kind.PLAN else 0)
    if len(body) != size:
        raise TunnelDecodeError(f"{kind.name} body of {len(body)} bytes, expected {size}")
    points = tuple(quant.decode(*_POINT.unpack_from(body, i * _POINT.size)) for i in range(expected))
    next_s = None
    if kind is Kind.PLAN:
        (raw,) = _NEXT_DECISION.unpack_from(body, expected * _POINT.size)
        next_s = raw if math.isfinite(raw) and raw >= 0 else None  # NaN: none; anything else invalid is none too
    return Fragment(kind, sender, batch, index, count, stamp_ms, points=points, next_decision_s=next_s)


def _unpack_observations(body: bytes, sender: int, quant: Quantizer) -> tuple[Observation, ...]:
    n, rest = divmod(len(body) - _OBS_BASE.size, _SAMPLE.size)
    if len(body) < _OBS_BASE.size + _SAMPLE.size or rest:
        raise TunnelDecodeError(f"OBSERVATIONS body of {len(body)} bytes is not base + whole samples")
    t_base, seq_base = _OBS_BASE.unpack_from(body)
    observations = []
    for i in range(n):
        qx, qy, value, dt_ms, dseq = _SAMPLE.unpack_from(body, _OBS_BASE.size + i * _SAMPLE.size)
        if not math.isfinite(value):
            raise TunnelDecodeError(f"sample {i} has a non-finite value")
        if seq_base + dseq > 0xFFFFFFFF:
            raise TunnelDecodeError(f"sample {i} seq overflows uint32")
        x, y = quant.decode(qx, qy)
        observations.append(Observation(x=x, y=y, value=float(value), t=(t_base + dt_ms) / 1000.0,
                                        vehicle=sender, seq=seq_base + dseq))
    return tuple(observations)


# --- receiving ------------------------------------------------------------------------------


@dataclass
class _BatchRecord:
    stamp_ms: int
    count: int
    seen: int = 0  # bit i set: fragment i arrived


class TunnelReceiver:
    """Deduplicates fragments by (sender, batch, fragment) and turns them into events.

    Memory is bounded by ``max_batches`` batch records (least recently touched evicted first);
    a fragment of an evicted batch that arrives again is taken as new, so consumers should
    still drop observations by (vehicle, seq). A fragment that reuses a remembered
    (sender, batch) with a different stamp or count is a new incarnation of the sender (an
    agent restarted with its batch counter reset) and replaces the record.
    Every plan fragment is delivered as PlanReceived, late ones included: the peer table
    (``mission.peers.PeerTable``) keeps the newest by the sender's stamp.
    """

    def __init__(self, arena: Box, max_batches: int = 256, payload_type: int = DEFAULT_PAYLOAD_TYPE,
                 own_sysid: int | None = None):
        check_payload_type(payload_type)
        Quantizer.for_arena(arena)
        if max_batches < 1:
            raise ValueError("max_batches must be >= 1")
        self.arena = arena
        self.max_batches = max_batches
        self.payload_type = payload_type
        self.own_sysid = own_sysid
        self.last_error = ""  # why the last malformed payload was dropped
        self._batches: OrderedDict[tuple[int, int], _BatchRecord] = OrderedDict()
        self._counts = dict.fromkeys(TunnelCounters.__dataclass_fields__, 0)

    @property
    def counters(self) -> TunnelCounters:
        return TunnelCounters(**self._counts)

    @property
    def remembered_batches(self) -> int:
        """How many batch records are held (never more than ``max_batches``)."""
        return len(self._batches)

    def feed(self, payload: bytes | bytearray | memoryview | Sequence[int], payload_type: int | None = None) -> list[TunnelEvent]:
        """Take one TUNNEL payload (already cut to payload_length); return the events it yields.

        Never raises on bad input: malformed payloads are counted (``dropped_malformed``) and
        their reason kept in ``last_error``. ``payload_type=None`` means "the configured one".
        """
        if payload_type is not None and payload_type != self.payload_type:
            self._counts["ignored_other_type"] += 1
            return []
        try:
            frag = decode_fragment(payload, self.arena, self.payload_type)
        except TunnelDecodeError as exc:
            self._counts["dropped_malformed"] += 1
            self.last_error = str(exc)
            return []
        if frag.sender == self.own_sysid:
            self._counts["ignored_own"] += 1
            return []
        record = self._record_for(frag)
        bit = 1 << frag.index
        if record.seen & bit:
            self._counts["duplicates"] += 1
            return []
        record.seen |= bit
        self._counts["frames_ok"] += 1

        events: list[TunnelEvent] = []
        stamp = frag.stamp_ms / 1000.0
        if frag.kind is Kind.OBSERVATIONS:
            events.append(ObservationsReceived(frag.sender, frag.batch, stamp, frag.index, frag.count, frag.observations))
        elif frag.kind is Kind.PLAN:
            # every new plan is delivered: which one counts (the newest by its sender's stamp) is the
            # peer table's rule (mission.peers), the one both ways to fly share
            events.append(PlanReceived(frag.sender, frag.batch, stamp, frag.points[0], frag.points[1],
                                       frag.next_decision_s))
        else:
            events.append(FoundReceived(frag.sender, frag.batch, stamp, frag.points[0]))
        if record.seen == (1 << record.count) - 1:
            events.append(BatchComplete(frag.sender, frag.batch, stamp, frag.count))
        return events

    def _record_for(self, frag: Fragment) -> _BatchRecord:
        key = (frag.sender, frag.batch)
        record = self._batches.get(key)
        if record is None or record.stamp_ms != frag.stamp_ms or record.count != frag.count:
            record = _BatchRecord(frag.stamp_ms, frag.count)
            self._batches[key] = record
        self._batches.move_to_end(key)
        while len(self._batches) > self.max_batches:
            self._batches.popitem(last=False)
            self._counts["evicted_batches"] += 1
        return record


# --- MAVLink TUNNEL fields (pymavlink's generated class as a codec only) --------------------


def tunnel_message(payload: bytes, payload_type: int = DEFAULT_PAYLOAD_TYPE,
                   target_system: int = 0, target_component: int = 0) -> MAVLink_tunnel_message:
    """A TUNNEL message carrying ``payload`` (zero-padded to 128), broadcast by default."""
    check_payload_type(payload_type)
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    padded = list(bytes(payload)) + [0] * (MAX_PAYLOAD - len(payload))
    return MAVLink_tunnel_message(target_system, target_component, payload_type, len(payload), padded)


def tunnel_payload(message: object) -> tuple[bytes, int]:
    """(payload cut to payload_length, payload_type) of a decoded TUNNEL message.

    Raises TunnelDecodeError if ``message`` is not a TUNNEL or its fields are inconsistent.
    """
    if getattr(message, "id", None) != MAVLINK_MSG_ID_TUNNEL:
        raise TunnelDecodeError(f"not a TUNNEL message: {type(message).__name__}")
    try:
        length = int(message.payload_length)  # type: ignore[attr-defined]
        data = bytes(message.payload)  # type: ignore[attr-defined]
        payload_type = int(message.payload_type)  # type: ignore[attr-defined]
    except (AttributeError, TypeError, ValueError) as exc:
        raise TunnelDecodeError(f"malformed TUNNEL fields: {exc}") from None
    if not 0 <= length <= min(MAX_PAYLOAD, len(data)):
        raise TunnelDecodeError(f"payload_length {length} exceeds the {len(data)}-byte payload")
    return data[:length], payload_type
