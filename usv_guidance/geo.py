"""The geodetic origin of the local [north, east] frame, and ArduPilot's conversions to lat/lon.

Every conversion in the project between lat/lon and a local frame goes through this module and
does the arithmetic ArduPilot does (``libraries/AP_Common/Location.cpp``), so the service, the
mock, the charts and the tools put a point where the autopilot puts it:

- ``latlon_to_ned`` is ``Location::get_distance_NE`` (and ``get_vector_xy_from_origin_NE``, the
  same formula): north = dlat * LOCATION_SCALING_FACTOR, east = diff_longitude * the same factor
  * ``longitude_scale`` of the *mean* latitude of the two points. EKF3 fuses GPS with it
  (``get_distance_NE_ftype`` from its origin), so it is what LOCAL_POSITION_NED means.
- ``ned_to_latlon`` is ``Location::offset``: dlat = north / factor, dlng = east / factor /
  ``longitude_scale(lat + dlat/2)``, again the mean latitude, longitude wrapped. It is kept the
  exact inverse of ``latlon_to_ned`` (a round trip is exact to float precision): it divides by
  the factor where the C++ multiplies by its float32 inverse, which differs by 3e-8 (0.6 mm at
  20 km), and it does not truncate to int32 (up to 1.1 cm). ``offset_e7`` and
  ``distance_ne_e7`` are the integer forms with both, bit for bit, for where a Location is
  made (the mock's GLOBAL_POSITION_INT).
- Moving a frame (``reframe``) is not a translation: with mean-latitude scaling, east depends
  on how far north a point is, by ~e * tan(lat) * dn / 2R (21 m for 10 km at 70 deg N). Points
  go through lat/lon.

The service keeps its positions in the autopilot's own local frame and sends LOCAL_NED
setpoints (Rover offsets them from the EKF origin with ``Location::offset``); lat/lon enters
only from charts, mission items, AIS and GLOBAL_POSITION_INT, converted here. Before this the
module scaled longitude by cos(origin latitude): 13.7 m off 10 km north and east at 60.2 deg N
(docs/geodesy.md has the table).

The factor is ``LATLON_TO_M`` (earth radius 6378100 m) as Location stores it, a float32
constant; its inverse likewise. Floats in, floats out: the wire codec packs degE7 itself. The
integer forms do the C++'s arithmetic in double, as SITL builds it (``ftype`` is double where
the board has hardware double: HAL_WITH_EKF_DOUBLE).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["EARTH_RADIUS_M", "LOCATION_SCALING_FACTOR", "LOCATION_SCALING_FACTOR_INV",
           "GeoOrigin", "DEFAULT_ORIGIN", "ned_to_latlon", "latlon_to_ned", "frame_offset",
           "reframe", "longitude_scale", "offset_e7", "distance_ne_e7"]

EARTH_RADIUS_M = 6378100.0  # AP_Math definitions.h RADIUS_OF_EARTH
# Location::LOCATION_SCALING_FACTOR(_INV): LATLON_TO_M(_INV) stored as constexpr float, metres
# per 1e-7 degree and its inverse.
LOCATION_SCALING_FACTOR = float(np.float32(0.011131884502145034))
LOCATION_SCALING_FACTOR_INV = float(np.float32(89.83204953368922))
_M_PER_DEG = LOCATION_SCALING_FACTOR * 1e7
_DEG_PER_M = 1.0 / _M_PER_DEG


@dataclass(frozen=True)
class GeoOrigin:
    """Geodetic origin of the local [north, east] frame (degrees, metres AMSL).

    The field metadata is the ``origin:`` key's schema in scenario files.
    """

    lat: float = field(metadata={"min": -90.0, "max": 90.0, "help": "degrees"})
    lon: float = field(metadata={"min": -180.0, "max": 180.0, "help": "degrees"})
    alt: float = field(default=584.0, metadata={"help": "metres AMSL"})


# ArduPilot SITL's default location (CMAC, Canberra), as in Tools/autotest/locations.txt.
DEFAULT_ORIGIN = GeoOrigin(lat=-35.363262, lon=149.165237, alt=584.0)


def longitude_scale(lat_deg: float | np.ndarray) -> np.ndarray:
    """``Location::longitude_scale``: cos(lat), floored at 0.01 so it never divides by ~0."""
    return np.maximum(np.cos(np.radians(lat_deg)), 0.01)


def _wrap_lon(lon: np.ndarray) -> np.ndarray:
    # wrap_longitude / diff_longitude: into (-180, 180], values inside untouched (n * 0.0);
    # arithmetic, not np.where, so a scalar stays a numpy scalar.
    return lon - 360.0 * np.ceil((lon - 180.0) / 360.0)


def ned_to_latlon(n: float | np.ndarray, e: float | np.ndarray, lat0: float, lon0: float):
    """[n, e] metres from (lat0, lon0) to (lat, lon) degrees: ``Location::offset``."""
    lat = lat0 + np.asarray(n, dtype=float) * _DEG_PER_M
    lon = lon0 + np.asarray(e, dtype=float) * _DEG_PER_M / longitude_scale((lat0 + lat) / 2)
    return lat, _wrap_lon(lon)


def latlon_to_ned(lat: float | np.ndarray, lon: float | np.ndarray, lat0: float, lon0: float):
    """(lat, lon) degrees to [n, e] metres from (lat0, lon0): ``Location::get_distance_NE``."""
    lat = np.asarray(lat, dtype=float)
    n = (lat - lat0) * _M_PER_DEG
    e = _wrap_lon(np.asarray(lon, dtype=float) - lon0) * _M_PER_DEG \
        * longitude_scale((lat + lat0) / 2)
    return n, e


def reframe(points: np.ndarray, origin: GeoOrigin | tuple[float, float],
            to: GeoOrigin | tuple[float, float]) -> np.ndarray:
    """(..., 2) [n, e] points of the frame at ``origin`` in the frame at ``to`` (via lat/lon)."""
    (la, lo), (lb, lob) = _latlon(origin), _latlon(to)
    p = np.asarray(points, dtype=float)
    lat, lon = ned_to_latlon(p[..., 0], p[..., 1], la, lo)
    n, e = latlon_to_ned(lat, lon, lb, lob)
    return np.stack([n, e], axis=-1)


def frame_offset(origin: GeoOrigin, to: GeoOrigin) -> np.ndarray:
    """(2,) [n, e] of ``origin`` in the frame whose origin is ``to``.

    It moves the origin itself only: other points move by more or less (see ``reframe``).
    """
    n, e = latlon_to_ned(origin.lat, origin.lon, to.lat, to.lon)
    return np.array([float(n), float(e)])


def _latlon(o: GeoOrigin | tuple[float, float]) -> tuple[float, float]:
    return (o.lat, o.lon) if isinstance(o, GeoOrigin) else (float(o[0]), float(o[1]))


# ---------------------------------------------------------------------- the integer forms
_LAT_MAX, _LNG_MAX = 900_000_000, 1_800_000_000


def _scale_e7(lat_e7: np.ndarray) -> np.ndarray:
    # longitude_scale(int32 lat) in double, as SITL builds it (HAL_WITH_EKF_DOUBLE: ftype double).
    return np.maximum(np.cos(lat_e7 * (1.0e-7 * math.pi / 180.0)), 0.01)


def offset_e7(lat_e7: int | np.ndarray, lng_e7: int | np.ndarray,
              n: float | np.ndarray, e: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Location::offset_latlng`` on degE7 integers, with its truncations (int64 arrays)."""
    lat = np.asarray(lat_e7, dtype=np.int64)
    lng = np.asarray(lng_e7, dtype=np.int64)
    dlat = np.trunc(np.asarray(n, dtype=float) * LOCATION_SCALING_FACTOR_INV).astype(np.int64)
    half = np.trunc(dlat / 2).astype(np.int64)  # C integer division rounds toward zero
    dlng = np.trunc(np.asarray(e, dtype=float) * LOCATION_SCALING_FACTOR_INV
                    / _scale_e7(lat + half)).astype(np.int64)
    lat = lat + dlat
    lat = np.where(lat > _LAT_MAX, 2 * _LAT_MAX - lat,
                   np.where(lat < -_LAT_MAX, -(2 * _LAT_MAX + lat), lat))
    lng = lng + dlng
    lng = np.where(lng > _LNG_MAX, lng - 2 * _LNG_MAX,
                   np.where(lng < -_LNG_MAX, lng + 2 * _LNG_MAX, lng))
    return lat, lng


def distance_ne_e7(lat1_e7: int | np.ndarray, lng1_e7: int | np.ndarray,
                   lat2_e7: int | np.ndarray, lng2_e7: int | np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``Location::get_distance_NE`` from point 1 to point 2 on degE7 integers (metres)."""
    lat1, lat2 = np.asarray(lat1_e7, dtype=np.int64), np.asarray(lat2_e7, dtype=np.int64)
    dlng = np.asarray(lng2_e7, dtype=np.int64) - np.asarray(lng1_e7, dtype=np.int64)
    dlng = np.where(dlng > _LNG_MAX, dlng - 2 * _LNG_MAX,
                    np.where(dlng < -_LNG_MAX, dlng + 2 * _LNG_MAX, dlng))
    mean = np.trunc((lat1 + lat2) / 2).astype(np.int64)
    n = (lat2 - lat1) * LOCATION_SCALING_FACTOR
    e = dlng * LOCATION_SCALING_FACTOR * _scale_e7(mean)
    return n, e
