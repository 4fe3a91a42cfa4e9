"""Plane geometry primitives shared by obstacles, visibility, potentials, fences and the mock SITL.

Points are ``(..., 2)`` arrays of metres in the local [north, east] frame; every function
broadcasts, so callers vectorise over points, edges and obstacles without Python loops.
This is the one home of these primitives: a second copy drifts (argument orders, tolerances).

Two ways of handing over polygons:

* one polygon as its vertices ``(V, 2)`` (not closed): :func:`points_in_polygon`,
  :func:`signed_area2`, :func:`self_intersects`;
* outlines as edge arrays ``a -> b`` of shape ``(..., M, 2)``, the edge axis second to last:
  :func:`inside_outline`, :func:`outline_nearest`, :func:`outline_distance`. A point ``(..., 2)``
  is set against the edges ``a[..., :, :]`` it broadcasts with, so ``p[:, None, :]`` against
  packed polygons ``(Q, M, 2)`` answers for every (point, polygon) pair and ``p`` against
  ``(P, M, 2)`` answers pairwise. Zero-length padding edges never straddle and are never
  nearer than a real edge's end, so polygons of different vertex counts pack.

Distances go point first: ``point_segment_distance(p, a, b)``.

Bearings are compass bearings of [n, e] vectors (0 north, 90 east): :func:`bearing_deg`;
differences of angles come back to a half turn either side by :func:`wrap_180` (degrees) and
:func:`wrap_pi` (radians). Both work on floats and on arrays alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "EPS",
    "cross",
    "unit",
    "crossings",
    "inside_outline",
    "points_in_polygon",
    "point_segment_distance",
    "segment_segment_distance",
    "outline_nearest",
    "outline_distance",
    "PointOutlines",
    "signed_area2",
    "self_intersects",
    "bearing_deg",
    "wrap_180",
    "wrap_pi",
]

EPS = 1e-12
_TWO_PI = 2.0 * np.pi


def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z of the 2-D cross product u x v (broadcast)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def unit(v: np.ndarray, norm: np.ndarray) -> np.ndarray:
    """v / |v|, with an arbitrary fixed direction (north) where |v| is zero."""
    safe = np.where(norm > EPS, norm, 1.0)[..., None]
    u = v / safe
    return np.where((norm > EPS)[..., None], u, np.array([1.0, 0.0]))


def inside_outline(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon: p (..., 2) against the closed outline of edges a -> b.

    The edges lie along the second-to-last axis of a and b; p broadcasts with a[..., 0, :].
    """
    py = p[..., None, 1]
    px = p[..., None, 0]
    ay, by = a[..., 1], b[..., 1]
    straddle = (ay > py) != (by > py)
    denom = np.where(by != ay, by - ay, 1.0)
    xcross = a[..., 0] + (py - ay) * (b[..., 0] - a[..., 0]) / denom
    return (straddle & (px < xcross)).sum(-1) % 2 == 1


def crossings(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., Q) even-odd test of every point p (..., 2) in every packed polygon a -> b (Q, M, 2)."""
    return inside_outline(p[..., None, :], a, b)


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(...,) True where a point is inside the simple polygon (V, 2), by the even-odd rule."""
    poly = np.asarray(polygon, dtype=float)
    a = poly[None]
    b = np.roll(poly, -1, axis=0)[None]
    return crossings(np.asarray(points, dtype=float), a, b)[..., 0]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments a -> b (all broadcast over the leading axes)."""
    # Component-wise: no (..., 2) temporaries for the broadcast product of points and segments.
    ax, ay = a[..., 0], a[..., 1]
    abx, aby = b[..., 0] - ax, b[..., 1] - ay
    px, py = p[..., 0], p[..., 1]
    len2 = np.maximum(abx * abx + aby * aby, EPS)
    t = np.clip(((px - ax) * abx + (py - ay) * aby) / len2, 0.0, 1.0)
    dx = px - (ax + t * abx)
    dy = py - (ay + t * aby)
    return np.sqrt(dx * dx + dy * dy)


def segment_segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray,
                             d: np.ndarray) -> np.ndarray:
    """Distance between segments ab and cd (broadcast), 0 when they intersect."""
    r = b - a
    s = d - c
    denom = cross(r, s)
    qp = c - a
    ok = np.abs(denom) > EPS
    safe = np.where(ok, denom, 1.0)
    t = cross(qp, s) / safe
    u = cross(qp, r) / safe
    hit = ok & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    dist = np.minimum(
        np.minimum(point_segment_distance(a, c, d), point_segment_distance(b, c, d)),
        np.minimum(point_segment_distance(c, a, b), point_segment_distance(d, a, b)),
    )
    return np.where(hit, 0.0, dist)


def _dot2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(u * v).sum(-1) over a last axis of 2, to the bit, in two operations."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]


def _to_edges(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per edge, the vector from its nearest point to p (..., M, 2) and its square length."""
    ab = b - a
    len2 = np.maximum(_dot2(ab, ab), EPS)
    q = p[..., None, :]
    t = np.clip(_dot2(q - a, ab) / len2, 0.0, 1.0)
    diff = q - (a + t[..., None] * ab)
    return diff, _dot2(diff, diff)


