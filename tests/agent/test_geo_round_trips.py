"""geo.py: arena ⇄ WGS84 ⇄ NED round trips over a 1 km arena, vehicles with their own homes."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.geo import GeoPoint, LocalFrame, arena_frame, from_e7, to_e7

ORIGIN = (-35.363261, 149.165230, 584.0)
finite = dict(allow_nan=False, allow_infinity=False)
km = st.floats(-1000.0, 1000.0, **finite)
alt = st.floats(-50.0, 200.0, **finite)
lat = st.floats(-80.0, 80.0, **finite)
lon = st.floats(-179.0, 179.0, **finite)
MM = 1e-3
FAST = settings(max_examples=80, deadline=None)


@FAST
@given(km, km, alt)
def test_arena_wgs84_arena_round_trip_to_a_millimetre(x, y, z):
    frame = arena_frame(*ORIGIN)
    back = frame.geo_to_arena(frame.arena_to_geo(x, y, z))
    assert math.dist(back, (x, y, z)) < MM


@FAST
@given(lat, lon, km, km, alt)
def test_round_trips_hold_anywhere_on_earth(la, lo, x, y, z):
    frame = arena_frame(la, lo, 100.0)
    assert math.dist(frame.geo_to_arena(frame.arena_to_geo(x, y, z)), (x, y, z)) < MM


@FAST
@given(km, km, alt, st.floats(-300, 300, **finite), st.floats(-300, 300, **finite), st.floats(-5, 5, **finite))
def test_arena_ned_arena_round_trip_from_another_home(x, y, z, home_e, home_n, home_u):
    frame = arena_frame(*ORIGIN)
    home = frame.arena_to_geo(home_e, home_n, home_u)
    north, east, down = frame.arena_to_ned(home, x, y, z)
    assert math.dist(frame.ned_to_arena(home, north, east, down), (x, y, z)) < MM


@FAST
@given(km, km, st.floats(5, 50, **finite), st.floats(-400, 400, **finite), st.floats(-400, 400, **finite))
def test_a_vehicle_with_a_different_home_reaches_the_right_arena_point(x, y, z, home_e, home_n):
    """What the agent does: target in arena → NED from the vehicle's home; what the autopilot
    does: fly to home + NED. The point it reaches must be the arena target."""
    frame = arena_frame(*ORIGIN)
    home = frame.arena_to_geo(home_e, home_n, 1.5)  # homes differ, and sit a little above the origin
    north, east, down = frame.arena_to_ned(home, x, y, z)
    reached = LocalFrame(home).to_geo(east, north, -down)  # the autopilot's own view of its target
    assert math.dist(frame.geo_to_arena(reached), (x, y, z)) < MM
    # NED from a nearby home is close to the flat offset, but not equal (the planes are tilted)
    assert abs(north - (y - home_n)) < 0.5 and abs(east - (x - home_e)) < 0.5


@FAST
@given(km, km)
def test_global_int_encoding_keeps_centimetres(x, y):
    """SET_POSITION_TARGET_GLOBAL_INT carries degE7 (≈ 1.1 cm): the quantization is below 1 cm."""
    frame = arena_frame(*ORIGIN)
    g = frame.arena_to_geo(x, y, 10.0)
    sent = GeoPoint(from_e7(to_e7(g.lat)), from_e7(to_e7(g.lon)), g.alt)
    assert math.dist(frame.geo_to_arena(sent)[:2], (x, y)) < 0.01


def test_origin_maps_to_zero_and_axes_point_east_and_north():
    frame = arena_frame(*ORIGIN)
    assert math.dist(frame.geo_to_arena(GeoPoint(*ORIGIN)), (0, 0, 0)) < 1e-6
    east, north = frame.arena_to_geo(100, 0), frame.arena_to_geo(0, 100)
    assert east.lon > ORIGIN[1] and abs(east.lat - ORIGIN[0]) < 1e-5
    assert north.lat > ORIGIN[0] and abs(north.lon - ORIGIN[1]) < 1e-9
