"""The ArduPilot SITL backend of ``swarm-mission sim`` (``--autopilot ardupilot``, ``sitl.autopilot``).

Instead of one ``sitl-stub`` process, the orchestrator gets (docs/sitl.md "ArduPilot SITL backend"):

- N instances of the SITL binary (``sitl.ardupilot_bin``), vehicle ``s`` as ``-I i --sysid s``
  with its own working directory ``OUT/ardupilot/vehicle-s`` (eeprom.bin, logs), ``--home`` at
  the stub's home for that vehicle (``sitl_stub.server.homes_for``: the same spread around the
  arena start), ``--speedup``, ``--model`` and ``--defaults`` = the vehicle's defaults
  (``ardupilot_params.resolve_defaults``: ``sitl.ardupilot_defaults``, else the launcher's
  ``copter.parm`` from the binary's source tree, else what the model needs to arm, generated)
  plus a generated file with the parameters the mission needs (``mission_params``);
- one payload relay (``python -m sitl_stub.relay``) in front of them with the stub's UDP layout:
  the agents, the ground watcher and the control interface's ``ping``/``stats`` work unchanged.

The instances ``i`` are the first block of N whose TCP ports 5760 + 10·i are free (0.. when
nothing else runs). There is no lockstep: the binary runs at ``--speedup`` times the wall.
"""

from __future__ import annotations

import socket
import sys
import time
from pathlib import Path

from swarm_mission.geo import arena_frame

from .ardupilot_params import DefaultsError, DefaultsPlan, resolve_defaults
from .parent_death import die_with_parent

RELAY = "relay"
AUTOPILOT_PREFIX = "ardupilot-"  # the binaries' process names: ardupilot-<sysid>
MAX_INSTANCE = 50


class BackendError(Exception):
    """The binary or the relay did not come up; one line for the user."""


def mission_params(config) -> dict[str, float]:
    """What the generated defaults file sets: the mission's speed as the waypoint speed (the
    agent also commands it with DO_CHANGE_SPEED; this is the firmware-side fallback, cm/s), the
    stub's RTL altitude, landing speed and disarm delay, and no GCS failsafe (the agents are
    companions, not a GCS sending heartbeats as 255)."""
    sitl = config.sitl
    return {"WPNAV_SPEED": round(config.mission.speed * 100.0, 1), "RTL_ALT": round(sitl.rtl_alt_m * 100.0),
            "LAND_SPEED": round(sitl.land_speed_m_s * 100.0), "DISARM_DELAY": round(sitl.disarm_delay_s),
            "FS_GCS_ENABLE": 0}


def parm_text(config, plan: DefaultsPlan) -> str:
    """The generated ``mission.parm``: the mission's parameters, and what the model needs to arm
    when no defaults file sets a frame (``DefaultsPlan.arming_params``)."""
    lines = ["# swarm-mission: the parameters the mission needs (gcs/ardupilot_backend.py)\n"]
    lines += [f"{k} {v:g}\n" for k, v in mission_params(config).items()]
    if plan.arming_params:
        lines.append(f"# what the model {config.sitl.ardupilot_model!r} needs to arm (no defaults file set a frame)\n")
        lines += [f"{k} {v:g}\n" for k, v in plan.arming_params.items()]
    return "".join(lines)


def home_args(config, n: int) -> list[str]:
    """``--home`` per vehicle: the stub's homes (arena x, y) as lat,lng,alt,yaw."""
    from sitl_stub.server import homes_for

    geo = config.geo
    frame = arena_frame(geo.origin_lat, geo.origin_lon, geo.origin_alt)
    out = []
    for x, y in homes_for(config, n):
        p = frame.arena_to_geo(x, y, 0.0)
        out.append(f"{p.lat:.7f},{p.lon:.7f},{p.alt:.2f},0")
    return out


def binary_argv(config, binary: str, sysid: int, instance: int, home: str, speedup: float,
                defaults: list[str]) -> list[str]:
    """The SITL binary's documented command line (ArduPilot's SITL_cmdline / Tools/completion)."""
    return [binary, "--model", config.sitl.ardupilot_model, "-I", str(instance), "--sysid", str(sysid),
            "--home", home, "--speedup", f"{speedup:g}", "--defaults", ",".join(defaults)]


