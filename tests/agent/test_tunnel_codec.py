"""The TUNNEL codec: round trips under loss/duplication/reordering, bounds, garbage handling."""

from __future__ import annotations

import binascii
import dataclasses
import math
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarm_mission.protocol.tunnel import (
    MAX_PAYLOAD, SAMPLES_PER_FRAGMENT, BatchComplete, FoundReceived, FoundReport, Kind, ObservationsReceived,
    PeerUpdate, PlanReceived, Quantizer, TunnelDecodeError, TunnelReceiver, crc_seed, decode_fragment, encode_update,
    next_batch_id, representable, tunnel_message, tunnel_payload,
)
from swarm_mission.types import Observation

ARENA = ((-25.0, 25.0), (0.0, 50.0))
KM_ARENA = ((0.0, 1000.0), (-500.0, 500.0))
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

finite = dict(allow_nan=False, allow_infinity=False)


def inside(arena):
    (x0, x1), (y0, y1) = arena
    return st.tuples(st.floats(x0, x1, **finite), st.floats(y0, y1, **finite))


@st.composite
def updates(draw, arena=ARENA):
    sender = draw(st.integers(1, 255))
    n = draw(st.integers(0, 60))
    seq0 = draw(st.integers(0, 2**32 - 1 - 60 * 300))
    # seq gaps up to 300 (past the 255 a fragment can span) and irregular times
    gaps = draw(st.lists(st.integers(1, 300), min_size=n, max_size=n))
    t0 = draw(st.floats(0, 1e5, **finite))
    dts = draw(st.lists(st.floats(0, 80, **finite), min_size=n, max_size=n))
    observations, seq, t = [], seq0, t0
    for gap, dt in zip(gaps, dts):
        seq, t = seq + gap, t + dt
        x, y = draw(inside(arena))
        value = draw(st.floats(-1e30, 1e30, **finite) | st.floats(-2, 2, **finite))
        observations.append(Observation(x, y, value, t, sender, seq))
    plan = draw(st.none() | st.tuples(inside(arena), inside(arena)))
    if plan is None and not observations:
        plan = ((0.0, 1.0), (2.0, 3.0))
    leg_start, waypoint = plan if plan else (None, None)
    next_s = draw(st.none() | st.floats(0, 1e7, **finite)) if plan else None
    return PeerUpdate(sender, draw(st.integers(0, 0xFFFF)), draw(st.floats(-1e5, 1e5, **finite)),
                      tuple(draw(st.permutations(observations))), leg_start, waypoint, next_s)


def close_obs(a: Observation, b: Observation, quant: Quantizer) -> bool:
    ex, ey = quant.max_error
    return (abs(a.x - b.x) <= ex * (1 + 1e-9) + 1e-12 and abs(a.y - b.y) <= ey * (1 + 1e-9) + 1e-12
            and abs(a.value - b.value) <= max(abs(a.value) * 2**-24, 2**-149)
            and abs(a.t - b.t) <= 0.0005 + 1e-9 * abs(a.t) and a.seq == b.seq and a.vehicle == b.vehicle)


@FAST
@given(updates(), st.data())
def test_round_trip_survives_drops_duplicates_and_reordering(update, data):
    frames = encode_update(update, ARENA)
    assert all(len(f) <= MAX_PAYLOAD for f in frames)
    kept = [i for i in range(len(frames)) if data.draw(st.booleans(), label=f"keep {i}")]
    wire = [frames[i] for i in kept for _ in range(data.draw(st.integers(1, 3), label=f"copies {i}"))]
    wire = data.draw(st.permutations(wire), label="order")

    receiver = TunnelReceiver(ARENA)
    events = [e for f in wire for e in receiver.feed(f)]

    # Each kept fragment is delivered exactly once; a dropped one loses only its own samples.
    obs_events = [e for e in events if isinstance(e, ObservationsReceived)]
    kinds = {i: decode_fragment(frames[i], ARENA).kind for i in range(len(frames))}
    assert sorted(e.fragment for e in obs_events) == sorted(i for i in kept if kinds[i] is Kind.OBSERVATIONS)
    expected = {o.seq: o for i in kept for o in decode_fragment(frames[i], ARENA).observations}
    received = [o for e in obs_events for o in e.observations]
    assert len(received) == len(expected) and {o.seq for o in received} == set(expected)
    original = {o.seq: o for o in update.observations}
    quant = Quantizer.for_arena(ARENA)
    assert all(close_obs(original[o.seq], o, quant) for o in received)

    plans = [e for e in events if isinstance(e, PlanReceived)]
    assert len(plans) == (1 if update.waypoint is not None and 0 in kept else 0)
    for plan in plans:
        assert math.dist(plan.waypoint, update.waypoint) <= math.hypot(*quant.max_error) * 1.0001
        assert plan.as_peer_plan().vehicle == update.sender
        assert plan.next_decision_s == update.next_decision_s  # exact: the schedule's ties must survive
    complete = [e for e in events if isinstance(e, BatchComplete)]
    assert len(complete) == (1 if len(kept) == len(frames) else 0)

    c = receiver.counters
    assert c.frames_ok == len(kept) and c.duplicates == len(wire) - len(kept) and c.dropped_malformed == 0


