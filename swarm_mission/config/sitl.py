"""The ``[sitl]`` section: how sitl_stub simulates the autopilots (owned by sitl_stub)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SitlSection:
    base_port: int = 14600  # vehicle i's autopilot link listens on base_port + port_step * (i - 1)
    port_step: int = 10
    ground_url: str = "127.0.0.1:14550"  # the stub sends every vehicle's traffic here (SITL convention)
    speedup: float = 1.0
    gps_noise_m: float = 0.0  # σ of horizontal GPS noise, m
    max_speed: float = 5.0  # horizontal speed limit, m/s
    max_accel: float = 2.5  # horizontal acceleration limit, m/s²
    max_climb: float = 2.5  # climb/descent rate limit, m/s
    home_spread_m: float = 3.0  # homes spread this far apart around the arena start
    signal_name: str = "SIGNAL"
    seed: int = 0

    def _check(self):
        if not 1024 <= self.base_port <= 65000:
            yield "base_port", "must be in 1024..65000"
        if self.port_step < 1:
            yield "port_step", "must be >= 1"
        if self.speedup <= 0:
            yield "speedup", "must be > 0"
        for name in ("gps_noise_m", "home_spread_m"):
            if getattr(self, name) < 0:
                yield name, "must be >= 0"
        for name in ("max_speed", "max_accel", "max_climb"):
            if getattr(self, name) <= 0:
                yield name, "must be > 0"
        if not 1 <= len(self.signal_name) <= 10:
            yield "signal_name", "must be 1..10 characters (NAMED_VALUE_FLOAT name)"
