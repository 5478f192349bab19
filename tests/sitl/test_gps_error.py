"""The simulated GPS's horizontal error (sitl_stub/gps.py): ArduPilot SITL's slow wander by default,
per-instant white noise as a named option (docs/sitl.md, "Sensors")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st
from pymavlink import mavutil

from sitl_stub.gps import horizontal_error
from swarm_mission.config import ConfigError, load_config
from swarm_mission.geo import GeoPoint, arena_frame

from conftest import CASE1

M = mavutil.mavlink


@given(r=st.floats(0.01, 5.0), t=st.floats(0.0, 1e5))
def test_the_wander_is_a_circle_of_the_configured_radius_at_simsgps_rate(r, t):
    rng = np.random.default_rng(0)
    e, n = horizontal_error("wander", r, t, rng)
    assert math.hypot(e, n) == pytest.approx(r)
    # SIM_GPS.cpp: north r·sin(0.0005·now_ms), east r·cos(...): a 4π s (12.6 s) period, no jumps
    assert horizontal_error("wander", r, t + 4 * math.pi, rng) == pytest.approx((e, n), abs=1e-6 * r + 1e-9)
    e2, n2 = horizontal_error("wander", r, t + 0.1, rng)
    assert math.hypot(e2 - e, n2 - n) <= 0.05 * r + 1e-12  # 0.1 s later: moved 0.05 rad along the circle


def test_the_wander_starts_east_and_turns_north():
    rng = np.random.default_rng(0)
    assert horizontal_error("wander", 0.5, 0.0, rng) == pytest.approx((0.5, 0.0))
    assert horizontal_error("wander", 0.5, math.pi, rng) == pytest.approx((0.0, 0.5), abs=1e-12)


def test_white_noise_is_seeded_and_of_the_configured_sigma():
    draws = [horizontal_error("white", 0.5, 1.0, np.random.default_rng(7)) for _ in range(2)]
    assert draws[0] == draws[1]  # same seed, same error
    rng = np.random.default_rng(1)
    err = np.array([horizontal_error("white", 0.5, i * 0.1, rng) for i in range(4000)])
    assert np.allclose(err.std(axis=0), 0.5, rtol=0.05) and np.allclose(err.mean(axis=0), 0.0, atol=0.03)


def test_no_error_without_a_magnitude():
    for model in ("wander", "white"):
        assert horizontal_error(model, 0.0, 12.3, np.random.default_rng(0)) == (0.0, 0.0)


def test_an_unknown_model_is_a_config_error_naming_the_key():
    with pytest.raises(ConfigError) as info:
        load_config(CASE1, ["sitl.gps_noise_model=pink"])
    assert "sitl.gps_noise_model" in str(info.value)


@pytest.mark.integration
@pytest.mark.timeout(30)
def test_reported_positions_wander_smoothly_around_the_true_one(make_stub, client):
    """A vehicle standing at home reports positions on the 0.5 m circle, 10 Hz reports a few cm apart."""
    stub = make_stub(vehicles=1, speedup=5.0, overrides=["sitl.gps_noise_m=0.5", "sitl.gps_noise_model=\"wander\""])
    geo = stub.config.geo
    frame = arena_frame(geo.origin_lat, geo.origin_lon, geo.origin_alt)
    c = client(stub.endpoint(1).autopilot_url)
    c.hello()
    assert c.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000).result == 0
    truth = stub.true_position(1)
    offsets = []
    while len(offsets) < 40:
        m = c.recv("GLOBAL_POSITION_INT", timeout=2.0)
        assert m is not None
        x, y, _ = frame.geo_to_arena(GeoPoint(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0))
        offsets.append((x - truth[0], y - truth[1]))
    off = np.array(offsets)
    assert np.allclose(np.hypot(off[:, 0], off[:, 1]), 0.5, atol=0.02)  # on the circle (1e-7° ≈ 1 cm)
    steps = np.hypot(*np.diff(off, axis=0).T)
    assert steps.max() < 0.1  # 0.1 s of a 12.6 s circle is 2.5 cm; white noise would jump ~0.7 m
