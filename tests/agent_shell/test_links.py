"""The links against the real stub and a fake autopilot: COMMAND_ACK matching (rejected / timeout),
other systems ignored, garbage counted, a failing handler skipped; an agent whose arming is denied
fails cleanly after its retries."""

from __future__ import annotations

import asyncio
import os
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl_stub.mavlink_endpoint import Encoder
from swarm_mission.agent.link import AutopilotLink, CommandRejected, CommandTimeout, ConnectError
from swarm_mission.agent.shell import MissionAgent

from agent_shell_helpers import case1, open_link, run_in_loop, specs_for
from udp_helpers import free_port_range

pytestmark = [pytest.mark.integration]


def frame(msg, sysid, compid=1) -> bytes:
    return Encoder(sysid, compid).pack(msg)


HEARTBEAT = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                          mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mav.MAV_STATE_STANDBY, 3)


@pytest.mark.timeout(30)
def test_commands_against_the_stub_accept_and_reject(make_stub):
    stub = make_stub(case1(1), speedup=5.0)
    ep = stub.endpoint(1)

    async def scenario():
        async with open_link(ep.autopilot_url, 1) as link:
            assert await link.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
            stub.inject_fault("deny_arm", 1)
            with pytest.raises(CommandRejected) as rejected:
                await link.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert rejected.value.result == mav.MAV_RESULT_FAILED and rejected.value.result_name == "MAV_RESULT_FAILED"
            how = await link.request_streams({mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0})
            return link.stats, how

    stats, how = run_in_loop(scenario(), 20)
    assert how == "interval"
    assert stats.accepted == 2 and stats.rejected == 1 and stats.retries == 0
    assert stats.rejections == [("MAV_CMD_COMPONENT_ARM_DISARM", "MAV_RESULT_FAILED")]


@pytest.mark.timeout(30)
def test_fake_autopilot_timeouts_other_systems_garbage_and_failing_handlers():
    port = free_port_range(1)
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(("127.0.0.1", port))
    fake.setblocking(False)
    seen = []

    async def scenario():
        loop = asyncio.get_running_loop()
        link = AutopilotLink(f"udpout:127.0.0.1:{port}", 5, command_timeout_s=0.2, command_retries=2)
        link.link.on("HEARTBEAT", lambda m: 1 / 0)  # a broken handler: logged, counted, skipped
        link.link.on("HEARTBEAT", lambda m: seen.append(m.get_srcSystem()))
        link.start()
        rx = asyncio.create_task(link.link.receive_forever())
        try:
            hello = asyncio.create_task(link.wait_heartbeat(1.0))
            data, agent_addr = await loop.sock_recvfrom(fake, 4096)  # the agent says hello first
            fake.sendto(frame(HEARTBEAT, 9), agent_addr)  # another system: ignored
            fake.sendto(os.urandom(64), agent_addr)  # garbage
            with pytest.raises(ConnectError):
                await hello
            fake.sendto(frame(HEARTBEAT, 5), agent_addr)
            await link.wait_heartbeat(2.0)
            with pytest.raises(CommandTimeout) as timeout:  # the fake never ACKs
                await link.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert timeout.value.attempts == 3
            # an ACK for another component, then a late one for nobody: neither crashes anything
            fake.sendto(frame(mav.MAVLink_command_ack_message(400, 0, 0, 0, 5, 42), 5), agent_addr)
            await asyncio.sleep(0.1)
            return link
        finally:
            rx.cancel()
            link.close()

    try:
        link = run_in_loop(scenario(), 20)
    finally:
        fake.close()
    c = link.link.counters
    assert seen == [5]
    assert c.other_systems >= 1 and c.bad_data >= 1 and c.handler_errors == 1
    assert link.stats.timed_out == 1 and link.stats.retries == 2


