"""Charts in scenarios: GeoJSON and shapefiles, lon/lat about the origin, holes, clipping."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapefile
import yaml

from usv_guidance.api import plan
from usv_guidance.errors import ConfigError
from usv_guidance.geo import GeoOrigin, latlon_to_ned, ned_to_latlon
from usv_guidance.planner.metrics import collisions
from usv_guidance.scenario import load_mission, load_scenario
from usv_guidance.scenario.charts import chart_land

LAT0, LON0 = 60.2, 21.5
CHARTS = Path(__file__).resolve().parents[2] / "usv_guidance" / "data" / "charts"  # shipped


def _ring(n0: float, e0: float, half: float) -> list[list[float]]:
    """A closed square ring [lon, lat] of half-width ``half`` m about (n0, e0) m."""
    corners = [(n0 - half, e0 - half), (n0 - half, e0 + half), (n0 + half, e0 + half),
               (n0 + half, e0 - half), (n0 - half, e0 - half)]
    out = []
    for n, e in corners:
        lat, lon = ned_to_latlon(n, e, LAT0, LON0)
        out.append([float(lon), float(lat)])
    return out


def _island_with_lake() -> dict:
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "island"},
         "geometry": {"type": "Polygon", "coordinates": [_ring(0, 300, 100), _ring(0, 300, 30)]}},
        {"type": "Feature", "properties": {"name": "far"},
         "geometry": {"type": "MultiPolygon", "coordinates": [[_ring(0, 9000, 50)]]}},
        {"type": "Feature", "properties": {}, "geometry": None}]}


def _scenario(tmp_path: Path, charts: list[str], **extra) -> Path:
    lat, lon = ned_to_latlon(0.0, 600.0, LAT0, LON0)
    doc = {"origin": {"lat": LAT0, "lon": LON0}, "charts": charts, "start": [0.0, 0.0],
           "goal": {"lat": float(lat), "lon": float(lon)}, **extra}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_geojson_land_is_an_obstacle_and_its_hole_is_water(tmp_path: Path) -> None:
    (tmp_path / "c.geojson").write_text(json.dumps(_island_with_lake()))
    sc = load_scenario(_scenario(tmp_path, ["c.geojson"], chart_margin_m=0))
    assert sc.goal == pytest.approx([0.0, 600.0], abs=1e-6)
    obs = sc.obstacles
    assert obs.contains(np.array([[60.0, 300.0], [0.0, 9000.0]])).all()
    assert not obs.contains(np.array([[0.0, 300.0], [0.0, 150.0], [200.0, 300.0]])).any()
    assert float(obs.clearance(np.array([0.0, 300.0]))) == pytest.approx(30.0, abs=0.1)


def test_charts_are_clipped_around_start_and_goals(tmp_path: Path) -> None:
    (tmp_path / "c.geojson").write_text(json.dumps(_island_with_lake()))
    sc = load_scenario(_scenario(tmp_path, ["c.geojson"], chart_margin_m=1000))
    assert not sc.obstacles.contains(np.array([0.0, 9000.0]))  # beyond the box: dropped
    assert sc.obstacles.contains(np.array([60.0, 300.0]))


def test_a_shapefile_reads_as_the_same_land(tmp_path: Path) -> None:
    gj = _island_with_lake()
    with shapefile.Writer(str(tmp_path / "land"), shapeType=shapefile.POLYGON) as w:
        w.field("name", "C")
        outer, lake = gj["features"][0]["geometry"]["coordinates"]
        w.poly([outer[::-1], lake])  # shapefile rings: the outline clockwise, holes not
        w.record("island")
    (tmp_path / "c.geojson").write_text(json.dumps({**gj, "features": gj["features"][:1]}))
    a = load_scenario(_scenario(tmp_path, ["land.shp"], chart_margin_m=0)).obstacles
    b = load_scenario(_scenario(tmp_path, ["c.geojson"], chart_margin_m=0)).obstacles
    p = np.random.default_rng(0).uniform(-200, 800, (300, 2))
    np.testing.assert_allclose(a.clearance(p), b.clearance(p), atol=1e-6)


def test_a_mission_file_takes_charts_and_lat_lon_goals(tmp_path: Path) -> None:
    (tmp_path / "c.geojson").write_text(json.dumps(_island_with_lake()))
    m = load_mission(_scenario(tmp_path, ["c.geojson"]))
    assert len(m.obstacles) and m.origin == GeoOrigin(LAT0, LON0)
    # Into a frame 100 m further north the land moves 100 m south.
    lat, lon = ned_to_latlon(100.0, 0.0, LAT0, LON0)
    moved = m.in_frame((float(lat), float(lon)))
    assert moved.obstacles.contains(np.array([-40.0, 300.0]))


def test_the_service_chart_reader_clips_around_the_boat_and_goals() -> None:
    chart = CHARTS / "turku_6km.geojson"
    all_land = chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    around = np.array([[-850.0, -1150.0], [-350.0, -650.0]])
    near = chart_land([chart], (LAT0, LON0), around, 300.0)
    assert 0 < len(near) < len(all_land)
    for piece in near:
        assert (piece.min(0) >= around.min(0) - 300.0 - 1e-6).all()
        assert (piece.max(0) <= around.max(0) + 300.0 + 1e-6).all()


def test_lat_lon_start_out_of_range_names_the_key(tmp_path: Path) -> None:
    doc = {"origin": {"lat": LAT0, "lon": LON0}, "start": {"lat": 95.0, "lon": 0.0},
           "goal": [0.0, 10.0]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert exc.value.key == "start.lat"


def test_plan_across_a_real_archipelago_chart_reaches_without_touching_land() -> None:
    sc = load_scenario(CHARTS / "turku.yaml")
    start = latlon_to_ned(60.192369, 21.479266, LAT0, LON0)
    assert sc.start == pytest.approx(np.array(start, dtype=float), abs=1e-6)
    assert float(sc.obstacles.segment_clearance(sc.start, sc.goal)) <= 0.0  # land between
    r = plan(sc)
    assert r.reached
    assert collisions(r.path, sc.obstacles) == 0
