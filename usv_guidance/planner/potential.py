"""Artificial potential fields: the traditional APF and the paper's improved repulsion.

Sun et al., "Path planning for unmanned surface vehicles based on improved artificial potential
field method", Ship Science and Technology 48(4), 2026. Implements Eq. (1)-(7) (traditional APF)
and Eq. (8)-(11) (repulsion scaled by the squared goal distance, so a goal inside an obstacle's
repulsion range stays reachable).

Obstacles have size: rho_o is the signed distance to the obstacle's boundary and the repulsion
acts along the outward normal at the nearest boundary point (``Obstacles.nearest``); a circle of
radius 0 is exactly the paper's point obstacle. Every function takes query points of shape
``(..., 2)`` ([north, east], metres) and all K obstacles at once, with no Python loop over
either. Inputs are never mutated; float64 throughout.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import numpy as np

from .geometry import EPS as _EPS
from .geometry import PointOutlines, outline_nearest
from .geometry import unit as _unit
from .obstacles import Obstacles

__all__ = [
    "ApfParams",
    "attractive_potential",
    "attractive_force",
    "repulsive_potential",
    "repulsive_force",
    "total_potential",
    "total_force",
    "field_at",
    "PointField",
    "swarm_field",
]


@dataclass(frozen=True)
class ApfParams:
    """Gains and ranges of the potential field (the ``planner.apf`` config section)."""

    k_att: float = field(default=1.0, metadata={"min": 0.0, "min_exclusive": True,
                                                "help": "attraction gain K_att, 1/s"})
    k_rep: float = field(default=6.0, metadata={"min": 0.0,
                                                "help": "improved repulsion gain K_rep (Eq. 8)"})
    k_rep_traditional: float = field(
        default=4.0e6, metadata={"min": 0.0, "help": "traditional repulsion gain K_rep (Eq. 3)"}
    )
    rho0_m: float = field(default=60.0, metadata={"min": 0.0, "min_exclusive": True,
                                                  "help": "repulsion range rho0, m"})
    min_distance_m: float = field(
        default=0.5, metadata={"min": 0.0, "min_exclusive": True,
                               "help": "rho_o is clamped to this, m, so forces stay finite"}
    )


# ---------------------------------------------------------------------- public entry points
def attractive_potential(points: np.ndarray, goal: np.ndarray, k_att: float) -> np.ndarray:
    """Eq. (1): U_att = 1/2 K_att rho_g^2.  points (..., 2), goal (2,) -> (...,)."""
    diff = np.asarray(goal, dtype=float) - np.asarray(points, dtype=float)
    return 0.5 * k_att * (diff * diff).sum(-1)


def attractive_force(points: np.ndarray, goal: np.ndarray, k_att: float) -> np.ndarray:
    """Eq. (2): F_att = K_att (q_g - q).  points (..., 2), goal (2,) -> (..., 2)."""
    return k_att * (np.asarray(goal, dtype=float) - np.asarray(points, dtype=float))


def repulsive_potential(
    points: np.ndarray, goal: np.ndarray, obstacles: Obstacles, params: ApfParams, *,
    improved: bool,
) -> np.ndarray:
    """Eq. (3) (traditional) or Eq. (8) (improved), summed over obstacles.  -> (...,)."""
    return field_at(points, goal, obstacles, params, improved=improved, attraction=False)[0]


def repulsive_force(
    points: np.ndarray, goal: np.ndarray, obstacles: Obstacles, params: ApfParams, *,
    improved: bool,
) -> np.ndarray:
    """Eq. (4) (traditional) or Eq. (9)-(11) (improved), summed over obstacles.  -> (..., 2)."""
    return field_at(points, goal, obstacles, params, improved=improved, attraction=False)[1]


def total_potential(
    points: np.ndarray, goal: np.ndarray, obstacles: Obstacles, params: ApfParams, *,
    improved: bool,
) -> np.ndarray:
    """Eq. (5): U = U_att + sum of U_rep.  points (..., 2) -> (...,)."""
    return field_at(points, goal, obstacles, params, improved=improved)[0]


def total_force(
    points: np.ndarray, goal: np.ndarray, obstacles: Obstacles, params: ApfParams, *,
    improved: bool,
) -> np.ndarray:
    """Eq. (6)-(7): F = F_att + sum of F_rep, per axis.  points (..., 2) -> (..., 2)."""
    return field_at(points, goal, obstacles, params, improved=improved)[1]


def field_at(
    points: np.ndarray,
    goal: np.ndarray,
    obstacles: Obstacles,
    params: ApfParams,
    *,
    improved: bool,
    attraction: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (1)-(11) in one pass: potential (...,), force (..., 2), clearance (...,).

    One ``Obstacles.nearest`` call serves the potential, the force and the clearance (the
    signed distance to the nearest obstacle, +inf with none), which is what the planner's step
    and the PSO's whole-swarm scoring need.
    """
    q = np.asarray(points, dtype=float)
    g = np.asarray(goal, dtype=float)
    to_goal = g - q
    rho_g = np.sqrt((to_goal * to_goal).sum(-1))
    if attraction:
        u = 0.5 * params.k_att * rho_g * rho_g
        f = params.k_att * to_goal
    else:
        u = np.zeros(q.shape[:-1])
        f = np.zeros(q.shape)
    if not len(obstacles):
        return u, f, np.full(q.shape[:-1], np.inf)
    dist, normal = obstacles.nearest(q)
    u_rep, f_rep = _repulsion(dist, normal, to_goal, rho_g, params, improved)
    return u + u_rep, f + f_rep, dist.min(-1)


