"""Agents against the stub's firmware-like start-up and speed rule (issue 14): started at the
vehicles' boot, they wait for "ArduPilot Ready" and the EKF (ekf_ready_s = 40 s of autopilot time,
the firmware's), arm, command V with DO_CHANGE_SPEED (WPNAV_SPEED is 10 m/s), fly their legs at V,
answer TIMESYNC and place their mission starts on one clock (SYSTEM_TIME); refused ARMs retried by the
core's back-off over the link; a stop while the autopilot boots ends the agent at once."""

from __future__ import annotations

import asyncio

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.agent import core as ac
from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.commands import CommandRunner
from swarm_mission.agent.link import mode_name
from swarm_mission.agent.runner import run_agents
from swarm_mission.agent.shell import MissionAgent

from agent_shell_helpers import case1, open_link, run_in_loop, specs_for

pytestmark = [pytest.mark.integration]


@pytest.mark.timeout(120)
def test_agents_started_at_boot_arm_when_the_ekf_is_ready_and_fly_at_v(make_stub):
    config = case1(2, "sitl.ekf_ready_s=40", "mission.t_max=25", "sitl.rtl_alt_m=3", "sitl.boot_stagger_s=0.8")
    stub = make_stub(config, speedup=20.0)
    summaries = run_in_loop(run_agents(specs_for(stub, config)), 110)
    v = config.mission.speed
    starts_raw, starts_ref = [], []
    for s in summaries:
        assert s.success and s.final_phase == "done", (s.sysid, s.reason, s.events[-5:])
        vehicle = stub.vehicles[s.sysid].vehicle
        assert vehicle.armed_since + vehicle.boot_offset_s >= 40.0  # armed on its own clock after the EKF
        leg = s.leg_speed
        assert leg["judged"] >= 3 and abs(leg["median_m_s"] - v) <= 0.1 * v, leg  # V, not WPNAV_SPEED (10 m/s)
        assert s.clock["reference"] == "SYSTEM_TIME" and s.clock["timesync_answered"] >= 1, s.clock
        assert any("speed commanded" in e for e in s.events)
        starts_raw.append(s.mission_start_ms / 1000.0)
        starts_ref.append(s.clock["mission_start_ref_s"])
    # raw boot stamps are 0.8 s apart (their boot clocks); on the common reference the start barrier shows
    assert abs((starts_raw[1] - starts_raw[0]) - (starts_ref[1] - starts_ref[0]) - 0.8) < 0.05, (starts_raw, starts_ref)
    assert abs(starts_ref[1] - starts_ref[0]) < 0.5
    assert all(stub.vehicle_state(s)["timesync_answers"] >= 1 for s in (1, 2))


async def arm_through_the_core(link, config) -> ac.AgentCore:
    """The agent's arming path and nothing else of it: a core connected on the ground in GUIDED decides
    (ArmRefused -> RetryArm, or the state machine's rejection), a CommandRunner carries out one ARM
    attempt at a time on the link and the back-offs; returns the core once it has left ARMING."""
    core = ac.AgentCore(config, link.sysid)
    core.restore(None)
    events: asyncio.Queue = asyncio.Queue()
    runner = CommandRunner(link, core, config.agent.command_timeout_s, lambda text, e: events.put_nowait(e),
                           events.put_nowait)
    text = lambda m: ac.StatusText(m.text if isinstance(m.text, str) else m.text.decode())  # noqa: E731
    heartbeat = lambda m: ac.AutopilotHeartbeat(mode_name(m), bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED))  # noqa: E731,E501
    link.link.on("STATUSTEXT", lambda m: events.put_nowait(text(m)))
    link.link.on("HEARTBEAT", lambda m: link.is_autopilot_heartbeat(m) and events.put_nowait(heartbeat(m)))
    tasks = []

    def carry_out(actions):
        for a in actions:
            if isinstance(a, ac.Command) and a.command is sm.Command.ARM:
                tasks.append(asyncio.create_task(runner.run(a)))
            elif isinstance(a, ac.RetryArm):
                tasks.append(asyncio.create_task(runner.retry_arm(a)))

    carry_out(core.feed(ac.Connected("GUIDED", False)))
    try:
        while core.state.phase is sm.Phase.ARMING and not core.finished:
            carry_out(core.feed(await events.get()))
    finally:
        for task in tasks:
            task.cancel()
    return core


@pytest.mark.timeout(60)
def test_refused_arms_are_retried_until_the_position_estimate_is_ready_and_a_late_one_is_final(make_stub):
    """Without EKF_STATUS_REPORT the agent learns from refusals: back-off, reasons collected, then
    ACCEPTED at uptime >= ekf_ready_s; a refusal after the window is final, with the reasons."""
    config = case1(1, "sitl.ekf_ready_s=6", "agent.arm_ready_timeout_s=30")
    late_config = case1(1, "agent.arm_ready_timeout_s=0.5", "agent.command_retries=0")  # shorter than the refusals
    stub = make_stub(config, speedup=5.0)
    ep = stub.endpoint(1)

    async def scenario():
        async with open_link(ep.autopilot_url, 1) as link:
            await link.request_streams({mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0})
            assert await link.wait_ready(10.0)
            assert await link.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
            armed = await arm_through_the_core(link, config)
            uptime = stub.vehicle_state(1)["uptime"]
            stub.inject_fault("deny_arm", 1)
            await link.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            late = await arm_through_the_core(link, late_config)
            return armed, uptime, late

    armed, uptime, late = run_in_loop(scenario(), 50)
    assert armed.state.phase is sm.Phase.TAKING_OFF and armed.last_armed, armed.summary.events
    r = armed.arm_retry
    assert r.refusals >= 2 and r.reasons[-1] == "Need Position Estimate", r.reasons
    assert uptime >= 6.0
    s = late.fill_summary(1.0)
    assert late.finished and s.final_phase == "failed" and not s.success
    assert "Fault injected (deny_arm)" in s.arming["reasons"] and "Fault injected" in s.reason, s.reason
    assert any(e.startswith("MAV_CMD_COMPONENT_ARM_DISARM rejected: MAV_RESULT_FAILED: ") for e in s.events)


@pytest.mark.timeout(60)
def test_a_stop_while_the_autopilot_boots_ends_the_agent_at_once(make_stub):
    """A vehicle that stays in MAV_STATE_BOOT for 72 s ("ArduPilot Ready" at 6 % of ekf_ready_s =
    1200 s, speedup 1): a stop request during the agent's wait for it ends the agent within seconds."""
    config = case1(1, "sitl.ekf_ready_s=1200")
    stub = make_stub(config, speedup=1.0)
    agent = MissionAgent(specs_for(stub, config)[0])

    async def scenario():
        loop = asyncio.get_running_loop()
        run = asyncio.ensure_future(agent.run())
        while not agent.summary.stream_request:  # set just before the wait for "ArduPilot Ready"
            assert not run.done(), run
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.5)
        assert stub.vehicle_state(1)["uptime"] < 60.0  # still booting
        stopped = loop.time()
        agent.request_stop()
        summary = await run
        return summary, loop.time() - stopped

    summary, took = run_in_loop(scenario(), 50)
    assert took < 10.0, took  # the boot alone would take 70 s more
    assert not summary.success and summary.final_phase == "connecting", summary.reason
    assert summary.reason.startswith('stopped while waiting for "ArduPilot Ready"'), summary.reason
    assert not stub.vehicle_state(1)["armed"]
