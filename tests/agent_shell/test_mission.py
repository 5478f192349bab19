"""Three agents fly Case 1 against the real sitl_stub over UDP, to the mission's end (FOUND or T_max:
the planner's outcome, not asserted here) and down, while a fourth radio port lies and garbage hits
the agents' own sockets. Their observation sets must agree sample by sample."""

from __future__ import annotations

import asyncio
import math
import os
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl_stub.mavlink_endpoint import Encoder
from swarm_mission.agent.runner import run_agents
from swarm_mission.observe.base import RecordingObserver
from swarm_mission.protocol import tunnel
from swarm_mission.types import Observation

from agent_shell_helpers import assert_search_ended, case1, run_in_loop, specs_for

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def frame(msg, sysid: int, compid: int = 191) -> bytes:
    return Encoder(sysid, compid).pack(msg)


async def liar_and_garbage(stub, config, stop: asyncio.Event) -> dict:
    """Vehicle 4 has no agent: its radio port is ours. Also throw junk straight at the agents' sockets."""
    sent = {"garbage_tunnel": 0, "other_type": 0, "implausible": 0, "direct_junk": 0}
    arena = config.world.arena
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    radio = ("127.0.0.1", stub.endpoint(4).swarm_port)
    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    try:
        sock.sendto(frame(hb, 4), radio)
        await asyncio.sleep(0.5)
        rounds = 0
        while not stop.is_set() and rounds < 40:
            rounds += 1
            junk = tunnel.tunnel_message(os.urandom(40), config.agent.tunnel_payload_type)
            sock.sendto(frame(junk, 4), radio)
            sent["garbage_tunnel"] += 1
            sock.sendto(frame(tunnel.tunnel_message(b"\x01\x02", 40000), 4), radio)
            sent["other_type"] += 1
            lie = tunnel.PeerUpdate(4, rounds, 1.0 + rounds, (Observation(1.0, 1.0, 1e9, 1.0, 4, rounds),),
                                    (1.2, 1.2), (1.2, 1.3))
            for payload in tunnel.encode_update(lie, arena, config.agent.tunnel_payload_type):
                sock.sendto(frame(tunnel.tunnel_message(payload, config.agent.tunnel_payload_type), 4), radio)
            sent["implausible"] += 1
            for s in (1, 2, 3):  # junk and another system's traffic, straight at the agent's autopilot socket
                client = stub.vehicle_state(s)["autopilot_client"]
                if client:
                    sock.sendto(os.urandom(30), client)
                    sock.sendto(frame(hb, 77, 1), client)
                    sent["direct_junk"] += 1
            await asyncio.sleep(0.25)
    finally:
        sock.close()
    return sent


def observation_map(agent_obs: list[Observation]) -> dict:
    return {(o.vehicle, o.seq): o for o in agent_obs}


