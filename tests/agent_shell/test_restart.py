"""A killed agent, restarted on its journal, carries on: nothing it knew is lost, its vehicle (still
flying in GUIDED) is not taken off again, and the swarm finishes the mission."""

from __future__ import annotations

import asyncio

import pytest

from swarm_mission.agent.shell import MissionAgent

from agent_shell_helpers import case1, run_in_loop, specs_for

pytestmark = [pytest.mark.integration, pytest.mark.slow]


@pytest.mark.timeout(150)
def test_killed_agent_resumes_from_its_journal(make_stub, tmp_path):
    config = case1(3)
    stub = make_stub(config, speedup=20.0)
    specs = specs_for(stub, config, journal_dir=tmp_path)
    record = {}

    async def scenario():
        agents = {s.sysid: MissionAgent(s) for s in specs}
        tasks = {sysid: asyncio.create_task(a.run()) for sysid, a in agents.items()}
        victim = agents[2]
        while victim.decisions < 3:  # let it fly a few legs
            assert not tasks[2].done(), "agent 2 ended before it could be killed"
            await asyncio.sleep(0.02)
        record["before"] = {k: victim.obs.get(k) for k in victim.obs.keys()}
        record["decisions_before"] = victim.decisions
        record["max_own_seq"] = max(k[1] for k in victim.obs.keys() if k[0] == 2)
        tasks[2].cancel()  # the agent dies (its journal has everything it learned, line by line)
        with pytest.raises(asyncio.CancelledError):
            await tasks[2]
        await asyncio.sleep(0.5)  # 10 s of sim time without an agent: the vehicle holds its target
        record["state_while_dead"] = stub.vehicle_state(2)
        agents[2] = restarted = MissionAgent(specs[1])
        tasks[2] = asyncio.create_task(restarted.run())
        summaries = [await tasks[s] for s in (1, 2, 3)]
        return summaries, restarted

    summaries, restarted = run_in_loop(scenario(), timeout=120)
    dead = record["state_while_dead"]
    assert dead["armed"] and not dead["landed"] and dead["mode"] == 4  # still flying in GUIDED

    s2 = summaries[1]
    assert s2.resumed and s2.journal["replayed_records"] > 0
    first = restarted.transitions[0]
    assert (first[1], first[2]) == ("connecting", "planning"), first  # no second takeoff
    assert all(t[2] != "taking_off" for t in restarted.transitions)
    assert s2.decisions > record["decisions_before"]
    # Nothing known before the kill is lost, sample by sample.
    after = restarted.obs
    for key, obs in record["before"].items():
        assert after.get(key) == obs, key
    new_own = [k for k in after.keys() if k[0] == 2 and k not in record["before"]]
    assert new_own and min(k[1] for k in new_own) > record["max_own_seq"]  # the seq carries on

    for s in summaries:
        assert not s.error and s.final_phase == "done" and s.success and s.found, s.one_line()
    for sysid in (1, 2, 3):
        v = stub.vehicle_state(sysid)
        assert v["landed"] and not v["armed"]
