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
    config_from_table,
    load_config,
    with_values,
)

__all__ = [
    "VARIANTS", "ConfigError", "FaultSpec", "GeoSection", "MissionConfig", "MissionSection", "Peak",
    "PlannerSection", "RadioSection", "WorldConfig", "apply_overrides", "config_from_table", "load_config",
    "parse_override", "with_values",
]
