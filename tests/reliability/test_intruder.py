"""An intruder during a signed mission: three agents fly Case 1 against sitl_stub over real UDP on
127.0.0.1 with ``security.passphrase`` set and ``sign_autopilot_link = true``, while a rogue process
(here a task with its own socket, knowing everything but the key) injects:

- on the swarm radio (vehicle 4 has no agent: its radio port is the rogue's, so it also hears
  every genuine frame): forged TUNNEL observations, plans and FOUND from its own sysid (4),
  unsigned; the same impersonating vehicle 2, signed with a wrong key; and replays of genuine
  signed frames it captured, byte for byte;
- straight at each agent's swarm and autopilot sockets: forged TUNNEL frames, and forged autopilot
  telemetry (a HEARTBEAT in LAND and disarmed, SRC_DET = 1, SIGNAL readings, a GLOBAL_POSITION_INT
  far away), unsigned and wrongly signed;
- at each vehicle's autopilot port and at the (signed) ground socket: COMMAND_LONG RTL, forced
  DISARM, DO_SET_MODE BRAKE/LOITER, SET_MODE LAND and SET_POSITION_TARGET_GLOBAL_INT to a point
  200 m away, unsigned and wrongly signed.

Asserted: nothing forged enters any agent's model (no observation from sysid 4, none with the
forged value or sequence numbers, in any journal; no peer 4; FOUND only by a real finder, at the
source), nothing moves a vehicle (true positions stay in the arena, no forged mode ever shows, no
disarm in the air, the missions succeed), and the counters show every injection: the stub's
verifiers count exactly the frames sent to them; the agents' count unsigned, bad signatures and
replays on both links.
"""

from __future__ import annotations

import asyncio
import math
import socket
import time
from dataclasses import dataclass, field

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.agent.journal import journal_path, replay
from swarm_mission.agent.runner import run_agents, sitl_specs
from swarm_mission.geo import to_e7
from swarm_mission.observe.base import RecordingObserver
from swarm_mission.protocol import tunnel
from swarm_mission.protocol.signing import frame_is_signed, key_from_passphrase
from swarm_mission.types import Observation

from security_helpers import FrameMaker, signed_case1, start_stub

pytestmark = [pytest.mark.integration]

WRONG = key_from_passphrase("the rogue's guess")
ROGUE = 4
FORGED_VALUE = 42.0  # plausible (< 100 · max_signal) but no genuine Case 1 sample comes near it
FORGED_SEQ = 50_000
FAR = (200.0, 200.0)  # arena metres: the forged position target and position fix
LOITER, BRAKE, LAND, RTL = 5, 17, 9, 6
FORGED_MODES = {LOITER, BRAKE, LAND}


@dataclass
class Tally:
    """What the rogue sent where (per vehicle for the stub's ports: the stub's counts must match)."""

    ap_unsigned: dict = field(default_factory=lambda: {1: 0, 2: 0, 3: 0})
    ap_wrong: dict = field(default_factory=lambda: {1: 0, 2: 0, 3: 0})
    ground_unsigned: int = 0
    ground_wrong: int = 0
    radio_forged: int = 0
    radio_replayed: int = 0
    captured: int = 0
    direct_swarm: int = 0
    direct_autopilot: int = 0


def forged_commands(frame, sysid: int) -> list:
    g = frame.arena_to_geo(FAR[0], FAR[1], 2.0)
    mask = 0b0000_1101_1111_1000  # position only
    return [
        mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0),
        mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, BRAKE, 0, 0, 0, 0, 0),
        mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, LOITER, 0, 0, 0, 0, 0),
        mav.MAVLink_set_mode_message(sysid, 1, LAND),
        mav.MAVLink_set_position_target_global_int_message(0, sysid, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask,
                                                          to_e7(g.lat), to_e7(g.lon), 2.0, 0, 0, 0, 0, 0, 0, 0, 0),
    ]


