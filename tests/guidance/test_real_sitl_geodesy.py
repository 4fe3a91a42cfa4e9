"""A chart in lat/lon at 70 deg N, flown on the real ArduPilot SITL far from the file's origin.

The mission file's origin is at 70 N; the boat boots 80 km north of it, where an east-west
barrier 300 m north of the start has a 24 m gap 600 m east. Everything is drawn in lat/lon on
a sphere of ArduPilot's radius (great-circle offsets, not ArduPilot's flat earth). The boat goes
600 m east, south of the barrier, then north through the gap (``mission start --arm
--set-guided``). Judged from the simulator's own state (SIMSTATE lat/lon) against the chart in
lat/lon, not in the project's frame: no track segment through the barrier, the hull clear of it.

The geodesy before issue 23 (longitude scaled by the cosine of the file origin's latitude,
frames moved by one translation) put the gap 21.5 m east of where the autopilot has it here:
the boat then crossed the barrier in land (docs/geodesy.md gives the run).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from usv_guidance.api.simstate import SimstateTruth, follow_simstate
from usv_guidance.scenario import load_scenario

from .real_sitl_flights import HULL_RADIUS_M, SPEEDUP, fly_fresh, scenario_home

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(900)]

R = 6378100.0  # ArduPilot's earth radius, for the sphere the chart is drawn on
ORIGIN = (70.0, 20.0)  # the mission file's origin
START_N_M = 80_000.0  # the boat boots this far north of it
GAP_N_M, GAP_E_M, GAP_M, THICK_M = 300.0, 600.0, 24.0, 20.0  # from the start
WEST_M, EAST_M = 1000.0, 2500.0  # the barrier's reach west of the start and east of it
BEFORE_M, BEYOND_M = 150.0, 300.0  # the legs' turn south of the gap, the goal north of it


def destination(lat: float, lon: float, bearing_deg: float, dist_m: float) -> tuple[float, float]:
    """The great-circle destination on the sphere of radius R (degrees)."""
    p1, l1, b, d = math.radians(lat), math.radians(lon), math.radians(bearing_deg), dist_m / R
    p2 = math.asin(math.sin(p1) * math.cos(d) + math.cos(p1) * math.sin(d) * math.cos(b))
    l2 = l1 + math.atan2(math.sin(b) * math.sin(d) * math.cos(p1),
                         math.cos(d) - math.sin(p1) * math.sin(p2))
    return math.degrees(p2), math.degrees(l2)


def _walk(lat: float, lon: float, north_m: float, east_m: float) -> tuple[float, float]:
    """north_m along the meridian, then east_m along the great circle due east from there."""
    lat, lon = destination(lat, lon, 0.0 if north_m >= 0 else 180.0, abs(north_m))
    return destination(lat, lon, 90.0 if east_m >= 0 else 270.0, abs(east_m))


def local_m(lat: np.ndarray, lon: np.ndarray, at: tuple[float, float]) -> np.ndarray:
    """(..., 2) [n, e] metres about ``at`` on its own tangent plane: within 2 cm over the few
    hundred metres it is used for (clearances near the gap), independent of usv_guidance.geo."""
    n = np.radians(np.asarray(lat) - at[0]) * R
    e = np.radians(np.asarray(lon) - at[1]) * R * math.cos(math.radians(at[0]))
    return np.stack([n, e], axis=-1)


def layout() -> dict[str, Any]:
    """The start, the gap's centre, the two legs' goals and the barrier's two pieces, lat/lon."""
    start = destination(*ORIGIN, 0.0, START_N_M)
    gap = _walk(*start, GAP_N_M, GAP_E_M)
    south = destination(*gap, 180.0, THICK_M / 2)[0]
    north = destination(*gap, 0.0, THICK_M / 2)[0]
    west_end = _walk(*start, GAP_N_M, -WEST_M)[1]
    east_end = _walk(*start, GAP_N_M, EAST_M)[1]
    gap_w = destination(*gap, 270.0, GAP_M / 2)[1]
    gap_e = destination(*gap, 90.0, GAP_M / 2)[1]
    pieces = [[(west_end, south), (gap_w, south), (gap_w, north), (west_end, north)],
              [(gap_e, south), (east_end, south), (east_end, north), (gap_e, north)]]
    return {"start": start, "gap": gap, "north": north,
            "goals": [destination(*gap, 180.0, BEFORE_M), destination(*gap, 0.0, BEYOND_M)],
            "pieces": pieces}


