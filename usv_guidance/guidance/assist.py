"""AUTO-assist's decisions, pure: the mission's track, the stretch ahead, blocked or not, where
to rejoin, which item to hand back to.

No I/O and no clock: the service (:mod:`.assisting`) feeds positions and MISSION_CURRENT and
carries out what these functions decide.

* :func:`track_from_items` turns a downloaded mission into a :class:`Track`: its navigation
  items that have a position (waypoints, loiters; an RTL item goes home, item 0), in the
  autopilot's NED frame, each with its mission item number and the speed the mission's
  DO_CHANGE_SPEED items have set by then.
* :func:`stretch_ahead` is the path AUTO will drive from the boat: straight to the current
  navigation item (Rover's AUTO steers to it from where the boat is), then along the track,
  cut at the look-ahead (a distance, or the time at the boat's speed, whichever is longer).
* :func:`detour` is where the planner steers on a take-over: the bends of the shortest path
  around the obstacles (the visibility graph, at the margin plus the extra clearance) to the
  rejoin point, one at a time (:func:`next_bend`). A goal straight behind an obstacle is the
  potential field's trap: steered there directly, the planner crawls up to the obstacle and
  escapes backwards, doubling the time in GUIDED.
* :func:`assess` says whether that stretch is blocked: it passes closer than the margin to an
  obstacle (a circle, polygon, or a fence exclusion). A :class:`Blocked` names the obstacle,
  the distance along the stretch, the waypoint the boat was heading for, the rejoin point on
  the track beyond the obstacle (or a waypoint itself), the item to hand back to, and the
  waypoints between the conflict and the rejoin point (inside or beside an obstacle's
  margin), which are skipped rather than driven into.

The rules, each tested alone in tests/guidance/test_assist.py: the hand-back item is always a
navigation item at or after the current one (the mission is never reordered); the speed to
restore after a hand-back is the last DO_CHANGE_SPEED before that item (AUTO forgets it on
every entry).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geo import latlon_to_ned
from ..mavlink.codec import mavlink
from ..mavlink.missions import MissionItem
from ..planner.obstacles import Obstacles
from ..planner.visibility import VisibilityGraph, segments_clear

__all__ = ["AssistRules", "Track", "Blocked", "track_from_items", "stretch_ahead", "assess",
           "clear_ahead", "detour", "next_bend"]

_NAV_AT_POSITION = frozenset({
    mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM,
    mavlink.MAV_CMD_NAV_LOITER_TURNS, mavlink.MAV_CMD_NAV_LOITER_TIME,
    mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT})
_RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED


@dataclass(frozen=True)
class AssistRules:
    """What the decisions depend on. ``margin_m``: the least clearance the stretch ahead may
    have; ``lookahead_m`` / ``lookahead_s``: how far ahead to look (the longer of the distance
    and the time at the boat's speed); ``clear_extra_m``: the rejoin point and the hand-back
    need this much more than the margin (so a hand-back is not followed by a take-over at
    once); ``sample_m``: the spacing of the points the stretch is checked at;
    ``rejoin_at_waypoint_m``: a rejoin point this close to its waypoint becomes the waypoint;
    ``rejoin_beyond_m``: the rejoin point is moved this far on along its leg past the first
    clear point (while the leg stays clear): a goal just behind an obstacle sits in the
    potential field's trap, so the planner would crawl and escape instead of going round."""

    margin_m: float = 5.0
    lookahead_m: float = 15.0
    lookahead_s: float = 7.0
    clear_extra_m: float = 1.0
    sample_m: float = 1.0
    rejoin_at_waypoint_m: float = 5.0
    rejoin_beyond_m: float = 15.0

    @classmethod
    def from_config(cls, cfg: Any) -> AssistRules:
        return cls(margin_m=float(cfg.assist_margin_m),
                   lookahead_m=float(cfg.assist_lookahead_m),
                   lookahead_s=float(cfg.assist_lookahead_s))

    def lookahead(self, speed_m_s: float) -> float:
        return max(self.lookahead_m, self.lookahead_s * max(speed_m_s, 0.0))


@dataclass(frozen=True, eq=False)
class Track:
    """The mission's navigation items with positions: ``seqs`` (W,) item numbers, ``points``
    (W, 2) NED m, ``speeds`` (W,) the mission speed set before each (nan: none set, AUTO's
    default), ``last_seq`` the mission's last item number."""

    seqs: tuple[int, ...]
    points: np.ndarray
    speeds: tuple[float, ...]
    last_seq: int

    def __len__(self) -> int:
        return len(self.seqs)

    def index_of(self, current_seq: int) -> int | None:
        """The track index of the navigation item AUTO drives to when item ``current_seq`` is
        current (the item itself, or the next navigation item after a DO item); None past the
        end."""
        for i, seq in enumerate(self.seqs):
            if seq >= current_seq:
                return i
        return None

    def speed_for(self, seq: int) -> float | None:
        """The DO_CHANGE_SPEED speed in effect when AUTO resumes at ``seq`` (None: default)."""
        i = self.index_of(seq)
        if i is None:
            return None
        v = self.speeds[i]
        return None if np.isnan(v) else float(v)


@dataclass(frozen=True, eq=False)
class Blocked:
    """The stretch ahead is blocked (see the module docstring)."""

    waypoint: int  # the item number the boat was heading for at the conflict
    obstacle: int  # the obstacle's index in the set
    distance_m: float  # along the stretch, from the boat to the first point within the margin
    clearance_m: float  # the least clearance of the stretch
    rejoin: np.ndarray | None  # (2,) where to steer; None: nothing clear beyond (the end)
    handback: int | None  # the item to set current at the hand-back
    skipped: tuple[int, ...]  # waypoints passed over in GUIDED, not to be driven to


def track_from_items(items: Sequence[MissionItem], origin: tuple[float, float]) -> Track:
    """The :class:`Track` of a downloaded mission (item 0 is home, the RTL target)."""
    by_seq = sorted(items, key=lambda it: it.seq)
    home = next((it for it in by_seq if it.seq == 0 and (it.x or it.y)), None)
    seqs: list[int] = []
    points: list[tuple[float, float]] = []
    speeds: list[float] = []
    speed = float("nan")
    for it in by_seq:
        if it.command == _CHANGE_SPEED and it.params[1] > 0:
            speed = float(it.params[1])
            continue
        if it.seq == 0:
            continue
        if it.command in _NAV_AT_POSITION and (it.x or it.y):
            where = it
        elif it.command == _RTL and home is not None:
            where = home
            speed = float("nan")  # an RTL item drives at RTL_SPEED, not the mission's
        else:
            continue
        n, e = latlon_to_ned(where.lat, where.lon, origin[0], origin[1])
        seqs.append(it.seq)
        points.append((float(n), float(e)))
        speeds.append(speed)
    last = by_seq[-1].seq if by_seq else 0
    return Track(tuple(seqs), np.array(points, dtype=float).reshape(-1, 2), tuple(speeds), last)


def _polyline(pos: np.ndarray, track: Track, start: int) -> tuple[np.ndarray, np.ndarray]:
    """The boat's position then the track's points from ``start``; with the index, in the
    track, of the point each segment ends at."""
    pts = np.vstack([np.asarray(pos, dtype=float).reshape(1, 2), track.points[start:]])
    return pts, np.arange(start, len(track))


def _sample(pts: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``step`` m along the polyline (each segment's ends included): positions,
    distance along it, and the segment each point is on."""
    out, dist, seg = [pts[:1]], [np.zeros(1)], [np.zeros(1, dtype=int)]
    s0 = 0.0
    for k in range(len(pts) - 1):
        a, b = pts[k], pts[k + 1]
        length = float(np.hypot(*(b - a)))
        n = max(1, int(np.ceil(length / step)))
        f = np.arange(1, n + 1) / n
        out.append(a + f[:, None] * (b - a))
        dist.append(s0 + f * length)
        seg.append(np.full(n, k))
        s0 += length
    return np.vstack(out), np.concatenate(dist), np.concatenate(seg)


def stretch_ahead(track: Track, pos: np.ndarray, current_seq: int, speed_m_s: float,
                  rules: AssistRules) -> np.ndarray:
    """(P, 2) the path AUTO drives from ``pos`` with item ``current_seq`` current, cut at the
    look-ahead; just ``pos`` when no navigation item is left."""
    start = track.index_of(current_seq)
    pos = np.asarray(pos, dtype=float).reshape(2)
    if start is None:
        return pos.reshape(1, 2)
    pts, _ = _polyline(pos, track, start)
    samples, dist, _ = _sample(pts, rules.sample_m)
    return samples[dist <= rules.lookahead(speed_m_s) + 1e-9]


def assess(track: Track, pos: np.ndarray, current_seq: int, speed_m_s: float,
           obstacles: Obstacles, rules: AssistRules) -> Blocked | None:
    """None when the stretch ahead keeps ``margin_m`` from every obstacle, else
    :class:`Blocked` (see the module docstring)."""
    start = track.index_of(current_seq)
    if start is None or not len(obstacles):
        return None
    pts, ends = _polyline(np.asarray(pos, dtype=float).reshape(2), track, start)
    samples, dist, seg = _sample(pts, rules.sample_m)
    d = obstacles.distance(samples)  # (P, K)
    clear = d.min(axis=-1)
    ahead = dist <= rules.lookahead(speed_m_s) + 1e-9
    close = np.flatnonzero(ahead & (clear < rules.margin_m))
    if not len(close):
        return None
    first = int(close[0])
    # The rejoin point: the first point beyond the conflict, along the whole rest of the
    # track (not only the look-ahead), with the margin plus the extra clearance.
    blocked_from = dist[first]
    rejoin: np.ndarray | None = None
    handback: int | None = None
    rejoin_s = np.inf
    need = rules.margin_m + rules.clear_extra_m
    r = _first_clear(clear, need, first)
    if r >= 0:
        rejoin_s = float(dist[r])
        k = int(ends[seg[r]])  # the track point the rejoin point's segment ends at
        rejoin = samples[_beyond(clear, dist, seg, r, need, rules.rejoin_beyond_m)]
        if float(np.hypot(*(track.points[k] - rejoin))) <= rules.rejoin_at_waypoint_m:
            rejoin = track.points[k].copy()
        handback = track.seqs[k]
    # Waypoints between the conflict and the rejoin point: AUTO never drives to them.
    skipped = tuple(dict.fromkeys(
        track.seqs[int(ends[seg[j]])] for j in range(len(samples))
        if blocked_from <= dist[j] < rejoin_s and np.allclose(samples[j], pts[seg[j] + 1])))
    return Blocked(waypoint=track.seqs[int(ends[seg[first]])],
                   obstacle=int(np.argmin(d[first])), distance_m=float(blocked_from),
                   clearance_m=float(clear[ahead].min()), rejoin=rejoin, handback=handback,
                   skipped=skipped)


def _first_clear(clear: np.ndarray, need: float, first: int) -> int:
    """The index of the first point after ``first`` clear by ``need`` (-1: none is)."""
    idx = np.flatnonzero(clear[first + 1:] >= need)
    return -1 if not len(idx) else first + 1 + int(idx[0])


def _beyond(clear: np.ndarray, dist: np.ndarray, seg: np.ndarray, r: int, need: float,
            beyond_m: float) -> int:
    """The last point from ``r`` on, on the same segment, within ``beyond_m`` of it along the
    polyline, with every point from ``r`` to it clear by ``need``."""
    j = r
    while (j + 1 < len(clear) and seg[j + 1] == seg[r] and clear[j + 1] >= need
           and dist[j + 1] - dist[r] <= beyond_m + 1e-9):
        j += 1
    return j


def clear_ahead(track: Track, pos: np.ndarray, seq: int, speed_m_s: float,
                obstacles: Obstacles, rules: AssistRules,
                blocking: Sequence[int] = ()) -> bool:
    """Whether AUTO, resumed at item ``seq`` from ``pos``, keeps the margin plus the extra
    clearance: over the look-ahead from every obstacle, and from the ``blocking`` ones (those
    the take-over was for) over the whole straight line to the item, so the boat is past them.
    The hand-back test: the line AUTO then drives does not meet them again beyond the
    look-ahead, so a hand-back is never followed by a take-over for the same obstacle."""
    need = rules.margin_m + rules.clear_extra_m
    stricter = AssistRules(need, rules.lookahead_m, rules.lookahead_s, 0.0, rules.sample_m,
                           rules.rejoin_at_waypoint_m, rules.rejoin_beyond_m)
    if assess(track, pos, seq, speed_m_s, obstacles, stricter) is not None:
        return False
    start = track.index_of(seq)
    if start is None or not blocking:
        return True
    line = np.vstack([np.asarray(pos, dtype=float).reshape(1, 2), track.points[start]])
    samples, _, _ = _sample(line, rules.sample_m)
    return bool(obstacles.distance(samples)[:, list(blocking)].min() >= need)


def detour(graph: VisibilityGraph, pos: np.ndarray, rejoin: np.ndarray,
           max_expansions: int = 4000) -> np.ndarray:
    """(K, 2) the points to steer through from ``pos``, ending at ``rejoin``: the bends of the
    shortest path on ``graph`` (built at the clearance to keep); just ``rejoin`` when the
    search finds none within ``max_expansions`` (the planner alone then)."""
    rejoin = np.asarray(rejoin, dtype=float).reshape(1, 2)
    path = graph.shortest_path(np.asarray(pos, dtype=float).reshape(2), rejoin[0],
                               max_expansions=max_expansions)
    if not path.feasible or len(path.path) < 2:
        return rejoin
    return np.vstack([path.path[1:-1], rejoin])


def next_bend(bends: np.ndarray, i: int, pos: np.ndarray, obstacles: Obstacles, need: float,
              tolerance_m: float) -> int:
    """The index of the bend to steer to now: past bend ``i`` once within ``tolerance_m`` of
    it, or once the next one is in sight with ``need`` clearance (the boat cut the corner)."""
    pos = np.asarray(pos, dtype=float).reshape(1, 2)
    while i + 1 < len(bends):
        near = float(np.hypot(*(bends[i] - pos[0]))) <= tolerance_m
        if not near and not (len(obstacles) and bool(
                segments_clear(obstacles, pos, bends[i + 1].reshape(1, 2), need)[0])):
            break
        i += 1
    return i
