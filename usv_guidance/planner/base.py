"""The APF step machinery every planner shares: :class:`ApfPlanner`.

One :meth:`ApfPlanner.step` per call: the field at the position (Eq. (1)-(11)), the trap test of
step 1 (and the limit-cycle watch), the escape in progress and its release (step 9), then a
turn-limited, clearance-aware move. Subclasses decide what a trap does (:mod:`.traditional`,
:mod:`.improved`, :mod:`.sa`).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from .escape import Escape, EscapeEvent
from .interface import PlannerStep
from .obstacles import Obstacles
from .potential import PointField
from .settings import PlannerConfig
from .trap import CycleWatch, is_trapped
from .visibility import VisibilityGraph

__all__ = ["ApfPlanner", "TOUCH_M", "as_point", "limit_turn", "unit_vector"]

# A segment closer than this to an obstacle touches it: the clearance of a segment aimed through
# a point obstacle comes out as rounding residue (~1e-17 m), not 0.
TOUCH_M = 1e-6


class ApfPlanner:
    """APF step machinery shared by every planner; subclasses decide what a trap does.

    Not thread-safe; one instance per vessel. ``step`` is the only method called per tick.
    """

    name = "apf"
    improved = True
    turn_limited = False  # whether ``max_turn_deg`` applies (the improved planner only)
    watches_cycles = False  # whether ``trap.limit_cycle`` applies (the improved planner only)

    def __init__(self, config: PlannerConfig, obstacles: Obstacles, goal: Any, *,
                 seed: int = 0, name: str | None = None) -> None:
        if name is not None:
            self.name = name
        self.config = config
        self.obstacles = obstacles
        self._point_field = PointField(obstacles)
        self.goal = as_point(goal)
        self.rng = np.random.default_rng(seed)
        self._history: deque[tuple[float, float]] = deque(maxlen=config.trap.history)
        self._escape: Escape | None = None
        self._pending: list[EscapeEvent] = []
        self._minima = np.zeros((0, 2))
        self._minima_amp = np.zeros(0)
        self._k = -1
        self._enclosure = 0.0
        self._stall_at: np.ndarray | None = None
        self._traps: list[np.ndarray] = []  # trap positions on this leg
        self._last_q: np.ndarray = self.goal
        self._last_t = 0.0
        self._graph: VisibilityGraph | None = None  # built on the first visibility route
        self._turn_limit = math.radians(config.max_turn_deg) if self.turn_limited else math.pi
        self._heading: np.ndarray | None = None  # the last commanded unit direction
        trap = config.trap
        self._cycles = CycleWatch(trap.cycle_window, trap.cycle_min_lag) if (
            self.watches_cycles and trap.limit_cycle
            and trap.cycle_window > trap.cycle_min_lag) else None
        self._cause = "local_minimum"  # of the trap being started

    # ------------------------------------------------------------------ public
    def set_goal(self, goal: Any) -> None:
        """Start the next leg toward ``goal`` (2,); remembered minima are kept."""
        self.goal = as_point(goal)
        self._history.clear()
        if self._cycles is not None:
            self._cycles.clear()
        self._stall_at = None
        self._traps = []
        if self._escape is not None:
            self._pending += self._end_escape(self._last_q, self._last_t, "failed")

    def set_obstacles(self, obstacles: Obstacles) -> None:
        """Replace the obstacle set (e.g. a downloaded fence).

        A swarm target or boundary follow in progress is kept (the safety step sees the new
        obstacles); a visibility route was planned on the old map, so it ends as failed and
        the next trap plans again.
        """
        self.obstacles = obstacles
        self._point_field = PointField(obstacles)
        self._graph = None
        if self._escape is not None and self._escape.route is not None:
            self._pending += self._end_escape(self._last_q, self._last_t, "failed")

    def step(self, position: Any, *, heading: float | None = None, speed: float | None = None,
             t: float | None = None, step_m: float | None = None) -> PlannerStep:
        """One step as :meth:`~.interface.Planner.step`: the improved planner limits the
        commanded turn to ``max_turn_deg`` from the heading; ``speed`` is accepted for callers
        that know it and is not used yet (the step length already comes as ``step_m``)."""
        cfg = self.config
        q = as_point(position)
        self._k += 1
        self._last_q = q
        tt = float(self._k) if t is None else float(t)
        self._last_t = tt
        if heading is not None and math.isfinite(heading):
            h = math.radians(float(heading))
            self._heading = np.array([math.cos(h), math.sin(h)])
        step = cfg.step_m if step_m is None else float(step_m)
        events, self._pending = self._pending, []
        to_goal = self.goal - q
        rho_g = math.hypot(to_goal[0], to_goal[1])
        if rho_g <= cfg.goal_tolerance_m:
            if self._escape is not None:
                events += self._end_escape(q, tt, "reached")
            return self._result(np.zeros(2), q, np.zeros(2), "reached", True, events)
        u, f, clear = self._field(q)
        if self._escape is not None:
            outcome = self._release(q, f)
            if outcome is not None:
                events += self._end_escape(q, tt, outcome)
        hist = self._history
        esc = self._escape
        watching = esc is None or (esc.follow_side == 0 and esc.route is None
                                   and cfg.escape.redetect)
        trapped = watching and len(hist) == hist.maxlen and is_trapped(
            hist, q, step, math.hypot(f[0], f[1]),
            ratio=cfg.trap.displacement_ratio, force_epsilon=cfg.trap.force_epsilon,
        )
        hist.append((q[0], q[1]))
        cycle = self._cycles is not None and self._cycles.update(
            q, rho_g, cfg.trap.cycle_radius_ratio * step, step)
        if trapped or cycle:
            if self._escape is not None:
                events += self._end_escape(q, tt, "failed")
            hist.clear()
            if self._cycles is not None:
                self._cycles.clear()
            self._cause = "local_minimum" if trapped else "limit_cycle"
            events += (self._on_trap if trapped else self._on_cycle)(q, u, f, tt)
            if self._escape is not None:
                self._escape.cause = self._cause
        direction, f_cmd = self._direction(q, f, step)
        mode = self._mode()
        return self._move(q, direction, f_cmd, step, clear, rho_g, mode, events)

    # ------------------------------------------------------------------ subclass hooks
    def _on_trap(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        """Step 1 fired at q: record it (traditional) or start an escape (the others)."""
        raise NotImplementedError

    def _on_cycle(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        """A limit cycle closed at q (only planners that ``watches_cycles`` see one)."""
        raise NotImplementedError

    def _direction(self, q: np.ndarray, f: np.ndarray, step: float) -> tuple[np.ndarray,
                                                                            np.ndarray]:
        """The commanded unit direction and force; F/|F| for the plain APF (Eq. 6-7)."""
        return unit_vector(f), f

    def _mode(self) -> str:
        return "goal" if self._escape is None else "escape"

    # ------------------------------------------------------------------ shared machinery
    def _field(self, q: np.ndarray) -> tuple[float, np.ndarray, float]:
        """Potential, force and clearance at q, with the remembered minima's bumps."""
        u, f, clear = self._point_field(q, self.goal, self.config.apf, improved=self.improved)
        if len(self._minima):
            mu, mf = self._minima_field(q)
            u, f = u + float(mu), f + mf
        return u, f, clear

    def _minima_field(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A Gaussian bump of potential on each escaped minimum (an improvement).

        points (..., 2) -> potential (...,), force (..., 2). Each bump's amplitude was set when
        its minimum was escaped, so that its slope beats the attraction that made the minimum.
        """
        p = points if type(points) is np.ndarray and points.ndim == 1 else (
            np.asarray(points, dtype=float)[..., None, :])  # one point: (2,) broadcasts alone
        diff = p - self._minima  # (..., M, 2)
        s2 = self.config.escape.minima_sigma_m ** 2
        # x / (-c) is -(x / c) to the bit (IEEE division is sign-symmetric): one op fewer.
        e = self._minima_amp * np.exp((diff * diff).sum(-1) / (-2.0 * s2))
        return e.sum(-1), (e[..., None] * diff).sum(-2) / s2

    def _remember(self, minimum: np.ndarray) -> None:
        esc = self.config.escape
        if not esc.remember_minima:
            return
        rho_g = float(np.hypot(*(self.goal - minimum)))
        if rho_g < 3.0 * esc.minima_sigma_m:
            return  # a bump this close would wall off the goal itself
        amp = esc.minima_gain * self.config.apf.k_att * max(rho_g, esc.minima_sigma_m) * (
            esc.minima_sigma_m
        )
        self._minima = np.vstack([self._minima, minimum])
        self._minima_amp = np.append(self._minima_amp, amp)

    def _release(self, q: np.ndarray, f: np.ndarray) -> str | None:
        """Step 9: drop the target when reached, or when F no longer points at the minimum."""
        esc, cfg = self._escape, self.config.escape
        assert esc is not None
        if esc.follow_side:
            return self._follow_release(q, f, esc)
        if esc.route is not None:
            return self._route_release(q, esc)
        if esc.target is not None:
            d = esc.target - q
            if math.hypot(d[0], d[1]) <= max(cfg.release_distance_m, self.config.step_m):
                return "reached"
        back = esc.minimum - q
        if math.hypot(back[0], back[1]) >= cfg.min_travel_m and float(f @ back) < 0.0:
            return "force_turned"
        if self._k - esc.start_step >= cfg.max_steps:
            return "failed"
        return None

    def _follow_release(self, q: np.ndarray, f: np.ndarray, esc: Escape) -> str | None:
        """Leave the boundary once closer to the goal than the trap, with the way ahead free.

        Tangent-bug's leave rule: progress on the trap's goal distance, the force not pushing
        into the followed boundary, and a free straight run of rho0 toward the goal.
        """
        cfg = self.config
        to_goal = self.goal - q
        rho_g = math.hypot(to_goal[0], to_goal[1])
        if rho_g < esc.rho_g_start - cfg.step_m:
            dist, normal = self.obstacles.nearest(q)
            ahead = q + to_goal * (min(cfg.apf.rho0_m, rho_g) / max(rho_g, 1e-9))
            if float(f @ normal[int(dist.argmin())]) >= 0.0 and float(
                self.obstacles.segment_clearance(q, ahead)
            ) > cfg.safety.margin_m:
                return "force_turned"
        if self._k - esc.start_step >= cfg.escape.follow_max_steps:
            return "failed"
        return None

    def _route_release(self, q: np.ndarray, esc: Escape) -> str | None:
        """Advance along the route's vertices; done at the last one or when the goal is in view."""
        cfg = self.config
        assert esc.route is not None
        reach = max(cfg.escape.release_distance_m, cfg.step_m)
        # A route to the goal keeps its last vertex: the goal tolerance ends that escape.
        keep = 1 if esc.to_goal else 0
        while len(esc.route) > keep and float(np.hypot(*(esc.route[0] - q))) <= reach:
            esc.route.pop(0)
        if not esc.route:
            return "reached"
        esc.target = esc.route[0]
        if not esc.to_goal and float(
            self.obstacles.segment_clearance(q, self.goal)
        ) > cfg.escape.follow_distance_m:
            return "force_turned"
        if self._k - esc.start_step >= esc.budget:
            return "failed"
        return None

    @property
    def escape_budget(self) -> int | None:
        """Steps the escape in progress may last before it fails (None: no escape)."""
        esc = self._escape
        if esc is None:
            return None
        cfg = self.config.escape
        if esc.budget:
            return esc.budget
        return cfg.follow_max_steps if esc.follow_side else cfg.max_steps

    def _route_escape(self, q: np.ndarray, u: float, score: float, severe: bool,
                      route: list[np.ndarray], *, to_goal: bool = False) -> Escape:
        """An escape along ``route`` (its vertices after q), with a budget of its own length.

        A route is a plan of known length L: it is given L / step_m steps to fly it plus
        ``follow_max_steps`` for what the turn limit and the safety step add. A fixed budget
        failed routes round the long islands of real coasts half-way (7.5 km at the default
        1500 steps), and the field then led back into the bays the route was leading round.
        """
        pts = np.vstack([q, *route])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        budget = self.config.escape.follow_max_steps + math.ceil(length / self.config.step_m)
        return Escape(minimum=q, u_min=u, start_step=self._k, enclosure=score, severe=severe,
                      target=route[0], route=route, to_goal=to_goal, budget=budget)

    def _end_escape(self, q: np.ndarray, t: float, outcome: str) -> list[EscapeEvent]:
        esc = self._escape
        assert esc is not None
        self._escape = None
        self._remember(esc.minimum)
        return [self._event("escape_ended", q, t, esc, outcome)]

    def _event(self, kind: str, q: np.ndarray, t: float, esc: Escape,
               outcome: str | None) -> EscapeEvent:
        vt = None if esc.target is None else (float(esc.target[0]), float(esc.target[1]))
        cause = self._cause if kind == "trap_detected" else esc.cause
        return EscapeEvent(
            kind=kind, step=self._k, t=t, position=(float(q[0]), float(q[1])),
            enclosure=esc.enclosure, severe=esc.severe, particles=esc.particles,
            iterations=esc.iterations, search_radius=esc.radius, virtual_target=vt,
            score=esc.score, outcome=outcome, pso_time_s=esc.pso_time_s, planner=self.name,
            cause=cause,
        )

    def _move(self, q: np.ndarray, direction: np.ndarray, f: np.ndarray, step: float,
              clear: float, rho_g: float, mode: str,
              events: list[EscapeEvent]) -> PlannerStep:
        """Turn a direction into a safe next point; the last step lands on the goal."""
        if rho_g <= step and self._segment_free(q, self.goal):
            direction = (self.goal - q) / rho_g
            return self._result(direction, self.goal.copy(), f, mode, False, events)
        # Scalar truth tests (a NaN counts as nonzero, as in ndarray.any): a per-step saving.
        moving = bool(direction[0] or direction[1])
        if self._heading is not None and moving:
            direction = limit_turn(self._heading, direction, self._turn_limit)
        safety = self.config.safety
        if safety.enabled and clear - step <= safety.margin_m:
            direction = self._safe_direction(q, direction, step, clear)
            moving = bool(direction[0] or direction[1])
            if not moving:
                mode = "stalled"
        if moving:
            self._heading = direction
        return self._result(direction, q + step * direction, f, mode, False, events)

    def _segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        if not len(self.obstacles):
            return True
        return bool(self.obstacles.segment_clearance(a, b) > TOUCH_M)

    def _safe_direction(self, q: np.ndarray, want: np.ndarray, step: float,
                        clear: float) -> np.ndarray:
        """The free direction closest to ``want`` whose whole segment keeps clear of obstacles.

        Probes directions at multiples of ``probe_deg`` either side of ``want`` in one call;
        a segment is free when its clearance is at least the margin (or, when the vessel is
        already inside the margin, half its present clearance: it may not get closer). From
        inside an obstacle, the way out is along the nearest boundary's outward normal.
        """
        safety = self.config.safety
        if not want.any():
            return want
        n = int(180.0 // safety.probe_deg)
        k = np.arange(-n, n + 1)
        offs = np.radians(safety.probe_deg) * k[np.argsort(np.abs(k), kind="stable")]
        base = math.atan2(want[1], want[0])
        dirs = np.stack([np.cos(base + offs), np.sin(base + offs)], axis=-1)
        seg = self.obstacles.segment_clearance(q, q + step * dirs)
        need = min(safety.margin_m, 0.5 * max(clear, 0.0))
        ok = (seg >= need) & (seg > TOUCH_M)  # touching (to rounding) is never free
        if ok[0]:
            return want
        if ok.any():
            return dirs[int(ok.argmax())]
        if (seg > TOUCH_M).any():
            return dirs[int(seg.argmax())]
        if clear <= 0.0:
            # Already inside (a boat blown onto an island): leave by the shortest way out.
            dist, normal = self.obstacles.nearest(q)
            return normal[int(dist.argmin())].copy()
        return np.zeros(2)

    def _result(self, direction: np.ndarray, nxt: np.ndarray, f: np.ndarray, mode: str,
                reached: bool, events: list[EscapeEvent]) -> PlannerStep:
        esc = self._escape
        vt = None if esc is None or esc.target is None else esc.target.copy()
        return PlannerStep(direction, nxt, f, mode, vt, self._enclosure, reached, tuple(events))



def as_point(value: Any) -> np.ndarray:
    p = np.array(value, dtype=float).reshape(-1)
    if p.shape != (2,) or not (math.isfinite(p[0]) and math.isfinite(p[1])):
        raise ValueError(f"expected a finite [north, east] point, got {value!r}")
    return p



def limit_turn(heading: np.ndarray, want: np.ndarray, limit: float) -> np.ndarray:
    """``want`` (unit) turned back toward ``heading`` (unit) so the two differ by <= limit rad.

    A reversal (exactly 180 degrees) turns to starboard (clockwise, bearing increasing).
    """
    if limit >= math.pi:
        return want
    cross = heading[0] * want[1] - heading[1] * want[0]
    dot = heading[0] * want[0] + heading[1] * want[1]
    ang = math.atan2(cross, dot)
    if abs(ang) <= limit:
        return want
    a = math.atan2(heading[1], heading[0]) + math.copysign(limit, ang if ang else 1.0)
    return np.array([math.cos(a), math.sin(a)])


def unit_vector(v: np.ndarray) -> np.ndarray:
    n = math.hypot(v[0], v[1])
    if n <= 0.0 or not math.isfinite(n):
        return np.zeros(2)
    return v / n
