"""Fuzz the tunnel decoder with 100,000+ random and mutated frames: no crash, bounded memory, drops counted."""

import tracemalloc

import numpy as np

from swarm_mission.protocol.tunnel import (FoundReport, PeerUpdate, TunnelReceiver, decode_fragment, encode_update,
                                           TunnelDecodeError)
from swarm_mission.types import Observation

ARENA = ((0.0, 2.4), (0.0, 2.4))
FRAMES = 120_000


def valid_frames(rng: np.random.Generator, count: int) -> list[bytes]:
    frames = []
    batch = 0
    while len(frames) < count:
        sender = int(rng.integers(1, 20))
        n = int(rng.integers(0, 30))
        obs = tuple(Observation(float(x), float(y), float(v), 10.0 + i, sender, 1000 * batch + i)
                    for i, (x, y, v) in enumerate(zip(rng.uniform(0, 2.4, n), rng.uniform(0, 2.4, n),
                                                      rng.normal(size=n))))
        if rng.random() < 0.1:
            msg = FoundReport(sender, batch % 65536, 12.0, (1.0, 1.0))
        else:
            msg = PeerUpdate(sender, batch % 65536, 10.0 + n, obs, (0.1, 0.2), (0.5, 0.6))
        frames.extend(encode_update(msg, ARENA))
        batch += 1
    return frames


def mutate(frame: bytes, rng: np.random.Generator) -> bytes:
    data = bytearray(frame)
    choice = rng.integers(0, 5)
    if choice == 0 and data:  # flip bits
        for _ in range(int(rng.integers(1, 4))):
            data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
    elif choice == 1:  # truncate
        data = data[: int(rng.integers(0, len(data) + 1))]
    elif choice == 2:  # extend with junk (up to the 128-byte TUNNEL payload)
        data += bytes(rng.integers(0, 256, int(rng.integers(1, 20)), dtype=np.uint8))
        data = data[:128]
    elif choice == 3 and len(data) > 4:  # splice two halves
        cut = int(rng.integers(1, len(data)))
        data = data[cut:] + data[:cut]
    else:  # overwrite a random byte
        if data:
            data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
    return bytes(data)


def test_decoder_survives_random_and_mutated_frames_with_bounded_memory():
    rng = np.random.default_rng(2026)
    receiver = TunnelReceiver(ARENA, max_batches=256)
    valid = valid_frames(rng, 5_000)
    tracemalloc.start()
    fed = 0
    peak_after_warmup = None
    for i in range(FRAMES):
        r = rng.random()
        if r < 0.4:
            frame = bytes(rng.integers(0, 256, int(rng.integers(0, 129)), dtype=np.uint8))
        elif r < 0.9:
            frame = mutate(valid[int(rng.integers(0, len(valid)))], rng)
        else:
            frame = valid[int(rng.integers(0, len(valid)))]
        events = receiver.feed(frame)  # must never raise
        assert isinstance(events, list)
        fed += 1
        if i == 20_000:
            peak_after_warmup = tracemalloc.get_traced_memory()[0]
    current, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    c = receiver.counters
    assert fed == FRAMES
    assert c.dropped_malformed > 0.5 * FRAMES  # random and mutated frames are counted, not accepted
    assert c.frames_ok + c.duplicates + c.dropped_malformed + c.ignored_other_type + c.ignored_own >= FRAMES * 0.99
    assert receiver.remembered_batches <= 256
    # memory does not grow with the number of frames fed after warm-up (bounded receiver state)
    assert current < peak_after_warmup + 2_000_000


def test_decode_fragment_raises_only_its_own_error():
    rng = np.random.default_rng(7)
    valid = valid_frames(rng, 500)
    for _ in range(20_000):
        frame = mutate(valid[int(rng.integers(0, len(valid)))], rng)
        try:
            decode_fragment(frame, ARENA)
        except TunnelDecodeError:
            pass
