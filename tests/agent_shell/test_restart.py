"""A killed agent, restarted on its journal, carries on: nothing it knew is lost, its vehicle (still
flying in GUIDED) is not taken off again, and the swarm finishes the mission (by FOUND or T_max: the
planner's outcome is not what this is about)."""

from __future__ import annotations

import asyncio
import math

import pytest

from swarm_mission.agent.shell import MissionAgent

from agent_shell_helpers import assert_search_ended, case1, run_in_loop, specs_for

pytestmark = [pytest.mark.integration, pytest.mark.slow]


@pytest.mark.timeout(150)
def test_killed_agent_resumes_from_its_journal(make_stub, tmp_path):
    config = case1(3)
    # The restarted agent must rejoin a mission still on: no robot can detect the source before it has
    # flown from the start to within the detection radius at V (29 s of Case 1). The kill comes after the
    # 3rd decision (t <= 10 s: legs of at most T = 5 s), 5 s of sim pass while the agent is dead, then the
    # restart's own wall time (connecting, replaying) times 10: the rejoin must come 5 s of sim before the
    # earliest find, checked below. At 20x the wall sleep alone was 10 s of sim, the margin a few seconds.
    world, mission = config.world, config.mission
    earliest_find = (math.dist(world.start, world.source) - world.detection_radius - world.start_jitter_m) / mission.speed
    stub = make_stub(config, speedup=10.0)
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
        await asyncio.sleep(0.5)  # 5 s of sim time without an agent: the vehicle holds its target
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
    assert first[0] < earliest_find - 5.0, (first, earliest_find)  # it rejoined a mission that was still on
    assert all(t[2] != "taking_off" for t in restarted.transitions)
    assert s2.decisions > record["decisions_before"]
    # Nothing known before the kill is lost, sample by sample.
    after = restarted.obs
    for key, obs in record["before"].items():
        assert after.get(key) == obs, key
    new_own = [k for k in after.keys() if k[0] == 2 and k not in record["before"]]
    assert new_own and min(k[1] for k in new_own) > record["max_own_seq"]  # the seq carries on

    for s in summaries:
        assert not s.error and s.final_phase == "done" and s.success, s.one_line()
    assert_search_ended(summaries, config.mission.t_max)
    for sysid in (1, 2, 3):
        v = stub.vehicle_state(sysid)
        assert v["landed"] and not v["armed"]
