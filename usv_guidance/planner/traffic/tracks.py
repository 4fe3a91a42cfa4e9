"""Other vessels: a track model, prediction in time, and CPA / TCPA against own ship.

A :class:`Vessel` starts at ``position`` ([n, e] m at t = 0) and moves at ``speed_m_s``, either
at constant velocity along ``course_deg`` (bearing from north toward east) or, with a ``route``,
along its waypoints in order at that speed, holding the last leg's course after the last one
(a ship does not stop at its last waypoint). Everything is numpy and vectorised over times and
vessels; nothing reads a clock.

CPA / TCPA are the closest point of approach of own ship and each vessel when both keep their
present velocity: the relative position r and relative velocity v give TCPA = -(r . v) / |v|^2
and CPA = |r + v max(TCPA, 0)|. A negative TCPA means the two are already opening (the CPA is
then the present range); equal velocities give TCPA = 0 and CPA = the present range.
:func:`cpa_tcpa` with ``within_s`` is the closest approach within a time (own ship's time to
its goal).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geometry import bearing_deg

__all__ = [
    "Vessel",
    "course_vector",
    "predict",
    "positions_at",
    "cpa_tcpa",
    "closest_approach",
    "closest_approach_at",
]


def course_vector(course_deg: float | np.ndarray) -> np.ndarray:
    """(..., 2) unit [n, e] vector of a bearing in degrees (0 north, 90 east)."""
    c = np.radians(np.asarray(course_deg, dtype=float))
    return np.stack([np.cos(c), np.sin(c)], axis=-1)


@dataclass(frozen=True, eq=False)
class Vessel:
    """One other vessel and how it moves.

    name : unique label (the scenario's, or the AIS name); mmsi : its AIS identity, if known.
    position : (2,) [n, e] m at t = 0. course_deg : bearing of its motion (the first leg's when
    a route is given). speed_m_s : speed over ground (>= 0). length_m : hull length; a hull
    nearer than this counts as a collision. route : (R, 2) waypoints it follows, or None.
    """

    name: str
    position: np.ndarray
    course_deg: float
    speed_m_s: float
    length_m: float = 20.0
    mmsi: int | None = None
    route: np.ndarray | None = None
    # The route as a polyline from the start: vertices (R+1, 2), cumulative length (R+1,) and
    # unit leg directions (R, 2); built once.
    _vertices: np.ndarray = field(init=False, repr=False)
    _cum: np.ndarray = field(init=False, repr=False)
    _dirs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=float).reshape(2)
        if not np.isfinite(p).all():
            raise ValueError(f"vessel {self.name!r}: position must be finite, got {p.tolist()}")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s >= 0.0):
            raise ValueError(f"vessel {self.name!r}: speed must be >= 0, got {self.speed_m_s}")
        if not (math.isfinite(self.length_m) and self.length_m > 0.0):
            raise ValueError(f"vessel {self.name!r}: length must be > 0, got {self.length_m}")
        object.__setattr__(self, "position", p)
        p.setflags(write=False)
        verts = p[None, :]
        course = float(self.course_deg) % 360.0
        if self.route is not None:
            r = np.asarray(self.route, dtype=float).reshape(-1, 2)
            object.__setattr__(self, "route", r)
            r.setflags(write=False)
            verts = np.vstack([p, r])
            # Zero-length legs (a waypoint at the start, or repeated) carry no direction.
            keep = np.concatenate([[True], np.linalg.norm(np.diff(verts, axis=0), axis=1) > 1e-9])
            verts = verts[keep]
            if len(verts) >= 2:
                course = float(bearing_deg(verts[1] - verts[0]))
        object.__setattr__(self, "course_deg", course)
        seg = np.diff(verts, axis=0)
        lens = np.linalg.norm(seg, axis=1)
        dirs = seg / lens[:, None] if len(seg) else np.zeros((0, 2))
        object.__setattr__(self, "_vertices", verts)
        object.__setattr__(self, "_cum", np.concatenate([[0.0], np.cumsum(lens)]))
        object.__setattr__(self, "_dirs", dirs)

    def state_at(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (..., 2) and velocity (..., 2) at time(s) ``t`` (s; negative t runs back)."""
        tt = np.asarray(t, dtype=float)
        if not len(self._dirs):
            v = self.speed_m_s * course_vector(self.course_deg)
            return self.position + tt[..., None] * v, np.broadcast_to(v, tt.shape + (2,)).copy()
        s = self.speed_m_s * tt  # distance run along the route
        k = np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._dirs) - 1)
        d = self._dirs[k]
        pos = self._vertices[k] + (s - self._cum[k])[..., None] * d
        return pos, self.speed_m_s * d

    def position_at(self, t: float | np.ndarray) -> np.ndarray:
        """(..., 2) position at time(s) ``t``."""
        return self.state_at(t)[0]