def _tcp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def free_instances(n: int) -> list[int]:
    from sitl_stub.instance import serial0_port

    for first in range(0, MAX_INSTANCE - n + 2):
        block = list(range(first, first + n))
        if all(_tcp_free(serial0_port(i)) for i in block):
            return block
    raise BackendError(f"no {n} free SITL instances (TCP 5760+10*I taken up to I={MAX_INSTANCE})")


def start(mission, timeout_s: float = 30.0) -> str:
    """Start the binaries and the relay for ``mission`` (an orchestrator.Mission); set its
    ``base_port``; return the relay's process name (the orchestrator's ``stub_name``)."""
    from sitl_stub.instance import serial0_port

    from .ports import reserve_ports

    config, n = mission.config, mission.vehicles
    binary = config.sitl.ardupilot_bin
    if not binary:
        raise BackendError("sitl.autopilot = \"ardupilot\" needs the binary: --ardupilot-bin PATH "
                           "(or sitl.ardupilot_bin)")
    path = Path(binary).expanduser()
    if not path.is_file():
        raise BackendError(f"--ardupilot-bin {binary}: no such file")
    try:  # before anything is launched: a frame the firmware would refuse is the user's to fix
        plan = resolve_defaults(path.resolve(), config.sitl.ardupilot_model, config.sitl.ardupilot_defaults)
    except DefaultsError as exc:
        raise BackendError(str(exc)) from None
    mission.notes.append(plan.describe())
    instances = free_instances(n)
    extra = [str(f) for f in plan.files]
    root = mission.run_dir / "ardupilot"
    for sysid, instance, home in zip(mission.sysids, instances, home_args(config, n)):
        cwd = root / f"vehicle-{sysid}"
        cwd.mkdir(parents=True, exist_ok=True)
        parm = cwd / "mission.parm"
        parm.write_text(parm_text(config, plan))
        argv = binary_argv(config, str(path.resolve()), sysid, instance, home, mission.speedup, extra + [str(parm)])
        mission.procs.start(f"{AUTOPILOT_PREFIX}{sysid}", argv, env=mission._env(), cwd=str(cwd),
                            preexec=die_with_parent)
    deadline = time.monotonic() + timeout_s
    for sysid, instance in zip(mission.sysids, instances):
        _wait_tcp(mission.procs.children[f"{AUTOPILOT_PREFIX}{sysid}"], serial0_port(instance), deadline)
    sitl = config.sitl
    # the relay's ports as the stub's: reserved by binding, the bound sockets handed over (no race)
    reservation = reserve_ports(mission.req.base_port or sitl.base_port, sitl.port_step, n)
    mission.base_port = reservation.base_port
    argv = [sys.executable, "-m", "sitl_stub.relay", "--config", str(mission.config_path),
            "--base-port", str(mission.base_port), "--instances", ",".join(map(str, instances)),
            "--speedup", str(mission.speedup), "--ground", mission.ground.url,
            "--inherit-sockets", reservation.handover()]
    for o in mission.overrides:
        argv += ["--set", o]
    try:
        child = mission.procs.start(RELAY, argv, env=mission._env(), preexec=die_with_parent,
                                    pass_fds=reservation.fds())
    finally:
        reservation.release()  # the relay holds its own copies now
    if not mission._wait_stub_ready(child):
        raise BackendError(f"the payload relay did not start: {child.tail() or 'no output'}")
    mission.notes.append(f"ArduPilot SITL backend: {n} instances of {path.name} (I = {instances[0]}.."
                         f"{instances[-1]}), payload relay on {mission.base_port}; no lockstep")
    return RELAY


def _wait_tcp(child, port: int, deadline: float) -> None:
    while time.monotonic() < deadline:
        if child.returncode() is not None:
            raise BackendError(f"the SITL binary exited with status {child.returncode()}: {child.tail() or 'no output'}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.3)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise BackendError(f"the SITL binary did not open TCP {port}: {child.tail() or 'no output'}")
