"""Helpers of the security tests (imported by name: tests/ has no packages, and several folders
have a conftest.py). Frame builders with and without a signing key, free UDP ports, and an agent
whose links exist but whose mission does not run (to drive its inbound and send paths directly)."""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.config import load_config
from swarm_mission.protocol.signing import configure_codec, signing_timestamp

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "configs" / "case1.toml"
PASSPHRASE = "swarm secret"


class _Sink:
    __slots__ = ("data",)

    def __init__(self):
        self.data = b""

    def write(self, buf) -> None:
        self.data = bytes(buf)


class FrameMaker:
    """A MAVLink 2 codec that returns the bytes of what it packs: unsigned, or signed with ``key``."""

    def __init__(self, sysid: int, compid: int = 191, key: bytes | None = None, link_id: int = 0,
                 timestamp: int | None = None):
        self._sink = _Sink()
        self.mav = mav.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        if key is not None:
            import time

            configure_codec(self.mav, key, link_id, signing_timestamp(time.time()) if timestamp is None else timestamp)

    def __call__(self, msg) -> bytes:
        self.mav.send(msg)
        return self._sink.data


def free_udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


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


def free_port_range(count: int) -> int:
    """A base port b (multiple of 10, in 20000..60000) with b-2 .. b+count-1 all free right now."""
    import random

    for _ in range(50):
        base = random.randrange(20000, 60000, 10)
        socks = []
        try:
            for port in range(base - 2, base + count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port range")


def start_stub(config, vehicles: int, speedup: float = 20.0, **kw):
    """A started sitl_stub on a free port range of 127.0.0.1 (the caller stops it)."""
    from sitl_stub.server import Stub

    last = None
    for _ in range(10):
        base = free_port_range(config.sitl.port_step * vehicles + 2)
        try:
            return Stub(config, vehicles=vehicles, speedup=speedup, base_port=base, ground_url="", **kw).start()
        except OSError as exc:  # raced with someone for the range
            last = exc
    raise RuntimeError(f"no free port range: {last}")
