"""Obstacle geometry: circles and simple polygons, vectorised over points and obstacles.

Coordinates are metres in the local [north, east] frame. Every query takes points of shape
``(..., 2)`` and answers for all obstacles at once; there is no Python loop over obstacles or
points. Distances are taken to the obstacle *boundary* (the paper's rho_o, see
``docs/algorithm.md`` and the planner's Eq. (3)), signed: negative inside.

A circle of radius 0 is the paper's point obstacle. Polygons are padded to a common vertex
count with zero-length edges, which change neither the distance nor the crossing count.

Large maps (charts: more than ``INDEX_MIN_POLYGONS`` polygons, which :mod:`.tiles` makes of a
coastline by splitting it into pieces of a few hundred vertices) are answered through their
bounding circles instead of by scanning every edge: for each query, only the polygons whose
bounding circle comes within ``max(exact_within_m, the nearest upper bound)`` are computed
edge by edge. Minima (clearance, segment clearance, containment) stay exact, as does every
per-obstacle distance up to ``exact_within_m``; a polygon beyond both is reported at its
bounding-circle distance, a lower bound that is itself beyond them, with the normal pointing
away from its centre. Small maps (every scenario of circles and drawn polygons) are computed
exactly as before.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .geometry import outline_nearest, point_segment_distance, segment_segment_distance, unit

__all__ = ["Obstacles", "INDEX_MIN_POLYGONS", "EXACT_WITHIN_M"]

# Below this many polygons a full scan is cheaper than screening (and is bit for bit what every
# plan on the shipped scenarios was made with).
INDEX_MIN_POLYGONS = 64
# Per-obstacle distances are exact up to here on large maps: well beyond any repulsion range
# (rho0) or trap reading the planner is configured with.
EXACT_WITHIN_M = 1000.0
_CHUNK = 128  # query points per pass on large maps: (N, Q) temporaries stay a few MB
# Small maps scan every edge; past this many (segment, edge) pairs a query goes in slices
# (a 3,000-step path against 35 pieces of 126 edges made 1.3 GB of temporaries at once).
_SCAN_ELEMENTS = 1 << 18
# Up to this many points (or segments) a chart answers clearance queries one by one through the
# grid; more go through the bounding-circle screen at once.
_FEW = 4
_GROW_CELLS = 16  # the grid search's widest reach, in cells (33 x 33 cells read)


def _pack(polys: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Polygon edges packed (Q, Mmax, 2) from a to b, padded with zero-length edges at the
    first vertex, and each polygon's bounding circle (centroid of the vertices, radius)."""
    q = len(polys)
    m = np.array([len(p) for p in polys], dtype=int)
    mmax = int(m.max()) if q else 0
    a = np.zeros((q, mmax, 2))
    b = np.zeros((q, mmax, 2))
    if not q:
        return a, b, np.zeros((0, 2)), np.zeros(0)
    flat = np.concatenate(polys)
    pid = np.repeat(np.arange(q), m)
    start = np.concatenate([[0], np.cumsum(m)[:-1]])
    loc = np.arange(len(flat)) - start[pid]
    nxt = np.where(loc == m[pid] - 1, start[pid], np.arange(len(flat)) + 1)
    a[:] = flat[start][:, None, :]  # padding: zero-length edges at the first vertex
    b[:] = a
    a[pid, loc] = flat
    b[pid, loc] = flat[nxt]
    if q < INDEX_MIN_POLYGONS:  # numpy's mean: the same bits every small map was made with
        ref = np.array([p.mean(axis=0) for p in polys])
    else:  # a chart: one pass over every vertex
        ref = np.add.reduceat(flat, start, axis=0) / m[:, None]
    size = np.maximum.reduceat(np.linalg.norm(flat - ref[pid], axis=1), start)
    return a, b, ref, size