@pytest.mark.timeout(60)
def test_agent_whose_arming_is_denied_fails_cleanly(make_stub):
    """A refused ARM is retried with back-off for agent.arm_ready_timeout_s of autopilot time (the
    firmware's start-up refuses it for ~40 s); a refusal that outlasts it fails, with its reason."""
    config = case1(1, "agent.command_timeout_s=0.5", "agent.arm_ready_timeout_s=8")
    stub = make_stub(config, speedup=10.0)
    stub.inject_fault("deny_arm", 1)
    spec = specs_for(stub, config)[0]
    summary = run_in_loop(MissionAgent(spec).run(), 40)
    assert summary.final_phase == "failed" and not summary.success
    assert summary.reason == "arm rejected (MAV_RESULT_FAILED: Fault injected (deny_arm)) 3 times"
    # back-off 1, 2, 4 s within the 8 s window (each refusal's STATUSTEXT wait, 0.05 s of wall, is 0.5 s
    # of autopilot time at 10x: ~4 refusals on an idle host, 3 under load), then the state machine's
    # two retries at once. (A 4 s window left 2 refusals in it and no margin under load.)
    assert 4 <= summary.commands["rejected"] <= 9, summary.commands
    assert summary.arming["reasons"] == ["Fault injected (deny_arm)"]
    assert not stub.vehicle_state(1)["armed"]


@pytest.mark.timeout(30)
def test_stop_request_while_connecting_does_not_wait_for_the_timeout():
    base = free_port_range(2)
    config = case1(1, "agent.connect_timeout_s=20")
    from swarm_mission.agent.shell import AgentSpec

    agent = MissionAgent(AgentSpec(config, 1, f"udpout:127.0.0.1:{base}", f"udpout:127.0.0.1:{base + 1}"))

    async def scenario():
        loop = asyncio.get_running_loop()
        loop.call_later(0.3, agent.request_stop)
        started = loop.time()
        summary = await agent.run()
        return summary, loop.time() - started

    summary, took = run_in_loop(scenario(), 15)
    assert took < 3.0
    assert not summary.success and summary.reason == "stopped before the vehicle answered"
    assert summary.final_phase == "connecting"


@pytest.mark.timeout(30)
def test_stream_request_falls_back_to_request_data_stream_when_refused():
    """An autopilot that answers SET_MESSAGE_INTERVAL with UNSUPPORTED (older firmware) gets
    REQUEST_DATA_STREAM for the position and status groups instead."""
    port = free_port_range(1)
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(("127.0.0.1", port))
    fake.setblocking(False)
    parser = mav.MAVLink(None)
    requested = []

    async def autopilot(agent_addr):
        loop = asyncio.get_running_loop()
        while True:
            data, _ = await loop.sock_recvfrom(fake, 4096)
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "COMMAND_LONG" and msg.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                    ack = mav.MAVLink_command_ack_message(msg.command, mav.MAV_RESULT_UNSUPPORTED, 0, 0,
                                                          msg.get_srcSystem(), msg.get_srcComponent())
                    fake.sendto(frame(ack, 3), agent_addr)
                elif msg.get_type() == "REQUEST_DATA_STREAM":
                    requested.append((msg.target_system, msg.req_stream_id, msg.req_message_rate, msg.start_stop))

    async def scenario():
        loop = asyncio.get_running_loop()
        link = AutopilotLink(f"udpout:127.0.0.1:{port}", 3, command_timeout_s=0.3, command_retries=1)
        link.start()
        rx = asyncio.create_task(link.link.receive_forever())
        try:
            hello = asyncio.create_task(link.wait_heartbeat(2.0))
            _, agent_addr = await loop.sock_recvfrom(fake, 4096)
            fake.sendto(frame(HEARTBEAT, 3), agent_addr)
            await hello
            answering = asyncio.create_task(autopilot(agent_addr))
            how = await link.request_streams({mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0})
            await asyncio.sleep(0.2)
            answering.cancel()
            return how, link.stats
        finally:
            rx.cancel()
            link.close()

    try:
        how, stats = run_in_loop(scenario(), 20)
    finally:
        fake.close()
    assert how == "data_stream"
    assert stats.rejections == [("MAV_CMD_SET_MESSAGE_INTERVAL", "MAV_RESULT_UNSUPPORTED")]  # refused, not lost
    assert (3, mav.MAV_DATA_STREAM_POSITION, 10, 1) in requested
    assert (3, mav.MAV_DATA_STREAM_EXTENDED_STATUS, 10, 1) in requested
