"""Charts in any projection (shapefile .prj, GeoJSON crs, GeoPackage) and coastline ways."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapefile
import shapely
import yaml
from pyproj import CRS, Transformer

from usv_guidance.errors import ConfigError
from usv_guidance.geo import ned_to_latlon
from usv_guidance.scenario import load_scenario

LAT0, LON0 = 60.2, 21.5
UTM34, TM35FIN = "EPSG:32634", "EPSG:3067"  # UTM zone 34N; Finland's national grid
PROBES = np.random.default_rng(1).uniform(-400, 700, (300, 2))  # [n, e] m


def _lonlat(n: float, e: float) -> list[float]:
    lat, lon = ned_to_latlon(n, e, LAT0, LON0)
    return [float(lon), float(lat)]


def _square(n0: float, e0: float, half: float) -> list[list[float]]:
    """A closed ring [lon, lat], counter-clockwise (land on the left going round)."""
    return [_lonlat(n, e) for n, e in [(n0 - half, e0 - half), (n0 - half, e0 + half),
                                       (n0 + half, e0 + half), (n0 + half, e0 - half),
                                       (n0 - half, e0 - half)]]


def _project(ring: list[list[float]], crs: str) -> list[list[float]]:
    tr = Transformer.from_crs("OGC:CRS84", crs, always_xy=True)
    x, y = tr.transform(*np.asarray(ring).T)
    return np.column_stack([x, y]).tolist()


def _collection(geoms: list[dict], **extra) -> dict:
    return {"type": "FeatureCollection", **extra, "features": [
        {"type": "Feature", "properties": {}, "geometry": g} for g in geoms]}


def _load(tmp_path: Path, chart: str):
    doc = {"origin": {"lat": LAT0, "lon": LON0}, "charts": [chart], "start": [-300.0, -300.0],
           "goal": [-300.0, 600.0], "chart_margin_m": 0}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    return load_scenario(path).obstacles


@pytest.fixture
def lonlat_island(tmp_path: Path):
    """The island (with its lake) as plain lon/lat GeoJSON: what the others must match."""
    rings = [_square(0, 300, 100), _square(0, 300, 30)[::-1]]
    (tmp_path / "ll.geojson").write_text(json.dumps(_collection(
        [{"type": "Polygon", "coordinates": rings}])))
    return rings, _load(tmp_path, "ll.geojson")


def test_a_utm_shapefile_with_its_prj_is_the_same_land(tmp_path: Path, lonlat_island) -> None:
    rings, want = lonlat_island
    with shapefile.Writer(str(tmp_path / "utm"), shapeType=shapefile.POLYGON) as w:
        w.field("name", "C")
        w.poly([_project(rings[0], UTM34)[::-1], _project(rings[1], UTM34)[::-1]])
        w.record("island")
    (tmp_path / "utm.prj").write_text(CRS(UTM34).to_wkt("WKT1_ESRI"))
    got = _load(tmp_path, "utm.shp")
    np.testing.assert_allclose(got.clearance(PROBES), want.clearance(PROBES), atol=1e-3)


def test_a_geojson_crs_member_is_honoured(tmp_path: Path, lonlat_island) -> None:
    rings, want = lonlat_island
    doc = _collection([{"type": "Polygon", "coordinates": [_project(r, TM35FIN) for r in rings]}],
                      crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3067"}})
    (tmp_path / "tm35.geojson").write_text(json.dumps(doc))
    got = _load(tmp_path, "tm35.geojson")
    np.testing.assert_allclose(got.clearance(PROBES), want.clearance(PROBES), atol=1e-3)


def test_a_geopackage_is_read_in_its_layers_projection(tmp_path: Path, lonlat_island) -> None:
    rings, want = lonlat_island
    poly = shapely.Polygon(_project(rings[0], TM35FIN), [_project(rings[1], TM35FIN)])
    from pyogrio.raw import write

    write(str(tmp_path / "land.gpkg"), shapely.to_wkb(np.array([poly])),
          [np.array(["island"])], ["name"], layer="land", driver="GPKG",
          geometry_type="Polygon", crs=TM35FIN)
    got = _load(tmp_path, "land.gpkg")
    np.testing.assert_allclose(got.clearance(PROBES), want.clearance(PROBES), atol=1e-3)


def test_coastline_ways_are_closed_into_land_on_their_left(tmp_path: Path) -> None:
    # A coast running west to east across the extract (land north of it, on its left) and an
    # islet drawn as a closed way, counter-clockwise; the extract's bbox given, as osmium does.
    west, east = _lonlat(0, -1000)[0], _lonlat(0, 1000)[0]
    south, north = _lonlat(-1000, 0)[1], _lonlat(1000, 0)[1]
    coast = [[west, _lonlat(200, 0)[1]], _lonlat(250, 0), [east, _lonlat(300, 0)[1]]]
    islet = _square(-300, 300, 50)
    doc = _collection([{"type": "LineString", "coordinates": coast},
                       {"type": "MultiLineString", "coordinates": [islet]}],
                      bbox=[west, south, east, north])
    (tmp_path / "coast.geojson").write_text(json.dumps(doc))
    obs = _load(tmp_path, "coast.geojson")
    assert obs.contains(np.array([[400.0, 0.0], [900.0, -900.0], [-300.0, 300.0]])).all()
    assert not obs.contains(np.array([[100.0, 0.0], [-900.0, 900.0], [-300.0, 400.0]])).any()


def test_projected_coastlines_close_against_the_projected_bounds(tmp_path: Path) -> None:
    coast = _project([[_lonlat(0, -1000)[0], _lonlat(200, 0)[1]],
                      [_lonlat(0, 1000)[0], _lonlat(200, 0)[1]]], UTM34)
    x0, x1 = coast[0][0], coast[1][0]
    doc = _collection([{"type": "LineString", "coordinates": coast}],
                      bbox=[x0, coast[0][1] - 1000, x1, coast[1][1] + 1000],
                      crs={"type": "name", "properties": {"name": UTM34}})
    (tmp_path / "c.geojson").write_text(json.dumps(doc))
    obs = _load(tmp_path, "c.geojson")
    assert obs.contains(np.array([400.0, 0.0])) and not obs.contains(np.array([0.0, 0.0]))


def test_a_coastline_that_ends_in_open_water_is_one_clear_line(tmp_path: Path) -> None:
    doc = _collection([{"type": "Polygon", "coordinates": [_square(0, -600, 50)]},
                       {"type": "LineString", "coordinates": [_lonlat(0, 0), _lonlat(100, 0),
                                                              _lonlat(100, 100)]}],
                      bbox=[*_lonlat(-1000, -1000), *_lonlat(1000, 1000)])
    (tmp_path / "c.geojson").write_text(json.dumps(doc))
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, "c.geojson")
    assert exc.value.key == "charts[0]"
    assert "features[1].geometry.coordinates" in exc.value.reason
    assert "give land as Polygons" in exc.value.reason and "\n" not in str(exc.value)


@pytest.mark.parametrize(("crs", "key"), [
    ({"type": "name", "properties": {"name": "EPSG:999999"}}, "crs.properties.name"),
    ({"type": "link", "properties": {"href": "x"}}, "crs"),
])
def test_an_unknown_geojson_crs_is_one_line(tmp_path: Path, crs: dict, key: str) -> None:
    doc = _collection([{"type": "Polygon", "coordinates": [_square(0, 0, 50)]}], crs=crs)
    (tmp_path / "c.geojson").write_text(json.dumps(doc))
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, "c.geojson")
    assert f": {key}: " in exc.value.reason and "\n" not in str(exc.value)


def test_an_unreadable_prj_names_it(tmp_path: Path) -> None:
    with shapefile.Writer(str(tmp_path / "land"), shapeType=shapefile.POLYGON) as w:
        w.field("name", "C")
        w.poly([_square(0, 0, 50)[::-1]])
        w.record("x")
    (tmp_path / "land.prj").write_text("PROJCS[nonsense")
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, "land.shp")
    assert "land.prj" in exc.value.reason and "unknown coordinate reference system" in \
        exc.value.reason and "\n" not in str(exc.value)


def test_an_islet_way_needs_no_bbox_and_a_shapefiles_lines_close_on_its_header_bounds(
        tmp_path: Path) -> None:
    doc = _collection([{"type": "LineString", "coordinates": _square(-300, 300, 50)}])
    (tmp_path / "islet.geojson").write_text(json.dumps(doc))
    obs = _load(tmp_path, "islet.geojson")
    assert obs.contains(np.array([-300.0, 300.0])) and not obs.contains(np.array([0.0, 0.0]))
    # A UTM polyline shapefile: a bay's coast runs edge to edge of the file's own bbox (its
    # header's), land north of it, up to that bbox.
    coast = _project([_lonlat(200, -1000), _lonlat(-100, 0), _lonlat(200, 1000)], UTM34)
    with shapefile.Writer(str(tmp_path / "coast"), shapeType=shapefile.POLYLINE) as w:
        w.field("name", "C")
        w.line([coast])
        w.record("coast")
    (tmp_path / "coast.prj").write_text(CRS(UTM34).to_wkt("WKT1_ESRI"))
    obs = _load(tmp_path, "coast.shp")
    assert obs.contains(np.array([[100.0, 0.0], [150.0, -100.0]])).all()
    assert not obs.contains(np.array([[-200.0, 0.0], [-300.0, 300.0]])).any()
