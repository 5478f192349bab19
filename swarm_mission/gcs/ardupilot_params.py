"""Which parameter defaults the ArduPilot SITL backend gives the binary, and whether they can arm.

A freshly built ArduCopter SITL binary started on its own leaves ``FRAME_CLASS`` at 0 (undefined):
its motors library never initialises and every ARM is refused with "Arm: Motors: Check frame class
and type". ArduPilot's own launcher (``sim_vehicle.py``) never starts it that way: it passes the
vehicle's defaults from the binary's source tree, ``Tools/autotest/default_params/copter.parm``
(FRAME_CLASS 1, FRAME_TYPE 0, RC trims, calibrated simulated IMUs, ...), plus a frame file
``copter-<model>.parm`` for the models that have one. The backend does the same, in this order
(``resolve_defaults``):

1. ``sitl.ardupilot_defaults`` when given: the user's files, as they are; they must set a frame
   (``FRAME_CLASS`` other than 0), or the run stops before any vehicle is launched;
2. else the launcher's files, found from the binary's path: a binary at
   ``SRC/build/sitl/bin/arducopter`` has its tree at ``SRC`` (four levels up);
3. else nothing but the generated ``mission.parm``, which then also carries what the model needs
   to arm: its ``FRAME_CLASS`` / ``FRAME_TYPE`` (``frame_for_model``) and the simulated sensors'
   calibration (``SITL_ARMING_PARAMS``).

The generated file always comes last (the mission's own parameters win). Reading and stat'ing
files is all this module does; no processes, no sockets.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from sitl_stub.instance import parse_defaults

VEHICLE_DEFAULTS = "copter"  # Tools/autotest/default_params/<vehicle>.parm for ArduCopter
TREE_DEFAULTS_DIR = ("Tools", "autotest", "default_params")
BINARY_DEPTH = 4  # SRC/build/sitl/bin/arducopter: the source tree is the binary's fourth parent

# SITL --model -> (FRAME_CLASS, FRAME_TYPE), ArduCopter's values (FRAME_CLASS 1 quad, 2 hexa,
# 3 octa, 4 octaquad, 5 Y6, 7 tri, 12 dodecahexa, 14 deca; FRAME_TYPE 0 plus, 1 X, 3 H,
# 10 Y6B, 12 BetaFlightX, 13 DJIX, 14 ClockwiseX; the type is ignored for tri)
MODEL_FRAMES: dict[str, tuple[int, int]] = {
    "+": (1, 0), "quad": (1, 0), "quad+": (1, 0), "x": (1, 1), "quadx": (1, 1), "h": (1, 3),
    "bfx": (1, 12), "djix": (1, 13), "cwx": (1, 14),
    "hexa": (2, 0), "hexax": (2, 1), "hexa-cwx": (2, 14), "hexa-dji": (2, 13),
    "octa": (3, 0), "octax": (3, 1), "octa-cwx": (3, 14), "octa-dji": (3, 13),
    "octa-quad": (4, 1), "octaquad": (4, 1), "octa-quad-cwx": (4, 14),
    "y6": (5, 10), "tri": (7, 0), "dodeca-hexa": (12, 0), "deca": (14, 0), "deca-cwx": (14, 14),
}

# What else a fresh SITL eeprom needs to pass the pre-arm checks once the frame is set: the
# simulated accelerometers count as calibrated only with offsets/scales off their defaults, and a
# compass only with offsets, which SITL simulates as (5, 13, -18) mGauss per compass by default
# (the launcher's copter.parm sets the same values for these reasons)
SIM_COMPASS_OFFSETS = {"X": 5.0, "Y": 13.0, "Z": -18.0}
SITL_ARMING_PARAMS: dict[str, float] = {
    **{f"INS_ACC{n}OFFS_{a}": 0.001 for n in ("", "2", "3") for a in "XYZ"},
    **{f"INS_ACC{n}SCAL_{a}": 1.001 for n in ("", "2", "3") for a in "XYZ"},
    **{f"COMPASS_OFS{n}_{a}": v for n in ("", "2", "3") for a, v in SIM_COMPASS_OFFSETS.items()},
}


class DefaultsError(Exception):
    """The defaults set no frame (or cannot be read): one line for the user, before any launch."""


@dataclass
class DefaultsPlan:
    """The ``--defaults`` files before ``mission.parm``, what ``mission.parm`` adds for arming,
    and a sentence saying where they came from (the run's notes)."""

    files: list[Path] = field(default_factory=list)
    source: str = ""  # "sitl.ardupilot_defaults" | "the binary's source tree" | "generated"
    arming_params: dict[str, float] = field(default_factory=dict)  # added to mission.parm
    frame: tuple[int, int | None] = (0, None)  # FRAME_CLASS, FRAME_TYPE the vehicle will boot with

    def describe(self) -> str:
        fc, ft = self.frame
        frame = f"FRAME_CLASS {fc}" + ("" if ft is None else f", FRAME_TYPE {ft}")
        files = f"{', '.join(str(f) for f in self.files)} ({self.source}), then " if self.files else ""
        if self.arming_params:
            return (f"ArduPilot defaults: {files}mission.parm with the mission's parameters, {frame} for the "
                    f"model and the simulated sensors' calibration"
                    + ("" if self.files else " (no copter.parm beside the binary)"))
        return f"ArduPilot defaults: {files}mission.parm with the mission's parameters ({frame} from the files)"


def model_name(model: str) -> str:
    """The frame part of a ``--model`` (``quad:params.json`` or ``quad@...`` -> ``quad``), lower case."""
    return model.split(":", 1)[0].split("@", 1)[0].strip().lower()


def frame_for_model(model: str) -> tuple[int, int] | None:
    return MODEL_FRAMES.get(model_name(model))


def tree_defaults(binary: Path, model: str) -> list[Path]:
    """The launcher's defaults for ``binary``: ``copter.parm`` of its source tree, and the frame's
    ``copter-<model>.parm`` when the tree has one; [] when the binary is not in a build tree."""
    binary = Path(binary)
    parents = binary.parents
    if len(parents) < BINARY_DEPTH:
        return []
    directory = parents[BINARY_DEPTH - 1].joinpath(*TREE_DEFAULTS_DIR)
    base = directory / f"{VEHICLE_DEFAULTS}.parm"
    if not base.is_file():
        return []
    name = model_name(model)
    if name in ("+", "quad"):  # the launcher's plain quad: copter.parm alone
        return [base]
    given = model.split(":", 1)[0].split("@", 1)[0].strip()  # the tree names some files in capitals (X)
    frame_files = [directory / f"{VEHICLE_DEFAULTS}-{n}.parm" for n in dict.fromkeys((given, name))]
    return [base] + [f for f in frame_files if f.is_file()][:1]


def read_params(files: list[Path], key: str) -> dict[str, float]:
    params: dict[str, float] = {}
    for f in files:
        try:
            text = Path(f).read_text()
        except OSError as exc:
            raise DefaultsError(f"{key}: {f}: {exc.strerror or exc}") from None
        try:
            params.update(parse_defaults(text, str(f)))
        except ValueError as exc:
            raise DefaultsError(f"{key}: {exc}") from None
    return params


def _frame_of(params: dict[str, float]) -> tuple[int, int | None]:
    fc = int(params.get("FRAME_CLASS", 0))
    ft = params.get("FRAME_TYPE")
    return fc, None if ft is None else int(ft)


def resolve_defaults(binary: Path, model: str, given: str) -> DefaultsPlan:
    """Which defaults the binary gets (module docstring); DefaultsError when they set no frame."""
    if given.strip():
        files = [Path(f.strip()).expanduser().resolve() for f in given.split(",") if f.strip()]
        fc, ft = _frame_of(read_params(files, "sitl.ardupilot_defaults"))
        if fc == 0:
            names = ",".join(str(f) for f in files)
            raise DefaultsError(
                f"sitl.ardupilot_defaults ({names}) sets no FRAME_CLASS: the firmware would refuse every arm "
                f"(\"Motors: Check frame class and type\"); add FRAME_CLASS and FRAME_TYPE (quad +: 1 and 0), "
                f"or leave sitl.ardupilot_defaults out to use the binary's copter.parm")
        return DefaultsPlan(files, "sitl.ardupilot_defaults", {}, (fc, ft))
    files = tree_defaults(binary, model)
    if files:
        fc, ft = _frame_of(read_params(files, "the binary's default_params"))
        if fc != 0:
            return DefaultsPlan(files, "the binary's source tree, as ArduPilot's launcher", {}, (fc, ft))
    frame = frame_for_model(model)
    if frame is None:
        raise DefaultsError(
            f"sitl.ardupilot_model = {model!r}: no frame known for it and no copter.parm beside the binary; "
            f"give sitl.ardupilot_defaults a file with FRAME_CLASS and FRAME_TYPE (known models: "
            f"{', '.join(sorted(MODEL_FRAMES))})")
    arming = {"FRAME_CLASS": float(frame[0]), "FRAME_TYPE": float(frame[1]), **SITL_ARMING_PARAMS}
    source = "the binary's source tree, as ArduPilot's launcher" if files else "generated"
    return DefaultsPlan(files, source, arming, frame)
