"""Setpoint shaping: from one planner step to the setpoint and speed the service commands.

Pure functions of the ``service:`` config (``cfg``, a :class:`ServiceConfig`), the boat's
position and heading, the obstacles and the fence; no I/O.

* :func:`limit_turn`: the commanded direction turns at most the planner's own ``max_turn_deg``
  off the boat's heading (a hull cannot turn in place);
* :func:`safe_carrot`: the carrot ``lookahead_m`` ahead, pulled back along its segment until
  the segment keeps ``obstacle_margin_m`` from every obstacle and the carrot is inside the
  :func:`geofence` (a :class:`~usv_guidance.planner.fence.Fence`);
* :func:`make_setpoint`: both, as a :class:`Setpoint` of the configured frame and mode;
* :func:`pace`: the speed schedule (slow near obstacles, in quarter m/s);
* :func:`geofence`: the fence setpoints must stay in (the autopilot's inclusion zones and the
  configured polygon and radius).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..planner.fence import Fence
from ..planner.geometry import wrap_pi
from ..planner.interface import PlannerStep
from ..planner.obstacles import Obstacles
from .backends.base import Setpoint

__all__ = ["safe_carrot", "limit_turn", "make_setpoint", "pace", "geofence",
           "cruise_speed"]


def geofence(fence: Fence, cfg: Any) -> Fence:
    """Where setpoints may go: the autopilot's inclusion zones plus ``geofence_polygon_ned`` and
    ``geofence_radius_m`` (around the EKF origin; 0 = none). Its exclusion zones are left out
    here: the service already avoids them as obstacles, with the obstacle margin."""
    inclusions = Fence(inclusion_polygons=fence.inclusion_polygons,
                       inclusion_circles=fence.inclusion_circles)
    return inclusions.with_zones(cfg.geofence_polygon_ned, cfg.geofence_radius_m)


_FRACTIONS = np.linspace(1.0, 0.0, 21)[:-1]  # carrot pull-back candidates, longest first


def safe_carrot(
    position: np.ndarray,
    carrot: np.ndarray,
    obstacles: Obstacles,
    margin: float,
    fence: Fence,
    fallback: np.ndarray | None = None,
) -> np.ndarray | None:
    """The farthest point along position->carrot whose segment keeps ``margin`` from every
    obstacle and that lies inside the fence; else ``fallback`` if it is safe; else None."""
    p = np.asarray(position, dtype=float)
    c = np.asarray(carrot, dtype=float)
    cand = p + _FRACTIONS[:, None] * (c - p)  # (F, 2)
    ok = np.ones(len(cand), dtype=bool)
    if len(obstacles):
        ok &= obstacles.segment_clearance(np.broadcast_to(p, cand.shape), cand) > margin
    if fence:
        ok &= fence.inside(cand)
    if ok.any():
        return cand[int(np.argmax(ok))]
    if fallback is not None:
        fb = np.asarray(fallback, dtype=float)
        free = not len(obstacles) or bool(obstacles.clearance(fb) > margin)
        if free and (not fence or bool(fence.inside(fb))):
            return fb
    return None


def limit_turn(direction: np.ndarray, heading_deg: float | None,
               max_turn_deg: float) -> np.ndarray:
    """(2,) the commanded unit direction, at most ``max_turn_deg`` off the boat's heading.

    A carrot far off the heading (worst: dead astern) makes a boat under way sail on by its
    stopping distance and half a turning circle before it comes round, so the carrot turns
    toward the planner's direction by at most the limit per setpoint (dead astern to starboard,
    as a vessel under way turns); :func:`safe_carrot`'s pull-back then slows the boat where that
    arc is blocked. The limit is the planner's ``max_turn_deg``: one number for the hull.
    """
    if heading_deg is None or not np.any(direction):
        return direction
    h = math.radians(heading_deg)
    off = wrap_pi(math.atan2(direction[1], direction[0]) - h)
    limit = math.radians(max_turn_deg)
    if abs(off) <= limit:
        return direction
    side = 1.0 if off >= 0 or abs(off) > math.pi - 1e-6 else -1.0  # + = starboard
    b = h + side * limit
    return np.array([math.cos(b), math.sin(b)])


def cruise_speed(cfg: Any) -> float:
    """The cruise speed, never above the hard cap ``max_speed_m_s``."""
    return float(min(cfg.cruise_speed_m_s, cfg.max_speed_m_s))


def make_setpoint(cfg: Any, pos: np.ndarray, step: PlannerStep, goal: np.ndarray,
                  heading_deg: float | None, *, obstacles: Obstacles, fence: Fence,
                  max_turn_deg: float) -> Setpoint | None:
    """The setpoint for one planner ``step`` (``direction``, ``mode``, ``next_point``) from
    ``pos``; None when no safe carrot exists (then nothing new is sent)."""
    d = limit_turn(np.asarray(step.direction, dtype=float), heading_deg, max_turn_deg)
    if not np.any(d):
        carrot = pos.copy()
    else:
        reach = cfg.lookahead_m
        if step.mode == "goal":
            reach = min(reach, float(np.hypot(*(goal - pos))))
        carrot = pos + d * reach
    safe = safe_carrot(pos, carrot, obstacles, cfg.obstacle_margin_m, fence,
                       fallback=step.next_point)
    if safe is None:
        return None
    travel = float(np.hypot(*(safe - pos)))
    vel = d * cruise_speed(cfg) * min(1.0, travel / max(cfg.lookahead_m, 1e-9))
    kind = cfg.setpoint_mode if travel > 0.01 else "position"
    return Setpoint(kind, safe, vel, cfg.setpoint_frame)


def pace(cfg: Any, pos: np.ndarray, obstacles: Obstacles) -> float:
    """The speed to command at ``pos``: a boat turns inside a smaller circle at a lower speed.

    It ramps from the cruise speed, ``slow_zone_m`` out from the carrot margin, down to
    ``min_speed_m_s`` at the margin, in quarter m/s.
    """
    cruise = cruise_speed(cfg)
    clear = float(obstacles.clearance(pos)) if len(obstacles) else math.inf
    frac = min(max((clear - cfg.obstacle_margin_m) / cfg.slow_zone_m, 0.0), 1.0)
    want = min(cfg.min_speed_m_s, cruise) + frac * max(cruise - cfg.min_speed_m_s, 0.0)
    return round(want * 4.0) / 4.0 or cfg.min_speed_m_s