@FAST
@given(updates())
def test_all_observations_arrive_without_loss(update):
    receiver = TunnelReceiver(ARENA)
    events = [e for f in encode_update(update, ARENA) for e in receiver.feed(f)]
    got = sorted((o.seq for e in events if isinstance(e, ObservationsReceived) for o in e.observations))
    assert got == sorted(o.seq for o in update.observations)


@FAST
@given(updates(KM_ARENA))
def test_quantization_error_within_stated_bound_on_a_km_arena(update):
    quant = Quantizer.for_arena(KM_ARENA)
    original = {o.seq: o for o in update.observations}
    for frame in encode_update(update, KM_ARENA):
        for o in decode_fragment(frame, KM_ARENA).observations:
            assert close_obs(original[o.seq], o, quant)


def test_stated_bounds():
    quant = Quantizer.for_arena(((0.0, 50.0), (0.0, 50.0)))
    assert max(quant.max_error) < 0.0005  # sub-millimetre over a 50 m arena (with its 12.5% margins)
    assert SAMPLES_PER_FRAGMENT == 9


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_the_codec_error(blob):
    try:
        decode_fragment(blob, ARENA)
    except TunnelDecodeError:
        pass
    receiver = TunnelReceiver(ARENA)
    receiver.feed(blob)  # never raises
    assert receiver.counters.frames_ok + receiver.counters.dropped_malformed == 1


@settings(max_examples=200, deadline=None)
@given(updates(), st.data())
def test_corrupted_valid_frames_raise_only_the_codec_error(update, data):
    frame = bytearray(data.draw(st.sampled_from(encode_update(update, ARENA))))
    for _ in range(data.draw(st.integers(1, 4))):
        frame[data.draw(st.integers(0, len(frame) - 1))] = data.draw(st.integers(0, 255))
    frame = frame[: data.draw(st.integers(0, len(frame)))]
    try:
        fragment = decode_fragment(bytes(frame), ARENA)
    except TunnelDecodeError:
        return
    assert all(math.isfinite(o.value) for o in fragment.observations)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([0xB5]), st.integers(0, 5), st.binary(max_size=MAX_PAYLOAD - 4))
def test_garbage_with_a_valid_crc_raises_only_the_codec_error(magic, kind, body):
    # Past the CRC every field check must still hold: only TunnelDecodeError, or a sane fragment.
    frame = bytes([magic, 1, kind]) + body
    frame += struct.pack("<H", binascii.crc_hqx(frame, crc_seed(ARENA)))
    try:
        fragment = decode_fragment(frame, ARENA)
    except TunnelDecodeError:
        return
    assert 1 <= fragment.sender <= 255 and 0 <= fragment.index < fragment.count
    assert all(math.isfinite(o.value) and o.vehicle == fragment.sender for o in fragment.observations)
    assert len(fragment.points) == {Kind.PLAN: 2, Kind.FOUND: 1, Kind.OBSERVATIONS: 0}[fragment.kind]


@pytest.mark.parametrize("garbage", [5, "text", [300], None, 3.5, [1, 2, -1]])
def test_non_bytes_are_malformed_not_crashes(garbage):
    with pytest.raises(TunnelDecodeError):
        decode_fragment(garbage, ARENA)
    receiver = TunnelReceiver(ARENA)
    assert receiver.feed(garbage) == [] and receiver.counters.dropped_malformed == 1


