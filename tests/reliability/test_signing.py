"""MAVLink 2 signing: keys as MAVProxy derives them, pymavlink interop, and the spec's checks."""

import hashlib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarm_mission.protocol.signing import (NEW_STREAM_TOLERANCE, SignatureVerifier, SigningKeyError, Verdict,
                                            configure_codec, key_from_passphrase, load_key, signing_timestamp)

KEY = key_from_passphrase("swarm secret")
WRONG = key_from_passphrase("not it")
NOW = signing_timestamp(1_800_000_000)


def codec(sysid, key=None, link_id=0, timestamp=NOW):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=191)
    if key is not None:
        configure_codec(mav, key, link_id, timestamp)
    return mav


def tunnel_frame(mav, payload=b"hello"):
    msg = mavlink.MAVLink_tunnel_message(0, 0, 33000, len(payload), list(payload) + [0] * (128 - len(payload)))
    return bytes(msg.pack(mav))


def test_passphrase_key_is_sha256_like_mavproxy():
    assert key_from_passphrase("abc") == hashlib.sha256(b"abc").digest()
    assert len(KEY) == 32


def test_key_files(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex() + "\n")
    assert load_key(raw) == KEY == load_key(hexed)
    bad = tmp_path / "bad.key"
    bad.write_text("short")
    with pytest.raises(SigningKeyError):
        load_key(bad)
    with pytest.raises(SigningKeyError):
        load_key(tmp_path / "missing.key")


def test_accepts_frames_signed_by_pymavlink_and_rejects_the_rest():
    verifier = SignatureVerifier(KEY)
    good = codec(3, KEY, link_id=3)
    assert verifier.check(tunnel_frame(good), NOW) is Verdict.ACCEPTED
    assert verifier.check(tunnel_frame(good), NOW) is Verdict.ACCEPTED  # next time stamp
    assert verifier.check(tunnel_frame(codec(3)), NOW) is Verdict.UNSIGNED
    assert verifier.check(tunnel_frame(codec(4, WRONG, link_id=4)), NOW) is Verdict.BAD_SIGNATURE
    assert verifier.check(b"\xfd\x01garbage", NOW) is Verdict.MALFORMED
    c = verifier.counters
    assert (c.accepted, c.unsigned, c.bad_signature, c.malformed) == (2, 1, 1, 1)


def test_replayed_frame_is_rejected():
    verifier = SignatureVerifier(KEY)
    frame = tunnel_frame(codec(2, KEY, link_id=2))
    assert verifier.check(frame, NOW) is Verdict.ACCEPTED
    assert verifier.check(frame, NOW) is Verdict.REPLAY
    assert verifier.counters.replay == 1


def test_tampered_payload_fails_the_signature():
    verifier = SignatureVerifier(KEY)
    frame = bytearray(tunnel_frame(codec(2, KEY, link_id=2)))
    frame[20] ^= 0xFF
    assert verifier.check(bytes(frame), NOW) is Verdict.BAD_SIGNATURE


def test_new_stream_far_behind_our_clock_is_stale():
    verifier = SignatureVerifier(KEY)
    old = codec(5, KEY, link_id=5, timestamp=NOW - 2 * NEW_STREAM_TOLERANCE)
    assert verifier.check(tunnel_frame(old), NOW) is Verdict.STALE_STREAM
    recent = codec(6, KEY, link_id=6, timestamp=NOW - NEW_STREAM_TOLERANCE // 2)
    assert verifier.check(tunnel_frame(recent), NOW) is Verdict.ACCEPTED


def test_forged_future_timestamp_cannot_block_the_real_stream():
    """pymavlink records a stream's time stamp before checking the signature; we must not."""
    verifier = SignatureVerifier(KEY)
    forger = codec(2, WRONG, link_id=2, timestamp=NOW + 10**12)  # same stream key as the real sender
    assert verifier.check(tunnel_frame(forger), NOW) is Verdict.BAD_SIGNATURE
    real = codec(2, KEY, link_id=2)
    assert verifier.check(tunnel_frame(real), NOW) is Verdict.ACCEPTED


def test_unsigned_frames_only_when_explicitly_allowed():
    assert SignatureVerifier(KEY, accept_unsigned=True).check(tunnel_frame(codec(3)), NOW) is Verdict.ACCEPTED_UNSIGNED
    assert SignatureVerifier(KEY).check(tunnel_frame(codec(3)), NOW) is Verdict.UNSIGNED


def test_stream_memory_is_bounded():
    verifier = SignatureVerifier(KEY, max_streams=8)
    for sysid in range(1, 40):
        assert verifier.check(tunnel_frame(codec(sysid, KEY, link_id=sysid)), NOW) is Verdict.ACCEPTED
    assert len(verifier._streams) == 8


def test_configured_codec_still_decodes_every_frame_for_the_verifier_to_judge():
    receiver = codec(9, KEY, link_id=9)
    for frame in (tunnel_frame(codec(4, WRONG, link_id=4)), tunnel_frame(codec(4))):
        msgs = receiver.parse_buffer(frame)
        assert msgs and msgs[0].get_type() == "TUNNEL"
        assert SignatureVerifier(KEY).check(msgs[0].get_msgbuf(), NOW) is not Verdict.ACCEPTED
