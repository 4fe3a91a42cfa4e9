"""Local-minimum detection, enclosure score and the free sector outside the tangent lines.

Sun et al. 2026 (see ``potential``), section 2.3: step 1 (trap detection from the last positions
or a vanishing force), step 2 with Eq. (14) (enclosure score and the 0.6 escalation) and step 3
(the two obstacles bounding the largest angular gap and the tangent lines from the vessel to
them). Bearings are angles from north toward east, radians: a bearing b is the direction
``[cos b, sin b]`` in the [north, east] frame. Only obstacles that currently repel
(boundary distance <= rho0) count, as in the paper.

Two named readings of which bearings Eq. (14) sorts (``reading``):

* ``"obstacles"`` (the paper's): one bearing per repelling obstacle, toward its nearest
  boundary point. A vessel inside a cup made of one polygon sees one obstacle and scores 0.
* ``"boundary"``: the bearings of the *repelling boundary*: the nearest point of each
  repelling obstacle plus, for every polygon within rho0, the points of its boundary that are
  themselves within rho0, sampled every ``rho0 / BOUNDARY_SAMPLES_PER_RHO0`` along each edge.
  Circles contribute their nearest point only, so on the paper's point and circle obstacles
  both readings agree (one obstacle 0, four at 90 degrees 0.75); inside a one-polygon cup the
  walls around the vessel are seen and the score is the cup's angular enclosure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .geometry import wrap_pi
from .obstacles import Obstacles

__all__ = ["Sector", "is_trapped", "enclosure_score", "free_sector", "bearings", "READINGS",
           "BOUNDARY_SAMPLES_PER_RHO0", "CycleWatch"]

_TWO_PI = 2.0 * np.pi
READINGS = ("obstacles", "boundary")
BOUNDARY_SAMPLES_PER_RHO0 = 12  # 5 m at rho0 = 60 m: ~5 deg of bearing at the range limit


@dataclass(frozen=True)
class Sector:
    """The free sector of step 3: bearings from ``start`` counter-clockwise through ``width``.

    ``left`` and ``right`` index the two obstacles (into the obstacle set) that bound the
    largest gap, -1 when fewer than one obstacle repels; ``score`` is Eq. (14).
    """

    start: float
    width: float
    left: int
    right: int
    score: float

    def contains(self, bearing: np.ndarray) -> np.ndarray:
        """(...,) True where a bearing (radians) lies inside the sector."""
        return np.mod(np.asarray(bearing, dtype=float) - self.start, _TWO_PI) <= self.width


def is_trapped(
    history: Sequence[Sequence[float]] | np.ndarray, position: np.ndarray, step_m: float,
    force_norm: float, *,
    ratio: float = 3.0, force_epsilon: float = 1e-9,
) -> bool:
    """Step 1: trapped when the vessel moved < ratio x step from the oldest remembered position.

    history (H, 2) the last H positions, oldest first (free straight motion over H steps covers
    H x step, so ratio 3 with H = 4 flags oscillation and stalls); or when |F| ~ 0.
    """
    if force_norm <= force_epsilon:
        return True
    oldest = history[0]
    d = float(np.hypot(position[0] - oldest[0], position[1] - oldest[1]))
    return d < ratio * step_m


class CycleWatch:
    """Limit-cycle test: back where it was, with no progress toward the goal since.

    A steady orbit or a slow oscillation moves a full step every step, so step 1's 4-position
    test never fires on it. This remembers the last ``window`` positions with the best goal
    distance reached up to each; it fires at a position within ``radius`` of one remembered
    at least ``min_lag`` steps earlier when the best goal distance has not improved by
    ``progress`` since then. A detour, however long, never comes back to its own wake, and a
    way out of a cup that passes the way in has come closer to the goal at the cup's bottom.
    A ring buffer, and a lower bound on the distance to the remembered positions (the last
    exact one less the distance travelled since, lowered by each position as it comes of age):
    the vectorised test runs only when the bound comes within ``radius``, about one step in
    ten in open water, and answers exactly as it would every step.
    """

    def __init__(self, window: int, min_lag: int) -> None:
        self._pos = np.zeros((window, 2))
        self._best = np.zeros(window)
        self._k = np.full(window, -1, dtype=np.int64)
        self.min_lag = min_lag
        self._n = 0
        self._best_now = np.inf
        self._bound = math.inf  # <= the distance from the last q to every old position
        self._last: tuple[float, float] | None = None

    def clear(self) -> None:
        """Forget every position (a new leg, or a cycle just escaped)."""
        self._k[:] = -1
        self._best_now = np.inf
        self._bound = math.inf

    def update(self, q: np.ndarray, rho_g: float, radius: float, progress: float) -> bool:
        """Remember q (goal distance rho_g); True when it closes a cycle without progress."""
        self._best_now = min(self._best_now, rho_g)
        qx, qy = float(q[0]), float(q[1])
        if self._last is not None:  # the triangle inequality: q moved this far at most
            self._bound -= math.hypot(qx - self._last[0], qy - self._last[1])
        self._last = (qx, qy)
        w = len(self._k)
        j = self._n - self.min_lag  # the one position that comes of age now
        if j >= 0 and self._k[j % w] == j:
            px, py = self._pos[j % w].tolist()
            self._bound = min(self._bound, math.hypot(qx - px, qy - py))
        fired = False
        if self._bound <= radius * (1.0 + 1e-9) + 1e-9:
            old = (self._k >= 0) & (self._k <= j)
            if old.any():
                d = self._pos - q
                d2 = (d * d).sum(-1)
                near = old & (d2 <= radius * radius)
                fired = bool(near.any()) and bool(
                    (self._best[near] - self._best_now < progress).any())
                self._bound = math.sqrt(float(d2[old].min()))
            else:
                self._bound = math.inf
        i = self._n % len(self._k)
        self._pos[i] = q
        self._best[i] = self._best_now
        self._k[i] = self._n
        self._n += 1
        return fired


def bearings(position: np.ndarray, obstacles: Obstacles, rho0: float, *,
             reading: str = "obstacles") -> tuple[np.ndarray, ...]:
    """Bearings of the repelling obstacles (or boundary) and their angular extents.

    Returns ``(index (R,), bearing (R,), lo (R,), hi (R,))``: for each entry the obstacle
    index, the bearing, and the extents of its tangent lines relative to that bearing
    (lo <= 0 <= hi, radians). With ``reading="obstacles"`` one entry per obstacle with
    boundary distance <= rho0, at its nearest boundary point; ``"boundary"`` adds the sampled
    polygon boundary points within rho0 (extents 0: a point has no width).
    """
    if reading not in READINGS:
        raise ValueError(f"unknown enclosure reading {reading!r} (known: {READINGS})")
    q = np.asarray(position, dtype=float)
    dist, normal = obstacles.nearest(q)
    idx = np.flatnonzero(dist <= rho0)
    toward = -normal[idx]
    b = np.arctan2(toward[:, 1], toward[:, 0])
    lo, hi = _extents(q, obstacles, b, idx)
    if reading == "boundary":
        pi, pb = _boundary_samples(q, obstacles, idx[idx >= obstacles.n_circles], rho0)
        z = np.zeros(len(pb))
        idx, b, lo, hi = (np.concatenate([idx, pi]), np.concatenate([b, pb]),
                          np.concatenate([lo, z]), np.concatenate([hi, z]))
    return idx, b, lo, hi


def enclosure_score(position: np.ndarray, obstacles: Obstacles, rho0: float, *,
                    reading: str = "obstacles") -> float:
    """Eq. (14): S = (2 pi - largest gap between sorted bearings) / (2 pi), in [0, 1).

    position (2,). One repelling obstacle (or none) gives 0; four at 90 degrees give 0.75
    (in both readings, see the module docstring).
    """
    _, b, _, _ = bearings(position, obstacles, rho0, reading=reading)
    if len(b) < 2:
        return 0.0
    return float((_TWO_PI - _gaps(np.sort(b)).max()) / _TWO_PI)


def free_sector(position: np.ndarray, obstacles: Obstacles, rho0: float, *,
                reading: str = "obstacles") -> Sector:
    """Step 3: the sector between the tangent lines that bound the largest angular gap.

    The largest gap in Eq. (14) runs counter-clockwise from obstacle ``left`` to obstacle
    ``right``; the free sector starts at ``left``'s tangent line on the gap side and ends at
    ``right``'s. With one repelling obstacle both are the same obstacle and the sector is
    everything outside its shadow. When the tangents overlap (no line of sight through the
    gap) the sector falls back to the gap between the bearings themselves.
    """
    idx, b, lo, hi = bearings(position, obstacles, rho0, reading=reading)
    if len(b) == 0:
        return Sector(0.0, _TWO_PI, -1, -1, 0.0)
    order = np.argsort(b)
    bs = b[order]
    gaps = _gaps(bs)
    k = int(gaps.argmax())
    i, j = order[k], order[(k + 1) % len(bs)]
    score = 0.0 if len(b) < 2 else float((_TWO_PI - gaps[k]) / _TWO_PI)
    start = bs[k] + hi[i]
    width = gaps[k] - hi[i] + lo[j]  # lo <= 0
    if width <= 0.0:
        start, width = bs[k], gaps[k]
    return Sector(float(np.mod(start, _TWO_PI)), float(width), int(idx[i]), int(idx[j]), score)


# ---------------------------------------------------------------------- helpers
def _gaps(sorted_b: np.ndarray) -> np.ndarray:
    """Angular gaps between consecutive sorted bearings, closed with the first + 2 pi."""
    return np.diff(np.append(sorted_b, sorted_b[0] + _TWO_PI))


def _boundary_samples(q: np.ndarray, obstacles: Obstacles, idx: np.ndarray,
                      rho0: float) -> tuple[np.ndarray, np.ndarray]:
    """Polygon boundary points within rho0 of q: (obstacle index (S,), bearing (S,)).

    idx are obstacle indices of polygons (>= n_circles); each edge is sampled at a common
    count of points that spaces the longest edge at most rho0 / BOUNDARY_SAMPLES_PER_RHO0.
    """
    if not len(idx):
        return np.zeros(0, dtype=int), np.zeros(0)
    a, b = obstacles.edges(idx - obstacles.n_circles)  # (R, M, 2), padding has length 0
    e = b - a
    longest = float(np.sqrt((e * e).sum(-1)).max())
    n = max(1, int(np.ceil(longest * BOUNDARY_SAMPLES_PER_RHO0 / rho0)))
    t = np.arange(n) / n
    pts = a[:, :, None, :] + t[:, None] * e[:, :, None, :]  # (R, M, n, 2)
    rel = pts - q
    d2 = (rel * rel).sum(-1)
    keep = (d2 <= rho0 * rho0) & (d2 > 0.0)
    owner = np.broadcast_to(idx[:, None, None], keep.shape)[keep]
    rel = rel[keep]
    return owner, np.arctan2(rel[:, 1], rel[:, 0])


def _extents(
    q: np.ndarray, obstacles: Obstacles, b: np.ndarray, idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Tangent-line offsets (lo, hi) of the selected obstacles around their bearings b."""
    nc = obstacles.n_circles
    lo = np.zeros(len(idx))
    hi = np.zeros(len(idx))
    circ = idx < nc
    if circ.any():
        c = idx[circ]
        dc = np.linalg.norm(obstacles.centers[c] - q, axis=-1)
        half = np.arcsin(np.clip(obstacles.radii[c] / np.maximum(dc, 1e-12), 0.0, 1.0))
        lo[circ], hi[circ] = -half, half
    if (~circ).any():
        # Polygon vertices, packed (Q, M, 2) with repeats of the first vertex as padding; the
        # repeats change no extent. Offsets of every vertex bearing from the nearest-point one.
        verts = obstacles.edges(idx[~circ] - nc)[0]
        rel = verts - q
        ang = wrap_pi(np.arctan2(rel[..., 1], rel[..., 0]) - b[~circ][:, None])
        lo[~circ] = np.minimum(ang.min(-1), 0.0)
        hi[~circ] = np.maximum(ang.max(-1), 0.0)
    return lo, hi
