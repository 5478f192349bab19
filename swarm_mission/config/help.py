"""The default mission's values for a help text (``sitl.speedup = 5 in case1.toml``), shared by the
ground station's and sitl-stub's ``--help``. Light on purpose (TOML text and dataclass defaults, no
numpy): ``--help`` stays fast."""

from __future__ import annotations

from functools import lru_cache


@lru_cache(maxsize=1)
def _default_table() -> dict:
    """The default mission's raw TOML (validated when a command loads it; help only reads values)."""
    from swarm_mission.config import DEFAULT_CONFIG
    from swarm_mission.config.loader import read_toml

    try:
        return read_toml(DEFAULT_CONFIG)
    except ValueError:  # a broken checkout: help still prints, with the code's defaults
        return {}


def _code_default(section: str, key: str):
    import dataclasses

    from swarm_mission.config import MissionSection
    from swarm_mission.config.sitl import SitlSection

    cls = {"sitl": SitlSection, "mission": MissionSection}.get(section)
    for f in dataclasses.fields(cls) if cls else ():
        if f.name == key and f.default is not dataclasses.MISSING:
            return f.default
    return None


def config_default(dotted: str) -> str:
    """``dotted`` and its value in the default mission, for a help text: ``sitl.speedup = 5 in case1.toml``.

    Read from the TOML text and the dataclass defaults, not by loading the config: loading and
    validating it took 0.15 s of a loaded machine, on every ``--help``."""
    from swarm_mission.config import DEFAULT_CONFIG

    section, _, key = dotted.partition(".")
    value = (_default_table().get(section) or {}).get(key)
    if value is None:
        value = _code_default(section, key)
    if value is None:
        return dotted
    if isinstance(value, bool):
        text = str(value).lower()
    elif isinstance(value, float):
        text = f"{value:g}"
    elif isinstance(value, str):
        text = f"'{value}'"
    else:
        text = str(value)
    return f"{dotted} = {text} in {DEFAULT_CONFIG.name}"