def predict(vessels: Sequence[Vessel], t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of every vessel at time(s) t: (..., V, 2) each."""
    tt = np.asarray(t, dtype=float)
    if not len(vessels):
        return np.zeros(tt.shape + (0, 2)), np.zeros(tt.shape + (0, 2))
    states = [v.state_at(tt) for v in vessels]
    return (np.stack([s[0] for s in states], axis=-2), np.stack([s[1] for s in states], axis=-2))


def positions_at(vessels: Sequence[Vessel], t: float | np.ndarray) -> np.ndarray:
    """(..., V, 2) positions of every vessel at time(s) t."""
    return predict(vessels, t)[0]


def cpa_tcpa(own_position: Any, own_velocity: Any, positions: np.ndarray,
             velocities: np.ndarray, *, within_s: float | np.ndarray = math.inf
             ) -> tuple[np.ndarray, np.ndarray]:
    """CPA (m) and TCPA (s) of own ship against many vessels, all keeping their velocity.

    own_position, own_velocity (2,) or broadcastable (..., 2); positions, velocities (..., V, 2).
    Returns cpa (..., V) >= 0 and tcpa (..., V) (negative: opening; the CPA is then the present
    range). ``within_s`` (broadcastable to (..., V); own ship's time to its goal) looks only
    that far ahead: a closest approach that would come later is the range at ``within_s``, its
    TCPA ``within_s``.
    """
    r = np.asarray(positions, dtype=float) - np.asarray(own_position, dtype=float)[..., None, :]
    v = np.asarray(velocities, dtype=float) - np.asarray(own_velocity, dtype=float)[..., None, :]
    vv = (v * v).sum(-1)
    moving = vv > 1e-12
    tcpa = np.where(moving, -(r * v).sum(-1) / np.where(moving, vv, 1.0), 0.0)
    tcpa = np.minimum(tcpa, within_s)
    at = r + np.maximum(tcpa, 0.0)[..., None] * v
    return np.sqrt((at * at).sum(-1)), tcpa


def closest_approach(own_track: np.ndarray, vessel_track: np.ndarray) -> tuple[float, int]:
    """Smallest distance between two tracks sampled at the same times, exact between samples.

    own_track, vessel_track (N, 2): both move linearly between samples, so the relative motion
    is a polyline and its distance to the origin is the exact closest approach. Returns the
    distance and the index of the sample interval where it happens (0 for a single sample).
    """
    d, k, _ = closest_approach_at(own_track, vessel_track)
    return d, k


def closest_approach_at(own_track: np.ndarray, vessel_track: np.ndarray
                        ) -> tuple[float, int, float]:
    """:func:`closest_approach` and where in its interval: (distance, k, s), the closest
    approach at sample k + s (0 <= s <= 1; the point itself is track[k] + s (track[k+1] -
    track[k]) on both tracks)."""
    rel = np.asarray(vessel_track, dtype=float) - np.asarray(own_track, dtype=float)
    if len(rel) == 1:
        return float(np.hypot(*rel[0])), 0, 0.0
    a, b = rel[:-1], rel[1:]
    ab = b - a
    den = np.maximum((ab * ab).sum(-1), 1e-18)
    s = np.clip(-(a * ab).sum(-1) / den, 0.0, 1.0)
    d = np.linalg.norm(a + s[:, None] * ab, axis=1)
    k = int(d.argmin())
    return float(d[k]), k, float(s[k])
