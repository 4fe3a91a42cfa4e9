"""The shared plane-geometry primitives against hand-worked cases."""

import math

import numpy as np
import pytest

from usv_guidance.planner.geometry import (
    PointOutlines,
    bearing_deg,
    crossings,
    inside_outline,
    outline_distance,
    outline_nearest,
    point_segment_distance,
    points_in_polygon,
    segment_segment_distance,
    self_intersects,
    signed_area2,
    wrap_180,
    wrap_pi,
)

SQUARE = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0]])
CUP = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 8.0], [2.0, 8.0], [2.0, 2.0],
                [10.0, 2.0], [10.0, 0.0]])


def test_points_in_polygon_square_and_concave_cup():
    pts = np.array([[5.0, 5.0], [11.0, 5.0], [-1.0, -1.0]])
    assert points_in_polygon(pts, SQUARE).tolist() == [True, False, False]
    # inside the cup's mouth is water, its arms are land
    assert points_in_polygon(np.array([[5.0, 5.0], [1.0, 5.0], [5.0, 9.0]]), CUP).tolist() == [
        False, True, True]


def test_points_in_polygon_keeps_leading_shape():
    grid = np.stack(np.meshgrid(np.linspace(-5, 15, 7), np.linspace(-4.5, 14.5, 5)), axis=-1)
    inside = points_in_polygon(grid, SQUARE)
    assert inside.shape == (5, 7)
    assert inside.sum() == int(((grid >= 0) & (grid <= 10)).all(-1).sum())


def test_point_segment_distance_interior_and_ends():
    a, b = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    pts = np.array([[5.0, 3.0], [-4.0, 3.0], [13.0, -4.0]])
    assert np.allclose(point_segment_distance(pts, a, b), [3.0, 5.0, 5.0])


def test_point_segment_distance_broadcasts_points_against_segments():
    # (E, 1, 2) segments against (K, 2) points -> (E, K), the visibility graph's layout
    a = np.array([[0.0, 0.0], [0.0, 0.0]])[:, None]
    b = np.array([[10.0, 0.0], [0.0, 10.0]])[:, None]
    pts = np.array([[5.0, 3.0], [-4.0, 3.0]])
    assert np.allclose(point_segment_distance(pts, a, b), [[3.0, 5.0], [5.0, 4.0]])


def _edges(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return poly, np.roll(poly, -1, axis=0)


def test_inside_outline_pairwise_and_packed_agree():
    a_sq, b_sq = _edges(SQUARE)
    a_cup, b_cup = _edges(CUP)
    # pad the square with zero-length edges to the cup's vertex count
    a_sq = np.vstack([a_sq, np.repeat(SQUARE[:1], 4, axis=0)])
    b_sq = np.vstack([b_sq, np.repeat(SQUARE[:1], 4, axis=0)])
    a, b = np.stack([a_sq, a_cup]), np.stack([b_sq, b_cup])  # (2, 8, 2)
    pts = np.array([[5.0, 5.0], [1.0, 5.0], [11.0, 5.0]])
    packed = crossings(pts, a, b)  # every point in every polygon
    assert packed.tolist() == [[True, False], [True, True], [False, False]]
    # pairwise: point i against polygon i
    assert inside_outline(pts[:2], a, b).tolist() == [True, True]


def test_outline_nearest_signed_distance_and_gradient_normal():
    a, b = _edges(SQUARE)
    pts = np.array([[5.0, 13.0], [5.0, 9.0], [-3.0, -4.0]])
    d, n = outline_nearest(pts, a, b)
    assert np.allclose(d, [3.0, -1.0, 5.0])
    # outward: away from the square outside, toward the nearest edge's outside inside
    assert np.allclose(n, [[0.0, 1.0], [0.0, 1.0], [-0.6, -0.8]])
    assert np.array_equal(outline_distance(pts, a, b), d)


def test_prepared_outlines_answer_one_point_as_outline_nearest_does_to_the_bit():
    a_sq, b_sq = _edges(SQUARE)
    a_cup, b_cup = _edges(CUP)
    a_sq = np.vstack([a_sq, np.repeat(SQUARE[:1], 4, axis=0)])  # padded, as a chart packs
    b_sq = np.vstack([b_sq, np.repeat(SQUARE[:1], 4, axis=0)])
    a, b = np.stack([a_sq, a_cup]), np.stack([b_sq, b_cup])
    po = PointOutlines(a, b)
    rng = np.random.default_rng(0)
    # inside, outside, on an edge, on a vertex (north there), in the cup's mouth
    pts = np.vstack([rng.uniform(-5.0, 15.0, (300, 2)), [[0.0, 5.0], [10.0, 10.0], [6.0, 5.0]]])
    for p in pts:
        d0, n0 = outline_nearest(p, a, b)
        d1, n1 = po.nearest(p)
        assert d1.tobytes() == d0.tobytes() and n1.tobytes() == n0.tobytes(), p


def test_signed_area2_orientation():
    assert signed_area2(SQUARE) == -200.0  # (n, e) listed clockwise in the (x=n, y=e) plane
    assert signed_area2(SQUARE[::-1]) == 200.0
    assert signed_area2(CUP) == -2 * (100.0 - 48.0)


def test_self_intersects_bow_tie_only():
    assert self_intersects(np.array([[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]]))
    assert not self_intersects(SQUARE)
    assert not self_intersects(CUP)
    assert not self_intersects(SQUARE[:3])  # a triangle has no non-adjacent edges


def test_segment_segment_distance_crossing_parallel_apart():
    a, b = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    assert segment_segment_distance(a, b, np.array([5.0, -1.0]), np.array([5.0, 1.0])) == 0.0
    assert np.isclose(segment_segment_distance(a, b, np.array([0.0, 2.0]),
                                               np.array([10.0, 2.0])), 2.0)
    assert np.isclose(segment_segment_distance(a, b, np.array([13.0, 4.0]),
                                               np.array([20.0, 4.0])), 5.0)


def test_bearing_is_the_compass_bearing_of_an_ne_vector_for_one_or_many() -> None:
    ne = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, -1.0], [0.0, 0.0]])
    assert bearing_deg(ne) == pytest.approx([0.0, 90.0, 180.0, 270.0, 315.0, 0.0])
    assert float(bearing_deg((-1.0, -1.0))) == pytest.approx(225.0)


@pytest.mark.parametrize(("deg", "want"), [(0.0, 0.0), (180.0, -180.0), (-180.0, -180.0),
                                           (190.0, -170.0), (-190.0, 170.0), (725.0, 5.0)])
def test_wrap_180_takes_degrees_into_a_half_turn_either_side(deg: float, want: float) -> None:
    assert wrap_180(deg) == pytest.approx(want)
    assert wrap_pi(math.radians(deg)) == pytest.approx(math.radians(want))


def test_the_wraps_take_floats_to_floats_and_arrays_to_arrays() -> None:
    assert isinstance(wrap_180(190.0), float) and isinstance(wrap_pi(4.0), float)
    assert wrap_180(np.array([350.0, -350.0])) == pytest.approx([-10.0, 10.0])
    assert wrap_pi(np.array([3 * math.pi / 2])) == pytest.approx([-math.pi / 2])
