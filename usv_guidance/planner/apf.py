"""The planners: one step per call, picked by name, all behind one interface.

Sun et al. 2026, "Path planning for unmanned surface vehicles based on improved artificial
potential field method" (Ship Science and Technology 48(4)). ``improved`` is the paper's method:
the improved repulsion of Eq. (8)-(11) and, in a local minimum, the PSO virtual target of
section 2.2-2.3 (steps 1-9, Eq. (12)-(15)), with named improvements on by default: a potential
bump on each escaped minimum (``escape.remember_minima``), targets visible from the minimum
(``escape.line_of_sight``) and beyond the release distance (``escape.target_beyond_release``), a
fallback when a trap repeats on the leg after the swarm's target (``escape.boundary_fallback``:
the visibility-graph route on the known map, or tangent-bug boundary following,
``escape.fallback``; which trap is a repeat: ``escape.repeat_scope``), a step that never enters
an obstacle (``safety.enabled``), a commanded turn of at most ``max_turn_deg`` per step, Eq.
(14) read on the repelling boundary (``trap.enclosure_reading: boundary``) and a limit-cycle
test beside step 1's (``trap.limit_cycle``: an orbit escaped by the route to the goal);
``improved-paper`` switches them off and is the paper's behaviour.
``traditional`` is the plain APF of Eq. (1)-(7), which honestly stalls in the paper's traps.
``sa`` is the APF with a simulated-annealing escape after the paper's ref. [14] (Zhao et al.
2022).

The caller gives the current position (and heading, speed and time when it knows them) and gets
a :class:`PlannerStep`: the commanded unit direction, the next point at ``step_m`` along it, the
mode and any :class:`EscapeEvent` that happened. Everything is numpy; the only clock read is
``time.perf_counter`` to time the swarm search. Randomness comes from one seeded
``numpy.random.Generator``, so a scenario, config and seed give a bit-identical path.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .obstacles import Obstacles
from .potential import ApfParams, PointField, field_at
from .pso import INFEASIBLE, PsoParams, minimize, seed_swarm, virtual_target_cost
from .trap import READINGS, CycleWatch, enclosure_score, free_sector, is_trapped
from .visibility import VisibilityGraph

__all__ = [
    "PLANNERS",
    "REPEAT_SCOPES",
    "PlannerConfig",
    "TrapParams",
    "EscapeParams",
    "SafetyParams",
    "SaParams",
    "RunParams",
    "EscapeEvent",
    "PlannerStep",
    "Planner",
    "make_planner",
]

PLANNERS = ("improved", "improved-paper", "traditional", "sa")

# Which earlier traps make a trap a repeat (``escape.repeat_scope``): any on this leg, or one
# within ``escape.revisit_radius_m``.
REPEAT_SCOPES = ("leg", "radius")

# A segment closer than this to an obstacle touches it: the clearance of a segment aimed through
# a point obstacle comes out as rounding residue (~1e-17 m), not 0.
_TOUCH_M = 1e-6


# ---------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class TrapParams:
    """Step 1-2: trap detection and the severe-enclosure threshold."""

    history: int = field(default=4, metadata={"min": 2})
    displacement_ratio: float = field(default=3.0, metadata={"min": 0.0, "min_exclusive": True})
    force_epsilon: float = field(default=1e-9, metadata={"min": 0.0})
    severe_enclosure: float = field(default=0.6, metadata={"min": 0.0, "max": 1.0})
    enclosure_reading: str = field(default="boundary", metadata={"choices": READINGS})
    limit_cycle: bool = True
    cycle_window: int = field(default=200, metadata={"min": 2})
    cycle_min_lag: int = field(default=12, metadata={"min": 2})
    cycle_radius_ratio: float = field(default=1.0, metadata={"min": 0.0, "min_exclusive": True})


@dataclass(frozen=True)
class EscapeParams:
    """Steps 8-9: the virtual-target force, its release rule, and the improvements."""

    k_virtual: float = field(default=1.0, metadata={"min": 0.0, "min_exclusive": True})
    release_distance_m: float = field(default=10.0, metadata={"min": 0.0})
    min_travel_m: float = field(default=10.0, metadata={"min": 0.0})
    max_steps: int = field(default=400, metadata={"min": 1})
    remember_minima: bool = True
    minima_gain: float = field(default=3.0, metadata={"min": 0.0})
    minima_sigma_m: float = field(default=40.0, metadata={"min": 0.0, "min_exclusive": True})
    line_of_sight: bool = True
    target_beyond_release: bool = True
    redetect: bool = True
    boundary_fallback: bool = True
    fallback: str = field(default="visibility", metadata={"choices": ("boundary", "visibility")})
    repeat_scope: str = field(default="leg", metadata={"choices": REPEAT_SCOPES})
    revisit_radius_m: float = field(default=30.0, metadata={"min": 0.0})
    follow_distance_m: float = field(default=8.0, metadata={"min": 0.0, "min_exclusive": True})
    follow_max_steps: int = field(default=1500, metadata={"min": 1})
    route_max_expansions: int = field(default=4000, metadata={"min": 1})


@dataclass(frozen=True)
class SafetyParams:
    """The clearance-aware step: never command a segment into an obstacle."""

    enabled: bool = True
    margin_m: float = field(default=4.0, metadata={"min": 0.0})
    probe_deg: float = field(default=10.0, metadata={"min": 1.0, "max": 90.0})


@dataclass(frozen=True)
class SaParams:
    """The ``sa`` baseline's simulated-annealing escape (ref. [14])."""

    trials: int = field(default=16, metadata={"min": 1})
    t0: float = field(default=5000.0, metadata={"min": 0.0, "min_exclusive": True})
    cooling: float = field(default=0.97, metadata={"min": 0.0, "min_exclusive": True,
                                                   "max": 1.0})
    t_min: float = field(default=1.0, metadata={"min": 0.0, "min_exclusive": True})


