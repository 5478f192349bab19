"""Helpers of the agent shell tests (imported by name: tests/ has no packages)."""

from __future__ import annotations

import asyncio
from pathlib import Path

from threadpoolctl import threadpool_limits

from swarm_mission.config import load_config

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "configs" / "case1.toml"


def case1(robots: int = 3, *overrides: str):
    return load_config(CASE1, [f"mission.robots={robots}", *overrides])


def specs_for(stub, config, journal_dir=None, sysids=None):
    from swarm_mission.agent.runner import sitl_specs

    return sitl_specs(config, sysids=sysids, journal_dir=journal_dir, base_port=stub.base_port)


def run_in_loop(coro, timeout: float = 120.0):
    async def bounded():
        return await asyncio.wait_for(coro, timeout)

    with threadpool_limits(1):
        return asyncio.run(bounded())


class open_link:
    """``async with open_link(url, sysid) as link``: an AutopilotLink receiving, its heartbeat seen."""

    def __init__(self, url: str, sysid: int, **kw):
        self.url, self.sysid, self.kw = url, sysid, {"command_timeout_s": 0.5, "command_retries": 1, **kw}

    async def __aenter__(self):
        from swarm_mission.agent.link import AutopilotLink

        self.link = AutopilotLink(self.url, self.sysid, **self.kw)
        self.link.start()
        self.rx = asyncio.create_task(self.link.link.receive_forever())
        try:
            await self.link.wait_heartbeat(5.0)
        except BaseException:
            await self.__aexit__()
            raise
        return self.link

    async def __aexit__(self, *exc):
        self.rx.cancel()
        self.link.close()


def assert_search_ended(summaries, t_max: float) -> bool:
    """Every agent ended its search as a search ends, by FOUND or by T_max, and they agree; whether the
    source was found is the planner's outcome (chaotic: it flips on centimetres of a sample's position),
    so the mechanics tests take either. With a find, every agent that ended with it names a finder that
    detected the source itself, at a mission time inside (0, T_max); an agent that reached T_max instead
    did so only because the find came within a second of T_max (its FOUND still in flight). Returns
    whether the source was found."""
    lines = [s.one_line() for s in summaries]
    for s in summaries:
        assert s.found or s.reason == "T_max reached", lines
    finders = {s.sysid for s in summaries if s.found and s.found_by == s.sysid}
    assert all(s.found_by in finders for s in summaries if s.found), lines  # no FOUND but a real finder's
    for s in summaries:
        if s.sysid in finders:
            assert s.t_found is not None and 0 < s.t_found < t_max, lines
    if finders and not all(s.found for s in summaries):
        assert min(s.t_found for s in summaries if s.sysid in finders) > t_max - 1.0, lines
    return bool(finders)