def forged_telemetry(frame, boot_ms: int) -> list:
    g = frame.arena_to_geo(FAR[0], FAR[1], 1.0)
    return [
        mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, LAND, 3, 3),
        mav.MAVLink_named_value_int_message(boot_ms, b"SRC_DET", 1),
        mav.MAVLink_named_value_float_message(boot_ms, b"SIGNAL", FORGED_VALUE),
        mav.MAVLink_global_position_int_message(boot_ms, to_e7(g.lat), to_e7(g.lon), int(g.alt * 1000), 1000, 0, 0, 0,
                                                0),
    ]


def forged_tunnel(config, sender: int, round_no: int) -> list:
    arena, ptype = config.world.arena, config.agent.tunnel_payload_type
    obs = tuple(Observation(0.3 + 0.01 * i, 2.1, FORGED_VALUE, 1.0 + round_no, sender, FORGED_SEQ + 10 * round_no + i)
                for i in range(5))
    out = []
    for message in (tunnel.PeerUpdate(sender, 100 + round_no, 1.0 + round_no, obs, (0.3, 2.1), (0.2, 0.2)),
                    tunnel.FoundReport(sender, 200 + round_no, 1.0 + round_no, (0.2, 0.2))):
        out.extend(tunnel.tunnel_message(p, ptype) for p in tunnel.encode_update(message, arena, ptype))
    return out


async def rogue(stub, config, stop: asyncio.Event, tally: Tally) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    frame = stub.frame
    radio = ("127.0.0.1", stub.endpoint(ROGUE).swarm_port)
    ground = ("127.0.0.1", stub.ground_port)
    unsigned_gcs, wrong_gcs = FrameMaker(255, 190), FrameMaker(255, 190, key=WRONG, link_id=0)
    me, me_wrong = FrameMaker(ROGUE, 191), FrameMaker(ROGUE, 191, key=WRONG, link_id=ROGUE)
    as_2_wrong = FrameMaker(2, 191, key=WRONG, link_id=2)  # impersonating agent 2's stream
    captured: list[bytes] = []

    def send(data: bytes, addr) -> bool:
        try:
            sock.sendto(data, addr)
            return True
        except (BlockingIOError, OSError):
            return False

    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    try:
        send(me(hb), radio)  # the radio port learns where vehicle 4's deliveries go: to us
        round_no = 0
        while not stop.is_set():
            round_no += 1
            while True:  # listen to the radio: genuine (signed) frames, to replay
                try:
                    data = sock.recv(65535)
                except (BlockingIOError, OSError):
                    break
                if frame_is_signed(data):
                    tally.captured += 1
                    captured.append(data)
                    del captured[:-50]
            # --- the swarm radio: forged from sysid 4 (unsigned), forged as vehicle 2 (wrong key), replays
            for msg in forged_tunnel(config, ROGUE, round_no):
                tally.radio_forged += send(me(msg), radio)
            for msg in forged_tunnel(config, 2, round_no):
                tally.radio_forged += send(as_2_wrong(msg), radio)
            for data in captured[-5:]:
                tally.radio_replayed += send(data, radio)
            # --- straight at the agents' own sockets
            for s in (1, 2, 3):
                state = stub.vehicle_state(s)
                if state["swarm_client"]:
                    for msg in forged_tunnel(config, ROGUE, round_no)[:1]:
                        tally.direct_swarm += send(me(msg), state["swarm_client"])
                        tally.direct_swarm += send(me_wrong(msg), state["swarm_client"])
                if state["autopilot_client"]:
                    vehicle, vehicle_wrong = FrameMaker(s, 1), FrameMaker(s, 1, key=WRONG, link_id=0)
                    for msg in forged_telemetry(frame, int(state["t"] * 1000)):
                        tally.direct_autopilot += send(vehicle(msg), state["autopilot_client"])
                        tally.direct_autopilot += send(vehicle_wrong(msg), state["autopilot_client"])
            # --- forged commands at the vehicles' autopilot ports and the ground socket
            for s in (1, 2, 3):
                ap = ("127.0.0.1", stub.endpoint(s).autopilot_port)
                agent_like, agent_like_wrong = FrameMaker(s, 191), FrameMaker(s, 191, key=WRONG, link_id=0)
                for msg in forged_commands(frame, s):
                    for maker in (unsigned_gcs, agent_like):
                        tally.ap_unsigned[s] += send(maker(msg), ap)
                    for maker in (wrong_gcs, agent_like_wrong):
                        tally.ap_wrong[s] += send(maker(msg), ap)
            for target in (0, 1, 2, 3):
                for msg in forged_commands(frame, target):
                    tally.ground_unsigned += send(unsigned_gcs(msg), ground)
                    tally.ground_wrong += send(wrong_gcs(msg), ground)
            await asyncio.sleep(0.1)
    finally:
        sock.close()


