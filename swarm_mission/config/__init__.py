"""Typed mission configuration (TOML -> frozen dataclasses, validated on load)."""

from .loader import ConfigError, apply_overrides, parse_override
from .schema import (
    VARIANTS,
    FaultSpec,
    GeoSection,
    MissionConfig,
    MissionSection,
    Peak,
    PlannerSection,
    RadioSection,
    WorldConfig,
    load_config,
)

__all__ = [
    "VARIANTS", "ConfigError", "FaultSpec", "GeoSection", "MissionConfig", "MissionSection", "Peak",
    "PlannerSection", "RadioSection", "WorldConfig", "apply_overrides", "load_config",
    "parse_override",
]
