"""Fixtures for the agent shell tests: a sitl_stub factory on free high port ranges of 127.0.0.1."""

from __future__ import annotations

import pytest

from udp_helpers import start_stub


@pytest.fixture
def make_stub():
    """make_stub(config, speedup=20) -> a started Stub on a free port range (stopped after the test)."""
    stubs = []

    def factory(config, speedup: float = 20.0, **kw):
        stub = start_stub(config, speedup=speedup, **kw)
        stubs.append(stub)
        return stub

    yield factory
    for stub in stubs:
        stub.stop()
