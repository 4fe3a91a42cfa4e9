"""Path metrics shared by ``usv-guidance plan`` and the benchmarks.

A path is an ``(N, 2)`` array of [north, east] points in metres. Headings are bearings from
north toward east; heading changes are wrapped to [0, pi] so a turn through north is not
counted as a full circle.
"""

from __future__ import annotations

import numpy as np

from .geometry import wrap_pi
from .obstacles import Obstacles

__all__ = ["path_length", "headings", "heading_changes", "smoothness", "collisions",
           "min_clearance"]


def path_length(path: np.ndarray) -> float:
    """Sum of segment lengths, m.  path (N, 2)."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def headings(path: np.ndarray) -> np.ndarray:
    """(S,) heading of each non-zero segment, radians, bearing from north toward east."""
    d = np.diff(np.asarray(path, dtype=float).reshape(-1, 2), axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9]
    return np.arctan2(d[:, 1], d[:, 0])


def heading_changes(path: np.ndarray) -> np.ndarray:
    """(S - 1,) absolute heading change between consecutive segments, radians in [0, pi]."""
    h = headings(path)
    return np.abs(wrap_pi(np.diff(h)))


def smoothness(path: np.ndarray) -> tuple[float, float]:
    """(sum, max) of the heading changes along the path, degrees; (0, 0) for a straight line."""
    c = np.degrees(heading_changes(path))
    if not len(c):
        return 0.0, 0.0
    return float(c.sum()), float(c.max())


def collisions(path: np.ndarray, obstacles: Obstacles) -> int:
    """How many path segments enter an obstacle (``Obstacles.segment_hits``)."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) < 2 or not len(obstacles):
        return 0
    return int(obstacles.segment_hits(p[:-1], p[1:]).sum())


def min_clearance(path: np.ndarray, obstacles: Obstacles) -> float:
    """Smallest distance from any path segment to any obstacle, m (+inf with none)."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) < 2 or not len(obstacles):
        return float("inf")
    return float(obstacles.segment_clearance(p[:-1], p[1:]).min())
