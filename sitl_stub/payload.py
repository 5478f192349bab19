"""The payload sensor of a vehicle whose autopilot is not the stub (pure): reported positions in,
the SIGNAL / SRC_DET readings the stub's own sensor would give out.

The ArduPilot SITL backend (``sitl_stub/relay.py``, docs/sitl.md "ArduPilot SITL backend") has
no simulated payload: the autopilot only knows where it is. The vehicle's own GLOBAL_POSITION_INT
is the ground truth here, as the stub's true position is for its own sensor; the field, the noise
and the ε-disk detector are the scenario's, as the stub's own sensor reads them (``swarm_mission.world``:
``SignalField``, ``detection.path_entry_time``), so both backends measure the same world the same way:

- SIGNAL (NAMED_VALUE_FLOAT): f(x) + N(0, world.sensor_noise²) at the reported position, at
  ``sitl.signal_rate_hz`` (else ``mission.sensor_rate``) of the autopilot's boot clock;
- SRC_DET (NAMED_VALUE_INT): at the same rate 1 while inside the ε-disk, else 0; and, as the
  stub's continuous detector, a 1 stamped with the instant of entry as soon as the straight path
  between two position reports enters the disk.

Readings are stamped on the autopilot's boot clock (``time_boot_ms`` of the report), as the stub
stamps its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_mission.config import MissionConfig
from swarm_mission.geo import GeoPoint, arena_frame
from swarm_mission.world import SignalField
from swarm_mission.world.detection import path_entry_time


@dataclass(frozen=True)
class Reading:
    boot_s: float  # the autopilot's boot clock
    name: str
    value: float
    is_int: bool


class PayloadSensor:
    """One vehicle's simulated payload: ``position(boot_s, lat, lon, alt)`` -> readings due."""

    def __init__(self, config: MissionConfig, rng: np.random.Generator):
        geo = config.geo
        self.frame = arena_frame(geo.origin_lat, geo.origin_lon, geo.origin_alt)
        self.field = SignalField(config.world)
        self.world = config.world
        self.signal_name = config.sitl.signal_name
        self.detector_name = config.sitl.detector_name
        self.rate_hz = config.sitl.signal_rate_hz or config.mission.sensor_rate
        self.rng = rng
        self.last: tuple[float, float, float] | None = None  # (boot_s, x, y) of the previous report
        self.arena_xyz: tuple[float, float, float] | None = None
        self.inside = False
        self.next_reading_s: float | None = None
        self.readings = 0

    def position(self, boot_s: float, lat: float, lon: float, alt: float) -> list[Reading]:
        x, y, z = self.frame.geo_to_arena(GeoPoint(lat, lon, alt))
        out: list[Reading] = []
        if self.last is not None and boot_s < self.last[0]:
            self.last = None  # the autopilot rebooted (its clock went back): start afresh
            self.next_reading_s = None
        trace = [self.last, (boot_s, x, y)] if self.last is not None else [(boot_s, x, y)]
        if not self.inside:
            entered = path_entry_time(trace, self.world.source, self.world.detection_radius)
            if entered is not None:
                out.append(Reading(entered, self.detector_name, 1, True))
        self.inside = self.field.within_detection((x, y))
        self.last, self.arena_xyz = (boot_s, x, y), (x, y, z)
        if self.rate_hz > 0 and (self.next_reading_s is None or boot_s >= self.next_reading_s):
            period = 1.0 / self.rate_hz
            # the stub's rule: one reading per period, no burst after a gap in the reports
            self.next_reading_s = boot_s + period if self.next_reading_s is None else \
                max(self.next_reading_s + period, boot_s - 0.5 * period)
            value = float(self.field((x, y)))
            if self.world.sensor_noise > 0:
                value += float(self.rng.normal(0.0, self.world.sensor_noise))
            out.append(Reading(boot_s, self.signal_name, value, False))
            out.append(Reading(boot_s, self.detector_name, 1 if self.inside else 0, True))
            self.readings += 1
        return out