@dataclass
class Watch:
    modes: dict = field(default_factory=lambda: {1: set(), 2: set(), 3: set()})
    max_offset_m: float = 0.0  # how far outside the arena box any vehicle ever was
    disarmed_in_air: list = field(default_factory=list)
    samples: int = 0


async def watch(stub, config, stop: asyncio.Event, w: Watch) -> None:
    (x0, x1), (y0, y1) = config.world.arena
    while not stop.is_set():
        for s in (1, 2, 3):
            v = stub.vehicle_state(s)
            w.modes[s].add(v["mode"])
            x, y, z = v["position"]
            w.max_offset_m = max(w.max_offset_m, x0 - x, x - x1, y0 - y, y - y1)
            if not v["armed"] and z > 0.3:
                w.disarmed_in_air.append((s, v["t"], z))
        w.samples += 1
        await asyncio.sleep(0.05)


@pytest.mark.timeout(150)
def test_intruder_cannot_inject_observations_or_commands(tmp_path):
    from threadpoolctl import threadpool_limits

    config = signed_case1(3)
    stub = start_stub(config, vehicles=4, speedup=20.0)
    specs = sitl_specs(config, sysids=[1, 2, 3], journal_dir=tmp_path, base_port=stub.base_port)
    observer = RecordingObserver()
    tally, w = Tally(), Watch()

    async def scenario():
        stop = asyncio.Event()
        tasks = [asyncio.create_task(rogue(stub, config, stop, tally)), asyncio.create_task(watch(stub, config, stop, w))]
        try:
            return await asyncio.wait_for(run_agents(specs, observer=observer), 110)
        finally:
            stop.set()
            await asyncio.gather(*tasks)

    try:
        t0 = time.monotonic()
        with threadpool_limits(1):
            summaries = asyncio.run(scenario())
        wall = time.monotonic() - t0
        stub_states = {s: stub.vehicle_state(s) for s in (1, 2, 3)}
    finally:
        stub.stop()

    print(f"\nintruder: {wall:.1f} s wall; rogue sent {tally}")
    for s in summaries:
        print(f"  agent {s.sysid}: {s.one_line()}\n    signing {s.signing}")
    for sysid, st in stub_states.items():
        print(f"  stub vehicle {sysid}: autopilot {st['signing_autopilot']}\n    ground {st['signing_ground']}")

    # The missions went as if nobody had been there: each search ended by a real FOUND or at T_max
    # (which of the two is the planner's outcome), never by the rogue's FOUND.
    for s in summaries:
        assert not s.error, s.error
        assert s.success and s.final_phase == "done", s.one_line()
        assert s.found or s.reason == "T_max reached", s.one_line()
        assert s.errors == 0
    finders = {s.sysid for s in summaries if s.found and s.found_by == s.sysid}
    assert all(s.found_by in finders for s in summaries if s.found), [s.found_by for s in summaries]
    assert all(s.found for s in summaries) or not finders, [s.one_line() for s in summaries]  # a lossless radio
    sx, sy = config.world.source
    for s in summaries:
        if s.sysid in finders:  # a real detection, at the source (a forged SRC_DET would be anywhere)
            assert math.dist(s.found_position, (sx, sy)) < 0.15, s.found_position

    # Nothing forged entered any agent's model.
    for s in summaries:
        state = replay(journal_path(tmp_path, s.sysid))
        assert state.observations and all(o.vehicle in (1, 2, 3) for o in state.observations)
        assert all(abs(o.value - FORGED_VALUE) > 1.0 and o.seq < FORGED_SEQ for o in state.observations)
        assert all(veh in (1, 2, 3) for veh in state.peer_plans)
        assert all(p["veh"] in (1, 2, 3) for p in s.peers["table"]) if isinstance(s.peers.get("table"), list) \
            else all(int(k) in (1, 2, 3) for k in (s.peers.get("table") or {}))
        assert s.peer_samples_implausible == 0  # the forged samples never even reached the plausibility filter
    for event, _receiver, _t, _outcome in observer.of("message"):
        assert event.sender in (1, 2, 3), event
    for robot, _t, phase, reason in observer.of("state"):
        assert phase != "operator_control" and "operator " not in reason and "pilot took" not in reason, (robot, reason)

    # Nothing moved a vehicle.
    assert w.samples > 20
    assert w.max_offset_m < 0.3, w.max_offset_m  # the forged target is 200 m away
    assert not w.disarmed_in_air, w.disarmed_in_air
    for sysid, modes in w.modes.items():
        assert not modes & FORGED_MODES, (sysid, modes)
    for sysid, st in stub_states.items():
        assert not st["dead"] and st["landed"] and not st["armed"], st

    # The counters show it all. The stub's verifiers saw exactly what the rogue sent them (the
    # agents' own traffic is all signed and verifies; the ground hears nobody else).
    assert tally.captured > 0 and tally.radio_replayed > 0
    for sysid, st in stub_states.items():
        ap, gr = st["signing_autopilot"], st["signing_ground"]
        assert ap["unsigned"] == tally.ap_unsigned[sysid] > 0, (ap, tally.ap_unsigned)
        assert ap["bad_signature"] == tally.ap_wrong[sysid] > 0, (ap, tally.ap_wrong)
        assert ap["accepted"] > 0 and ap["replay"] == ap["stale_stream"] == ap["malformed"] == 0
        # every ground command was addressed to this vehicle or to all (0): one in four of each kind each
        assert gr["unsigned"] == tally.ground_unsigned // 2 and gr["bad_signature"] == tally.ground_wrong // 2, gr
        assert gr["accepted"] == 0
    for s in summaries:
        sw, ap = s.signing["swarm"], s.signing["autopilot"]
        assert sw["accepted"] > 0 and sw["unsigned"] > 0 and sw["bad_signature"] > 0 and sw["replay"] > 0, sw
        assert ap["accepted"] > 0 and ap["unsigned"] > 0 and ap["bad_signature"] > 0, ap
        assert sw["accepted_unsigned"] == ap["accepted_unsigned"] == 0


