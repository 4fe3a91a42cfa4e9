"""The physical limit of path length: the shortest collision-free path, by a visibility graph.

Every obstacle is grown by the clearance ``c`` and replaced by a circumscribed polygon:

* a circle of radius r by a regular ``sides``-gon whose edges are tangent to the circle of
  radius r + c (vertices at (r + c) / cos(pi / sides));
* a simple polygon by its offset outline: the offset edges at distance c, joined at every convex
  vertex by a circumscribed polyline around the vertex's c-disc (one node per at most
  2 pi / ``sides`` of turn); reflex vertices get no node, since no shortest path bends there.

The nodes are those outline vertices (plus start and goal). An edge u -> v is kept when it is
tangent at both ends (each end's two outline neighbours lie on one side of the line, the
classic reduced visibility graph) and its whole segment keeps clearance >= c from the *true*
obstacles (``Obstacles.segment_clearance``, all candidate edges in one vectorised call per
batch). Dijkstra (heapq) then gives the optimum. Because the true obstacles are checked, not the
polygons, the result lies between the exact optimum around the c-grown obstacles and the
optimum around their circumscribed polygons: for a single circle detour, between the tangent-arc
closed form at r + c and at (r + c) / cos(pi / sides).

Edges from the start or the goal need only the clearance that end point itself has, so a goal
placed closer than c to an obstacle is still reachable (the planner's own tolerance case).

``shortest_path_epf`` solves the same polygons with extremitypathfinder, as a cross-check.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..obstacles import Obstacles

__all__ = ["OptimalPath", "shortest_path", "inflated_outlines", "shortest_path_epf"]

# Nodes are pushed this much (relative and absolute) beyond the tangent radius so that the edges
# between neighbouring nodes pass the clearance check despite rounding (~1e-10 m at 1 km).
_PUSH = 1e-9
_TOL = 1e-8
# The clearance is at least this, so that a segment through an obstacle (clearance <= 0) always
# fails the check, even when the requested clearance is zero.
_MIN_CLEARANCE = 1e-6
_BATCH = 8192  # candidate edges per vectorised clearance call (bounds peak memory)


@dataclass(frozen=True)
class OptimalPath:
    """The optimum: length (m, +inf when no path exists) and its vertices (K, 2)."""

    length: float
    path: np.ndarray
    nodes: int
    edges: int

    @property
    def feasible(self) -> bool:
        return math.isfinite(self.length)


def shortest_path(
    obstacles: Obstacles,
    start: Any,
    goal: Any,
    *,
    clearance_m: float = 0.0,
    sides: int = 32,
) -> OptimalPath:
    """Shortest path from ``start`` (2,) to ``goal`` (2,) keeping ``clearance_m`` from obstacles."""
    s = np.asarray(start, dtype=float).reshape(2)
    g = np.asarray(goal, dtype=float).reshape(2)
    c = max(float(clearance_m), _MIN_CLEARANCE)
    nodes, prev, nxt = _outline_nodes(obstacles, c, sides)
    if len(nodes) and len(obstacles):
        keep = obstacles.clearance(nodes) >= c - _TOL
        nodes, prev, nxt = nodes[keep], prev[keep], nxt[keep]
    pts = np.vstack([s, g, nodes])  # index 0 start, 1 goal
    n = len(pts)
    i, j = np.triu_indices(n, k=1)
    tangent = _tangent(pts, prev, nxt, i, j) & _tangent(pts, prev, nxt, j, i)
    i, j = i[tangent], j[tangent]
    need = np.full(len(i), c)
    if len(obstacles):
        end_clear = obstacles.clearance(np.vstack([s, g]))
        for k in (0, 1):  # edges at the start / goal need only that end's own clearance
            need = np.where((i == k) | (j == k), np.minimum(need, end_clear[k]), need)
        ok = np.concatenate([
            obstacles.segment_clearance(pts[i[a:a + _BATCH]], pts[j[a:a + _BATCH]])
            >= need[a:a + _BATCH] - _TOL
            for a in range(0, len(i), _BATCH)
        ]) if len(i) else np.zeros(0, dtype=bool)
        i, j = i[ok], j[ok]
    w = np.linalg.norm(pts[i] - pts[j], axis=1)
    length, order = _dijkstra(n, i, j, w, 0, 1)
    return OptimalPath(length, pts[order] if order else np.zeros((0, 2)), n, len(i))


def inflated_outlines(
    obstacles: Obstacles, clearance_m: float, sides: int = 32
) -> list[np.ndarray]:
    """The circumscribed outline of every grown obstacle, (M, 2) counter-clockwise each.

    For a polygon the outline is the arc nodes in order; its straight runs between convex
    vertices are the offset edges. Used by the extremitypathfinder cross-check and by plots.
    """
    c = max(float(clearance_m), _MIN_CLEARANCE)
    out = []
    for k in range(obstacles.n_circles):
        out.append(_circle_nodes(obstacles.centers[k], obstacles.radii[k], c, sides))
    for poly in obstacles.polygons:
        out.append(_polygon_nodes(poly, c, sides)[0])
    return out


def shortest_path_epf(
    obstacles: Obstacles, start: Any, goal: Any, *, clearance_m: float = 0.0, sides: int = 32
) -> float:
    """The same circumscribed outlines solved by extremitypathfinder (a cross-check).

    extremitypathfinder needs disjoint holes inside one boundary, so this only suits obstacle
    sets whose grown outlines do not overlap. Returns the length (+inf when unreachable).
    """
    from extremitypathfinder import PolygonEnvironment

    s = np.asarray(start, dtype=float).reshape(2)
    g = np.asarray(goal, dtype=float).reshape(2)
    holes = [h[::-1] for h in inflated_outlines(obstacles, clearance_m, sides)]  # clockwise
    allpts = np.vstack([s, g, *holes]) if holes else np.vstack([s, g])
    lo, hi = allpts.min(axis=0) - 100.0, allpts.max(axis=0) + 100.0
    boundary = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    env = PolygonEnvironment()
    env.store(boundary, [[tuple(p) for p in h] for h in holes], validate=False)
    path, length = env.find_shortest_path(tuple(s), tuple(g))
    return float("inf") if length is None or not path else float(length)


# ---------------------------------------------------------------------- nodes
def _outline_nodes(
    obstacles: Obstacles, c: float, sides: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 2) nodes and, per node, a point on the outline just before and just after it."""
    nodes, prev, nxt = [], [], []
    for k in range(obstacles.n_circles):  # build-time only: one ring of nodes per obstacle
        ring = _circle_nodes(obstacles.centers[k], obstacles.radii[k], c, sides)
        nodes.append(ring)
        prev.append(np.roll(ring, 1, axis=0))
        nxt.append(np.roll(ring, -1, axis=0))
    for poly in obstacles.polygons:
        arc, before, after = _polygon_nodes(poly, c, sides)
        nodes.append(arc)
        prev.append(before)
        nxt.append(after)
    if not nodes:
        empty = np.zeros((0, 2))
        return empty, empty, empty
    return np.vstack(nodes), np.vstack(prev), np.vstack(nxt)