@dataclass(frozen=True)
class RunParams:
    """The offline kinematic run's budget (``usv-guidance plan``)."""

    max_steps: int = field(default=4000, metadata={"min": 1})
    no_progress_steps: int = field(default=600, metadata={"min": 1})
    nominal_speed_mps: float = field(default=2.0, metadata={"min": 0.0, "min_exclusive": True})


@dataclass(frozen=True)
class PlannerConfig:
    """The ``planner`` config section; defaults equal configs/default.yaml."""

    step_m: float = field(default=5.0, metadata={"min": 0.0, "min_exclusive": True})
    goal_tolerance_m: float = field(default=5.0, metadata={"min": 0.0, "min_exclusive": True})
    max_turn_deg: float = field(default=60.0, metadata={"min": 0.0, "min_exclusive": True,
                                                        "max": 180.0})
    apf: ApfParams = field(default_factory=ApfParams)
    trap: TrapParams = field(default_factory=TrapParams)
    pso: PsoParams = field(default_factory=PsoParams)
    escape: EscapeParams = field(default_factory=EscapeParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    sa: SaParams = field(default_factory=SaParams)
    run: RunParams = field(default_factory=RunParams)


# ---------------------------------------------------------------------- results
@dataclass(frozen=True)
class EscapeEvent:
    """One trap detection or one escape ending; data, never a print."""

    kind: str  # "trap_detected" | "escape_ended"
    step: int
    t: float
    position: tuple[float, float]
    enclosure: float
    severe: bool
    particles: int
    iterations: int
    search_radius: float
    virtual_target: tuple[float, float] | None
    score: float | None
    outcome: str | None  # None on trap_detected; "reached" | "force_turned" | "failed"
    pso_time_s: float
    planner: str
    cause: str = "local_minimum"  # trap_detected: "local_minimum" (step 1) | "limit_cycle"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict (lists, floats, None)."""
        vt = self.virtual_target
        return {
            "kind": self.kind,
            "step": int(self.step),
            "t": float(self.t),
            "position": [float(self.position[0]), float(self.position[1])],
            "enclosure": float(self.enclosure),
            "severe": bool(self.severe),
            "particles": int(self.particles),
            "iterations": int(self.iterations),
            "search_radius": float(self.search_radius),
            "virtual_target": None if vt is None else [float(vt[0]), float(vt[1])],
            "score": None if self.score is None else float(self.score),
            "outcome": self.outcome,
            "pso_time_s": float(self.pso_time_s),
            "planner": self.planner,
            "cause": self.cause,
        }


@dataclass(frozen=True)
class PlannerStep:
    """The result of one planner step.

    direction (2,) unit vector of the commanded motion (zeros at the goal or when stalled with
    no free direction); next_point (2,) = position + step * direction, never inside an
    obstacle; force (2,) the resultant used; mode "goal" | "escape" | "reached" | "stalled";
    virtual_target (2,) or None; enclosure the Eq. (14) score of the last trap; reached within
    goal tolerance of the current goal; events the escape events of this step.
    """

    direction: np.ndarray
    next_point: np.ndarray
    force: np.ndarray
    mode: str
    virtual_target: np.ndarray | None
    enclosure: float
    reached: bool
    events: tuple[EscapeEvent, ...]


def make_planner(
    name: str, config: PlannerConfig, obstacles: Obstacles, goal: Any, *, seed: int = 0
) -> Planner:
    """The planner called ``name`` (one of PLANNERS) on ``obstacles`` toward ``goal`` (2,)."""
    if name == "improved":
        return ImprovedPlanner(config, obstacles, goal, seed=seed)
    if name == "improved-paper":
        cfg = replace(
            config,
            escape=replace(config.escape, remember_minima=False, line_of_sight=False,
                           boundary_fallback=False, target_beyond_release=False),
            safety=replace(config.safety, enabled=False),
            pso=replace(config.pso, weights=replace(config.pso.weights, w_g=0.0)),
            max_turn_deg=180.0,
            trap=replace(config.trap, enclosure_reading="obstacles", limit_cycle=False),
        )
        return ImprovedPlanner(cfg, obstacles, goal, seed=seed, name="improved-paper")
    if name == "traditional":
        return TraditionalPlanner(config, obstacles, goal, seed=seed)
    if name == "sa":
        return SaPlanner(config, obstacles, goal, seed=seed)
    raise ValueError(f"unknown planner {name!r} (known: {', '.join(PLANNERS)})")


# ---------------------------------------------------------------------- the planners
@dataclass
class _Escape:
    """State of one escape in progress (a virtual target or an annealing walk)."""

    minimum: np.ndarray
    u_min: float
    start_step: int
    enclosure: float
    severe: bool
    particles: int
    iterations: int
    radius: float
    target: np.ndarray | None
    score: float | None
    pso_time_s: float
    temperature: float = 0.0
    follow_side: int = 0  # +1 / -1: following the boundary (the fallback), 0: not
    rho_g_start: float = 0.0
    route: list[np.ndarray] | None = None  # visibility fallback: the vertices still ahead
    budget: int = 0  # steps this escape may last (0: the config's for its kind)
    to_goal: bool = False  # the route ends at the goal itself (a limit cycle's way out)
    cause: str = "local_minimum"


class Planner:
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
        self.goal = _point(goal)
        self.rng = np.random.default_rng(seed)
        self._history: deque[tuple[float, float]] = deque(maxlen=config.trap.history)
        self._escape: _Escape | None = None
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
        self.goal = _point(goal)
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
        """One planner step from ``position`` (2,) [n, e] m.

        ``heading`` (degrees, bearing from north toward east), when given, is the vessel's
        actual heading: the improved planner limits the commanded turn to ``max_turn_deg`` from
        it (without it, from the last commanded direction, which is the heading in the
        offline kinematic run). ``speed`` (m/s) is accepted for callers that know it and is
        not used yet: the step length already comes as ``step_m``. ``t`` (s) stamps events
        (the call index when None); ``step_m`` is the travel per call (the config's
        ``step_m`` when None).
        """
        cfg = self.config
        q = _point(position)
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
        return _unit(f), f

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

    def _follow_release(self, q: np.ndarray, f: np.ndarray, esc: _Escape) -> str | None:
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

    def _route_release(self, q: np.ndarray, esc: _Escape) -> str | None:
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
                      route: list[np.ndarray], *, to_goal: bool = False) -> _Escape:
        """An escape along ``route`` (its vertices after q), with a budget of its own length.

        A route is a plan of known length L: it is given L / step_m steps to fly it plus
        ``follow_max_steps`` for what the turn limit and the safety step add. A fixed budget
        failed routes round the long islands of real coasts half-way (7.5 km at the default
        1500 steps), and the field then led back into the bays the route was leading round.
        """
        pts = np.vstack([q, *route])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        budget = self.config.escape.follow_max_steps + math.ceil(length / self.config.step_m)
        return _Escape(q, u, self._k, score, severe, 0, 0, 0.0, route[0], None, 0.0,
                       route=route, to_goal=to_goal, budget=budget)

    def _end_escape(self, q: np.ndarray, t: float, outcome: str) -> list[EscapeEvent]:
        esc = self._escape
        assert esc is not None
        self._escape = None
        self._remember(esc.minimum)
        return [self._event("escape_ended", q, t, esc, outcome)]

    def _event(self, kind: str, q: np.ndarray, t: float, esc: _Escape,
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
            direction = _limit_turn(self._heading, direction, self._turn_limit)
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
        return bool(self.obstacles.segment_clearance(a, b) > _TOUCH_M)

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
        ok = (seg >= need) & (seg > _TOUCH_M)  # touching (to rounding) is never free
        if ok[0]:
            return want
        if ok.any():
            return dirs[int(ok.argmax())]
        if (seg > _TOUCH_M).any():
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


class TraditionalPlanner(Planner):
    """Eq. (1)-(7): plain APF. A trap is detected and reported, and never escaped."""

    name = "traditional"
    improved = False

    def _on_trap(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        rho0 = self.config.apf.rho0_m
        fresh = self._stall_at is None or float(np.hypot(*(q - self._stall_at))) > rho0
        self._stall_at = q
        if not fresh:
            return []
        s = enclosure_score(q, self.obstacles, rho0, reading=self.config.trap.enclosure_reading)
        self._enclosure = s
        esc = _Escape(q, u, self._k, s, s > self.config.trap.severe_enclosure, 0, 0, 0.0,
                      None, None, 0.0, cause=self._cause)
        return [self._event("trap_detected", q, t, esc, None)]

    def _mode(self) -> str:
        if self._stall_at is not None and float(
            np.hypot(*(self._last_q - self._stall_at))
        ) <= self.config.apf.rho0_m:
            return "stalled"
        return "goal"


class ImprovedPlanner(Planner):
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
        esc = _Escape(q, u, self._k, sector.score, severe, n, res.iterations, radius,
                      res.best.copy() if found else None, res.value if found else None, elapsed)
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
        esc = _Escape(q, u, self._k, score, severe, 0, 0, 0.0, None, None, 0.0,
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
            return _unit(esc.target - q), f
        if esc is not None and esc.follow_side:
            dist, normal = self.obstacles.nearest(q)
            k = int(dist.argmin())
            n = normal[k]
            df = self.config.escape.follow_distance_m
            err = min(max((float(dist[k]) - df) / df, -1.0), 1.0)
            d = esc.follow_side * np.array([-n[1], n[0]]) - err * n
            return _unit(d), f
        if esc is None or esc.target is None:
            return _unit(f), f
        f_cmd = f + self.config.escape.k_virtual * (esc.target - q)
        return _unit(f_cmd), f_cmd


class SaPlanner(Planner):
    """APF with a simulated-annealing escape (ref. [14]): Metropolis moves on the potential.

    In a trap, each step draws ``sa.trials`` trial points one step away, accepts the first
    that passes the Metropolis rule (always when the potential falls, with probability
    exp(-dU/T) when it rises), and cools T by ``sa.cooling``; the walk ends like the PSO escape
    (force no longer toward the minimum), or fails when T falls below ``sa.t_min``.
    """

    name = "sa"
    improved = True

    def _on_trap(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        sa = self.config.sa
        s = enclosure_score(q, self.obstacles, self.config.apf.rho0_m,
                            reading=self.config.trap.enclosure_reading)
        self._enclosure = s
        esc = _Escape(q, u, self._k, s, s > self.config.trap.severe_enclosure, sa.trials, 0,
                      self.config.step_m, None, None, 0.0, temperature=sa.t0)
        self._escape = esc
        return [self._event("trap_detected", q, t, esc, None)]

    def _direction(self, q: np.ndarray, f: np.ndarray, step: float) -> tuple[np.ndarray,
                                                                            np.ndarray]:
        esc = self._escape
        if esc is None:
            return _unit(f), f
        sa = self.config.sa
        if esc.temperature < sa.t_min:
            self._pending += self._end_escape(q, self._last_t, "failed")
            return _unit(f), f
        ang = self.rng.random(sa.trials) * 2.0 * np.pi
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        u_q = self._field(q)[0]
        u_t, _, clear = field_at(q + step * dirs, self.goal, self.obstacles, self.config.apf,
                                 improved=self.improved)
        if len(self._minima):
            u_t = u_t + self._minima_field(q + step * dirs)[0]
        du = np.where(clear > 0.0, u_t - u_q, np.inf)
        accept = (du <= 0.0) | (self.rng.random(sa.trials) < np.exp(-du / esc.temperature))
        pick = int(accept.argmax()) if accept.any() else int(du.argmin())
        esc.temperature *= sa.cooling
        esc.iterations += 1
        return dirs[pick], f


# ---------------------------------------------------------------------- helpers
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


def _point(value: Any) -> np.ndarray:
    p = np.array(value, dtype=float).reshape(-1)
    if p.shape != (2,) or not (math.isfinite(p[0]) and math.isfinite(p[1])):
        raise ValueError(f"expected a finite [north, east] point, got {value!r}")
    return p


def _limit_turn(heading: np.ndarray, want: np.ndarray, limit: float) -> np.ndarray:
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


def _unit(v: np.ndarray) -> np.ndarray:
    n = math.hypot(v[0], v[1])
    if n <= 0.0 or not math.isfinite(n):
        return np.zeros(2)
    return v / n
