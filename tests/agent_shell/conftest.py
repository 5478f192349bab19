"""Fixtures for the agent shell tests: a sitl_stub factory on free high port ranges of 127.0.0.1."""

from __future__ import annotations

import pytest

from agent_shell_helpers import free_port_range


@pytest.fixture
def make_stub():
    """make_stub(config, speedup=20) -> a started Stub on a free port range (stopped after the test)."""
    from sitl_stub.server import Stub

    stubs = []

    def factory(config, speedup: float = 20.0, **kw):
        last = None
        for _ in range(10):
            n = kw.get("vehicles") or config.mission.robots
            base = free_port_range(config.sitl.port_step * n + 2)
            try:
                stub = Stub(config, speedup=speedup, base_port=base, ground_url="", **kw).start()
            except OSError as exc:  # raced with someone for the range: take another
                last = exc
                continue
            stubs.append(stub)
            return stub
        raise RuntimeError(f"no free port range: {last}")

    yield factory
    for stub in stubs:
        stub.stop()