def write_mission(folder: Path, geo: dict[str, Any]) -> Path:
    feats = [{"type": "Feature", "properties": {"name": f"barrier {i}"},
              "geometry": {"type": "Polygon", "coordinates": [[*map(list, p), list(p[0])]]}}
             for i, p in enumerate(geo["pieces"])]
    (folder / "barrier.geojson").write_text(json.dumps({"type": "FeatureCollection",
                                                        "features": feats}))
    ll = [{"lat": la, "lon": lo} for la, lo in (geo["start"], *geo["goals"])]
    path = folder / "gap70n.yaml"
    path.write_text(json.dumps({  # YAML is a superset of JSON
        "name": "gap70n", "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1]},
        "charts": ["barrier.geojson"], "start": ll[0], "goals": ll[1:]}, indent=1))
    return path


class LatLonTruth(SimstateTruth):
    """SIMSTATE as it comes: the simulator's lat/lon (degE7), besides the scenario-frame truth."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.latlon: list[tuple[float, float]] = []

    def feed(self, msg: Any) -> list[Any]:
        if (msg.get_type() == "SIMSTATE" and (msg.get_srcSystem(), msg.get_srcComponent())
                == (1, 1) and (msg.lat, msg.lng) != (0, 0)):
            self.latlon.append((msg.lat / 1e7, msg.lng / 1e7))
        return super().feed(msg)


def test_a_70_north_chart_gap_is_flown_where_the_chart_has_it(tmp_path: Path,
                                                              real_sitl) -> None:
    geo = layout()
    mission = write_mission(tmp_path, geo)
    sc = load_scenario(mission)
    sitl = real_sitl(speedup=SPEEDUP, home=scenario_home(sc))
    truth = LatLonTruth(sc, HULL_RADIUS_M)

    async def fly() -> Any:
        follow = asyncio.create_task(follow_simstate(sitl.serial_url(1), truth,
                                                     connect_timeout_s=60.0))
        try:
            return await asyncio.to_thread(fly_fresh, mission, sitl.url, tmp_path / "logs",
                                           timeout_s=840)
        finally:
            follow.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await follow

    flight = asyncio.run(fly())
    ll = np.array(truth.latlon).reshape(-1, 2)
    assert len(ll) > 100, flight.output[-3000:]
    # Judged in lat/lon: the barrier as drawn, the track as simulated.
    barrier = shapely.MultiPolygon([Polygon(p) for p in geo["pieces"]])
    through = LineString(ll[:, ::-1]).intersection(barrier)
    gap = geo["gap"]
    near = local_m(ll[:, 0], ll[:, 1], gap)
    pieces = [local_m(*np.array(p)[:, ::-1].T, gap) for p in geo["pieces"]]
    close = np.hypot(*near.T) < 300.0
    clearance = float(min(shapely.distance(shapely.points(near[close]), Polygon(p)).min()
                          for p in pieces))
    north = ll[:, 0] > geo["north"]
    k = int(np.argmax(north))  # the first truth sample past the barrier's north edge
    crossed_e = float(near[k, 1]) if north.any() else math.nan
    through_m = LineString(near).intersection(shapely.MultiPolygon(map(Polygon, pieces))).length
    print("real SITL 70 N gap:", {
        "reached": flight.reached, "through_barrier_m": round(float(through_m), 1),
        "crossed_east_of_gap_centre_m": round(crossed_e, 2),
        "least_clearance_m": round(clearance, 2), "truth_samples": len(ll)})
    assert north.any(), "the boat never got north of the barrier"
    assert through.is_empty, f"the track crossed the barrier {crossed_e:.1f} m east of the gap"
    assert abs(crossed_e) < GAP_M / 2 - HULL_RADIUS_M
    assert clearance > HULL_RADIUS_M
    assert flight.returncode == 0 and flight.reached, flight.output[-3000:]
