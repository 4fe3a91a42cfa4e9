"""The shortest collision-free path, by a reduced visibility graph searched lazily with A*.

Every obstacle is grown by the clearance ``c`` and replaced by a circumscribed polygon:

* a circle of radius r by a regular ``sides``-gon whose edges are tangent to the circle of
  radius r + c (vertices at (r + c) / cos(pi / sides));
* a simple polygon by its offset outline: the offset edges at distance c, joined at every convex
  vertex by a circumscribed polyline around the vertex's c-disc (one node per at most
  2 pi / ``sides`` of turn); reflex vertices get no node, since no shortest path bends there.

The nodes are those outline vertices that keep clearance c from every obstacle (plus start and
goal). An edge u -> v exists when it is tangent at both ends (each end's two outline neighbours
lie on one side of the line: the classic reduced visibility graph) and its whole segment keeps
clearance >= c from the *true* obstacles. Because the true obstacles are checked, not the
polygons, the length lies between the exact optimum around the c-grown obstacles and the optimum
around their circumscribed polygons: for a single circle detour, between the tangent-arc closed
form at r + c and at (r + c) / cos(pi / sides). Edges from the start or the goal need only the
clearance that end point itself has, so a goal closer than c to an obstacle stays reachable.

Search (what makes a query cheap enough for a control tick):

* **A\\*** with the straight-line distance to the goal as heuristic (consistent for Euclidean
  edge weights, so the first time the goal is popped its distance is optimal, the same length
  Dijkstra over the whole graph gives). Edges are *lazy*: a node's edges are tested only when
  the node is expanded, so the O(N^2) all-pairs test of a full graph never runs.
* **Ellipse bound.** A path of length <= L from s to g lies inside the ellipse with foci s, g
  and major axis L. A search with bound L uses only the nodes inside that ellipse and tests
  edges only against the obstacles that come within c of it; an edge with both ends inside the
  (convex) ellipse lies inside it, so only those obstacles can block it, and its verdict holds
  for the whole obstacle set. If the path found is no longer than L it is the global optimum;
  otherwise (or when none is found) L doubles, until the ellipse holds every node.
* **Edge cache.** Node-to-node verdicts depend on the obstacles only, so a
  :class:`VisibilityGraph` built once per obstacle set keeps them across queries (up to
  16 MiB, then it starts over); a new query tests only the edges of its start and goal and
  of nodes it expands for the first time.
* **Vectorised clearance test.** One expansion tests all its candidate edges at once: circles
  exactly by centre-to-segment distance (E x C), polygons first screened by their bounding
  circles and then the surviving (edge, polygon) pairs by segment-to-edge distance.

Pure numpy + heapq.
"""

from __future__ import annotations

import heapq
import math
import threading
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from .geometry import (
    outline_distance,
    point_segment_distance,
    segment_segment_distance,
    signed_area2,
)
from .obstacles import Obstacles

__all__ = ["OptimalPath", "VisibilityGraph", "shortest_path", "inflated_outlines",
           "segments_clear"]

# Nodes are pushed this much (relative and absolute) beyond the tangent radius so that the edges
# between neighbouring nodes pass the clearance check despite rounding (~1e-10 m at 1 km).
_PUSH = 1e-9
_TOL = 1e-8
# The clearance is at least this, so that a segment through an obstacle (clearance <= 0) always
# fails the check, even when the requested clearance is zero.
_MIN_CLEARANCE = 1e-6
_GROW = 2.0  # ellipse major-axis growth factor between search rounds
# The edge cache holds two bools per (expanded node, node); past this many bytes it starts over,
# so a long mission on a large map cannot grow it without bound (8000 nodes: ~1000 rows).
_CACHE_BYTES = 16 * 2**20


@dataclass(frozen=True)
class OptimalPath:
    """The optimum: length (m, +inf when no path exists) and its vertices (K, 2).

    nodes: graph nodes including start and goal; edges: edges tested by the search.
    """

    length: float
    path: np.ndarray
    nodes: int
    edges: int

    @property
    def feasible(self) -> bool:
        return math.isfinite(self.length)


