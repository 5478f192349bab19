"""The watchdog: an autopilot link frozen past agent.link_timeout_s holds the mission; when the link
comes back the agent re-plans from where the vehicle is and finishes."""

from __future__ import annotations

import asyncio

import pytest

from swarm_mission.agent.shell import MissionAgent

from agent_shell_helpers import case1, run_in_loop, specs_for

pytestmark = [pytest.mark.integration, pytest.mark.slow]


@pytest.mark.timeout(90)
def test_frozen_link_holds_then_replans(make_stub):
    config = case1(1, "agent.link_timeout_s=0.5", "mission.t_max=60")
    stub = make_stub(config, speedup=20.0)
    agent = MissionAgent(specs_for(stub, config)[0])

    async def scenario():
        task = asyncio.create_task(agent.run())
        while agent.decisions < 2:
            assert not task.done()
            await asyncio.sleep(0.02)
        stub.inject_fault("freeze", 1, duration=30.0, links=["autopilot"])  # 1.5 s of wall time at 20x
        return await task

    summary = run_in_loop(scenario(), 60)
    assert summary.final_phase == "done" and summary.success, summary.one_line()
    assert summary.link_losses == 1
    phases = [(f, t) for _, f, t, _ in agent.transitions]
    i = phases.index(("transit", "link_lost_hold")) if ("transit", "link_lost_hold") in phases else \
        phases.index(("planning", "link_lost_hold"))
    assert phases[i + 1] == ("link_lost_hold", "planning")  # re-planning from where it is
    reasons = [r for *_, r in agent.transitions]
    assert "link restored: re-planning from here" in reasons
    assert any("link lost" in e for e in summary.events) and any("link restored" in e for e in summary.events)