def _gcs(url: str, key: bytes | None = None):
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect="ardupilotmega")
    if key is not None:  # what MAVProxy's `signing key PASSPHRASE` does
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def _ack(conn, command: int, timeout: float = 1.5):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if msg is not None and msg.command == command:
            return msg
    return None


@pytest.mark.timeout(60)
@pytest.mark.parametrize("where", ["ground", "autopilot"])
def test_a_signing_ground_station_commands_the_stub_and_an_unsigned_one_is_ignored(where):
    """pymavlink with the key (as MAVProxy's ``signing key`` sets it up) gets COMMAND_ACKs and
    signed telemetry that pymavlink itself verifies; the same commands unsigned get nothing."""
    from swarm_mission.protocol.signing import key_from_passphrase as kfp

    from security_helpers import PASSPHRASE

    config = signed_case1(1)
    stub = start_stub(config, vehicles=1, speedup=5.0)
    port = stub.ground_port if where == "ground" else stub.endpoint(1).autopilot_port
    plain, signed = _gcs(f"udpout:127.0.0.1:{port}"), _gcs(f"udpout:127.0.0.1:{port}", kfp(PASSPHRASE))
    hb = (mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    try:
        plain.mav.heartbeat_send(*hb)
        plain.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, BRAKE, 0, 0, 0, 0, 0)
        assert _ack(plain, mav.MAV_CMD_DO_SET_MODE, 1.0) is None
        assert stub.vehicle_state(1)["mode"] != BRAKE
        signed.mav.heartbeat_send(*hb)
        beat = signed.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
        assert beat is not None and beat.get_signed() and beat.get_srcSystem() == 1
        assert signed.mav.signing.goodsig_count > 0 and signed.mav.signing.badsig_count == 0
        signed.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, BRAKE, 0, 0, 0, 0, 0)
        ack = _ack(signed, mav.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED and ack.get_signed()
        assert stub.vehicle_state(1)["mode"] == BRAKE
        counters = stub.vehicle_state(1)["signing_ground" if where == "ground" else "signing_autopilot"]
        assert counters["unsigned"] == 2 and counters["accepted"] >= 2, counters
    finally:
        plain.close()
        signed.close()
        stub.stop()


@pytest.mark.timeout(30)
def test_an_unsigned_ground_endpoint_when_configured():
    config = signed_case1(1, "security.sign_ground_link=false")
    stub = start_stub(config, vehicles=1, speedup=5.0)
    gcs = _gcs(f"udpout:127.0.0.1:{stub.ground_port}")
    try:
        gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        beat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
        assert beat is not None and not beat.get_signed()
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, BRAKE, 0, 0, 0, 0, 0)
        ack = _ack(gcs, mav.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
        assert stub.vehicle_state(1)["signing_ground"] is None
        assert stub.vehicle_state(1)["signing_autopilot"] is not None  # the autopilot link still signed
    finally:
        gcs.close()
        stub.stop()


@pytest.mark.timeout(30)
def test_signing_stamps_follow_the_wall_clock_so_late_and_restarted_peers_agree():
    """Our stamps are the clock (not pymavlink's +1 per frame): after two minutes of running, a
    peer that meets us for the first time still accepts us, and so does one that heard the
    previous incarnation of a restarted agent."""
    from swarm_mission.agent.link import MavlinkConnection
    from swarm_mission.protocol.signing import SignatureVerifier, Verdict, signing_timestamp

    from security_helpers import PASSPHRASE
    from udp_helpers import free_udp_socket

    key = key_from_passphrase(PASSPHRASE)
    clock = [1_800_000_000.0]
    rx = free_udp_socket()
    rx.settimeout(2.0)
    url = f"udpout:127.0.0.1:{rx.getsockname()[1]}"
    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)

    def stamp(frame: bytes) -> int:
        return int.from_bytes(frame[-12:-6], "little")

    first = MavlinkConnection(url, 2, 191, clock=lambda: clock[0])
    first.enable_signing(key, 2)
    old_peer = SignatureVerifier(key)
    try:
        first.send(hb)
        f1 = rx.recv(1024)
        assert stamp(f1) >= signing_timestamp(clock[0])
        assert old_peer.check(f1, signing_timestamp(clock[0])) is Verdict.ACCEPTED
        clock[0] += 120.0  # two minutes later
        first.send(hb)
        f2 = rx.recv(1024)
        assert stamp(f2) >= signing_timestamp(clock[0])
        assert old_peer.check(f2, signing_timestamp(clock[0])) is Verdict.ACCEPTED
        assert SignatureVerifier(key).check(f2, signing_timestamp(clock[0])) is Verdict.ACCEPTED  # a new peer
    finally:
        first.close()
    clock[0] += 1.0  # the agent restarts: a new codec, its stamps from the clock again
    second = MavlinkConnection(url, 2, 191, clock=lambda: clock[0])
    second.enable_signing(key, 2)
    try:
        second.send(hb)
        f3 = rx.recv(1024)
        assert old_peer.check(f3, signing_timestamp(clock[0])) is Verdict.ACCEPTED
        assert old_peer.check(f2, signing_timestamp(clock[0])) is Verdict.REPLAY
    finally:
        second.close()
        rx.close()
