"""Missions as crews have them: QGroundControl ``.plan`` and ``.waypoints`` (QGC WPL 110, what
Mission Planner saves) files, read into the :class:`Mission` the service flies.

Both become mission-protocol items (:class:`~usv_guidance.mavlink.missions.MissionItem`), the
form a download from the autopilot has, so goals and fences come out exactly as from the
autopilot (:func:`goals_from_items`, :func:`fence_from_items`):

* goals: every NAV_WAYPOINT / loiter / spline item with a position, in order; the frame's origin
  is the file's home (``plannedHomePosition`` of a .plan, row 0 of a .waypoints), so the service
  moves the goals into the autopilot's frame through lat/lon as for any file with an ``origin``;
* a .plan's ``geoFence``: exclusion polygons and circles become obstacles. An inclusion zone
  is refused with a one-line error: upload the fence to the autopilot, whose fence the service
  downloads and keeps (``use_autopilot_fence``), rather than have two fences that may differ;
* a .waypoints file may hold fence items (MAV_CMD_NAV_FENCE_*, as Mission Planner's fence
  files do): exclusion ones become obstacles, inclusion ones are refused as above;
* survey and corridor items of a .plan are flown through the waypoints QGroundControl stored in
  them (``TransectStyleComplexItem.Items``); another complex item is refused, naming it.

Every problem is a :class:`ConfigError` naming the file and the item.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..geo import GeoOrigin
from ..mavlink.codec import mavlink
from ..mavlink.missions import GLOBAL_FRAMES, MissionItem
from ..planner.obstacles import Obstacles
from .mission import Mission, fence_from_items, goals_from_items

__all__ = ["SUFFIXES", "load_gcs_mission", "load_plan", "load_waypoints"]

SUFFIXES = (".plan", ".waypoints")

_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
_FENCE_CMDS = frozenset({
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT})
_INCLUSION_CMDS = frozenset({mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                             mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION})
_INCLUSION_HELP = ("an inclusion fence is not taken from a file: upload it to the autopilot "
                   "(the service downloads and keeps the autopilot's fence)")
_WPL_HEADER = "QGC WPL 110"
_TRANSECT_ITEMS = ("survey", "CorridorScan")


def load_gcs_mission(path: str | Path) -> Mission:
    """A .plan or .waypoints file as a :class:`Mission` (by its suffix)."""
    p = Path(path)
    loader = load_plan if p.suffix.lower() == ".plan" else load_waypoints
    return loader(p)


# ---------------------------------------------------------------------- QGroundControl .plan
def load_plan(path: str | Path) -> Mission:
    """A QGroundControl .plan file: its mission items and its geofence's exclusion zones."""
    src = str(path)
    doc = _read(path)
    try:
        data = json.loads(doc)
    except json.JSONDecodeError as exc:
        raise ConfigError(src, "", f"not JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise ConfigError(src, "fileType", "not a QGroundControl plan (fileType 'Plan')")
    mission = _mapping(data.get("mission"), src, "mission")
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) >= 2 and all(_is_num(v) for v in home[:2])):
        raise ConfigError(src, "mission.plannedHomePosition", "expected [lat, lon, alt]")
    origin = _origin(home[0], home[1], home[2] if len(home) > 2 and _is_num(home[2]) else 0.0,
                     src, "mission.plannedHomePosition")
    raw = mission.get("items", [])
    if not isinstance(raw, list):
        raise ConfigError(src, "mission.items", "expected a list")
    items = [_plan_item(seq, it, src, key)
             for seq, (it, key) in enumerate(_simple_items(raw, src), start=1)]
    fence = _plan_fence(data.get("geoFence"), src)
    return _mission(Path(path).stem, items, fence, origin, src, skip_home=False)


