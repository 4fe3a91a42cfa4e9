"""The cache of converted charts: a second load reads no chart, for any origin and clip box,
and a changed chart, other depth rules or a spoilt entry are converted afresh."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely

from usv_guidance.geo import ned_to_latlon
from usv_guidance.scenario import charts
from usv_guidance.scenario.chart_cache import CACHE_ENV
from usv_guidance.scenario.charts import chart_land
from usv_guidance.scenario.enc import DepthRules

LAT0, LON0 = 60.2, 21.5
TURKU = Path(__file__).resolve().parents[2] / "usv_guidance" / "data" / "charts" / \
    "turku_6km.geojson"
CELL = Path(__file__).resolve().parents[1] / "data" / "enc" / "harbour.000"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def _no_reading(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*args, **kwargs):
        raise AssertionError("the chart was read again")

    monkeypatch.setattr(charts, "read_chart", fail)


def _union(cut: list[np.ndarray]):
    return shapely.union_all([shapely.Polygon(c) for c in cut])


def test_a_second_load_reads_nothing_and_gives_the_same_pieces(
        tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    chart = tmp_path / "turku.geojson"
    shutil.copy(TURKU, chart)
    first = chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    assert len(list(cache.glob("*.npz"))) == 1
    _no_reading(monkeypatch)
    second = chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    assert len(second) == len(first)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_cached_chart_serves_another_origin_and_clip_box(
        tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    chart = tmp_path / "turku.geojson"
    shutil.copy(TURKU, chart)
    chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    lat, lon = (float(v) for v in ned_to_latlon(-600.0, -900.0, LAT0, LON0))
    around = np.array([[-250.0, -250.0], [250.0, 250.0]])
    monkeypatch.setenv(CACHE_ENV, "off")
    fresh = chart_land([chart], (lat, lon), around, 300.0)
    monkeypatch.setenv(CACHE_ENV, str(cache))
    _no_reading(monkeypatch)
    cached = chart_land([chart], (lat, lon), around, 300.0)
    assert _union(cached).symmetric_difference(_union(fresh)).area < 1e-3
    assert _union(cached).area > 1e4  # land in the window
    assert all((c.min(0) >= -550.0 - 1e-6).all() and (c.max(0) <= 550.0 + 1e-6).all()
               for c in cached)


def test_a_changed_chart_is_read_afresh(tmp_path: Path, cache: Path) -> None:
    chart = tmp_path / "c.geojson"
    doc = json.loads(TURKU.read_text())
    chart.write_text(json.dumps(doc))
    whole = chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    doc["features"] = doc["features"][:1]
    chart.write_text(json.dumps(doc))
    os.utime(chart, ns=(1, 1))  # a different mtime even on a coarse clock
    less = chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    assert _union(less).area < _union(whole).area
    assert len(list(cache.glob("*.npz"))) == 1  # the old entry replaced


def test_other_depth_rules_are_another_entry(tmp_path: Path, cache: Path) -> None:
    cell = tmp_path / "harbour.000"
    shutil.copy(CELL, cell)
    shallow = chart_land([cell], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    deep = chart_land([cell], (LAT0, LON0), np.zeros((1, 2)), 0.0, DepthRules(draft_m=1.5))
    assert _union(deep).area > _union(shallow).area + 3e4  # the 1-2 m area, 200 m square
    again = chart_land([cell], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    assert _union(again).symmetric_difference(_union(shallow)).area < 1e-3


def test_a_spoilt_entry_is_a_miss_and_off_writes_nothing(
        tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    chart = tmp_path / "turku.geojson"
    shutil.copy(TURKU, chart)
    first = chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    (entry,) = cache.glob("*.npz")
    entry.write_bytes(b"not an npz")
    assert len(chart_land([chart], (LAT0, LON0), np.zeros((1, 2)), 0.0)) == len(first)
    monkeypatch.setenv(CACHE_ENV, "off")
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(TURKU, other / "t.geojson")
    chart_land([other / "t.geojson"], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    assert len(list(cache.glob("*.npz"))) == 1
