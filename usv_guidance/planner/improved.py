"""The ``improved`` planner: the paper's Eq. (8)-(11) repulsion and PSO virtual target.

Sun et al. 2026, section 2.2-2.3 (steps 1-9, Eq. (12)-(15)): in a local minimum, a seeded swarm
searches the free sector for a virtual target; with the improvements of :mod:`.factory`'s list
(remembered minima, line of sight, the fallback on a repeat trap, the limit-cycle route).
"""

from __future__ import annotations

import time

import numpy as np

from .base import ApfPlanner, unit_vector
from .escape import Escape, EscapeEvent
from .obstacles import Obstacles
from .pso import INFEASIBLE, minimize, seed_swarm, virtual_target_cost
from .trap import free_sector
from .visibility import VisibilityGraph

__all__ = ["ImprovedPlanner"]


class ImprovedPlanner(ApfPlanner):
    """The paper: Eq. (8)-(11) repulsion and a PSO virtual target in local minima."""

    name = "improved"
    improved = True
    turn_limited = True
    watches_cycles = True

    def _on_trap(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        """Steps 2-7: enclosure, escalation, tangent sector, seeded swarm, gbest as target.

        With ``escape.boundary_fallback``, a repeat trap means the virtual target did not get
        the vessel clear: it takes the fallback instead (the visibility route, or a
        tangent-bug-like boundary follow; an improvement on the paper). A repeat is any trap
        after the first on this leg (``escape.repeat_scope: leg``) or one within
        ``revisit_radius_m`` of an earlier one (``radius``). On a real coast a swarm target
        that got the vessel out of one bay led it into the next (on the coastline bench half the
        pairs' second traps lay 60 m - 2.9 km from their first), and every dive into a bay
        costs its depth twice; the leg's first trap is still the paper's escape.
        """
        cfg = self.config
        pso = cfg.pso
        sector = free_sector(q, self.obstacles, cfg.apf.rho0_m,
                             reading=cfg.trap.enclosure_reading)
        severe = sector.score > cfg.trap.severe_enclosure
        self._enclosure = sector.score
        revisit = bool(self._traps) if cfg.escape.repeat_scope == "leg" else any(
            float(np.hypot(*(q - p))) <= cfg.escape.revisit_radius_m for p in self._traps)
        self._traps.append(q)
        if cfg.escape.boundary_fallback and revisit and len(self.obstacles):
            return self._start_follow(q, u, t, sector.score, severe)
        n = pso.severe_particles if severe else pso.particles
        iters = pso.severe_iterations if severe else pso.iterations
        radius = pso.severe_search_radius_m if severe else pso.search_radius_m
        t0 = time.perf_counter()
        swarm = seed_swarm(self.rng, q, radius, n, sector.start, sector.width,
                           pso.sector_share, pso.min_radius_fraction)
        margin = cfg.safety.margin_m if cfg.safety.enabled else 0.0
        extra = self._minima_field if len(self._minima) else None
        local = _within(self.obstacles, q, radius + cfg.apf.rho0_m)
        reach = max(cfg.escape.release_distance_m, cfg.step_m)  # step 9's "reached"

        def objective(points: np.ndarray) -> np.ndarray:
            return virtual_target_cost(
                points, q, self.goal, local, cfg.apf, pso.weights,
                improved=self.improved, extra_potential=extra, margin_m=margin,
                line_of_sight=cfg.escape.line_of_sight,
                sector=(sector.start, sector.width) if pso.sector_constraint else None,
                min_distance_m=reach if cfg.escape.target_beyond_release else 0.0,
            )

        res = minimize(objective, swarm, q, radius, iters, pso, self.rng)
        elapsed = time.perf_counter() - t0
        found = res.value < 0.5 * INFEASIBLE
        esc = Escape(minimum=q, u_min=u, start_step=self._k, enclosure=sector.score,
                     severe=severe, particles=n, iterations=res.iterations, radius=radius,
                     target=res.best.copy() if found else None,
                     score=res.value if found else None, pso_time_s=elapsed)
        self._escape = esc
        events = [self._event("trap_detected", q, t, esc, None)]
        if not found:
            events += self._end_escape(q, t, "failed")
        return events

    def _on_cycle(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        """A limit cycle: the shortest route on the known map, all the way to the goal.

        The field itself makes the orbit (a swarm target is released back into it, and a
        boundary follow circles an island for ever when the goal lies off its stand-off), so
        with the visibility fallback the route's last vertex is the goal and the goal
        tolerance ends the escape. Without it, the cycle is escaped like a trap.
        """
        esc = self.config.escape
        if esc.boundary_fallback and esc.fallback == "visibility" and len(self.obstacles):
            route = self._route(q, to_goal=True)
            if route is not None:
                sector = free_sector(q, self.obstacles, self.config.apf.rho0_m,
                                     reading=self.config.trap.enclosure_reading)
                self._enclosure = sector.score
                self._traps.append(q)
                self._escape = self._route_escape(
                    q, u, sector.score, sector.score > self.config.trap.severe_enclosure, route,
                    to_goal=True)
                return [self._event("trap_detected", q, t, self._escape, None)]
        return self._on_trap(q, u, f, t)

    def _start_follow(self, q: np.ndarray, u: float, t: float, score: float,
                      severe: bool) -> list[EscapeEvent]:
        """Begin following the nearest boundary, on the side that heads more toward the goal."""
        if self.config.escape.fallback == "visibility":
            route = self._route(q)
            if route is not None:
                esc = self._route_escape(q, u, score, severe, route)
                self._escape = esc
                return [self._event("trap_detected", q, t, esc, None)]
        dist, normal = self.obstacles.nearest(q)
        n = normal[int(dist.argmin())]
        tangent = np.array([-n[1], n[0]])
        side = 1 if float(tangent @ (self.goal - q)) >= 0.0 else -1
        esc = Escape(minimum=q, u_min=u, start_step=self._k, enclosure=score, severe=severe,
                     follow_side=side, rho_g_start=float(np.hypot(*(self.goal - q))))
        self._escape = esc
        return [self._event("trap_detected", q, t, esc, None)]

    def _route(self, q: np.ndarray, *, to_goal: bool = False) -> list[np.ndarray] | None:
        """The shortest path's vertices from q to the goal (visibility graph), or None.

        Without ``to_goal`` the inner vertices (None when the goal is in view); with it, every
        vertex after q, the goal last.

        The graph of the current obstacle set is built on the first route of any planner on
        it and kept (:meth:`VisibilityGraph.shared`: its edge verdicts are cached across
        routes, legs and planners); each route is a bounded A* query
        (``escape.route_max_expansions``), see :mod:`usv_guidance.planner.visibility`.
        """
        esc = self.config.escape
        if self._graph is None:
            self._graph = VisibilityGraph.shared(self.obstacles, esc.follow_distance_m, sides=8)
        opt = self._graph.shortest_path(q, self.goal, max_expansions=esc.route_max_expansions)
        if not opt.feasible or len(opt.path) < (2 if to_goal else 3):
            return None
        return [v.copy() for v in opt.path[1:None if to_goal else -1]]

    def _direction(self, q: np.ndarray, f: np.ndarray, step: float) -> tuple[np.ndarray,
                                                                            np.ndarray]:
        """Step 8: goal + virtual-target attraction + repulsion (or the boundary tangent)."""
        esc = self._escape
        if esc is not None and esc.route is not None and esc.target is not None:
            return unit_vector(esc.target - q), f
        if esc is not None and esc.follow_side:
            dist, normal = self.obstacles.nearest(q)
            k = int(dist.argmin())
            n = normal[k]
            df = self.config.escape.follow_distance_m
            err = min(max((float(dist[k]) - df) / df, -1.0), 1.0)
            d = esc.follow_side * np.array([-n[1], n[0]]) - err * n
            return unit_vector(d), f
        if esc is None or esc.target is None:
            return unit_vector(f), f
        f_cmd = f + self.config.escape.k_virtual * (esc.target - q)
        return unit_vector(f_cmd), f_cmd



def _within(obstacles: Obstacles, q: np.ndarray, reach: float) -> Obstacles:
    """The obstacles that come within ``reach`` of q (by bounding circle); the rest cannot
    act on a swarm confined to a disc of radius reach - rho0 around q, nor block its view."""
    ref, size = obstacles.reference_points(), obstacles.size()
    return _subset(obstacles, np.linalg.norm(ref - q, axis=-1) - size <= reach)


def _subset(obstacles: Obstacles, keep: np.ndarray) -> Obstacles:
    """The obstacles where ``keep`` (K,) is True, circles then polygons as before."""
    nc = obstacles.n_circles
    polys = tuple(p for p, k in zip(obstacles.polygons, keep[nc:], strict=True) if k)
    return Obstacles(obstacles.centers[keep[:nc]], obstacles.radii[keep[:nc]], polys)

