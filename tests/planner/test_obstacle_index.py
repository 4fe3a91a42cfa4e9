"""Large maps: the bounding-circle screen answers as the full scan does.

``Obstacles.indexed`` switches on at INDEX_MIN_POLYGONS polygons; the same set queried with the
screen switched off (the threshold raised) is the reference.
"""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from usv_guidance.planner import obstacles as obstacles_mod
from usv_guidance.planner.obstacles import INDEX_MIN_POLYGONS, Obstacles
from usv_guidance.planner.potential import PointField, field_at
from usv_guidance.planner.settings import PlannerConfig
from usv_guidance.planner.tiles import pieces


def _islands(n: int, seed: int) -> Obstacles:
    rng = np.random.default_rng(seed)
    polys = []
    for c in rng.uniform(-2000, 2000, (n, 2)):
        k = int(rng.integers(3, 12))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(10, 80, k)
        polys.append(c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    return Obstacles.from_shapes([((0.0, 0.0), 30.0)], polys, )


@pytest.fixture
def full_scan(monkeypatch: pytest.MonkeyPatch):
    def run(fn):
        monkeypatch.setattr(obstacles_mod, "INDEX_MIN_POLYGONS", 10**9)
        try:
            return fn()
        finally:
            monkeypatch.setattr(obstacles_mod, "INDEX_MIN_POLYGONS", INDEX_MIN_POLYGONS)
    return run


def test_minima_and_near_distances_equal_the_full_scan(full_scan) -> None:
    obs = _islands(300, 1)
    assert obs.indexed
    rng = np.random.default_rng(2)
    p = rng.uniform(-2500, 2500, (400, 2))
    a, b = p[:200], p[200:] * 0.1 + p[:200]
    d, n = obs.nearest(p)
    d0, n0 = full_scan(lambda: obs.nearest(p))
    near = d0 <= obs.exact_within_m
    np.testing.assert_allclose(d[near], d0[near], rtol=0, atol=1e-9)
    np.testing.assert_allclose(n[near], n0[near], rtol=0, atol=1e-9)
    assert (d[~near] <= d0[~near] + 1e-9).all() and (d[~near] > obs.exact_within_m).all()
    np.testing.assert_allclose(obs.clearance(p), full_scan(lambda: obs.clearance(p)), atol=1e-9)
    np.testing.assert_array_equal(d.argmin(-1), d0.argmin(-1))
    np.testing.assert_allclose(obs.segment_clearance(a, b),
                               full_scan(lambda: obs.segment_clearance(a, b)), atol=1e-9)


def test_a_few_points_and_segments_go_through_the_grid_to_the_same_answer(full_scan) -> None:
    """One point or segment at a time (the mock's truth, the setpoint guard) is answered by
    a growing grid search; near the islands, in open water, far off the map, inside one."""
    obs = _islands(300, 7)
    rng = np.random.default_rng(8)
    p = np.vstack([rng.uniform(-2500, 2500, (150, 2)), rng.uniform(-40000, 40000, (20, 2)),
                   Polygon(obs.polygons[3]).representative_point().coords])
    q = p + rng.normal(0.0, 80.0, p.shape)
    q[:5] = p[:5] + rng.normal(0.0, 3000.0, (5, 2))  # long segments
    ref_c = full_scan(lambda: obs.clearance(p))
    ref_s = full_scan(lambda: obs.segment_clearance(p, q))
    got_c = np.array([obs.clearance(x) for x in p])
    got_s = np.array([obs.segment_clearance(x, y) for x, y in zip(p, q, strict=True)])
    np.testing.assert_allclose(got_c, ref_c, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got_s, ref_s, rtol=0, atol=1e-9)
    assert got_c[-1] < 0  # inside an island
    np.testing.assert_allclose(obs.clearance(p[:3]), ref_c[:3], rtol=0, atol=1e-9)


def test_point_field_on_a_large_map_matches_field_at() -> None:
    obs = _islands(300, 3)
    params = PlannerConfig().apf
    pf = PointField(obs)
    goal = np.array([1900.0, 1900.0])
    for q in np.random.default_rng(4).uniform(-2000, 2000, (200, 2)):
        u, f, clear = pf(q, goal, params, improved=True)
        u0, f0, c0 = field_at(q, goal, obs, params, improved=True)
        assert u == pytest.approx(float(u0), rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(f, f0, rtol=1e-12, atol=1e-9)
        assert clear <= float(c0) + 1e-9
        if float(c0) <= params.rho0_m:
            assert clear == pytest.approx(float(c0), abs=1e-9)


def test_point_field_along_a_track_matches_field_at() -> None:
    """Steps a few metres apart, as a planner takes them: the field keeps its grid answer and
    its prepared outlines from step to step, and must still answer as field_at does."""
    obs = _islands(300, 5)
    params = PlannerConfig().apf
    pf = PointField(obs)
    goal = np.array([1900.0, -1900.0])
    rng = np.random.default_rng(6)
    q = np.array([-1900.0, 1900.0])
    repelled = 0
    for _ in range(1500):
        u, f, clear = pf(q, goal, params, improved=True)
        u0, f0, c0 = field_at(q, goal, obs, params, improved=True)
        assert u == pytest.approx(float(u0), rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(f, f0, rtol=1e-12, atol=1e-9)
        if float(c0) <= params.rho0_m:
            repelled += 1
            assert clear == pytest.approx(float(c0), abs=1e-9)
        q = q + 5.0 * (goal - q) / np.hypot(*(goal - q)) + rng.normal(0.0, 3.0, 2)
    assert repelled > 100  # the track passed islands, not only open water


def test_pieces_cover_the_land_without_holes() -> None:
    outer = Point(0, 0).buffer(1000.0, quad_segs=200)  # 800 vertices
    lake = Point(200, 100).buffer(150.0, quad_segs=20)
    land = Polygon(outer.exterior.coords, [lake.exterior.coords])
    parts = pieces([land], max_vertices=64)
    assert all(len(p) <= 64 for p in parts)
    assert sum(Polygon(p).area for p in parts) == pytest.approx(land.area, rel=1e-9)
    obs = Obstacles(polygons=tuple(parts))
    inside = np.array([[-503.7, 11.3], [7.1, 900.3]])
    water = np.array([[200.0, 100.0], [1100.0, 0.0], [0.0, -1001.0]])
    assert obs.contains(inside).all()
    assert not obs.contains(water).any()


def test_grid_finds_every_polygon_within_reach() -> None:
    obs = _islands(300, 5)
    rng = np.random.default_rng(6)
    for q in rng.uniform(-2500, 2500, (100, 2)):
        found = set(obs.polygons_near(q, 60.0).tolist())
        d = obs.distance(q)[obs.n_circles:]
        assert set(np.flatnonzero(d <= 60.0).tolist()) <= found
