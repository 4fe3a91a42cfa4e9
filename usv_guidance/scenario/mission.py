"""Missions: what the service flies (goal legs, obstacles), from a file or from the autopilot.

* :class:`Mission` is the model; a :class:`usv_guidance.scenario.Scenario` is a mission with a
  start, and a mission file is a scenario file (:func:`usv_guidance.scenario.load_mission`).
* :func:`goals_from_items` turns a downloaded mission (MAV_MISSION_TYPE_MISSION, see
  :mod:`usv_guidance.mavlink.missions`) into goal legs: every NAV_WAYPOINT / loiter / spline
  item with a position, in order, converted to [n, e] metres from the EKF origin. ArduPilot's
  item 0 is home and is skipped.
* :func:`fence_from_items` turns a downloaded fence (MAV_MISSION_TYPE_FENCE) into a
  :class:`Fence`: exclusion polygons and circles as obstacles, inclusion zones apart.

All coordinates are [north, east] metres in the autopilot's local frame; lat/lon conversion is
ArduPilot's flat-earth model (:mod:`usv_guidance.geo`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar

import numpy as np

from ..errors import VehicleProtocolError
from ..geo import GeoOrigin, frame_offset, latlon_to_ned, reframe
from ..mavlink.codec import mavlink
from ..mavlink.missions import MissionItem
from ..planner.fence import Fence
from ..planner.obstacles import Obstacles

__all__ = ["Mission", "Fence", "goals_from_items", "fence_from_items"]

M = TypeVar("M", bound="Mission")

_NAV_WITH_POSITION = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_LOITER_TURNS,
        mavlink.MAV_CMD_NAV_LOITER_TIME,
        mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT,
    }
)
_FENCE_POLY_EXCL = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
_FENCE_POLY_INCL = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_FENCE_CIRCLE_EXCL = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
_FENCE_CIRCLE_INCL = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION


@dataclass(frozen=True, eq=False)
class Mission:
    """What the service flies: goal legs (L, 2) and the obstacles to avoid, [n, e] m.

    ``origin`` is the geodetic origin of the frame the goals are in (None: the autopilot's EKF
    origin); a ``(lat, lon)`` pair is taken as a :class:`GeoOrigin`. ``planner_overrides`` is a
    file's ``planner:`` mapping, applied over the config's planner section.
    """

    name: str
    goals: np.ndarray
    obstacles: Obstacles = field(default_factory=Obstacles)
    source: str = "<memory>"
    planner_overrides: Mapping[str, Any] = field(default_factory=dict)
    origin: GeoOrigin | None = None

    def __post_init__(self) -> None:
        if self.origin is not None and not isinstance(self.origin, GeoOrigin):
            object.__setattr__(self, "origin", GeoOrigin(*self.origin))

    @property
    def goal(self) -> np.ndarray:
        """(2,) the final goal."""
        return self.goals[-1]

    def shifted(self: M, d: np.ndarray) -> M:
        """The same mission with every position moved by d (2,) metres."""
        d = np.asarray(d, dtype=float).reshape(2)
        return self.moved(lambda p: p + d)

    def moved(self: M, f: Callable[[np.ndarray], np.ndarray]) -> M:
        """The same mission with every position p (..., 2) replaced by f(p) (radii kept)."""
        return replace(self, goals=f(self.goals), obstacles=_moved(self.obstacles, f))

    def in_frame(self: M, ekf_origin: GeoOrigin | tuple[float, float]) -> M:
        """The same mission in the autopilot's local frame (relative to its EKF origin).

        A real SITL or boat has its EKF origin where it got its first fix, not at the file's
        ``origin``: every position goes through lat/lon with ArduPilot's arithmetic
        (:func:`usv_guidance.geo.reframe`), which is not a translation: east is scaled by the
        mean latitude of the point and the origin. Without a file origin nothing moves.
        """
        if self.origin is None:
            return self
        to = ekf_origin if isinstance(ekf_origin, GeoOrigin) else GeoOrigin(*ekf_origin)
        if not np.any(np.abs(frame_offset(self.origin, to)) > 1e-3):
            return self
        src = self.origin
        return replace(self.moved(lambda p: reframe(p, src, to)), origin=to)


def _moved(obs: Obstacles, f: Callable[[np.ndarray], np.ndarray]) -> Obstacles:
    return Obstacles(f(obs.centers), obs.radii, tuple(f(p) for p in obs.polygons),
                     obs.exact_within_m)


# ---------------------------------------------------------------------- from the autopilot
def _ned(item: MissionItem, origin: tuple[float, float]) -> np.ndarray:
    n, e = latlon_to_ned(item.lat, item.lon, origin[0], origin[1])
    return np.array([float(n), float(e)])


def goals_from_items(
    items: Sequence[MissionItem], origin: tuple[float, float], *, skip_home: bool = True
) -> np.ndarray:
    """(L, 2) goal legs from a downloaded mission (home item 0 skipped, as ArduPilot numbers)."""
    legs = [
        _ned(it, origin)
        for it in items
        if not (skip_home and it.seq == 0)
        and it.command in _NAV_WITH_POSITION
        and not (it.x == 0 and it.y == 0)
    ]
    return np.array(legs, dtype=float).reshape(-1, 2)


def fence_from_items(items: Sequence[MissionItem], origin: tuple[float, float]) -> Fence:
    """Exclusion polygons/circles as obstacles, inclusion zones apart (malformed -> error)."""
    circles: list[tuple[np.ndarray, float]] = []
    polys: list[np.ndarray] = []
    incl_polys: list[np.ndarray] = []
    incl_circles: list[tuple[np.ndarray, float]] = []
    i = 0
    items = sorted(items, key=lambda it: it.seq)
    while i < len(items):
        it = items[i]
        if it.command in (_FENCE_POLY_EXCL, _FENCE_POLY_INCL):
            n = int(it.params[0])
            group = items[i : i + n]
            if n < 3 or len(group) < n or any(g.command != it.command for g in group):
                raise VehicleProtocolError(f"fence polygon at item {it.seq}: bad vertex count {n}")
            pts = np.array([_ned(g, origin) for g in group])
            (polys if it.command == _FENCE_POLY_EXCL else incl_polys).append(pts)
            i += n
            continue
        if it.command in (_FENCE_CIRCLE_EXCL, _FENCE_CIRCLE_INCL):
            shape = (_ned(it, origin), float(it.params[0]))
            (circles if it.command == _FENCE_CIRCLE_EXCL else incl_circles).append(shape)
        i += 1  # return point and unknown items carry no shape
    return Fence(Obstacles.from_shapes(circles, polys), tuple(incl_polys), tuple(incl_circles))
