"""The project's lat/lon conversions against ArduPilot's own arithmetic, written out again here.

``ap_offset`` and ``ap_distance_ne`` are ``Location::offset_latlng`` and
``Location::get_distance_NE`` (libraries/AP_Common/Location.cpp) in Python integers with the
C++'s truncations and float32 constants, independently of :mod:`usv_guidance.geo`.
``python tests/scenario/test_geodesy.py`` prints the before/after table of docs/geodesy.md.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from usv_guidance import geo
from usv_guidance.geo import GeoOrigin, latlon_to_ned, ned_to_latlon, reframe
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.scenario.mission import Mission
from usv_guidance.sim.location import latlon_e7_to_ne, ne_to_latlon


def _f32(x: float) -> float:
    return struct.unpack("f", struct.pack("f", x))[0]


# Location::LOCATION_SCALING_FACTOR(_INV) are constexpr float: LATLON_TO_M(_INV) rounded.
SF = _f32(0.011131884502145034)
SF_INV = _f32(89.83204953368922)


def _cdiv(a: int, b: int) -> int:
    """C integer division (toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def _scale(lat_e7: int) -> float:
    return max(math.cos(lat_e7 * (1.0e-7 * (math.pi / 180.0))), 0.01)


def _diff_longitude(lon1: int, lon2: int) -> int:
    d = lon1 - lon2
    if d > 1_800_000_000:
        d -= 3_600_000_000
    elif d < -1_800_000_000:
        d += 3_600_000_000
    return d


def ap_offset(lat: int, lng: int, north: float, east: float) -> tuple[int, int]:
    dlat = int(north * SF_INV)  # int32 from double: truncated
    dlng = int((east * SF_INV) / _scale(lat + _cdiv(dlat, 2)))
    lat += dlat
    if lat > 900_000_000:
        lat = 1_800_000_000 - lat
    elif lat < -900_000_000:
        lat = -(1_800_000_000 + lat)
    return lat, _diff_longitude(dlng + lng, 0)


def ap_distance_ne(lat1: int, lng1: int, lat2: int, lng2: int) -> tuple[float, float]:
    return ((lat2 - lat1) * SF,
            _diff_longitude(lng2, lng1) * SF * _scale(_cdiv(lat1 + lat2, 2)))


def old_ned_to_latlon(n: float, e: float, lat0: float, lon0: float) -> tuple[float, float]:
    """What geo.py did before: longitude scaled by cos(origin latitude), radius 6378100 m."""
    m = math.radians(1.0) * 6378100.0
    return lat0 + n / m, lon0 + e / (m * max(math.cos(math.radians(lat0)), 0.01))


LATS = (0.0, 43.8, 60.2, 70.0, -35.363262)
OFFSETS = [(100.0, 0.0), (0.0, 100.0), (-700.0, 300.0), (3000.0, 3000.0), (-5000.0, -2500.0),
           (10_000.0, 10_000.0), (20_000.0, 5000.0), (-20_000.0, 20_000.0)]
LON0 = 21.3


def _e7(x: float) -> int:
    return round(x * 1e7)


@pytest.mark.parametrize("lat0", LATS)
def test_a_point_lands_where_location_offset_puts_it(lat0: float) -> None:
    o7 = (_e7(lat0), _e7(LON0))
    for n, e in OFFSETS:
        want = ap_offset(*o7, n, e)
        lat, lon = ned_to_latlon(n, e, o7[0] / 1e7, o7[1] / 1e7)
        # The float form leaves out the int32 truncation (under one degE7, 1.1 cm) and the
        # float32 inverse's 3e-8 (0.03 degE7 at 10 km).
        assert abs(float(lat) * 1e7 - want[0]) < 1.1 and abs(float(lon) * 1e7 - want[1]) < 1.1
        got = geo.offset_e7(*o7, n, e)
        assert (int(got[0]), int(got[1])) == want, (n, e)
        assert ne_to_latlon(GeoOrigin(lat0, LON0), n, e) == (want[0] / 1e7, want[1] / 1e7)


@pytest.mark.parametrize("lat0", LATS)
def test_a_location_is_as_far_as_get_distance_ne_says(lat0: float) -> None:
    o7 = (_e7(lat0), _e7(LON0))
    for n, e in OFFSETS:
        p7 = ap_offset(*o7, n, e)
        want = ap_distance_ne(*o7, *p7)
        got = latlon_to_ned(p7[0] / 1e7, p7[1] / 1e7, o7[0] / 1e7, o7[1] / 1e7)
        # The float form takes the exact mean latitude, the C++ a truncated integer one.
        np.testing.assert_allclose([float(v) for v in got], want, rtol=0, atol=1e-4)
        np.testing.assert_allclose([float(v) for v in geo.distance_ne_e7(*o7, *p7)], want,
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(latlon_e7_to_ne(GeoOrigin(lat0, LON0), *p7), want,
                                   rtol=0, atol=1e-9)
        # ...and the autopilot's own round trip comes back to within its truncation.
        assert math.dist(want, (n, e)) < 0.02


@pytest.mark.parametrize("lat0", LATS)
def test_the_round_trip_is_exact_and_vectorised(lat0: float) -> None:
    p = np.array(OFFSETS)
    lat, lon = ned_to_latlon(p[:, 0], p[:, 1], lat0, LON0)
    assert lat.shape == lon.shape == (len(p),)
    n, e = latlon_to_ned(lat, lon, lat0, LON0)
    np.testing.assert_allclose(np.stack([n, e], axis=-1), p, rtol=0, atol=1e-6)
    back = reframe(reframe(p, (lat0, LON0), (lat0 + 0.1, LON0 - 0.2)), (lat0 + 0.1, LON0 - 0.2),
                   (lat0, LON0))
    np.testing.assert_allclose(back, p, rtol=0, atol=1e-6)


def test_the_old_origin_latitude_scaling_is_metres_off() -> None:
    """The regression: cos(origin latitude) puts a point 3 km N and 3 km E at 60.2 deg N 1.2 m
    east of where the autopilot puts it, 21.5 m at 10 km N and E at 70 deg N."""
    for lat0, n, e, off in ((60.2, 3000.0, 3000.0, 1.2), (70.0, 10_000.0, 10_000.0, 21.5),
                            (43.8, 20_000.0, 5000.0, 7.5)):
        o7 = (_e7(lat0), _e7(LON0))
        old = old_ned_to_latlon(n, e, lat0, LON0)
        where_old = ap_distance_ne(*o7, _e7(old[0]), _e7(old[1]))
        assert math.dist(where_old, (n, e)) == pytest.approx(off, abs=0.1)
        new = ned_to_latlon(n, e, lat0, LON0)
        assert math.dist(ap_distance_ne(*o7, _e7(float(new[0])), _e7(float(new[1]))),
                         (n, e)) < 0.02


def test_longitude_wraps_at_the_antimeridian_as_the_autopilot_does() -> None:
    o7 = (_e7(-16.5), _e7(179.99))
    want = ap_offset(*o7, 300.0, 2500.0)
    assert want[1] < 0  # across 180 deg
    lat, lon = ned_to_latlon(300.0, 2500.0, -16.5, 179.99)
    assert abs(float(lon) * 1e7 - want[1]) < 1.1 and -180.0 <= float(lon) < -179.9
    assert tuple(int(v) for v in geo.offset_e7(*o7, 300.0, 2500.0)) == want
    n, e = latlon_to_ned(want[0] / 1e7, want[1] / 1e7, -16.5, 179.99)
    np.testing.assert_allclose([float(n), float(e)], ap_distance_ne(*o7, *want), atol=1e-4)


def test_a_mission_moved_10_km_at_70_north_lands_where_the_autopilot_puts_it() -> None:
    """in_frame goes point by point through lat/lon: a translation would be ~21 m off."""
    a = GeoOrigin(70.0, LON0)
    b_n, b_e = 10_000.0, 10_000.0  # the EKF origin, 10 km N and E of the file's
    b = GeoOrigin(*(float(v) for v in ned_to_latlon(b_n, b_e, a.lat, a.lon)))
    pts = np.array([[0.0, 0.0], [10_000.0, 0.0], [0.0, 10_000.0], [-3000.0, 15_000.0]])
    m = Mission("m", pts, Obstacles.from_shapes([((10_000.0, 0.0), 5.0)], [pts[1:]]), origin=a)
    moved = m.in_frame(b)
    assert moved.origin == b
    b7 = (_e7(b.lat), _e7(b.lon))
    want = np.array([ap_distance_ne(*b7, *ap_offset(_e7(a.lat), _e7(a.lon), *p)) for p in pts])
    for got, exp in ((moved.goals, want), (moved.obstacles.polygons[0], want[1:]),
                     (moved.obstacles.centers, want[1:2])):
        np.testing.assert_allclose(got, exp, rtol=0, atol=0.02)
    shifted = pts + geo.frame_offset(a, b)
    assert np.max(np.linalg.norm(shifted - want, axis=1)) > 15.0


# ---------------------------------------------------------------------- the table
def error_table() -> list[tuple[float, float, float, float, float]]:
    """(lat, north, east, old error m, new error m): how far from (north, east) the autopilot
    puts the lat/lon each formula gives for it (both rounded to degE7, as the wire carries)."""
    rows = []
    for lat0 in (0.0, -35.363262, 43.8, 60.2, 70.0):
        o7 = (_e7(lat0), _e7(LON0))
        for n, e in ((100.0, 100.0), (1000.0, 1000.0), (3000.0, 3000.0), (10_000.0, 10_000.0),
                     (20_000.0, 5000.0), (20_000.0, 20_000.0)):
            old = old_ned_to_latlon(n, e, lat0, LON0)
            new = ned_to_latlon(n, e, lat0, LON0)
            err = [math.dist(ap_distance_ne(*o7, _e7(float(la)), _e7(float(lo))), (n, e))
                   for la, lo in (old, new)]
            rows.append((lat0, n, e, err[0], err[1]))
    return rows


def main() -> None:
    print("| latitude | north, east (km) | before (m) | after (m) |")
    print("|---:|---:|---:|---:|")
    for lat0, n, e, old, new in error_table():
        print(f"| {lat0:.1f} | {n / 1000:g}, {e / 1000:g} | {old:.3f} | {new:.3f} |")


if __name__ == "__main__":
    main()