def _update(n=20, sender=3, batch=7, stamp=125.5):
    obs = tuple(Observation(-20 + i, 1.5 * i, 0.1 * i, 100 + i, sender, seq=1000 + i) for i in range(n))
    return PeerUpdate(sender, batch, stamp, obs, (0.0, 0.0), (10.0, 10.0))


def test_a_receiver_with_another_arena_or_payload_type_rejects_everything():
    frames = encode_update(_update(), ARENA)
    other_arena = TunnelReceiver(((-25.0, 25.0), (0.0, 51.0)))
    assert all(other_arena.feed(f) == [] for f in frames)
    assert other_arena.counters.dropped_malformed == len(frames) and "CRC" in other_arena.last_error
    typed = TunnelReceiver(ARENA, payload_type=33001)
    assert all(typed.feed(f, payload_type=33001) == [] for f in frames)
    assert typed.counters.dropped_malformed == len(frames)
    assert TunnelReceiver(ARENA).feed(frames[0], payload_type=40000) == []


def test_other_payload_types_and_own_echoes_are_ignored_and_counted():
    frames = encode_update(_update(sender=4), ARENA)
    receiver = TunnelReceiver(ARENA, own_sysid=4)
    assert receiver.feed(frames[0], payload_type=32769) == []
    assert receiver.feed(frames[0], payload_type=33000) == []
    c = receiver.counters
    assert (c.ignored_other_type, c.ignored_own, c.frames_ok) == (1, 1, 0)


def test_memory_is_bounded_and_old_batches_are_evicted():
    receiver = TunnelReceiver(ARENA, max_batches=8)
    for batch in range(50):
        for frame in encode_update(_update(n=3, batch=batch, stamp=batch), ARENA):
            receiver.feed(frame)
    assert receiver.remembered_batches == 8 and receiver.counters.evicted_batches == 42


def test_stale_plans_are_delivered_and_the_peer_table_drops_them():
    from swarm_mission.mission.peers import PeerTable

    old = encode_update(_update(batch=1, stamp=10.0), ARENA)
    new = encode_update(_update(batch=2, stamp=20.0), ARENA)
    receiver = TunnelReceiver(ARENA)
    table = PeerTable(own_sysid=99, timeout_s=60.0)
    newer = [e for e in receiver.feed(new[0]) if isinstance(e, PlanReceived)]
    older = [e for e in receiver.feed(old[0]) if isinstance(e, PlanReceived)]
    assert len(newer) == len(older) == 1
    assert table.update_plan(newer[0].as_peer_plan(), 0.0) and not table.update_plan(older[0].as_peer_plan(), 0.0)
    assert table.counters.plans_stale == 1
    assert any(isinstance(e, ObservationsReceived) for e in receiver.feed(old[1]))


def test_a_restarted_sender_reusing_a_batch_id_is_not_taken_for_a_duplicate():
    receiver = TunnelReceiver(ARENA)
    first = encode_update(_update(batch=0, stamp=5.0), ARENA)
    again = encode_update(_update(batch=0, stamp=300.0), ARENA)
    assert receiver.feed(first[1]) and receiver.feed(again[1])
    assert receiver.counters.duplicates == 0


def test_found_round_trip():
    frames = encode_update(FoundReport(sender=9, batch=12, stamp=42.25, position=(3.0, 4.0)), ARENA)
    assert len(frames) == 1 and len(frames[0]) == 18
    events = TunnelReceiver(ARENA).feed(frames[0])
    found = events[0]
    assert isinstance(found, FoundReceived) and (found.sender, found.batch, found.stamp) == (9, 12, 42.25)
    assert math.dist(found.position, (3.0, 4.0)) < 0.001
    assert events[1] == BatchComplete(9, 12, 42.25, 1)


