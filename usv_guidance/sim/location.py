"""Locations as the mock handles them (ArduPilot's Location): local (n, e) metres from the EKF
origin and integer degE7 latitude/longitude, plus the validity check MAVLink handlers apply.

The integer forms of :mod:`usv_guidance.geo` do it as the autopilot does: a position becomes a
Location with ``Location::offset`` from the degE7 origin (its truncations included), and a
Location becomes (n, e) with ``get_distance_NE``.
"""

from __future__ import annotations

from ..geo import distance_ne_e7, offset_e7
from ..scenario import GeoOrigin

__all__ = ["ne_to_latlon", "latlon_e7_to_ne", "valid_latlon"]


def _e7(origin: GeoOrigin) -> tuple[int, int]:
    return round(origin.lat * 1e7), round(origin.lon * 1e7)


def ne_to_latlon(origin: GeoOrigin, n: float, e: float) -> tuple[float, float]:
    """Degrees of the point (n, e) metres from ``origin`` (whole degE7, as a Location holds)."""
    lat, lon = offset_e7(*_e7(origin), n, e)
    return int(lat) / 1e7, int(lon) / 1e7


def latlon_e7_to_ne(origin: GeoOrigin, lat_e7: int, lon_e7: int) -> tuple[float, float]:
    """(n, e) metres from ``origin`` of a degE7 location."""
    n, e = distance_ne_e7(*_e7(origin), lat_e7, lon_e7)
    return float(n), float(e)


def valid_latlon(lat_e7: int, lon_e7: int) -> bool:
    """check_latlng(): on the globe."""
    return abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000