def outline_nearest(p: np.ndarray, a: np.ndarray, b: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (...,) and outward unit normal (..., 2) of p to the outline a -> b.

    Negative inside (even-odd); the normal points from the nearest boundary point toward p
    outside and away from it inside, i.e. it is the gradient of the signed distance.
    """
    diff, d2 = _to_edges(p, a, b)
    # The nearest edge of each outline by flat indexing (take_along_axis costs more than the
    # arithmetic for the one point of a planner step).
    m = d2.shape[-1]
    flat = d2.reshape(-1, m)
    rows = np.arange(len(flat))
    k = flat.argmin(axis=-1)
    best = diff.reshape(-1, m, 2)[rows, k].reshape(*d2.shape[:-1], 2)
    dist = np.sqrt(flat[rows, k]).reshape(d2.shape[:-1])
    inside = inside_outline(p, a, b)
    normal = unit(best, dist) * np.where(inside, -1.0, 1.0)[..., None]
    return np.where(inside, -dist, dist), normal


class PointOutlines:
    """Outlines a -> b (n, M, 2) prepared for many one-point queries (a planner's steps).

    :func:`outline_nearest` of one point costs some 25 numpy operations on small arrays, most
    of it fixed cost: this keeps what depends on the edges alone (per-axis coordinates, edge
    vectors, squared lengths, the crossing test's denominators) and answers with about half
    the operations, each the same arithmetic in the same order, so to the bit the same.
    """

    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.ax, self.ay = a[..., 0].copy(), a[..., 1].copy()
        self.by = b[..., 1].copy()
        self.abx, self.aby = b[..., 0] - self.ax, self.by - self.ay
        self.len2 = np.maximum(self.abx * self.abx + self.aby * self.aby, EPS)
        self.denom = np.where(self.aby != 0.0, self.aby, 1.0)
        self.rows = np.arange(len(self.ax))

    def nearest(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`outline_nearest` of the point p (2,): distance (n,), normal (n, 2)."""
        px, py = float(p[0]), float(p[1])
        rx, ry = px - self.ax, py - self.ay
        # min(max()) is np.clip's result without its dispatch (a third of its cost here).
        t = np.minimum(np.maximum((rx * self.abx + ry * self.aby) / self.len2, 0.0), 1.0)
        dx = px - (self.ax + t * self.abx)
        dy = py - (self.ay + t * self.aby)
        d2 = dx * dx + dy * dy
        rows, k = self.rows, d2.argmin(axis=-1)
        dist = np.sqrt(d2[rows, k])
        # Even-odd: the parity of the crossings, in one reduction.
        inside = np.logical_xor.reduce(
            ((self.ay > py) != (self.by > py)) & (px < self.ax + ry * self.abx / self.denom),
            axis=-1)
        ok = dist > EPS  # unit(): north where the point is on the outline
        safe = np.where(ok, dist, 1.0)
        sign = np.where(inside, -1.0, 1.0)
        normal = np.empty((len(rows), 2))
        normal[:, 0] = np.where(ok, dx[rows, k] / safe, 1.0) * sign
        normal[:, 1] = np.where(ok, dy[rows, k] / safe, 0.0) * sign
        return dist * sign, normal


def outline_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...,) signed distance of p to the outline a -> b, negative inside (no normal)."""
    dist = np.sqrt(_to_edges(p, a, b)[1].min(axis=-1))
    return np.where(inside_outline(p, a, b), -dist, dist)


def signed_area2(polygon: np.ndarray) -> float:
    """Twice the signed area of the polygon (V, 2): positive counter-clockwise in (x=n, y=e)."""
    p = np.asarray(polygon, dtype=float)
    return float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def self_intersects(polygon: np.ndarray) -> bool:
    """True when two non-adjacent edges of the closed polygon (V, 2) properly cross."""
    a = np.asarray(polygon, dtype=float)
    b = np.roll(a, -1, axis=0)
    m = len(a)
    i, j = np.triu_indices(m, k=2)
    keep = ~((i == 0) & (j == m - 1))  # first and last edges share a vertex
    i, j = i[keep], j[keep]
    if not len(i):
        return False
    ri, rj = b[i] - a[i], b[j] - a[j]
    o1 = np.sign(cross(ri, a[j] - a[i]))
    o2 = np.sign(cross(ri, b[j] - a[i]))
    o3 = np.sign(cross(rj, a[i] - a[j]))
    o4 = np.sign(cross(rj, b[i] - a[j]))
    return bool(((o1 * o2 < 0) & (o3 * o4 < 0)).any())


# ---------------------------------------------------------------------- bearings and angles
def bearing_deg(v: Any) -> np.ndarray:
    """(...,) compass bearing in [0, 360) degrees of [n, e] vectors (..., 2); 0 for a zero
    vector."""
    v = np.asarray(v, dtype=float)
    return np.degrees(np.arctan2(v[..., 1], v[..., 0])) % 360.0


def wrap_180(deg: Any) -> Any:
    """An angle (float or array) in degrees, taken into [-180, 180)."""
    return (deg + 180.0) % 360.0 - 180.0


def wrap_pi(rad: Any) -> Any:
    """An angle (float or array) in radians, taken into [-pi, pi)."""
    return (rad + np.pi) % _TWO_PI - np.pi
