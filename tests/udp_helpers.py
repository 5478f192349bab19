"""Free ports and sockets on 127.0.0.1 for the tests that talk real UDP (or TCP): the one copy
(imported by name; tests/conftest.py puts this folder on sys.path).

A port found free here can be taken by another process before the test binds it: the callers
that start a stub on a range retry with another range on OSError.
"""

from __future__ import annotations

import random
import socket


def free_udp_port() -> int:
    """A UDP port of 127.0.0.1 that is free right now (the system's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    """A TCP port of 127.0.0.1 that is free right now (the system's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_socket() -> socket.socket:
    """A UDP socket bound to a free port of 127.0.0.1 (the caller closes it)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def free_port_range(count: int) -> int:
    """A base port b (multiple of 10, in 20000..60000) with b-2 .. b+count-1 all free right now."""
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


def start_on_free_range(start, count: int, tries: int = 10):
    """``start(base)`` with a base port from ``free_port_range(count)``; another range when it
    raises OSError (a port taken between the check and its bind). What ``start`` returned."""
    last = None
    for _ in range(tries):
        try:
            return start(free_port_range(count))
        except OSError as exc:  # raced with someone for the range: take another
            last = exc
    raise RuntimeError(f"no free port range: {last}")


def start_stub(config, vehicles: int | None = None, speedup: float = 1.0, ground_port: int | None = None,
               tries: int = 10, **kw):
    """A started in-process sitl_stub ``Stub`` of ``config`` on a free port range of 127.0.0.1
    (``vehicles``: the config's robots when None), its ground endpoint sending to ``ground_port``
    when given; the caller stops it. ``kw`` goes to ``Stub``."""
    from sitl_stub.server import Stub

    ground = f"127.0.0.1:{ground_port}" if ground_port else ""
    count = config.sitl.port_step * (vehicles or config.mission.robots) + 2
    return start_on_free_range(lambda base: Stub(config, vehicles=vehicles, speedup=speedup, base_port=base,
                                                 ground_url=ground, **kw).start(), count, tries)
