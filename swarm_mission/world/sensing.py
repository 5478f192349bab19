"""The sensor model (pure): a reading is the true field value plus independent Gaussian noise of
std ``world.sensor_noise``, drawn from the vehicle's own sensor stream. The fast simulator, the
ground-truth model (``SignalField.sample``) and sitl_stub's signal sensor all read through here.

One draw per reading, in reading order: ``rng.normal(0, σ, size=k)`` gives the same numbers as k
scalar draws, so a vectorized leg and a stub sampling one tick at a time consume a stream alike.
"""

from __future__ import annotations

import numpy as np


def sensor_readings(true_values, noise_std: float, rng: np.random.Generator) -> np.ndarray:
    """Noisy readings of ``true_values`` (an array of any length); no draw when ``noise_std`` is 0."""
    values = np.asarray(true_values, dtype=float)
    if noise_std > 0:
        values = values + rng.normal(0.0, noise_std, size=values.shape)
    return values


def sensor_reading(true_value: float, noise_std: float, rng: np.random.Generator) -> float:
    """One noisy reading (a stub's sensor tick)."""
    value = float(true_value)
    if noise_std > 0:
        value += float(rng.normal(0.0, noise_std))
    return value