def test_frame_sizes_and_layout():
    frames = encode_update(_update(n=20), ARENA)
    assert [len(f) for f in frames] == [30, 121, 121, 44]
    magic, version, kind, sender, batch, index, count, stamp = struct.unpack_from("<BBBBHBBi", frames[1])
    assert (magic, version, kind, sender, batch, index, count, stamp) == (0xB5, 2, 1, 3, 7, 1, 4, 125500)
    assert math.isnan(struct.unpack_from("<d", frames[0], 20)[0])  # no schedule kept: NaN
    scheduled = encode_update(dataclasses.replace(_update(n=0), next_decision_s=140.000000001), ARENA)
    assert struct.unpack_from("<d", scheduled[0], 20) == (140.000000001,)


@pytest.mark.parametrize("bad", [
    PeerUpdate(0, 0, 0.0, (), (0, 0), (1, 1)),  # sender 0 is broadcast
    PeerUpdate(1, 70000, 0.0, (), (0, 0), (1, 1)),  # batch beyond uint16
    PeerUpdate(1, 0, math.nan, (), (0, 0), (1, 1)),
    PeerUpdate(1, 0, 0.0, (), (0, 0), None),  # half a plan
    PeerUpdate(1, 0, 0.0, ()),  # nothing at all
    PeerUpdate(1, 0, 0.0, (Observation(0, 1, math.nan, 0, 1),)),
    PeerUpdate(1, 0, 0.0, (Observation(0, 1, 1e39, 0, 1),)),  # beyond float32
    PeerUpdate(1, 0, 0.0, (Observation(0, 1, 1.0, 0, 2),)),  # someone else's sample
    PeerUpdate(1, 0, 0.0, (Observation(500, 1, 1.0, 0, 1),)),  # far outside the position box
    PeerUpdate(1, 0, 0.0, (Observation(0, 1, 1.0, 0, 1, seq=-1),)),
    PeerUpdate(1, 0, 0.0, (), (math.inf, 0), (1, 1)),
    PeerUpdate(1, 0, 0.0, (), (0, 0), (1, 1), -1.0),  # a next decision before the mission's start
    PeerUpdate(1, 0, 0.0, (), (0, 0), (1, 1), math.nan),  # 'none' is None, not NaN
    PeerUpdate(1, 0, 0.0, (), (0, 0), (1, 1), math.inf),
])
def test_encoder_refuses_what_the_wire_cannot_carry(bad):
    with pytest.raises(ValueError):
        encode_update(bad, ARENA)


def test_representable_drops_only_unencodable_samples():
    good = Observation(0, 1, 1.0, 0, 1, seq=1)
    update = PeerUpdate(1, 0, 0.0, (good, Observation(500, 1, 1.0, 0, 1, seq=2), Observation(0, 1, math.inf, 0, 1, seq=3)))
    assert representable(update, ARENA).observations == (good,)


def test_too_many_fragments_is_an_error_not_a_truncation():
    obs = tuple(Observation(0, 1, 1.0, i, 1, seq=i) for i in range(255 * SAMPLES_PER_FRAGMENT + 1))
    with pytest.raises(ValueError, match="downsample"):
        encode_update(PeerUpdate(1, 0, 0.0, obs), ARENA)


def test_payload_type_must_be_private_and_not_ardupilots():
    for bad in (100, 32769, 32770, 70000):
        with pytest.raises(ValueError):
            encode_update(_update(), ARENA, payload_type=bad)
        with pytest.raises(ValueError):
            TunnelReceiver(ARENA, payload_type=bad)


def test_batch_ids_wrap():
    assert next_batch_id(0xFFFF) == 0 and next_batch_id(4) == 5


def test_tunnel_message_through_pymavlink_codec():
    frames = encode_update(_update(), ARENA)
    sender_mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=191)
    receiver_mav = mavlink.MAVLink(None)
    receiver = TunnelReceiver(ARENA)
    events = []
    for frame in frames:
        message = tunnel_message(frame, 33000)
        assert (message.target_system, message.payload_type, message.payload_length) == (0, 33000, len(frame))
        decoded = receiver_mav.decode(bytearray(message.pack(sender_mav)))
        payload, payload_type = tunnel_payload(decoded)
        assert payload == frame
        events += receiver.feed(payload, payload_type=payload_type)
    assert sum(len(e.observations) for e in events if isinstance(e, ObservationsReceived)) == 20
    with pytest.raises(TunnelDecodeError):
        tunnel_payload(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))
    with pytest.raises(ValueError):
        tunnel_message(bytes(129))