@pytest.mark.timeout(150)
def test_three_agents_fly_case1_to_the_end_and_land(make_stub, tmp_path):
    config = case1(3)
    stub = make_stub(config, speedup=20.0, vehicles=4)
    specs = specs_for(stub, config, journal_dir=tmp_path)
    observer = RecordingObserver()

    async def scenario():
        stop_liar = asyncio.Event()
        liar = asyncio.create_task(liar_and_garbage(stub, config, stop_liar))
        summaries = await run_agents(specs, observer=observer)
        stop_liar.set()
        return summaries, await liar

    summaries, lies = run_in_loop(scenario(), timeout=120)
    for s in summaries:
        assert not s.error, s.error
        assert s.final_phase == "done" and s.success, s.one_line()
        assert s.decisions >= 3 and s.observations_own > 10
        assert s.commands["rejected"] == 0 and s.commands["accepted"] >= 5, (s.sysid, s.commands)  # which one, if any
        assert s.planning["count"] - s.decisions in (0, 1)  # a plan may finish after the mission ended
        assert s.tunnel["frames_sent"] > 0 and s.tunnel["frames_ok"] > 0
        assert s.tunnel["dropped_malformed"] > 0 and s.tunnel["ignored_other_type"] > 0
        assert s.peer_samples_implausible > 0
        assert s.autopilot_link["bad_data"] > 0 and s.autopilot_link["other_systems"] > 0
        assert s.errors == 0
    # Ended by FOUND (two vehicles may detect the source before either hears the other's FOUND: both
    # are finders; every agent names one) or by T_max, all alike.
    found = assert_search_ended(summaries, config.mission.t_max)
    for sysid in (1, 2, 3):
        v = stub.vehicle_state(sysid)
        assert v["landed"] and not v["armed"], v
    # lockstep: every decision was announced to the autopilot (DECIDING 1, then 0 once its target
    # and plan were out), so the stub's clock held for each and no hold waited for a silent agent
    ls = stub.stats()["lockstep"]
    assert ls["decisions"] >= sum(s.decisions for s in summaries), ls
    assert ls["released"]["done"] == ls["decisions"] and ls["released"]["silent"] == 0 and not ls["held"], ls
    assert ls["mission_start"] is not None

    # Every agent ends with the same observation set: all its own samples and every peer's
    # (no radio loss here, and each agent broadcasts its last leg's samples as the mission ends).
    from swarm_mission.agent.journal import journal_path, replay

    sets = {s.sysid: observation_map(replay(journal_path(tmp_path, s.sysid)).observations) for s in summaries}
    assert {len(v) for v in sets.values()} == {summaries[0].observations_total}
    keys = {sysid: set(m) for sysid, m in sets.items()}
    assert keys[1] == keys[2] == keys[3]
    assert {k[0] for k in keys[1]} == {1, 2, 3}
    q = tunnel.Quantizer.for_arena(config.world.arena).max_error
    for sysid, m in sets.items():
        for key, o in m.items():
            own = sets[key[0]][key]  # the sample as its taker recorded it
            assert abs(o.x - own.x) <= q[0] + 1e-12 and abs(o.y - own.y) <= q[1] + 1e-12
            assert math.isclose(o.value, own.value, rel_tol=1e-6, abs_tol=1e-7)
            assert abs(o.t - own.t) <= 0.0005

    # The observer saw the mission: transitions, observations, plans, the find, the end.
    kinds = {kind for kind, _ in observer.events}
    assert {"state", "observation", "plan", "message", "mission_end", "event"} <= kinds
    assert ("found" in kinds) == found
    assert len(observer.of("mission_end")) == 3


@pytest.mark.timeout(150)
def test_with_radio_loss_every_broadcast_sample_arrived_or_was_counted_lost(make_stub, tmp_path):
    config = case1(3, "radio.loss=0.3")
    stub = make_stub(config, speedup=20.0)
    summaries = run_in_loop(run_agents(specs_for(stub, config, journal_dir=tmp_path)), timeout=120)
    for s in summaries:
        assert not s.error and s.final_phase == "done" and s.success, s.one_line()
    from swarm_mission.agent.journal import journal_path, replay

    keys = {s.sysid: {(o.vehicle, o.seq) for o in replay(journal_path(tmp_path, s.sysid)).observations}
            for s in summaries}
    radio = stub.stats()["radio"]
    lost_somewhere = 0
    for sender in (1, 2, 3):
        own = {k for k in keys[sender] if k[0] == sender}
        for receiver in (1, 2, 3):
            if receiver == sender:
                continue
            missing = own - keys[receiver]
            lost_packets = radio[f"{sender}->{receiver}"]["lost"]
            # one radio packet is one TUNNEL frame: at most SAMPLES_PER_FRAGMENT samples each
            assert len(missing) <= tunnel.SAMPLES_PER_FRAGMENT * lost_packets, (sender, receiver)
            assert keys[receiver] & own, (sender, receiver)  # and most did arrive
            lost_somewhere += len(missing)
    assert lost_somewhere > 0  # the loss was real
