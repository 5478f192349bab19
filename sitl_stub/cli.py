"""``sitl-stub``: run N simulated ArduCopters, the swarm radio and the ground endpoint."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from swarm_mission.config import ConfigError, load_config

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "case1.toml"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl-stub", description=__doc__)
    p.add_argument("--vehicles", "-n", type=int, default=None, help="vehicles (default: sitl.vehicles or mission.robots)")
    p.add_argument("--base-port", type=int, default=None, help="sitl.base_port (vehicle 1's autopilot link)")
    p.add_argument("--speedup", type=float, default=None, help="sim time runs this many times faster than the wall")
    p.add_argument("--config", "-c", default=None, help=f"mission TOML (default: {DEFAULT_CONFIG.name})")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set radio.loss=0.2 (repeatable)")
    p.add_argument("--ground", default=None, help="ground endpoint destination HOST:PORT (default sitl.ground_url)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--verbose", "-v", action="store_true")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    path = Path(args.config) if args.config else DEFAULT_CONFIG
    try:
        config = load_config(path, args.overrides)
    except ConfigError as exc:
        print(f"sitl-stub: {exc}", file=sys.stderr)
        return 2
    from .server import Stub

    try:
        stub = Stub(config, vehicles=args.vehicles, speedup=args.speedup, base_port=args.base_port,
                    ground_url=args.ground, host=args.host)
        stub._bind()
    except (ValueError, OSError) as exc:
        print(f"sitl-stub: {exc}", file=sys.stderr)
        return 2
    print(f"sitl-stub: {stub.n} vehicles, speedup {stub.speedup:g}, config {path}", flush=True)
    for ep in stub.endpoints():
        print(f"  vehicle {ep.sysid}: autopilot link {ep.autopilot_url}   swarm link {ep.swarm_url}")
    g = stub.ground_dest
    print(f"  ground endpoint: sends to {g[0]}:{g[1]} from udp {args.host}:{stub.ground_port}" if g else
          f"  ground endpoint: udp {args.host}:{stub.ground_port} (no fixed destination)")
    print(f"  control interface: udp {args.host}:{stub.control_port} (JSON, see docs/sitl.md)", flush=True)
    ls = stub.lockstep
    print(f"  lockstep: {'on' if ls.enabled else 'off'}" + (
        f" (the clock holds while an agent announces DECIDING; a hold silent for {ls.timeout_s:g} s of wall ends)"
        if ls.enabled else ""), flush=True)

    def _stop(signum, frame):
        stub.stop()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    stub.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