def _simple_items(raw: Sequence[Any], src: str) -> Iterable[tuple[dict[str, Any], str]]:
    for i, it in enumerate(raw):
        key = f"mission.items[{i}]"
        it = _mapping(it, src, key)
        kind = it.get("type")
        if kind == "SimpleItem":
            yield it, key
        elif kind == "ComplexItem" and it.get("complexItemType") in _TRANSECT_ITEMS:
            inner = _mapping(it.get("TransectStyleComplexItem"), src, key)
            sub = inner.get("Items")
            if not isinstance(sub, list):
                raise ConfigError(src, key, "survey without its stored Items: save the plan "
                                  "again with QGroundControl 4 or later")
            yield from ((_mapping(s, src, f"{key}.Items[{j}]"), f"{key}.Items[{j}]")
                        for j, s in enumerate(sub))
        else:
            what = it.get("complexItemType") or kind
            raise ConfigError(src, key, f"unsupported item {what!r} (simple items, surveys and "
                              "corridor scans are read)")


def _plan_item(seq: int, it: dict[str, Any], src: str, key: str) -> MissionItem:
    params = it.get("params")
    if not isinstance(params, list) or len(params) != 7:
        raise ConfigError(src, f"{key}.params", "expected 7 params")
    if not all(v is None or _is_num(v) for v in params):
        raise ConfigError(src, f"{key}.params", "expected numbers or null")
    p = [math.nan if v is None else float(v) for v in params]  # QGC writes NaN as null
    command, frame = it.get("command"), it.get("frame", mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    if not (isinstance(command, int) and isinstance(frame, int)):
        raise ConfigError(src, key, "expected integer command and frame")
    x, y = _latlon_e7(p[4], p[5], src, key) if command not in _NO_POSITION else (0, 0)
    return MissionItem(seq, frame, command, (p[0], p[1], p[2], p[3]), x, y, p[6], _MISSION,
                       autocontinue=int(bool(it.get("autoContinue", True))))


# commands whose params 5 and 6 are not a position (DO_ items, speed changes, ...)
_NO_POSITION = frozenset({
    mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_DO_JUMP, mavlink.MAV_CMD_DO_SET_SERVO,
    mavlink.MAV_CMD_DO_SET_RELAY, mavlink.MAV_CMD_CONDITION_DELAY,
    mavlink.MAV_CMD_CONDITION_DISTANCE, mavlink.MAV_CMD_CONDITION_YAW,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH})


def _plan_fence(raw: Any, src: str) -> list[MissionItem]:
    if raw is None:
        return []
    fence = _mapping(raw, src, "geoFence")
    items: list[MissionItem] = []
    for i, poly in enumerate(fence.get("polygons", []) or []):
        key = f"geoFence.polygons[{i}]"
        poly = _mapping(poly, src, key)
        if poly.get("inclusion", True):
            raise ConfigError(src, key, _INCLUSION_HELP)
        pts = poly.get("polygon")
        if not isinstance(pts, list) or len(pts) < 3:
            raise ConfigError(src, f"{key}.polygon", "expected at least 3 [lat, lon] vertices")
        cmd = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        for j, pt in enumerate(pts):
            if not (isinstance(pt, list) and len(pt) >= 2):
                raise ConfigError(src, f"{key}.polygon[{j}]", "expected [lat, lon]")
            x, y = _latlon_e7(pt[0], pt[1], src, f"{key}.polygon[{j}]")
            items.append(MissionItem(len(items), mavlink.MAV_FRAME_GLOBAL, cmd,
                                     (float(len(pts)), 0.0, 0.0, 0.0), x, y, 0.0, _FENCE))
    for i, circ in enumerate(fence.get("circles", []) or []):
        key = f"geoFence.circles[{i}]"
        circ = _mapping(circ, src, key)
        if circ.get("inclusion", True):
            raise ConfigError(src, key, _INCLUSION_HELP)
        c = _mapping(circ.get("circle"), src, f"{key}.circle")
        centre, radius = c.get("center"), c.get("radius")
        if not (isinstance(centre, list) and len(centre) >= 2 and _is_num(radius)
                and radius > 0):
            raise ConfigError(src, f"{key}.circle", "expected center [lat, lon] and radius > 0")
        x, y = _latlon_e7(centre[0], centre[1], src, f"{key}.circle.center")
        items.append(MissionItem(len(items), mavlink.MAV_FRAME_GLOBAL,
                                 mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                                 (float(radius), 0.0, 0.0, 0.0), x, y, 0.0, _FENCE))
    return items


# ---------------------------------------------------------------------- QGC WPL 110
def load_waypoints(path: str | Path) -> Mission:
    """A QGC WPL 110 file (Mission Planner's .waypoints): row 0 home, then the mission; fence
    items among them (a Mission Planner fence file) give the exclusion zones."""
    src = str(path)
    lines = [ln for ln in _read(path).splitlines() if ln.strip()]
    if not lines or lines[0].strip() != _WPL_HEADER:
        raise ConfigError(src, "line 1", f"expected the header {_WPL_HEADER!r}")
    rows = [_wpl_row(ln, n, src) for n, ln in enumerate(lines[1:], start=2)]
    if not rows:
        raise ConfigError(src, "line 2", "no home row")
    # Mission Planner writes home as 0, 0 when it had none: the first position is the origin
    home = next((it for it in rows if (it.x, it.y) != (0, 0)), rows[0])
    origin = _origin(home.lat, home.lon, home.z, src, "line 2")
    if any(it.command in _INCLUSION_CMDS for it in rows):
        raise ConfigError(src, "", _INCLUSION_HELP)
    fence = [it for it in rows if it.command in _FENCE_CMDS]
    mission = [it for it in rows if it.command not in _FENCE_CMDS]
    return _mission(Path(path).stem, mission, fence, origin, src, skip_home=True)


def _wpl_row(line: str, n: int, src: str) -> MissionItem:
    cols = line.split("\t") if "\t" in line else line.split()
    key = f"line {n}"
    if len(cols) != 12:
        raise ConfigError(src, key, f"expected 12 tab-separated columns, got {len(cols)}")
    try:
        seq, current, frame, command = (int(c) for c in cols[:4])
        p1, p2, p3, p4, lat, lon, alt = (float(c) for c in cols[4:11])
        autocontinue = int(cols[11])
    except ValueError:
        raise ConfigError(src, key, "expected numbers in every column") from None
    x, y = (0, 0) if command in _NO_POSITION else _latlon_e7(lat, lon, src, key)
    return MissionItem(seq, frame, command, (p1, p2, p3, p4), x, y, alt, _MISSION,
                       current=current, autocontinue=autocontinue)


# ---------------------------------------------------------------------- shared
def _mission(name: str, items: list[MissionItem], fence: list[MissionItem], origin: GeoOrigin,
             src: str, *, skip_home: bool) -> Mission:
    o = (origin.lat, origin.lon)
    local = next((it for it in items if it.frame not in GLOBAL_FRAMES and (it.x, it.y) != (0, 0)),
                 None)
    if local is not None:
        raise ConfigError(src, f"item {local.seq}", f"frame {local.frame} is not a global "
                          "(lat/lon) frame: only global frames are read")
    goals = goals_from_items(items, o, skip_home=skip_home)
    if not len(goals):
        raise ConfigError(src, "", "no waypoint with a position: nothing to fly")
    obstacles = fence_from_items(fence, o).exclusions if fence else Obstacles()
    return Mission(name, goals, obstacles, src, origin=origin)


def _origin(lat: Any, lon: Any, alt: Any, src: str, key: str) -> GeoOrigin:
    _latlon_e7(lat, lon, src, key)
    return GeoOrigin(float(lat), float(lon), float(alt))


def _latlon_e7(lat: Any, lon: Any, src: str, key: str) -> tuple[int, int]:
    if not (_is_num(lat) and _is_num(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise ConfigError(src, key, f"lat/lon [{lat}, {lon}] out of range")
    return round(float(lat) * 1e7), round(float(lon) * 1e7)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _mapping(v: Any, src: str, key: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ConfigError(src, key, "expected a mapping")
    return v


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "", f"cannot read: {exc}") from None