def _circle_nodes(center: np.ndarray, radius: float, c: float, sides: int) -> np.ndarray:
    """Vertices of the regular ``sides``-gon circumscribing the circle of radius r + c."""
    ang = (np.arange(sides) + 0.5) * (2 * np.pi / sides)
    rad = (radius + c) / math.cos(math.pi / sides) * (1 + _PUSH) + _PUSH
    return center + rad * np.column_stack([np.cos(ang), np.sin(ang)])


def _polygon_nodes(poly: np.ndarray, c: float, sides: int) -> tuple[np.ndarray, ...]:
    """Arc nodes at each convex vertex, with the outline neighbours of each node."""
    p = np.asarray(poly, dtype=float)
    area2 = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    if area2 < 0:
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


# ---------------------------------------------------------------------- graph
def _tangent(pts: np.ndarray, prev: np.ndarray, nxt: np.ndarray, a: np.ndarray,
             b: np.ndarray) -> np.ndarray:
    """Whether the line a -> b leaves both outline neighbours of a on one side (or on it).

    Start and goal (indices 0 and 1) have no outline and always pass.
    """
    out = np.ones(len(a), dtype=bool)
    on = a >= 2
    if not on.any():
        return out
    ia = a[on]
    d = pts[b[on]] - pts[ia]
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    q = pts[ia]
    s1 = _side(d, prev[ia - 2] - q)
    s2 = _side(d, nxt[ia - 2] - q)
    out[on] = s1 * s2 >= -1e-12
    return out


def _side(d: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sine of the angle from unit d to v (sign says which side of the line v lies)."""
    n = np.maximum(np.linalg.norm(v, axis=1), 1e-300)
    return (d[:, 0] * v[:, 1] - d[:, 1] * v[:, 0]) / n


def _dijkstra(n: int, i: np.ndarray, j: np.ndarray, w: np.ndarray, src: int,
              dst: int) -> tuple[float, list[int]]:
    """Shortest src -> dst distance over the undirected edges (i, j, w), and its node order."""
    adj: list[list[tuple[float, int]]] = [[] for _ in range(n)]
    for a, b, x in zip(i.tolist(), j.tolist(), w.tolist(), strict=True):
        adj[a].append((x, b))
        adj[b].append((x, a))
    dist = [math.inf] * n
    back = [-1] * n
    dist[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == dst:
            break
        if d > dist[u]:
            continue
        for x, v in adj[u]:
            nd = d + x
            if nd < dist[v]:
                dist[v], back[v] = nd, u
                heapq.heappush(heap, (nd, v))
    if not math.isfinite(dist[dst]):
        return math.inf, []
    order = [dst]
    while order[-1] != src:
        order.append(back[order[-1]])
    return dist[dst], order[::-1]