class VisibilityGraph:
    """The reduced visibility graph of one obstacle set at one clearance, queried many times.

    Build once per obstacle set, or take the one :meth:`shared` keeps per obstacle set. Its
    caches grow during queries, so a query holds the graph's lock: queries from several
    threads (the service's planning worker, a second planner) take turns.
    """

    def __init__(self, obstacles: Obstacles, clearance_m: float = 0.0, sides: int = 32) -> None:
        self.obstacles = obstacles
        self.clearance = max(float(clearance_m), _MIN_CLEARANCE)
        c = self.clearance
        self.nodes, prev, nxt = _outline_nodes(obstacles, c, sides)
        # Each node's outline neighbours, relative, and the product of their lengths (the
        # tangency test's scale).
        self._pv, self._nv = prev - self.nodes, nxt - self.nodes
        self._pn = np.linalg.norm(self._pv, axis=1) * np.linalg.norm(self._nv, axis=1)
        # Whether each node keeps clearance c from every obstacle: 0 not yet known, 1 yes,
        # -1 no. Tested when a search first brings the node into its ellipse.
        self._valid = np.zeros(len(self.nodes), dtype=np.int8)
        self._ref = obstacles.reference_points()
        self._size = obstacles.size()
        self._nc = obstacles.n_circles
        # Per expanded node: which other nodes were tested, and the verdicts.
        self._tested: dict[int, np.ndarray] = {}
        self._ok: dict[int, np.ndarray] = {}
        self._bands: tuple[Any, Any] | None = None  # see _sure
        self._tree: Any = None  # STRtree of the polygons, see _exact
        self._lock = threading.Lock()

    @classmethod
    def shared(cls, obstacles: Obstacles, clearance_m: float = 0.0, sides: int = 32
               ) -> VisibilityGraph:
        """The graph of ``obstacles`` at this clearance, built on first use and kept while the
        obstacle set lives: every planner on one chart (each leg of a mission, each case of a
        bench site) reuses the nodes, bands and edge verdicts the earlier routes tested."""
        with _SHARED_LOCK:
            graphs = _SHARED.setdefault(obstacles, {})
            key = (max(float(clearance_m), _MIN_CLEARANCE), int(sides))
            graph = graphs.get(key)
            if graph is None:
                graph = graphs[key] = cls(obstacles, clearance_m, sides)
            return graph

    # ------------------------------------------------------------------ queries
    def shortest_path(self, start: Any, goal: Any, *,
                      max_expansions: int | None = None) -> OptimalPath:
        """Shortest path from ``start`` (2,) to ``goal`` (2,).

        ``max_expansions`` bounds the node expansions over all rounds (a bounded-time query
        for a control loop); when the bound is hit the result is infeasible (+inf).
        """
        with self._lock:
            return self._shortest_path(start, goal, max_expansions)

    def _shortest_path(self, start: Any, goal: Any, max_expansions: int | None
                       ) -> OptimalPath:
        s = np.asarray(start, dtype=float).reshape(2)
        g = np.asarray(goal, dtype=float).reshape(2)
        n = len(self.nodes)
        d_s = np.linalg.norm(self.nodes - s, axis=1)
        d_g = np.linalg.norm(self.nodes - g, axis=1)
        span = np.linalg.norm(self._ref - s, axis=1) + np.linalg.norm(self._ref - g, axis=1) - (
            2.0 * (self._size + self.clearance))
        end_clear = (self.obstacles.clearance(np.vstack([s, g])) if len(self.obstacles)
                     else np.full(2, np.inf))
        straight = float(np.hypot(*(g - s)))
        bound = max(straight * 1.2, straight + 2.0 * self.clearance, 1.0)
        widest = max(float(d_s.max() + d_g.max()) if n else 0.0,
                     float(span.max()) if len(span) else 0.0, straight) * (1.0 + 1e-9)
        budget = [math.inf if max_expansions is None else int(max_expansions)]
        tested = 0
        while True:
            near = span <= bound
            sub = _Blockers(self, near)
            active = d_s + d_g <= bound
            unknown = np.flatnonzero(active & (self._valid == 0))
            if len(unknown):
                self._valid[unknown] = np.where(sub.points_clear(self.nodes[unknown]), 1, -1)
            active &= self._valid > 0
            # The last round holds every node: any path counts, however long.
            last = bound >= widest
            length, order, k = self._astar(s, g, active, sub, end_clear, budget,
                                           math.inf if last else bound)
            tested += k
            if math.isfinite(length) and length <= bound:
                break
            if budget[0] <= 0:
                length, order = math.inf, []
                break
            if last:
                break  # every node and obstacle was in play: the answer stands
            bound = min(bound * _GROW, widest)
        pts = np.vstack([s, g, self.nodes])
        path = pts[order] if order else np.zeros((0, 2))
        return OptimalPath(length if order else math.inf, path, n + 2, tested)

    # ------------------------------------------------------------------ search
    def _astar(self, s: np.ndarray, g: np.ndarray, active: np.ndarray, sub: _Blockers,
               end_clear: np.ndarray, budget: list[float], bound: float
               ) -> tuple[float, list[int], int]:
        """A* from s (index 0) to g (index 1) over the active nodes (index 2 + i).

        Only paths no longer than ``bound`` matter (a longer result makes the caller grow the
        ellipse), so an edge u -> v with g(u) + |uv| + |vg| > bound is never tested.
        """
        nodes = self.nodes
        act = np.flatnonzero(active)
        at = nodes[act]  # gathered once: every expansion measures to all of them
        h_act = np.linalg.norm(at - g, axis=1)
        limit = bound * (1.0 + 1e-12)
        tested = 0
        # Goal and start edges need only that end's own clearance.
        need_s = min(self.clearance, float(end_clear[0]))
        need_g = min(self.clearance, float(end_clear[1]))
        dist: dict[int, float] = {0: 0.0}
        back: dict[int, int] = {}
        done: set[int] = set()
        # Entries (f, g, node, parent): the parent is -1 but on the goal's entries, whose edge
        # is tested only when the entry is popped (lazily: an edge's length is exact, so the
        # first goal entry popped with a free edge is the optimum, and the goal edges of the
        # many nodes expanded before it are never tested).
        heap = [(float(np.hypot(*(g - s))), 0.0, 0, -1)]
        while heap:
            _, d, u, p = heapq.heappop(heap)
            if u in done:
                continue
            if u == 1:
                pp = s if p == 0 else nodes[p - 2]
                tested += 1
                if not self._free(pp[None], g[None], min(need_g, need_s) if p == 0 else need_g,
                                  sub)[0]:
                    continue
                back[1] = p
                order = [1]
                while order[-1] != 0:
                    order.append(back[order[-1]])
                return d, order[::-1], tested
            if budget[0] <= 0:
                return math.inf, [], tested
            budget[0] -= 1
            done.add(u)
            pu = s if u == 0 else nodes[u - 2]
            rel = at - pu
            w = np.sqrt(np.einsum("ij,ij->i", rel, rel))
            keep = d + w + h_act <= limit
            cand, w, rel = act[keep], w[keep], rel[keep]
            cand_ok, k = self._edges(u, pu, cand, rel, sub, need_s)
            tested += k
            # The direct edge to the goal (tangent at u when u is an outline node).
            to_g = g - pu
            if u == 0 or self._tangent(np.array([u - 2]), to_g[None])[0]:
                nd = d + float(np.hypot(*to_g))
                heapq.heappush(heap, (nd, nd, 1, u))
            for v, wv, hv in zip((cand[cand_ok] + 2).tolist(), w[cand_ok].tolist(),
                                 h_act[keep][cand_ok].tolist(), strict=True):
                if v in done:
                    continue
                nd = d + wv
                if nd < dist.get(v, math.inf):
                    dist[v], back[v] = nd, u
                    heapq.heappush(heap, (nd + hv, nd, v, -1))
        return math.inf, [], tested

    def _edges(self, u: int, pu: np.ndarray, cand: np.ndarray, rel: np.ndarray,
               sub: _Blockers, need_s: float) -> tuple[np.ndarray, int]:
        """Which edges u -> cand exist (rel = nodes[cand] - pu): (verdicts, newly tested).

        Tangent at both ends (the start has no outline), then free of the obstacles; the
        node-to-node verdicts are cached, the start's are not (it moves every query).
        """
        if u == 0:
            tan = self._tangent(cand, -rel)
            ok = tan.copy()
            ok[tan] = self._free(np.broadcast_to(pu, (int(tan.sum()), 2)),
                                 self.nodes[cand[tan]], need_s, sub)
            return ok, int(tan.sum())
        i = u - 2
        # Tangent at u first (one node: no gathers), then at the far end for what is left.
        at_u = np.flatnonzero(self._tangent(i, rel) & (cand != i))
        tan = np.zeros(len(cand), dtype=bool)
        tan[at_u] = self._tangent(cand[at_u], -rel[at_u])
        tested = self._tested.get(i)
        if tested is None:
            if 2 * len(self.nodes) * (len(self._tested) + 1) > _CACHE_BYTES:
                self._tested.clear()
                self._ok.clear()
            tested = self._tested[i] = np.zeros(len(self.nodes), dtype=bool)
            self._ok[i] = np.zeros(len(self.nodes), dtype=bool)
        ok_all = self._ok[i]
        new = cand[tan & ~tested[cand]]
        if len(new):
            ok_all[new] = self._free(np.broadcast_to(pu, (len(new), 2)), self.nodes[new],
                                     self.clearance, sub)
            tested[new] = True
        return tan & ok_all[cand], len(new)

    def _free(self, a: np.ndarray, b: np.ndarray, need: float, sub: _Blockers) -> np.ndarray:
        """(E,) whether each segment a -> b keeps clearance ``need``: decided by the bands
        where they can (need is the graph's clearance), by the exact test for the rest. An
        end closer than the clearance to an obstacle (a start or goal by the shore) needs
        less, which only the exact test knows."""
        if need < self.clearance:
            return sub.free(a, b, need)
        ok, sure = self._sure(a, b)
        if not sure.all():
            ok[~sure] = self._exact(a[~sure], b[~sure])
        return ok

    def _exact(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(E,) the exact test at the clearance, of segments whose ends keep it: circles by
        centre distance, polygons edge by edge, but only the pieces GEOS's tree finds within
        the clearance of a segment (the bounding-circle screen of :class:`_Blockers` measures
        every piece in the ellipse, thousands on a real coast, for each of a few segments)."""
        lim = self.clearance - _TOL
        ok = np.ones(len(a), dtype=bool)
        obs = self.obstacles
        if obs.n_circles:
            d = point_segment_distance(obs.centers, a[:, None], b[:, None]) - obs.radii
            ok &= (d >= lim).all(axis=1)
        if obs.n_polygons and len(a):
            if self._tree is None:
                self._tree = shapely.STRtree([shapely.Polygon(p) for p in obs.polygons])
            segs = shapely.linestrings(np.stack([a, b], axis=1))
            e, k = self._tree.query(segs, predicate="dwithin", distance=self.clearance)
            if len(e):
                ea, eb = obs.edges(k)
                sd = segment_segment_distance(a[e, None, :], b[e, None, :], ea, eb).min(axis=1)
                ok[e[sd < lim]] = False
        return ok

    def _sure(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ok, sure) for node-to-node edges a -> b (E, 2), from two prepared shapely buffers
        of the obstacles: one a little inside the clearance band (a segment that meets it
        comes closer than the clearance: blocked), one a little outside (one that misses it
        keeps the clearance: free). Only the segments in between (``~sure``) need the exact
        test, so the verdicts are the exact test's; on long routes round real coasts nearly
        every edge is decided here (GEOS's prepared index, instead of every edge of every
        piece whose bounding circle the segment meets: 2.5 s a search on Kornati)."""
        if self._bands is None:
            self._bands = _clearance_bands(self.obstacles, self.clearance)
        inner, outer = self._bands
        a = np.broadcast_to(a, b.shape)
        free = np.zeros(len(b), dtype=bool)
        sure = _sample_inside(inner, a, b)  # a point inside the inner band: blocked
        rest = np.flatnonzero(~sure)
        segs = shapely.linestrings(np.stack([a[rest], b[rest]], axis=1))
        free[rest] = ~shapely.intersects(outer, segs)
        sure[rest] = free[rest]
        meets = rest[~free[rest]]
        sure[meets] = shapely.intersects(inner, segs[~free[rest]])
        return free, sure

    def _tangent(self, idx: np.ndarray | int, d: np.ndarray) -> np.ndarray:
        """Whether the line from node idx (E,) along d (E, 2) leaves both outline neighbours of
        the node on one side (or on it): sin(d, prev) * sin(d, next) >= -1e-12. One node
        (an int) for every line: its neighbours are not gathered E times."""
        pv, nv = self._pv[idx], self._nv[idx]
        c1 = d[:, 0] * pv[..., 1] - d[:, 1] * pv[..., 0]
        c2 = d[:, 0] * nv[..., 1] - d[:, 1] * nv[..., 0]
        return c1 * c2 >= -1e-12 * np.einsum("ij,ij->i", d, d) * self._pn[idx]


class _Blockers:
    """A subset of obstacles (``near``) that may block segments, for a vectorised test."""

    def __init__(self, graph: VisibilityGraph | Obstacles, near: np.ndarray | None = None
                 ) -> None:
        if isinstance(graph, VisibilityGraph):
            obs, ref, size, self.clearance = graph.obstacles, graph._ref, graph._size, (
                graph.clearance)
        else:
            obs, ref, size, self.clearance = graph, graph.reference_points(), graph.size(), 0.0
        nc = obs.n_circles
        if near is None:
            near = np.ones(len(obs), dtype=bool)
        ci = np.flatnonzero(near[:nc])
        self.centers, self.radii = obs.centers[ci], obs.radii[ci]
        pi = np.flatnonzero(near[nc:])
        self.p_ref, self.p_size = ref[nc + pi], size[nc + pi]
        self.p_a, self.p_b = obs.edges(pi)

    def points_clear(self, p: np.ndarray) -> np.ndarray:
        """(P,) whether each point (P, 2) keeps the graph's clearance from the obstacles."""
        lim = self.clearance - _TOL
        ok = np.ones(len(p), dtype=bool)
        if len(self.radii):
            d = np.linalg.norm(p[:, None, :] - self.centers, axis=-1) - self.radii
            ok &= (d >= lim).all(axis=1)
        if len(self.p_size):
            d = np.linalg.norm(p[:, None, :] - self.p_ref, axis=-1) - self.p_size
            e, k = np.nonzero((d < lim) & ok[:, None])
            if len(e):
                bad = np.zeros(len(p), dtype=bool)
                bad[e[outline_distance(p[e], self.p_a[k], self.p_b[k]) < lim]] = True
                ok &= ~bad
        return ok

    def free(self, a: np.ndarray, b: np.ndarray, need: float) -> np.ndarray:
        """(E,) whether each segment a -> b (E, 2) keeps clearance >= need from the obstacles.

        Nodes keep clearance c, so only a start or goal can lie inside an obstacle; its edges
        then need only its own (negative) clearance, as in the one-shot graph.
        """
        ok = np.ones(len(a), dtype=bool)
        if not len(a):
            return ok
        lim = need - _TOL
        sa, sb = a[:, None], b[:, None]  # (E, 1, 2): against every centre (K, 2) -> (E, K)
        if len(self.radii):
            d = point_segment_distance(self.centers, sa, sb) - self.radii
            ok &= (d >= lim).all(axis=1)
        if len(self.p_size):
            d = point_segment_distance(self.p_ref, sa, sb) - self.p_size
            e, k = np.nonzero((d < lim) & ok[:, None])  # pairs the bounding circle cannot clear
            if len(e):
                sd = segment_segment_distance(a[e, None, :], b[e, None, :], self.p_a[k],
                                           self.p_b[k]).min(axis=1)
                bad = np.zeros(len(a), dtype=bool)
                bad[e[sd < lim]] = True
                ok &= ~bad
        return ok


_BLOCKERS: weakref.WeakKeyDictionary[Obstacles, _Blockers] = weakref.WeakKeyDictionary()
_SHARED: weakref.WeakKeyDictionary[Obstacles, dict[tuple[float, int], VisibilityGraph]] = (
    weakref.WeakKeyDictionary())
_SHARED_LOCK = threading.Lock()


# Buffers approximate arcs by chords inside the true offset curve: with this many segments a
# quarter circle, a chord lies within r * (1 - cos(pi / 64)) = 0.0012 r of the arc.
_QUAD_SEGS = 16
_CHORD = 1.0 - math.cos(math.pi / (4 * _QUAD_SEGS))


def _clearance_bands(obstacles: Obstacles, c: float) -> tuple[Any, Any]:
    """Prepared shapely geometries of the obstacles grown by just under and just over ``c``
    (see :meth:`VisibilityGraph._sure`).

    A buffer's polygon lies inside the true offset curve (its chords cut the arcs) and within
    a factor cos(pi / 64) of its radius. So the inner band starts from circles inscribed in the
    true ones and the outer from circles circumscribing them, and ``margin`` covers the chords
    of the growth itself: anything meeting the inner band comes closer than c to an obstacle,
    anything missing the outer stays farther than c.
    """
    polygons = [shapely.Polygon(poly) for poly in obstacles.polygons]

    def land(scale: float) -> Any:
        discs = [shapely.Point(p).buffer(float(r) * scale, quad_segs=_QUAD_SEGS)
                 for p, r in zip(obstacles.centers, obstacles.radii, strict=True)]
        return shapely.unary_union(discs + polygons)

    margin = 1e-3 + 2.0 * _CHORD * (c + 1.0)
    inner = land(1.0).buffer(max(c - _TOL - margin, 0.0), quad_segs=_QUAD_SEGS)
    outer = land(1.0 / (1.0 - _CHORD)).buffer(c + margin, quad_segs=_QUAD_SEGS)
    for g in (inner, outer):
        shapely.prepare(g)
    return inner, outer


_SAMPLES = 7  # points per segment: on Kornati they catch 93 % of the blocked edges searched


def _sample_inside(band: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(E,) True where one of ``_SAMPLES`` evenly spaced inner points of segment a -> b lies
    inside the prepared ``band``. Most edges a search tests run across land, and a point test
    costs a small share of GEOS's whole-segment test (0.4 against 13 us on Kornati)."""
    t = np.arange(1, _SAMPLES + 1) / (_SAMPLES + 1.0)
    p = a[:, None, :] + t[:, None] * (b - a)[:, None, :]
    inside = shapely.contains_xy(band, p[..., 0].ravel(), p[..., 1].ravel())
    return inside.reshape(len(b), _SAMPLES).any(axis=1)


def segments_clear(obstacles: Obstacles, a: np.ndarray, b: np.ndarray, need: float
                   ) -> np.ndarray:
    """(E,) whether each segment a -> b (E, 2) keeps clearance >= ``need`` (to 1e-8 m).

    ``Obstacles.segment_clearance(a, b) >= need`` for segments whose ends lie outside every
    obstacle, computed with the bounding-circle screen: polygons only for the segments that
    come near them. The screen is built once per obstacle set.
    """
    blk = _BLOCKERS.get(obstacles)
    if blk is None:
        blk = _BLOCKERS[obstacles] = _Blockers(obstacles)
    return blk.free(np.asarray(a, dtype=float).reshape(-1, 2),
                    np.asarray(b, dtype=float).reshape(-1, 2), need)


def shortest_path(
    obstacles: Obstacles,
    start: Any,
    goal: Any,
    *,
    clearance_m: float = 0.0,
    sides: int = 32,
    max_expansions: int | None = None,
) -> OptimalPath:
    """Shortest path from ``start`` (2,) to ``goal`` (2,) keeping ``clearance_m`` from obstacles.

    A one-off query; build a :class:`VisibilityGraph` to query one obstacle set repeatedly.
    """
    graph = VisibilityGraph(obstacles, clearance_m, sides)
    return graph.shortest_path(start, goal, max_expansions=max_expansions)


def inflated_outlines(
    obstacles: Obstacles, clearance_m: float, sides: int = 32
) -> list[np.ndarray]:
    """The circumscribed outline of every grown obstacle, (M, 2) counter-clockwise each.

    For a polygon the outline is the arc nodes in order; its straight runs between convex
    vertices are the offset edges. Used by cross-checks and plots.
    """
    c = max(float(clearance_m), _MIN_CLEARANCE)
    out = []
    for k in range(obstacles.n_circles):
        out.append(_circle_nodes(obstacles.centers[k], obstacles.radii[k], c, sides))
    for poly in obstacles.polygons:
        out.append(_polygon_nodes(poly, c, sides)[0])
    return out


# ---------------------------------------------------------------------- nodes
def _outline_nodes(
    obstacles: Obstacles, c: float, sides: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 2) nodes and, per node, a point on the outline just before and just after it."""
    rings = _circle_nodes(obstacles.centers, obstacles.radii, c, sides)  # (C, sides, 2)
    nodes = [rings.reshape(-1, 2)]
    prev = [np.roll(rings, 1, axis=1).reshape(-1, 2)]
    nxt = [np.roll(rings, -1, axis=1).reshape(-1, 2)]
    for poly in obstacles.polygons:
        arc, before, after = _polygon_nodes(poly, c, sides)
        nodes.append(arc)
        prev.append(before)
        nxt.append(after)
    return np.vstack(nodes), np.vstack(prev), np.vstack(nxt)


def _circle_nodes(center: np.ndarray, radius: Any, c: float, sides: int) -> np.ndarray:
    """Vertices of the regular ``sides``-gon circumscribing the circle of radius r + c.

    center (..., 2), radius (...,) -> (..., sides, 2).
    """
    ang = (np.arange(sides) + 0.5) * (2 * np.pi / sides)
    rad = (np.asarray(radius, dtype=float) + c) / math.cos(math.pi / sides) * (1 + _PUSH) + _PUSH
    unit = np.column_stack([np.cos(ang), np.sin(ang)])
    return np.asarray(center, dtype=float)[..., None, :] + rad[..., None, None] * unit


def _polygon_nodes(poly: np.ndarray, c: float, sides: int) -> tuple[np.ndarray, ...]:
    """Arc nodes at each convex vertex, with the outline neighbours of each node."""
    p = np.asarray(poly, dtype=float)
    if signed_area2(p) < 0:
        p = p[::-1]  # counter-clockwise, so the outward normal of edge e is (e_y, -e_x)
    e_in = p - np.roll(p, 1, axis=0)
    e_out = np.roll(p, -1, axis=0) - p
    u_in = e_in / np.maximum(np.linalg.norm(e_in, axis=1, keepdims=True), 1e-300)
    u_out = e_out / np.maximum(np.linalg.norm(e_out, axis=1, keepdims=True), 1e-300)
    convex = u_in[:, 0] * u_out[:, 1] - u_in[:, 1] * u_out[:, 0] > 1e-12
    nodes, before, after = [], [], []
    step_max = 2 * np.pi / sides
    for v in np.flatnonzero(convex):  # build-time only
        t1 = math.atan2(-u_in[v, 0], u_in[v, 1])  # outward normal of the incoming edge
        t2 = math.atan2(-u_out[v, 0], u_out[v, 1])
        beta = (t2 - t1) % (2 * np.pi)
        k = max(1, math.ceil(beta / step_max)) if c > 1e-3 else 1
        ang = t1 + (np.arange(k) + 0.5) * (beta / k)
        rad = c / math.cos(beta / (2 * k)) * (1 + _PUSH) + _PUSH
        arc = p[v] + rad * np.column_stack([np.cos(ang), np.sin(ang)])
        nodes.append(arc)
        before.append(np.vstack([arc[0] - u_in[v], arc[:-1]]))
        after.append(np.vstack([arc[1:], arc[-1] + u_out[v]]))
    if not nodes:
        empty = np.zeros((0, 2))
        return empty, empty, empty
    return np.vstack(nodes), np.vstack(before), np.vstack(after)
