"""UDP port ranges for a simulated swarm: the stub's defaults when free, another free range if not."""

from __future__ import annotations

import random
import socket


def stub_ports(base_port: int, port_step: int, vehicles: int) -> list[int]:
    """Every UDP port a stub with this layout binds (docs/sitl.md): ground socket ``B-2``, control
    ``B-1``, then per vehicle its autopilot and swarm-radio ports."""
    ports = [base_port - 2, base_port - 1]
    for s in range(vehicles):
        ports += [base_port + port_step * s, base_port + port_step * s + 1]
    return ports


def udp_ports_free(ports, host: str = "127.0.0.1") -> bool:
    socks = []
    try:
        for port in ports:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(sock)
            sock.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        for sock in socks:
            sock.close()


def choose_base_port(preferred: int, port_step: int, vehicles: int, host: str = "127.0.0.1",
                     rng: random.Random | None = None, tries: int = 50) -> int:
    """``preferred`` if its whole range is free, else a random free range in 20000..60000.

    A user's SITL or QGC (5760, 14550, 14551, ...) stays untouched either way: the stub's default
    range starts at 14598, and fallbacks stay well above it.
    """
    if udp_ports_free(stub_ports(preferred, port_step, vehicles), host):
        return preferred
    rng = rng or random.Random()
    span = port_step * vehicles + 2
    for _ in range(tries):
        base = rng.randrange(20000, 60000 - span, 10)
        if udp_ports_free(stub_ports(base, port_step, vehicles), host):
            return base
    raise OSError(f"no free UDP port range for {vehicles} vehicles on {host}")
