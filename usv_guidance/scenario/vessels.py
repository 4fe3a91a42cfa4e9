"""The scenario key ``vessels:``: other vessels that move while own ship plans and flies.

::

    vessels:
      - name: ferry
        start: [600, 40]              # [north, east] m, or {lat: ..., lon: ...} with an origin
        course_deg: 180               # bearing of its motion, degrees from north
        speed_m_s: 3.0
        length_m: 30                  # optional, default 20; nearer than this is a collision
        mmsi: 503123456               # optional AIS identity
        route: [[300, 40], [0, 200]]  # optional: waypoints it follows instead, at its speed

With a ``route`` the course is the first leg's and ``course_deg`` may be left out. Every problem
is a :class:`ConfigError` naming the file and the key (``vessels[i].key``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..geo import latlon_to_ned
from ..planner.traffic.tracks import Vessel

__all__ = ["VESSEL_KEYS", "MAX_MMSI", "parse_vessels"]

VESSEL_KEYS = ("name", "start", "course_deg", "speed_m_s", "length_m", "mmsi", "route")
MAX_MMSI = 999_999_999  # nine digits; AIS carries 30 bits
_MAX_SPEED_M_S = 100.0  # beyond any ship: a unit mistake (knots or km/h given as m/s)
_MAX_COORD_M = 100_000.0  # as the scenario's own coordinates


def parse_vessels(value: Any, source: str, origin: Any = None) -> tuple[Vessel, ...]:
    """The vessels of a scenario's ``vessels:`` value (None or a list of mappings).

    ``origin`` (anything with ``lat`` and ``lon``) is needed for a ``{lat, lon}`` start.
    """
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ConfigError(source, "vessels", "expected a list of {name, start, course_deg, "
                                             "speed_m_s}")
    out: list[Vessel] = []
    seen: set[str] = set()
    for i, item in enumerate(value):
        v = _vessel(item, source, f"vessels[{i}]", origin)
        if v.name in seen:
            raise ConfigError(source, f"vessels[{i}].name", f"duplicate vessel name {v.name!r}")
        seen.add(v.name)
        out.append(v)
    return tuple(out)


def _vessel(item: Any, source: str, key: str, origin: Any) -> Vessel:
    if not isinstance(item, Mapping):
        raise ConfigError(source, key, "expected a mapping {name, start, course_deg, speed_m_s}")
    for k in item:
        if k not in VESSEL_KEYS:
            known = ", ".join(VESSEL_KEYS)
            raise ConfigError(source, f"{key}.{k}", f"unknown key (known: {known})")
    name = item.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(source, f"{key}.name", f"expected a non-empty string, got {name!r}")
    for k in ("start", "speed_m_s"):
        if k not in item:
            raise ConfigError(source, f"{key}.{k}", "missing")
    route = None
    if item.get("route") is not None:
        route = _route(item["route"], source, f"{key}.route")
    if "course_deg" in item:
        course = _number(item["course_deg"], source, f"{key}.course_deg")
    elif route is None:
        raise ConfigError(source, f"{key}.course_deg", "missing (or give a route)")
    else:
        course = 0.0  # the route's first leg sets it
    speed, length, mmsi = _motion(item, source, key)
    start = _start(item["start"], source, f"{key}.start", origin)
    return Vessel(name=name.strip(), position=start, course_deg=course, speed_m_s=speed,
                  length_m=length, mmsi=mmsi, route=route)


def _motion(item: Mapping[str, Any], source: str, key: str) -> tuple[float, float, int | None]:
    """speed_m_s, length_m (default 20) and mmsi (optional), checked."""
    speed = _number(item["speed_m_s"], source, f"{key}.speed_m_s")
    if not 0.0 <= speed <= _MAX_SPEED_M_S:
        raise ConfigError(source, f"{key}.speed_m_s",
                          f"expected 0 <= speed <= {_MAX_SPEED_M_S:.0f} m/s, got {speed}")
    length = _number(item.get("length_m", 20.0), source, f"{key}.length_m")
    if not 0.0 < length <= 500.0:
        raise ConfigError(source, f"{key}.length_m", f"expected 0 < length <= 500 m, got {length}")
    mmsi = item.get("mmsi")
    if mmsi is not None and (isinstance(mmsi, bool) or not isinstance(mmsi, int)
                             or not 0 < mmsi <= MAX_MMSI):
        raise ConfigError(source, f"{key}.mmsi",
                          f"expected an integer 1..{MAX_MMSI}, got {mmsi!r}")
    return speed, length, mmsi


def _start(value: Any, source: str, key: str, origin: Any) -> np.ndarray:
    if isinstance(value, Mapping):
        if set(value) != {"lat", "lon"}:
            raise ConfigError(source, key, "expected {lat, lon} in degrees or [north, east] m")
        if origin is None:
            raise ConfigError(source, key, "a {lat, lon} start needs the scenario's origin")
        lat = _number(value["lat"], source, f"{key}.lat")
        lon = _number(value["lon"], source, f"{key}.lon")
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ConfigError(source, key, f"lat/lon out of range: {lat}, {lon}")
        n, e = latlon_to_ned(lat, lon, origin.lat, origin.lon)
        return _bounded(np.array([float(n), float(e)]), source, key)
    return _point(value, source, key)


def _route(value: Any, source: str, key: str) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise ConfigError(source, key, "expected a non-empty list of [north, east] waypoints")
    return np.array([_point(p, source, f"{key}[{i}]") for i, p in enumerate(value)])


def _point(value: Any, source: str, key: str) -> np.ndarray:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise ConfigError(source, key, f"expected [north, east] in metres, got {value!r}")
    p = np.array([_number(v, source, f"{key}[{i}]") for i, v in enumerate(value)])
    return _bounded(p, source, key)


def _bounded(p: np.ndarray, source: str, key: str) -> np.ndarray:
    if np.any(np.abs(p) > _MAX_COORD_M):
        raise ConfigError(source, key, f"coordinate {p.tolist()} is more than "
                                       f"{_MAX_COORD_M:.0f} m from the origin")
    return p


def _number(value: Any, source: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(source, key, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(source, key, f"expected a finite number, got {value}")
    return float(value)
