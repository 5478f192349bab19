"""The ArduPilot SITL binary's command-line contract, for ``sitl-stub`` standing in for it (pure).

ArduCopter's SITL binary (``arducopter -h``; ArduPilot's Tools/completion/_ap_bin lists the
options) takes ``-I/--instance N`` (adds 10·N to every port: SERIAL0 is TCP 5760 + 10·N),
``--sysid S`` (sets the system id), ``-O/--home lat,lng,alt,yaw``, ``-s/--speedup X`` and
``--defaults FILE[,FILE]`` (parameter files, ``NAME VALUE`` or ``NAME,VALUE`` per line, ``#``
comments). Without a defaults file that sets ``FRAME_CLASS`` the binary has no frame and refuses
every ARM ("Arm: Motors: Check frame class and type"); so does the stub in its stead
(``BINARY_PARAM_DEFAULTS``). ``sitl-stub`` accepts the same for one vehicle so a launcher written for the binary can
start the stub instead (docs/sitl.md, "Standing in for the SITL binary").
"""

from __future__ import annotations

import math
from pathlib import Path

from swarm_mission.geo import GeoPoint

# The binary's own parameter defaults where they differ from the stub's (``vehicle.default_params``):
# a fresh SITL eeprom has no frame (FRAME_CLASS 0, "undefined"), so it refuses to arm until a
# defaults file sets one, as ArduPilot's launcher's copter.parm does (FRAME_CLASS 1)
BINARY_PARAM_DEFAULTS = {"FRAME_CLASS": 0.0}
SERIAL0_TCP_BASE = 5760  # the binary's SERIAL0 (MAVLink) TCP port for instance 0
PORTS_PER_INSTANCE = 10


def serial0_port(instance: int) -> int:
    return SERIAL0_TCP_BASE + PORTS_PER_INSTANCE * int(instance)


def parse_home(text: str) -> tuple[GeoPoint, float]:
    """``lat,lng,alt,yaw`` (alt m AMSL, yaw deg; yaw may be left out) -> (where, yaw); ValueError
    saying what is wrong."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (3, 4):
        raise ValueError(f"--home {text!r}: expected lat,lng,alt,yaw")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--home {text!r}: not numbers") from None
    if not all(math.isfinite(v) for v in values) or not (-90 <= values[0] <= 90 and -180 <= values[1] <= 180):
        raise ValueError(f"--home {text!r}: latitude/longitude out of range")
    return GeoPoint(values[0], values[1], values[2]), (values[3] if len(values) == 4 else 0.0)


def parse_defaults(text: str, source: str = "defaults") -> dict[str, float]:
    """The parameters of one defaults file (``NAME VALUE`` or ``NAME,VALUE``; ``#`` starts a comment)."""
    params: dict[str, float] = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.replace(",", " ").split()
        if len(fields) != 2:
            raise ValueError(f"{source}:{n}: expected NAME VALUE, got {raw.strip()!r}")
        try:
            value = float(fields[1])
        except ValueError:
            raise ValueError(f"{source}:{n}: {fields[1]!r} is not a number") from None
        params[fields[0].upper()] = value
    return params


def read_defaults(paths: str) -> dict[str, float]:
    """``--defaults a.parm,b.parm``: later files override earlier ones."""
    params: dict[str, float] = {}
    for path in (p for p in paths.split(",") if p):
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ValueError(f"--defaults {path}: {exc.strerror or exc}") from None
        params.update(parse_defaults(text, path))
    return params