class PointField:
    """Eq. (1)-(11) at one point, fast: what a planner step needs, equal to ``field_at``.

    Built once per obstacle set. Only the obstacles within rho0 contribute (Eq. 3/8 are zero
    beyond), so circles are screened with one vectorised distance and polygons by their
    bounding circles; the generic ``field_at`` then runs on the few that repel. The clearance
    returned is exact for circles and a lower bound (never more) for polygons beyond rho0.
    """

    def __init__(self, obstacles: Obstacles) -> None:
        self.obstacles = obstacles
        self._c = obstacles.centers
        self._r = obstacles.radii
        self._pref = obstacles.reference_points()[obstacles.n_circles:]
        self._psize = obstacles.size()[obstacles.n_circles:]
        # The polygons alone for field_at (a chart is screened instead: no copy).
        self._polys = None if obstacles.indexed else Obstacles(polygons=obstacles.polygons)
        self._n_circles = len(self._r)
        self._n_polygons = len(self._psize)
        # see _candidates: where the grid was asked, for what reach, and its answer
        self._near: tuple[np.ndarray, float, tuple[np.ndarray, ...]] | None = None
        self._prepared: dict[bytes, PointOutlines] = {}  # see _outlines

    def __call__(self, q: np.ndarray, goal: np.ndarray, params: ApfParams, *,
                 improved: bool) -> tuple[float, np.ndarray, float]:
        """q (2,), goal (2,) -> potential, force (2,), clearance (m, +inf with no obstacle).

        Called once per planner step, so the fixed cost matters as much as the per-obstacle
        one: scalars stay Python floats, and the screen is skipped outright when even the
        nearest circle is beyond rho0. The arithmetic on obstacle arrays is field_at's, op
        for op, so the result is the same to the bit.
        """
        to_goal = goal - q
        rho_g = math.sqrt(to_goal @ to_goal)
        k_att = params.k_att
        u = 0.5 * k_att * rho_g * rho_g
        f = k_att * to_goal
        rho0 = params.rho0_m
        clear = math.inf
        if self._n_circles:
            diff = q - self._c
            norm = np.sqrt(np.einsum("ij,ij->i", diff, diff))
            dist = norm - self._r
            clear = float(dist.min())
            if clear <= rho0:
                near = (dist <= rho0).nonzero()[0]
                few = (_few_repulsion(diff, norm, dist, near.tolist(), to_goal, rho_g, params)
                       if improved and len(near) <= 2 else None)
                if few is not None:
                    ur, fr = few
                else:
                    ur, fr = self._repulsion(diff, norm, dist, near, to_goal, rho_g, params,
                                             improved)
                u, f = u + float(ur), f + fr
        if self._n_polygons and self.obstacles.indexed:
            # A chart: only the polygons near q can repel; a grid finds them. The others
            # are all beyond rho0, which is the clearance's lower bound for them.
            cand, pref, psize = self._candidates(q, rho0)
            bound = np.sqrt(((q - pref) ** 2).sum(-1)) - psize
            near = cand[bound <= rho0]
            clear = min(clear, rho0)
            if len(near):
                d, n = self._outlines(near).nearest(q)
                few = (_few_outline_repulsion(d, n, to_goal, rho_g, params)
                       if improved and len(d) <= 2 else None)
                ur, fr = few or _repulsion(d, n, to_goal, np.asarray(rho_g), params, improved)
                u, f = u + float(ur), f + fr
                clear = min(clear, float(d.min()))
        elif self._n_polygons:
            bound = np.sqrt(((q - self._pref) ** 2).sum(-1)) - self._psize
            lower = float(bound.min())
            if lower <= rho0:
                # Some polygon may repel: the exact field and distance of all polygons.
                ur, fr, pc = field_at(q, goal, self._polys, params, improved=improved,
                                      attraction=False)
                u, f = u + float(ur), f + fr
                clear = min(clear, float(pc))
            else:
                clear = min(clear, lower)
        return u, f, clear

    def _candidates(self, q: np.ndarray, rho0: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A superset of the chart polygons within rho0 of q, with their bounding circles
        (centres, radii): the grid's answer for a wider reach, kept while q stays within the
        margin (a step moves metres, the grid lookup costs as much as the rest of the field)."""
        hit = self._near
        if hit is not None and hit[1] == rho0 and float(np.hypot(*(q - hit[0]))) <= rho0:
            return hit[2]
        cand = self.obstacles.polygons_near(q, 2.0 * rho0)
        found = (cand, self._pref[cand], self._psize[cand])
        self._near = (q.copy(), rho0, found)
        return found

    def _outlines(self, near: np.ndarray) -> PointOutlines:
        """The prepared outlines of the polygons ``near`` (the same few for many steps)."""
        key = near.tobytes()
        po = self._prepared.get(key)
        if po is None:
            if len(self._prepared) >= _PREPARED_MAX:
                self._prepared.clear()
            po = self._prepared[key] = PointOutlines(*self.obstacles.edges(near))
        return po

    @staticmethod
    def _repulsion(diff: np.ndarray, norm: np.ndarray, dist: np.ndarray, near: np.ndarray,
                   to_goal: np.ndarray, rho_g: float, params: ApfParams,
                   improved: bool) -> tuple[float, np.ndarray]:
        """The repulsion of the circles ``near`` (indices within rho0), on arrays."""
        nrm = norm[near]
        if float(nrm.min()) > _EPS:
            normal = diff[near] / nrm[:, None]
        else:  # at a centre: the normal Obstacles.nearest gives there
            normal = diff[near] / np.where(nrm > _EPS, nrm, 1.0)[:, None]
            normal[nrm <= _EPS] = (1.0, 0.0)
        if improved:
            return _point_repulsion(dist[near], normal, to_goal, rho_g, params)
        ur, fr = _repulsion(dist[near], normal, to_goal, np.asarray(rho_g), params, improved)
        return float(ur), fr


def swarm_field(
    points: np.ndarray, goal: np.ndarray, obstacles: Obstacles, params: ApfParams, *,
    improved: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``field_at`` for many points (P, 2), screened: what the PSO scores a swarm with.

    Potential and force equal ``field_at``'s bit for bit: circles are computed as there, and a
    polygon is computed exactly only for the points its bounding circle comes within rho0 of;
    for the other pairs Eq. (3)/(8) is zero anyway. The clearance (P,) is exact wherever it is
    below rho0 and a lower bound (never more) elsewhere, which is all a feasibility test with a
    margin below rho0 needs. Returns potential (P,), force (P, 2), clearance (P,).
    """
    q = np.asarray(points, dtype=float).reshape(-1, 2)
    g = np.asarray(goal, dtype=float)
    to_goal = g - q
    rho_g = np.sqrt((to_goal * to_goal).sum(-1))
    u = 0.5 * params.k_att * rho_g * rho_g
    f = params.k_att * to_goal
    if not len(obstacles):
        return u, f, np.full(len(q), np.inf)
    sc = _screen(obstacles)
    nc = obstacles.n_circles
    if not obstacles.n_polygons:
        # Circles only (the paper's obstacles): Obstacles.nearest's arithmetic, without the
        # empty polygon half.
        diff = q[:, None, :] - obstacles.centers
        norm = np.sqrt((diff * diff).sum(-1))
        dist = norm - obstacles.radii
        u_rep, f_rep = _repulsion(dist, _unit(diff, norm), to_goal, rho_g, params, improved)
        return u + u_rep, f + f_rep, dist.min(-1)
    dist = np.empty((len(q), len(obstacles)))
    normal = np.zeros((len(q), len(obstacles), 2))
    if nc:
        dist[:, :nc], normal[:, :nc] = sc.circles.nearest(q)
    if obstacles.n_polygons:
        rel = q[:, None, :] - sc.p_ref
        bound = np.sqrt((rel * rel).sum(-1)) - sc.p_size  # (P, Q) <= the true distance
        e, k = np.nonzero(bound <= params.rho0_m)
        dist[:, nc:] = bound
        if len(e):
            d, n = outline_nearest(q[e], *obstacles.edges(k))  # pairwise
            dist[e, nc + k] = d
            normal[e, nc + k] = n
    u_rep, f_rep = _repulsion(dist, normal, to_goal, rho_g, params, improved)
    return u + u_rep, f + f_rep, dist.min(-1)


@dataclass(frozen=True)
class _Screen:
    circles: Obstacles
    p_ref: np.ndarray
    p_size: np.ndarray


_PREPARED_MAX = 256  # near sets kept per field: a long mission meets many, each a few kB

_SCREENS: weakref.WeakKeyDictionary[Obstacles, _Screen] = weakref.WeakKeyDictionary()


def _screen(obstacles: Obstacles) -> _Screen:
    """The circles alone and the polygons' bounding circles, once per obstacle set."""
    sc = _SCREENS.get(obstacles)
    if sc is None:
        nc = obstacles.n_circles
        sc = _Screen(Obstacles(obstacles.centers, obstacles.radii),
                     obstacles.reference_points()[nc:], obstacles.size()[nc:])
        _SCREENS[obstacles] = sc
    return sc


# ---------------------------------------------------------------------- helpers
def _point_repulsion(dist: np.ndarray, normal: np.ndarray, to_goal: np.ndarray, rho_g: float,
                     params: ApfParams) -> tuple[float, np.ndarray]:
    """Eq. (8)-(11) at one point from the obstacles within rho0: dist (K,), normal (K, 2).

    ``_repulsion(..., improved=True)`` with its array operations in the same order (so the
    same bits), minus what a single point inside the range does not need: the rho0 mask
    (every dist is <= rho0) and the broadcasting of the goal distance.
    """
    k = params.k_rep
    rho = np.maximum(dist, params.min_distance_m)
    inv = 1.0 / rho - 1.0 / params.rho0_m
    g2 = rho_g * rho_g
    inv2 = float((inv * inv).sum())
    mag1 = k * (inv / (rho * rho)) * g2  # Eq. (10), away from the obstacle
    # Eq. (11): K_rep (..)^2 rho_g along unit(q_g - q); rho_g * unit = to_goal.
    return 0.5 * k * inv2 * g2, (mag1[:, None] * normal).sum(0) + (k * inv2) * to_goal


def _few_repulsion(diff: np.ndarray, norm: np.ndarray, dist: np.ndarray, near: list[int],
                   to_goal: np.ndarray, rho_g: float, params: ApfParams
                   ) -> tuple[float, np.ndarray] | None:
    """``_point_repulsion`` from one or two repelling circles, in Python floats.

    The common case of a planner step in open water, where a dozen small-array numpy calls
    cost more than the arithmetic. With one or two terms every sum has a single order and
    each operation is the same IEEE one, so the result is the same to the bit. None (the
    caller takes the array path) at a circle's centre.
    """
    terms = []
    for i in near:
        n = float(norm[i])
        if n <= _EPS:
            return None
        dx, dy = diff[i].tolist()
        terms.append((float(dist[i]), dx / n, dy / n))
    return _terms_repulsion(terms, to_goal, rho_g, params)


def _few_outline_repulsion(dist: np.ndarray, normal: np.ndarray, to_goal: np.ndarray,
                           rho_g: float, params: ApfParams) -> tuple[float, np.ndarray]:
    """``_repulsion(..., improved=True)`` of one or two chart polygons (dist (K,), normal
    (K, 2) from their outlines), in Python floats: those beyond rho0 add exact zeros there."""
    rho0 = params.rho0_m
    terms = [(d, nx, ny) for d, (nx, ny) in zip(dist.tolist(), normal.tolist(), strict=True)
             if d <= rho0]
    return _terms_repulsion(terms, to_goal, rho_g, params)


def _terms_repulsion(terms: list[tuple[float, float, float]], to_goal: np.ndarray,
                     rho_g: float, params: ApfParams) -> tuple[float, np.ndarray]:
    """Eq. (8)-(11) from a few (distance, normal north, normal east) terms, all within rho0,
    in the operation order of ``_point_repulsion``."""
    k = params.k_rep
    md = params.min_distance_m
    inv0 = 1.0 / params.rho0_m
    g2 = rho_g * rho_g
    inv2 = fx = fy = 0.0  # numpy's sums start from +0.0 too (the sign of a zero sum)
    for d, nx, ny in terms:
        rho = max(d, md)
        inv = 1.0 / rho - inv0
        mag = k * (inv / (rho * rho)) * g2
        inv2 += inv * inv
        fx += mag * nx
        fy += mag * ny
    ki = k * inv2
    tx, ty = to_goal.tolist()
    return 0.5 * k * inv2 * g2, np.array([fx + ki * tx, fy + ki * ty])


def _repulsion(
    dist: np.ndarray,
    normal: np.ndarray,
    to_goal: np.ndarray,
    rho_g: np.ndarray,
    params: ApfParams,
    improved: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Sum of Eq. (3)/(4) or Eq. (8)-(11) over obstacles from their distances and normals.

    dist (..., K), normal (..., K, 2), to_goal (..., 2), rho_g (...,).
    """
    rho0 = params.rho0_m
    rho = np.maximum(dist, params.min_distance_m)
    inv = np.where(dist <= rho0, 1.0 / rho - 1.0 / rho0, 0.0)  # (1/rho_o - 1/rho0), 0 outside
    if not improved:
        k = params.k_rep_traditional
        u = 0.5 * k * (inv * inv).sum(-1)  # Eq. (3)
        mag = k * inv / (rho * rho)  # Eq. (4)
        return u, (mag[..., None] * normal).sum(-2)
    k = params.k_rep
    g2 = rho_g * rho_g
    inv2 = (inv * inv).sum(-1)
    u = 0.5 * k * inv2 * g2  # Eq. (8)
    mag1 = k * (inv / (rho * rho)) * g2[..., None]  # Eq. (10), away from the obstacle
    f1 = (mag1[..., None] * normal).sum(-2)
    # Eq. (11): K_rep (..)^2 rho_g along unit(q_g - q); rho_g * unit = to_goal.
    f2 = (k * inv2)[..., None] * to_goal
    return u, f1 + f2
