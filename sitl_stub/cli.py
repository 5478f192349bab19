"""sitl-stub: run N simulated ArduCopters, the swarm radio and the ground endpoint."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from swarm_mission.config import DEFAULT_CONFIG, ConfigError, load_config
from swarm_mission.config.help import config_default

MAX_VEHICLES = 250


def _vehicle_count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= n <= MAX_VEHICLES:  # 0 once meant "the config's count" silently: say it instead
        raise argparse.ArgumentTypeError(f"must be in 1..{MAX_VEHICLES}, got {n} (leave it out for the config's)")
    return n


def version_text() -> str:
    """``sitl-stub X.Y.Z``: the installed distribution's version (the stub ships in swarm-mission's)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"sitl-stub {version('swarm-mission')}"
    except PackageNotFoundError:  # pragma: no cover - running from a tree that was never installed
        return "sitl-stub (not installed)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl-stub", description="Run N simulated ArduCopters, the swarm radio and "
                                                              "the ground endpoint (docs/sitl.md).")
    p.add_argument("--version", action="version", version=version_text())
    p.add_argument("--vehicles", "-n", type=_vehicle_count, default=None, metavar="N",
                   help=f"vehicles, 1..{MAX_VEHICLES} (default: the config's sitl.vehicles if > 0, else its "
                        f"{config_default('mission.robots')})")
    p.add_argument("--base-port", type=int, default=None, metavar="P",
                   help=f"vehicle 1's autopilot link (default: {config_default('sitl.base_port')})")
    p.add_argument("--speedup", "-s", type=float, default=None, metavar="X",
                   help=f"sim time runs this many times faster than the wall (default: {config_default('sitl.speedup')})")
    p.add_argument("--config", "-c", default=None, help=f"mission TOML (default: configs/{DEFAULT_CONFIG.name})")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set radio.loss=0.2 (repeatable)")
    p.add_argument("--ground", default=None, metavar="HOST:PORT",
                   help=f"ground endpoint destination (default: {config_default('sitl.ground_url')}; '' none)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--inherit-sockets", metavar="PORT=FD,...", default="",
                   help="use these bound UDP sockets (inherited file descriptors) instead of binding the ports: "
                        "how swarm-mission sim hands over the range it reserved")
    p.add_argument("--verbose", "-v", action="store_true", help="log at INFO level (default: warnings only)")
    # the ArduPilot SITL binary's contract, one vehicle (sitl_stub/instance.py; docs/sitl.md)
    sitl = p.add_argument_group("standing in for the ArduPilot SITL binary (one vehicle, SERIAL0 on TCP 5760+10*I)")
    sitl.add_argument("--instance", "-I", type=int, default=None, help="instance N: SERIAL0 on TCP 5760+10*N")
    sitl.add_argument("--sysid", type=int, default=None, help="the vehicle's system id (MAV_SYSID; default 1)")
    sitl.add_argument("--home", "-O", default=None, metavar="LAT,LNG,ALT,YAW", help="start location")
    sitl.add_argument("--defaults", default=None, metavar="FILE[,FILE]", help="parameter defaults files")
    sitl.add_argument("--model", "-M", default=None, help="accepted for the binary's sake; only a quad is simulated")
    return p


def _instance_kwargs(args, config) -> dict:
    """Stub keywords for one SITL-binary-like instance (raises ValueError on bad input)."""
    from swarm_mission.geo import arena_frame

    from .instance import BINARY_PARAM_DEFAULTS, parse_home, read_defaults, serial0_port

    instance = 0 if args.instance is None else args.instance
    if not 0 <= instance <= 50:
        raise ValueError("--instance must be in 0..50")
    sysid = 1 if args.sysid is None else args.sysid
    if not 1 <= sysid <= 250:
        raise ValueError("--sysid must be in 1..250")
    kw = {"sysids": [sysid], "tcp_port": serial0_port(instance), "sensors": False,
          # its own UDP ports (radio, control, ground socket) apart from other instances'
          "base_port": args.base_port if args.base_port is not None else config.sitl.base_port + 100 * instance}
    if args.home:
        home, _yaw = parse_home(args.home)  # the yaw is not simulated (the vehicle faces its travel)
        geo = config.geo
        x, y, _ = arena_frame(geo.origin_lat, geo.origin_lon, geo.origin_alt).geo_to_arena(home)
        kw["homes"] = [(x, y)]
    # the binary's own defaults (no frame), then the --defaults files, later ones winning
    kw["param_defaults"] = {**BINARY_PARAM_DEFAULTS, **(read_defaults(args.defaults) if args.defaults else {})}
    return kw


def _join_home(argv: list[str]) -> list[str]:
    """``--home -35.36,149.16,584,0`` as the binary takes it: argparse would read the southern
    latitude as an option, so the value is glued on (``--home=...``)."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in ("--home", "-O") and i + 1 < len(argv):
            out.append(f"--home={argv[i + 1]}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


def main(argv=None) -> int:
    args = build_parser().parse_args(_join_home(list(sys.argv[1:] if argv is None else argv)))
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    path = Path(args.config) if args.config else DEFAULT_CONFIG
    try:
        config = load_config(path, args.overrides)
    except ConfigError as exc:
        print(f"sitl-stub: config error: {exc}", file=sys.stderr)
        return 2
    from .mavlink_endpoint import adopt_sockets
    from .server import Stub

    binary_like = any(v is not None for v in (args.instance, args.sysid, args.home, args.defaults))
    try:
        adopt_sockets(args.inherit_sockets)
        kw = _instance_kwargs(args, config) if binary_like else {"vehicles": args.vehicles, "base_port": args.base_port}
        stub = Stub(config, speedup=args.speedup, ground_url=args.ground, host=args.host, **kw)
        stub._bind()
    except (ValueError, OSError) as exc:
        print(f"sitl-stub: {exc}", file=sys.stderr)
        return 2
    print(f"sitl-stub: {stub.n} vehicles, speedup {stub.speedup:g}, config {path}", flush=True)
    if stub.tcp_port is not None:
        print(f"  SERIAL0 on TCP port {stub.tcp_port} (the SITL binary's; no payload sensor)", flush=True)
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
