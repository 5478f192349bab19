"""Frames: arena (x east, y north, z up, metres from the arena origin) ⇄ WGS84 ⇄ a vehicle's NED.

Exact conversions through ECEF on the WGS84 ellipsoid (no flat-earth approximation), so
round trips hold to well under a millimetre over kilometres. Pure functions of numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# WGS84 ellipsoid
_A = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)
_B = _A * (1.0 - _F)
_EP2 = (_A * _A - _B * _B) / (_B * _B)


@dataclass(frozen=True)
class GeoPoint:
    lat: float  # degrees
    lon: float  # degrees
    alt: float  # metres above the ellipsoid-referenced datum used by the origin (AMSL in practice)


def geodetic_to_ecef(lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    phi, lam = math.radians(lat), math.radians(lon)
    s, c = math.sin(phi), math.cos(phi)
    n = _A / math.sqrt(1.0 - _E2 * s * s)
    return ((n + alt) * c * math.cos(lam), (n + alt) * c * math.sin(lam), (n * (1.0 - _E2) + alt) * s)


def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Bowring's method with two refinements (sub-millimetre near the surface)."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    theta = math.atan2(z * _A, p * _B)
    lat = math.atan2(z + _EP2 * _B * math.sin(theta) ** 3, p - _E2 * _A * math.cos(theta) ** 3)
    for _ in range(2):
        n = _A / math.sqrt(1.0 - _E2 * math.sin(lat) ** 2)
        alt = p / math.cos(lat) - n if abs(math.cos(lat)) > 1e-12 else abs(z) - _B
        lat = math.atan2(z, p * (1.0 - _E2 * n / (n + alt)))
    n = _A / math.sqrt(1.0 - _E2 * math.sin(lat) ** 2)
    alt = p / math.cos(lat) - n if abs(math.cos(lat)) > 1e-12 else abs(z) - _B
    return math.degrees(lat), math.degrees(lon), alt


class LocalFrame:
    """A local tangent plane (east, north, up) at ``origin``."""

    def __init__(self, origin: GeoPoint):
        self.origin = origin
        self._o = geodetic_to_ecef(origin.lat, origin.lon, origin.alt)
        phi, lam = math.radians(origin.lat), math.radians(origin.lon)
        sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
        # Rows: east, north, up unit vectors in ECEF.
        self._r = ((-sl, cl, 0.0), (-sp * cl, -sp * sl, cp), (cp * cl, cp * sl, sp))

    def to_geo(self, east: float, north: float, up: float = 0.0) -> GeoPoint:
        (e0, e1, e2), (n0, n1, n2), (u0, u1, u2) = self._r
        x = self._o[0] + e0 * east + n0 * north + u0 * up
        y = self._o[1] + e1 * east + n1 * north + u1 * up
        z = self._o[2] + e2 * east + n2 * north + u2 * up
        return GeoPoint(*ecef_to_geodetic(x, y, z))

    def from_geo(self, point: GeoPoint) -> tuple[float, float, float]:
        x, y, z = geodetic_to_ecef(point.lat, point.lon, point.alt)
        dx, dy, dz = x - self._o[0], y - self._o[1], z - self._o[2]
        return tuple(r[0] * dx + r[1] * dy + r[2] * dz for r in self._r)  # type: ignore[return-value]


class ArenaFrame(LocalFrame):
    """The arena frame: x east, y north, z up from the arena origin (config ``[geo]``)."""

    def arena_to_geo(self, x: float, y: float, z: float = 0.0) -> GeoPoint:
        return self.to_geo(x, y, z)

    def geo_to_arena(self, point: GeoPoint) -> tuple[float, float, float]:
        return self.from_geo(point)

    def arena_to_ned(self, home: GeoPoint, x: float, y: float, z: float = 0.0) -> tuple[float, float, float]:
        """Arena point → NED (north, east, down) relative to a vehicle's ``home`` / EKF origin."""
        e, n, u = LocalFrame(home).from_geo(self.arena_to_geo(x, y, z))
        return n, e, -u

    def ned_to_arena(self, home: GeoPoint, north: float, east: float, down: float) -> tuple[float, float, float]:
        return self.geo_to_arena(LocalFrame(home).to_geo(east, north, -down))


def arena_frame(origin_lat: float, origin_lon: float, origin_alt: float) -> ArenaFrame:
    return ArenaFrame(GeoPoint(origin_lat, origin_lon, origin_alt))


def to_e7(deg: float) -> int:
    """Degrees → MAVLink degE7 integer."""
    return int(round(deg * 1e7))


def from_e7(value: int) -> float:
    return value * 1e-7
