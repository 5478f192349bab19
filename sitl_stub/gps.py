"""The simulated GPS's horizontal position error (pure): how far the reported position is from the true one.

Two models (`sitl.gps_noise_model`, docs/sitl.md "Sensors"):

- ``"wander"`` (the default) is what ArduPilot's own SITL does with `SIM_GPS1_HNSE`
  (libraries/SITL/SIM_GPS.cpp, ``GPS::update``): "a slow circular horizontal wander of radius
  noise_horizontal (in metres)", north ``r·sin θ``, east ``r·cos θ`` with ``θ = 0.0005 · now_ms``
  on the autopilot's boot clock (a 12.6 s period). The firmware SITL adds no white noise to the
  horizontal position at all, and the EKF's GLOBAL_POSITION_INT follows its GPS smoothly. Each
  vehicle's own boot clock gives it its own phase.
- ``"white"`` is a fresh N(0, σ²) draw per axis at every reporting instant (``rng``), σ =
  `sitl.gps_noise_m`: the stub's model before its firmware-like start-up and clocks ("The stub imitates what the firmware
  does"). It is not what a real EKF reports — its output does not jump σ between two 10 Hz
  messages — and is kept as a named option for tests of the agent's filter.
"""

from __future__ import annotations

import math

import numpy as np

WANDER_RAD_PER_S = 0.5  # SIM_GPS.cpp: gps_wander_angle_rad = now_ms * 0.0005


def horizontal_error(model: str, magnitude_m: float, uptime_s: float,
                     rng: np.random.Generator) -> tuple[float, float]:
    """(east, north) error in metres of the position reported at autopilot uptime ``uptime_s``.

    ``magnitude_m`` is the wander's radius or the white noise's σ; 0 means an exact position.
    """
    if magnitude_m <= 0.0:
        return 0.0, 0.0
    if model == "white":
        return float(rng.normal(0.0, magnitude_m)), float(rng.normal(0.0, magnitude_m))
    if model == "wander":
        angle = WANDER_RAD_PER_S * uptime_s
        return magnitude_m * math.cos(angle), magnitude_m * math.sin(angle)
    raise ValueError(f"unknown GPS noise model {model!r} (config.sitl.GPS_NOISE_MODELS)")