@dataclass(frozen=True, eq=False)
class Obstacles:
    """A set of C circles and Q simple polygons; K = C + Q obstacles in that order.

    Parameters
    ----------
    centers : (C, 2) float, circle centres [n, e] in metres.
    radii : (C,) float, circle radii in metres (>= 0).
    polygons : tuple of (M_i, 2) float arrays, polygon vertices in order (not closed).
    """

    centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    polygons: tuple[np.ndarray, ...] = ()
    exact_within_m: float = EXACT_WITHIN_M
    # Packed polygon edges (Q, Mmax, 2) start and end points, built once.
    _a: np.ndarray = field(init=False, repr=False)
    _b: np.ndarray = field(init=False, repr=False)
    _pref: np.ndarray = field(init=False, repr=False)
    _psize: np.ndarray = field(init=False, repr=False)
    _m: np.ndarray = field(init=False, repr=False)  # (Q,) vertex count of each polygon

    def __post_init__(self) -> None:
        centers = np.asarray(self.centers, dtype=float).reshape(-1, 2)
        radii = np.asarray(self.radii, dtype=float).reshape(-1)
        if centers.shape[0] != radii.shape[0]:
            raise ValueError("centers and radii must have the same length")
        polys = tuple(np.asarray(p, dtype=float).reshape(-1, 2) for p in self.polygons)
        for arr in (centers, radii, *polys):
            arr.setflags(write=False)
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "polygons", polys)
        a, b, ref, size = _pack(polys)
        m = np.array([len(p) for p in polys], dtype=np.intp)
        for name, arr in (("_a", a), ("_b", b), ("_pref", ref), ("_psize", size), ("_m", m)):
            object.__setattr__(self, name, arr)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_shapes(
        cls,
        circles: Sequence[tuple[Sequence[float], float]] = (),
        polygons: Sequence[Sequence[Sequence[float]]] = (),
    ) -> Obstacles:
        """Build from ``[(center, radius), ...]`` and ``[[[n, e], ...], ...]``."""
        centers = np.array([c for c, _ in circles], dtype=float).reshape(-1, 2)
        radii = np.array([r for _, r in circles], dtype=float).reshape(-1)
        return cls(centers, radii, tuple(np.asarray(p, dtype=float) for p in polygons))

    @property
    def n_circles(self) -> int:
        return int(self.radii.shape[0])

    @property
    def n_polygons(self) -> int:
        return len(self.polygons)

    def __len__(self) -> int:
        return self.n_circles + self.n_polygons

    def merged(self, other: Obstacles) -> Obstacles:
        """Both sets in one (circles first, then polygons, each in order)."""
        return Obstacles(
            np.vstack([self.centers, other.centers]),
            np.concatenate([self.radii, other.radii]),
            self.polygons + other.polygons,
            min(self.exact_within_m, other.exact_within_m),
        )

    def shifted(self, d: np.ndarray) -> Obstacles:
        """The same obstacles moved by d (2,) metres."""
        d = np.asarray(d, dtype=float).reshape(2)
        return Obstacles(self.centers + d, self.radii, tuple(p + d for p in self.polygons),
                         self.exact_within_m)

    def reference_points(self) -> np.ndarray:
        """(K, 2) one representative point per obstacle: circle centre or polygon centroid."""
        return np.vstack([self.centers, self._pref])

    def size(self) -> np.ndarray:
        """(K,) a characteristic radius: circle radius, or the polygon's max vertex distance."""
        return np.concatenate([self.radii, self._psize])

    # ------------------------------------------------------------------ queries
    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed boundary distance and outward unit normal to every obstacle.

        Parameters
        ----------
        points : (..., 2) float.

        Returns
        -------
        dist : (..., K) signed distance to each obstacle's boundary, m (negative inside).
        normal : (..., K, 2) unit vector pointing away from the obstacle: from the nearest
            boundary point toward the point when outside (the gradient of ``dist``).
        """
        p = np.asarray(points, dtype=float)
        dc, nc = self._circles(p)
        dp, np_ = self._polys(p)
        return np.concatenate([dc, dp], axis=-1), np.concatenate([nc, np_], axis=-2)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(..., K) signed distance of each point to each obstacle boundary."""
        return self.nearest(points)[0]

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """(...,) signed distance to the nearest obstacle; +inf when there is none."""
        p = np.asarray(points, dtype=float)
        if self.indexed and p.size <= 2 * _FEW:
            flat = p.reshape(-1, 2)
            return np.array([self._clearance_near(q) for q in flat]).reshape(p.shape[:-1])
        d = self.distance(p)
        if d.shape[-1] == 0:
            return np.full(d.shape[:-1], np.inf)
        return d.min(axis=-1)

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(...,) True where a point is inside an obstacle grown by ``margin`` metres."""
        return self.clearance(points) < margin

    def segment_clearance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(...,) distance from each segment a->b to the nearest obstacle; <= 0 when it enters one.

        Parameters
        ----------
        a, b : (..., 2) segment end points.
        """
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        shape = np.broadcast_shapes(a.shape, b.shape)[:-1]
        out = np.full(shape, np.inf)
        if self.n_circles:
            # Closest point of each segment to each circle centre.
            d = point_segment_distance(self.centers, a[..., None, :], b[..., None, :])
            out = np.minimum(out, (d - self.radii).min(axis=-1))
        if self.indexed and math.prod(shape) <= _FEW:
            fa = np.broadcast_to(a, shape + (2,)).reshape(-1, 2)
            fb = np.broadcast_to(b, shape + (2,)).reshape(-1, 2)
            near = [self._segment_near(x, y) for x, y in zip(fa, fb, strict=True)]
            out = np.minimum(out, np.array(near).reshape(shape))
        elif self.indexed:
            out = np.minimum(out, self._segments_indexed(a, b, shape))
        elif self.n_polygons and math.prod(shape) * self._a.shape[0] * self._a.shape[1] > (
                _SCAN_ELEMENTS):
            # Many segments (a whole path) against every edge: in slices, so the (N, Q, M)
            # temporaries stay small; each segment's answer is the same as in one pass.
            fa = np.broadcast_to(a, shape + (2,)).reshape(-1, 2)
            fb = np.broadcast_to(b, shape + (2,)).reshape(-1, 2)
            n = max(1, _SCAN_ELEMENTS // (self._a.shape[0] * self._a.shape[1]))
            part = np.concatenate([self.segment_clearance(fa[i:i + n], fb[i:i + n])
                                   for i in range(0, len(fa), n)])
            out = np.minimum(out, part.reshape(shape))
        elif self.n_polygons:
            # Segment-edge distance (0 when they cross); a segment wholly inside has its
            # end point inside, which the signed point distance catches.
            sa = a[..., None, None, :]
            sb = b[..., None, None, :]
            d = segment_segment_distance(sa, sb, self._a, self._b).min(axis=-1)
            inside = np.minimum(self._polys(a)[0], self._polys(b)[0])
            d = np.where(inside < 0, inside, d)
            out = np.minimum(out, d.min(axis=-1))
        return out

    def segment_hits(self, a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(...,) True where the segment a->b comes within ``margin`` of an obstacle."""
        return self.segment_clearance(a, b) <= margin

    def edges(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The packed edges a -> b (len(k), M, 2) of polygons ``k``, cut after the last real
        edge of the largest of them. A chart pads every piece to its largest (128 vertices)
        while most have a dozen: the padding is zero-length edges that change no answer, so
        leaving it out is exact and a query near the coast does a tenth of the arithmetic."""
        m = max(int(self._m[k].max()), 1) if len(k) else 1
        return self._a[k, :m], self._b[k, :m]

    @property
    def indexed(self) -> bool:
        """True when polygon queries are screened by bounding circles (a large map)."""
        return self.n_polygons >= INDEX_MIN_POLYGONS

    def polygons_near(self, q: np.ndarray, reach: float) -> np.ndarray:
        """Indices (into ``polygons``) of every polygon whose bounding box comes within
        ``reach`` of the point q (2,), and maybe a few more: a uniform grid lookup, so its
        cost does not grow with the map."""
        grid = self._grid()
        cell = grid["cell"]
        lo = np.floor((q - reach - grid["origin"]) / cell).astype(int)
        hi = np.floor((q + reach - grid["origin"]) / cell).astype(int)
        cells, members = grid["cells"], grid["members"]
        found = [members[slice(*cells[k])] for i in range(lo[0], hi[0] + 1)
                 for j in range(lo[1], hi[1] + 1) if (k := (i, j)) in cells]
        if not found:
            return np.zeros(0, dtype=int)
        return found[0] if len(found) == 1 else np.unique(np.concatenate(found))

    def _grid(self) -> dict:
        """Polygon indices per grid cell (built on first use): cells about twice the median
        polygon, so a lookup within rho0 reads a handful of cells. Built with numpy (every
        (polygon, cell) pair at once, sorted by cell); the dict only maps a cell to its run."""
        grid = self.__dict__.get("_grid_cache")
        if grid is not None:
            return grid
        lo = self._pref - self._psize[:, None]
        hi = self._pref + self._psize[:, None]
        origin = lo.min(axis=0) if len(lo) else np.zeros(2)
        cell = max(2.0 * float(np.median(self._psize)) if len(lo) else 1.0, 1.0)
        i0 = np.floor((lo - origin) / cell).astype(np.int64)
        span = np.floor((hi - origin) / cell).astype(np.int64) - i0 + 1  # cells per axis
        count = span[:, 0] * span[:, 1]
        poly = np.repeat(np.arange(len(lo)), count)
        # Each (polygon, cell) pair: its rank k among the polygon's cells -> (row, column).
        k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        row = i0[poly, 0] + k // span[poly, 1]
        col = i0[poly, 1] + k % span[poly, 1]
        order = np.lexsort((poly, col, row))  # by cell, and within a cell by polygon
        row, col, members = row[order], col[order], poly[order]
        first = np.flatnonzero(np.r_[True, (row[1:] != row[:-1]) | (col[1:] != col[:-1])])
        # Each occupied cell -> (start, end) of its run in ``members``.
        ends = np.r_[first[1:], len(members)].tolist()
        cells = dict(zip(zip(row[first].tolist(), col[first].tolist(), strict=True),
                         zip(first.tolist(), ends, strict=True), strict=True))
        extent = (hi.max(axis=0) - origin) if len(lo) else np.zeros(2)
        grid = {"origin": origin, "cell": cell, "cells": cells, "members": members,
                "extent": extent}
        object.__setattr__(self, "_grid_cache", grid)
        return grid

    # ------------------------------------------------------------------ helpers
    def _clearance_near(self, q: np.ndarray) -> float:
        """``clearance`` of one point on a chart, through the grid: the polygons within a
        growing reach, measured exactly, until the nearest lies within the reach (what lies
        beyond is farther). The bounding-circle screen reads every piece (3 ms a point on a
        107k-vertex chart; the mock SITL's truth asks every tick)."""
        best = math.inf
        if self.n_circles:
            best = float((np.linalg.norm(q - self.centers, axis=-1) - self.radii).min())
        def exact(k: np.ndarray) -> float:
            k = k[self._candidates(np.linalg.norm(q - self._pref[k], axis=-1), -np.inf, k)]
            return float(outline_nearest(q, *self.edges(k))[0].min())

        got = self._grow(q, 0.0, best, exact)
        return float(self.distance(q).min()) if got is None else got

    def _segment_near(self, a: np.ndarray, b: np.ndarray) -> float:
        """``segment_clearance`` of one segment on a chart, through the grid as
        :meth:`_clearance_near` (about its midpoint, the reach less half its length)."""
        best = math.inf
        if self.n_circles:
            best = float((point_segment_distance(self.centers, a, b) - self.radii).min())

        def exact(k: np.ndarray) -> float:
            k = k[self._candidates(point_segment_distance(self._pref[k], a, b), -np.inf, k)]
            return float(self._to_pieces(np.broadcast_to(a, (len(k), 2)),
                                         np.broadcast_to(b, (len(k), 2)), k).min())

        got = self._grow((a + b) / 2.0, float(np.hypot(*(b - a))) / 2.0, best, exact)
        return float(self._segments_indexed(a, b, ())) if got is None else got

    def _grow(self, q: np.ndarray, half: float, best: float,
              exact: Callable[[np.ndarray], float]) -> float | None:
        """min(best, the polygons' exact distance) from ``exact(indices)``: polygons within
        ``reach`` of q are asked, reach growing until the least found lies within
        ``reach - half`` (every polygon not found is farther), or cannot beat ``best``.
        None far from every polygon (a reach of more than ``_GROW_CELLS`` cells: the grid
        lookup would read thousands of cells), where the caller takes the screen."""
        grid = self._grid()
        lo, hi = grid["origin"], grid["origin"] + grid["extent"]
        span = float(np.hypot(*np.maximum(np.abs(q - lo), np.abs(q - hi))))  # reaches all
        reach = grid["cell"] + half
        while True:
            k = self.polygons_near(q, reach)
            m = exact(k) if len(k) else math.inf
            if m <= reach - half or reach - half >= best or reach >= span:
                return min(best, m)
            reach = min(max(m + half, 2.0 * reach), span)
            if reach > _GROW_CELLS * grid["cell"] + half:
                return None

    def _candidates(self, centre_dist: np.ndarray, floor: float,
                    which: np.ndarray | None = None) -> np.ndarray:
        """(N, Q) the (query, polygon) pairs to compute exactly, from centre distances (N, Q)
        (or of the polygons ``which`` only, along the last axis).

        A polygon's boundary lies within its bounding circle, so its distance is between
        centre_dist - size and centre_dist + size; the pairs whose lower bound reaches the
        nearest upper bound (or ``floor``) are the only ones that can set a minimum or come
        within ``floor``.
        """
        size = self._psize if which is None else self._psize[which]
        lower = centre_dist - size
        cut = np.maximum((centre_dist + size).min(axis=-1, keepdims=True), floor)
        return lower <= cut

    def _polys_indexed(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        flat = p.reshape(-1, 2)
        q = self.n_polygons
        if len(flat) > _CHUNK:  # bounded (N, Q) temporaries for many points (a plot grid)
            parts = [self._polys_indexed(flat[i:i + _CHUNK]) for i in range(0, len(flat), _CHUNK)]
            dist = np.concatenate([d for d, _ in parts])
            normal = np.concatenate([n for _, n in parts])
            return dist.reshape(p.shape[:-1] + (q,)), normal.reshape(p.shape[:-1] + (q, 2))
        rel = flat[:, None, :] - self._pref  # (N, Q, 2)
        cd = np.sqrt((rel * rel).sum(-1))
        dist = cd - self._psize
        normal = unit(rel, cd)
        e, k = np.nonzero(self._candidates(cd, self.exact_within_m))
        if len(e):
            dist[e, k], normal[e, k] = outline_nearest(flat[e], *self.edges(k))
        return dist.reshape(p.shape[:-1] + (q,)), normal.reshape(p.shape[:-1] + (q, 2))

    def _segments_indexed(self, a: np.ndarray, b: np.ndarray, shape: tuple[int, ...]
                          ) -> np.ndarray:
        fa = np.broadcast_to(a, shape + (2,)).reshape(-1, 2)
        fb = np.broadcast_to(b, shape + (2,)).reshape(-1, 2)
        if len(fa) > _CHUNK:
            return np.concatenate([
                self._segments_indexed(fa[i:i + _CHUNK], fb[i:i + _CHUNK], (len(fa[i:i + _CHUNK]),))
                for i in range(0, len(fa), _CHUNK)]).reshape(shape)
        cd = point_segment_distance(self._pref, fa[:, None, :], fb[:, None, :])  # (N, Q)
        e, k = np.nonzero(self._candidates(cd, -np.inf))
        out = np.full(len(fa), np.inf)
        np.minimum.at(out, e, self._to_pieces(fa[e], fb[e], k))
        return out.reshape(shape)

    def _to_pieces(self, a: np.ndarray, b: np.ndarray, k: np.ndarray) -> np.ndarray:
        """(E,) signed distance of each segment a -> b (E, 2) to polygon k (E,): to its edges,
        or, with an end inside it, that end's (negative) distance."""
        ea, eb = self.edges(k)
        d = segment_segment_distance(a[:, None, :], b[:, None, :], ea, eb).min(axis=-1)
        inside = np.minimum(outline_nearest(a, ea, eb)[0], outline_nearest(b, ea, eb)[0])
        return np.where(inside < 0, inside, d)

    def _circles(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        diff = p[..., None, :] - self.centers  # (..., C, 2)
        norm = np.linalg.norm(diff, axis=-1)
        normal = unit(diff, norm)
        return norm - self.radii, normal

    def _polys(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.n_polygons:
            return np.zeros(p.shape[:-1] + (0,)), np.zeros(p.shape[:-1] + (0, 2))
        if self.indexed:
            return self._polys_indexed(p)
        return outline_nearest(p[..., None, :], self._a, self._b)  # (..., 1, 2) vs (Q, M, 2)
