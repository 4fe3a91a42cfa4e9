"""The core visibility graph: lazy A* with ellipse growth and a cached graph per obstacle set.

The hand-worked optima (circle detours, polygons, extremitypathfinder cross-check) are in
tests/bench/test_optimal.py; here: the search machinery that makes a query cheap.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_guidance.bench.suites import random_field
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.visibility import VisibilityGraph, segments_clear, shortest_path


def _wall() -> Obstacles:
    """A thin wall across the start-goal line, 600 m long: the detour is ~3 x the straight line,
    far outside the first search ellipse (1.2 x)."""
    return Obstacles(polygons=(np.array([[-1.0, -300.0], [1.0, -300.0], [1.0, 300.0],
                                         [-1.0, 300.0]]),))


def test_detour_beyond_the_first_ellipse_is_exact() -> None:
    res = shortest_path(_wall(), (-100.0, 0.0), (100.0, 0.0))
    exact = 2.0 * math.hypot(99.0, 300.0) + 2.0  # over a corner, along the end, down
    assert res.length == pytest.approx(exact, abs=1e-3)
    assert res.length > 1.2 * 200.0 * 2


def test_cached_graph_answers_like_a_fresh_one() -> None:
    """Many queries on one graph (its edge cache growing) equal one-shot queries, bit for bit."""
    sc = random_field(7)
    graph = VisibilityGraph(sc.obstacles, 8.0, sides=8)
    rng = np.random.default_rng(0)
    starts = rng.uniform(0.0, 900.0, size=(12, 2))
    starts = starts[sc.obstacles.clearance(starts) > 10.0]
    for s in starts:
        cached = graph.shortest_path(s, sc.goal)
        fresh = shortest_path(sc.obstacles, s, sc.goal, clearance_m=8.0, sides=8)
        assert cached.length == fresh.length
        np.testing.assert_array_equal(cached.path, fresh.path)


def test_path_keeps_the_clearance() -> None:
    sc = random_field(3)
    res = shortest_path(sc.obstacles, sc.start, sc.goal, clearance_m=5.0, sides=16)
    assert res.feasible
    clear = sc.obstacles.segment_clearance(res.path[:-1], res.path[1:])
    assert clear.min() >= 5.0 - 1e-6


def test_enclosed_goal_is_infeasible_and_the_bound_stops_early() -> None:
    ring = [((100.0 * math.cos(a), 100.0 * math.sin(a)), 20.0)
            for a in np.linspace(0.0, 2 * math.pi, 24, endpoint=False)]
    obs = Obstacles.from_shapes(ring)
    full = shortest_path(obs, (300.0, 0.0), (0.0, 0.0), clearance_m=2.0, sides=8)
    assert not full.feasible
    capped = shortest_path(obs, (300.0, 0.0), (0.0, 0.0), clearance_m=2.0, sides=8,
                           max_expansions=5)
    assert not capped.feasible and capped.edges < full.edges


def test_segments_clear_agrees_with_segment_clearance() -> None:
    sc = random_field(11)  # circles and polygons
    rng = np.random.default_rng(2)
    a = rng.uniform(0.0, 900.0, size=(600, 2))
    b = a + rng.uniform(-150.0, 150.0, size=(600, 2))
    ok = (sc.obstacles.clearance(a) > 0) & (sc.obstacles.clearance(b) > 0)
    a, b = a[ok], b[ok]
    for need in (0.0, 2.0, 8.0):
        clear = sc.obstacles.segment_clearance(a, b)
        decided = np.abs(clear - need) > 1e-6
        got = segments_clear(sc.obstacles, a, b, need)
        np.testing.assert_array_equal(got[decided], (clear >= need)[decided])
        assert got.any() and (~got).any()


@pytest.mark.parametrize("clearance", [0.5, 4.0, 12.0])
def test_the_shapely_bands_decide_only_what_the_exact_test_would(clearance: float) -> None:
    """Node-to-node edges decided by the prepared buffers (blocked: meets the inner band;
    free: misses the outer) get the exact segment test's verdict, grazing ones and large
    circles (whose chords cut deepest) included; the rest are left to the exact test."""
    rng = np.random.default_rng(3)
    square = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 40.0], [0.0, 40.0]])
    obs = Obstacles(np.array([[300.0, 300.0], [-200.0, 150.0]]), np.array([180.0, 25.0]),
                    (square, square[:, ::-1] * 1.5 + [-150.0, -250.0]))
    graph = VisibilityGraph(obs, clearance)
    a = rng.uniform(-600.0, 600.0, (4000, 2))
    b = rng.uniform(-600.0, 600.0, (4000, 2))
    # grazing: segments tangent to the big circle at about the clearance, either side of it
    t = rng.uniform(0.0, 2 * math.pi, 600)
    r = 180.0 + clearance + rng.uniform(-0.05, 0.05, 600)
    foot = obs.centers[0] + r[:, None] * np.c_[np.cos(t), np.sin(t)]
    along = np.c_[-np.sin(t), np.cos(t)] * 40.0
    a, b = np.vstack([a, foot - along]), np.vstack([b, foot + along])
    ends_clear = (obs.clearance(a) >= clearance) & (obs.clearance(b) >= clearance)
    a, b = a[ends_clear], b[ends_clear]  # as nodes are
    exact = segments_clear(obs, a, b, clearance)
    ok, sure = np.array([graph._sure(a[i], b[i:i + 1]) for i in range(len(a))])[:, :, 0].T
    assert (ok[sure] == exact[sure]).all()
    assert sure.mean() > 0.8  # most (the grazing ones, an eighth, are meant to be left)
    # The tree-screened exact test, and bands then exact test as a search runs them.
    np.testing.assert_array_equal(graph._exact(a, b), exact)
    np.testing.assert_array_equal(graph._free(a, b, graph.clearance, None), exact)


def test_planners_on_one_chart_share_its_graph_across_threads() -> None:
    """One graph per obstacle set and clearance; queries from several threads at once answer
    as one-shot queries do (each holds the graph's lock while its caches grow)."""
    import threading

    sc = random_field(11)
    graph = VisibilityGraph.shared(sc.obstacles, 8.0, sides=8)
    assert VisibilityGraph.shared(sc.obstacles, 8.0, sides=8) is graph
    assert VisibilityGraph.shared(sc.obstacles, 5.0, sides=8) is not graph
    rng = np.random.default_rng(1)
    starts = rng.uniform(0.0, 900.0, size=(24, 2))
    starts = starts[sc.obstacles.clearance(starts) > 10.0]
    got: dict[int, float] = {}

    def query(k: int) -> None:
        got[k] = graph.shortest_path(starts[k], sc.goal).length

    threads = [threading.Thread(target=query, args=(k,)) for k in range(len(starts))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k, s in enumerate(starts):
        assert got[k] == shortest_path(sc.obstacles, s, sc.goal, clearance_m=8.0,
                                       sides=8).length
