"""The coastline suite's machinery on a tiny synthetic coast (no GSHHG data needed)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from usv_guidance.bench import coastline, report
from usv_guidance.bench.quality import Job, evaluate
from usv_guidance.config import load_config

HALF = 600.0  # the synthetic window's half width, m
CLEARANCE = 4.0


def _coast() -> list[Polygon]:
    """A headland from the west edge, a square island and a small skerry."""
    return [box(-HALF, -150.0, 50.0, 150.0), box(250.0, -100.0, 450.0, 100.0),
            Polygon([(-300.0, 350.0), (-250.0, 420.0), (-200.0, 360.0)])]


def test_sites_are_named_windows_of_a_few_to_twenty_km() -> None:
    names = [s.name for s in coastline.SITES]
    assert len(names) == len(set(names)) and 4 <= len(names) <= 6
    assert set(coastline.QUICK_SITES) <= set(names)
    for s in coastline.SITES:
        assert 1.0 <= 2 * s.half_km <= 20.0 and -90 <= s.lat <= 90 and -180 <= s.lon <= 180


def test_pairs_are_in_open_water_across_land_and_reproducible() -> None:
    land = _coast()
    obstacles = coastline.site_obstacles(land)
    pairs = coastline.choose_pairs(obstacles, HALF, 4, clearance_m=CLEARANCE, seed=3,
                                   clear_m=30.0)
    assert len(pairs) == 4
    union = shapely.union_all(land)
    for p in pairs:
        ends = shapely.points(np.vstack([p.start, p.goal]))
        assert (shapely.distance(union, ends) >= 30.0 - 1e-9).all()  # open water
        assert shapely.LineString([p.start, p.goal]).intersects(union)  # across land
        assert np.hypot(*(p.goal - p.start)) >= coastline.MIN_SPAN * 2 * HALF
        assert p.optimum.feasible and np.abs(p.optimum.path).max() <= HALF
        # The shortest path keeps the clearance from the land itself.
        assert shapely.distance(union, shapely.LineString(p.optimum.path)) >= CLEARANCE - 1e-6
    again = coastline.choose_pairs(obstacles, HALF, 4, clearance_m=CLEARANCE, seed=3,
                                   clear_m=30.0)
    assert all(np.array_equal(a.start, b.start) and np.array_equal(a.goal, b.goal)
               for a, b in zip(pairs, again, strict=True))
    other = coastline.choose_pairs(obstacles, HALF, 4, clearance_m=CLEARANCE, seed=4,
                                   clear_m=30.0)
    assert not np.array_equal(pairs[0].start, other[0].start)


def test_shortest_path_round_an_island_is_the_grown_hull() -> None:
    # Around one convex island the shortest path at clearance c runs along the hull of the
    # ends and the island grown by c: half the hull's perimeter minus nothing, by symmetry.
    island = box(-100.0, -100.0, 100.0, 100.0)
    obstacles = coastline.site_obstacles([island])
    s, g = np.array([-300.0, 0.0]), np.array([300.0, 0.0])
    from usv_guidance.planner.visibility import shortest_path

    opt = shortest_path(obstacles, s, g, clearance_m=CLEARANCE)
    hull = shapely.convex_hull(shapely.union_all([island.buffer(CLEARANCE, quad_segs=256),
                                                  shapely.points(s), shapely.points(g)]))
    exact = hull.length / 2
    assert opt.length == pytest.approx(exact, rel=2e-3)
    assert opt.length > 600.0  # it does go round


def test_ratio_is_the_planners_path_over_the_shortest() -> None:
    land = _coast()
    obstacles = coastline.site_obstacles(land)
    site = coastline.Site("synthetic", 0.0, 0.0, HALF / 1e3, "a test coast")
    pairs = coastline.choose_pairs(obstacles, HALF, 2, clearance_m=CLEARANCE, seed=1,
                                   clear_m=30.0)
    cfg = load_config().planner
    scs = coastline.site_scenarios(site, obstacles, pairs, cfg)
    assert [s.name for s in scs] == ["synthetic#0", "synthetic#1"]
    cases = [evaluate(Job("coastline", sc, "improved", cfg, 0, p.optimum.length)).to_dict()
             for sc, p in zip(scs, pairs, strict=True)]
    for c, p in zip(cases, pairs, strict=True):
        assert c["ratio"] == pytest.approx(c["path_length_m"] / p.optimum.length)
        assert c["ratio"] >= 1.0 - 1e-6  # nothing beats the shortest path at the margin
    s = coastline.summary(cases)
    assert s["cases"] == 2 and s["land_touched"] == sum(c["collisions"] > 0 for c in cases)
    ok = [c["ratio"] for c in cases if c["success"]]
    assert ok, "the improved planner reaches these goals round a few simple islands"
    assert s["ratio_median"] == pytest.approx(float(np.median(ok)))


def _part(ratio: float, reached: int, touched: int) -> dict:
    case = {"scenario": "x#0", "success": True, "ratio": ratio, "collisions": 0,
            "min_clearance_m": 3.5, "compute_s": 1.0, "escapes": 1, "optimal_length_m": 900.0,
            "path_length_m": 900.0 * ratio, "steps": 200, "search_s": [0.02, 0.25]}
    cases = [dict(case, success=k < reached, collisions=int(k < touched)) for k in range(4)]
    site = {"name": "x", "what": "a test site", "half_km": 1.0, "vertices": 10, "pieces": 1,
            "load_s": 0.1, "load_cpu_s": 0.1, "map_mb": 1.0, "peak_mb": 100.0,
            "pairs": [{"straight_m": 800.0}] * 4, "cases": cases}
    return {"coastline": {"data": {"clearance_m": 4.0, "clear_m": 50.0, "seed": 0,
                                   "sites": [site], "summary": coastline.summary(cases)}}}


def test_coastline_goal_met_and_missed() -> None:
    goal = next(g for g in report.goals(_part(1.04, 4, 0)) if g.name.startswith("coastline"))
    assert goal.met
    goal = next(g for g in report.goals(_part(1.10, 3, 1)) if g.name.startswith("coastline"))
    assert not goal.met and "1 not reached" in goal.gap and "1 touched land" in goal.gap
    assert "5.0 % over" in goal.gap


def test_coastline_section_renders(tmp_path: Path) -> None:
    bench = tmp_path / "bench"
    data = _part(1.04, 4, 0)["coastline"]["data"]
    report.save_part(bench, "coastline", data,
                     report.part_meta("coastline", "usv-guidance bench --suite coastline",
                                      0.0, False, tmp_path))
    text = report.write_report(tmp_path / "b.md", bench).read_text()
    assert "## Real coastlines" in text and "| x: a test site | 2 km | 10 |" in text
    assert "4/4 reached, 0 touched land, path ratio median 1.040" in text
    assert "Escape searches" in text and ": 8, median 135.0 ms" in text
    assert "max 250.0 ms; 4 over 100 ms" in text and "| 250 ms |" in text


def test_the_step_budget_grows_with_a_long_shortest_path() -> None:
    obstacles = coastline.site_obstacles(_coast())
    cfg = load_config().planner
    pair = coastline.choose_pairs(obstacles, HALF, 1, clearance_m=CLEARANCE, seed=1,
                                  clear_m=30.0)[0]
    assert coastline.site_scenarios(coastline.SITES[0], obstacles, [pair], cfg)[
        0].planner_overrides == {}  # a short pair keeps the configured budget
    long = coastline.Pair(pair.start, pair.goal, dataclasses.replace(
        pair.optimum, length=cfg.run.max_steps * cfg.step_m))  # as long as the whole budget
    over = coastline.site_scenarios(coastline.SITES[0], obstacles, [long], cfg)[
        0].planner_overrides
    assert over["run"]["max_steps"] == math.ceil(coastline.BUDGET * cfg.run.max_steps)


def test_load_times_loads_a_chart_in_fresh_processes(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import json

    import yaml

    from usv_guidance.bench import map_scale

    def tiny(tmp: Path, half_km: float) -> tuple[Path, Path, int]:
        ring = [[21.5, 60.2], [21.51, 60.2], [21.51, 60.21], [21.5, 60.2]]
        chart = tmp / "c.geojson"
        chart.write_text(json.dumps({"type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {},
             "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
        scen = tmp / "c.yaml"
        scen.write_text(yaml.safe_dump({"origin": {"lat": 60.2, "lon": 21.5},
                                        "charts": ["c.geojson"], "start": [-500.0, -500.0],
                                        "goal": [-500.0, -400.0], "chart_margin_m": 0}))
        return scen, chart, 3

    monkeypatch.setattr(map_scale, "write_chart", tiny)
    rows = map_scale.load_times(1.0, 2)
    assert [r["code"] for r in rows] == ["this", "this"]
    assert all(r["wall_s"] > 0 and r["cpu_s"] >= 0 and r["vertices"] == 3 for r in rows)
