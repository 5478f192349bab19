"""Helpers of the security tests (imported by name: tests/ has no packages, and several folders
have a conftest.py). Frame builders with and without a signing key, and an agent
whose links exist but whose mission does not run (to drive its inbound and send paths directly)."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from sitl_stub.mavlink_endpoint import Encoder
from swarm_mission.config import load_config
from swarm_mission.protocol.signing import signing_timestamp
import udp_helpers

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "configs" / "case1.toml"
PASSPHRASE = "swarm secret"


class FrameMaker(Encoder):
    """A MAVLink 2 codec that returns the bytes of what it packs: unsigned, or signed with ``key``
    (sitl_stub's ``Encoder``, the one codec-to-bytes; called with a message, it packs it)."""

    def __init__(self, sysid: int, compid: int = 191, key: bytes | None = None, link_id: int = 0,
                 timestamp: int | None = None):
        super().__init__(sysid, compid)
        if key is not None:
            self.enable_signing(key, link_id, signing_timestamp(time.time()) if timestamp is None else timestamp)

    def __call__(self, msg) -> bytes:
        return self.pack(msg)


def case1(robots: int = 3, *overrides: str):
    return load_config(CASE1, [f"mission.robots={robots}", *overrides])


def signed_case1(robots: int = 3, *overrides: str):
    return case1(robots, f'security.passphrase="{PASSPHRASE}"', "security.sign_autopilot_link=true", *overrides)


def offline_agent(config, sysid: int, autopilot_url: str, swarm_url: str):
    """A MissionAgent with its two links built (signing as the config says) and its inbound
    handlers registered, but no mission running: the caller feeds datagrams or calls its send
    path. Must be called inside a running event loop (the links read the loop's clock)."""
    from swarm_mission.agent.link import AutopilotLink
    from swarm_mission.agent.shell import MissionAgent
    from swarm_mission.agent.swarm_link import SwarmLink

    agent = MissionAgent(_spec(config, sysid, autopilot_url, swarm_url))
    security, a = config.security, config.agent
    key = security.key() if security.enabled else None
    agent.link = AutopilotLink(autopilot_url, sysid, a.compid, a.command_timeout_s, a.command_retries,
                               key=key if security.sign_autopilot_link else None,
                               accept_unsigned=security.accept_unsigned)
    agent.swarm = SwarmLink(swarm_url, sysid, a.compid, config.world.arena, a.tunnel_payload_type,
                            agent._on_tunnel_event, key=key, accept_unsigned=security.accept_unsigned)
    agent._register_handlers()
    agent._events, agent._plans, agent._outbox = asyncio.Queue(), asyncio.Queue(), asyncio.Queue()
    agent.link._boot = asyncio.get_running_loop().time()
    return agent


def _spec(config, sysid, autopilot_url, swarm_url):
    from swarm_mission.agent.shell import AgentSpec

    return AgentSpec(config, sysid, autopilot_url, swarm_url, None)


def start_stub(config, vehicles: int, speedup: float = 20.0, **kw):
    """A started sitl_stub on a free port range of 127.0.0.1, no ground endpoint (the caller stops it)."""
    return udp_helpers.start_stub(config, vehicles, speedup, **kw)
