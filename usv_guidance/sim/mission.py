"""Server side of the MAVLink mission protocol, for missions, fences and rally points.

Upload: MISSION_COUNT -> MISSION_REQUEST_INT(0..n-1) -> MISSION_ITEM_INT... -> MISSION_ACK.
Download: MISSION_REQUEST_LIST -> MISSION_COUNT, then an item per MISSION_REQUEST(_INT).
Timers count sim time, stretched by :attr:`MissionStore.time_scale` (see there).
MISSION_CLEAR_ALL clears one type (or all, type 255). Like ArduPilot, item 0 of the mission is
home: whatever was uploaded there, a download returns the current home. A stalled upload is
re-requested every second and cancelled after 8 s (MissionItemProtocol.cpp ``update()``); an
item out of sequence gets MISSION_ACK INVALID_SEQUENCE and one from another system DENIED, the
upload carrying on; an item when no upload is running gets MAV_MISSION_ERROR.

Fence items (MAV_MISSION_TYPE_FENCE) are checked as AC_PolyFence_loader does: every vertex of a
polygon carries the vertex count in param1, circles carry the radius; a broken structure fails
the upload with MAV_MISSION_ERROR. :attr:`MissionStore.fence` holds the parsed shapes.

Sans-I/O: every handler returns the replies for the link that asked; the caller sends them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..mavlink.missions import GLOBAL_FRAMES, MissionItem

__all__ = ["MissionItem", "MissionStore", "FenceShapes", "MISSION", "FENCE", "RALLY",
           "GLOBAL_FRAMES"]

MISSION, FENCE = mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE
RALLY, ALL = mav.MAV_MISSION_TYPE_RALLY, mav.MAV_MISSION_TYPE_ALL
_TYPES = (MISSION, FENCE, RALLY)

ACCEPTED, ERROR = mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_ERROR
UNSUPPORTED_FRAME, UNSUPPORTED = mav.MAV_MISSION_UNSUPPORTED_FRAME, mav.MAV_MISSION_UNSUPPORTED
NO_SPACE, INVALID_SEQUENCE = mav.MAV_MISSION_NO_SPACE, mav.MAV_MISSION_INVALID_SEQUENCE
DENIED, OPERATION_CANCELLED = mav.MAV_MISSION_DENIED, mav.MAV_MISSION_OPERATION_CANCELLED

_POLY_INC = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_POLY_EXC = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
_CIRC_INC = mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
_CIRC_EXC = mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
_FENCE_CMDS = {mav.MAV_CMD_NAV_FENCE_RETURN_POINT, _POLY_INC, _POLY_EXC, _CIRC_INC, _CIRC_EXC}
_RALLY_CMDS = {mav.MAV_CMD_NAV_RALLY_POINT}
_MAX_ITEMS = 700
_RESEND_US = 1_000_000
_UPLOAD_TIMEOUT_US = 8_000_000


@dataclass(frozen=True)
class FenceShapes:
    """Parsed fence: polygons as lists of (lat, lon) degrees, circles as (lat, lon, radius m)."""

    exclusion_polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    inclusion_polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    exclusion_circles: tuple[tuple[float, float, float], ...] = ()
    inclusion_circles: tuple[tuple[float, float, float], ...] = ()


@dataclass
class _Upload:
    mission_type: int
    count: int
    link: int
    peer: tuple[int, int]
    items: list[MissionItem]
    last_request_us: int
    last_item_us: int


Reply = tuple[int, mav.MAVLink_message]  # (link id, message)


class MissionStore:
    """Stored items per mission type and the upload state machine."""

    def __init__(self, home_item: Callable[[], MissionItem]) -> None:
        self._items: dict[int, list[MissionItem]] = {t: [] for t in _TYPES}
        self._upload: _Upload | None = None
        self._home_item = home_item
        self.fence = FenceShapes()
        self.changed: set[int] = set()  # types changed since the caller last looked
        # Resend/cancel timers exist to notice a dead GCS; a server running faster than real
        # time stretches them by its speedup so wall-clock client latency does not trip them.
        self.time_scale = 1.0

    def items(self, mission_type: int) -> list[MissionItem]:
        """Stored items; the mission's item 0 is home."""
        items = list(self._items[mission_type])
        if mission_type == MISSION and items:
            items[0] = replace(self._home_item(), seq=0)
        return items

    def count(self, mission_type: int) -> int:
        return len(self._items[mission_type])

    # ------------------------------------------------------------------ protocol
    def handle(self, msg: mav.MAVLink_message, link: int, now_us: int) -> list[Reply]:
        """Handle one mission-protocol message; returns the replies."""
        kind = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        if kind != "MISSION_SET_CURRENT" and mtype not in _TYPES and not (
            kind == "MISSION_CLEAR_ALL" and mtype == ALL
        ):
            return [(link, _ack(peer, UNSUPPORTED, mtype))]
        if kind == "MISSION_COUNT":
            return self._start_upload(msg, link, peer, now_us)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._receive_item(msg, link, peer, now_us)
        if kind == "MISSION_REQUEST_LIST":
            return [(link, mav.MAVLink_mission_count_message(peer[0], peer[1],
                                                             self.count(mtype), mtype))]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.items(mtype)
            if not 0 <= msg.seq < len(items):
                return [(link, _ack(peer, INVALID_SEQUENCE, mtype))]
            return [(link, items[msg.seq].to_msg(peer, as_int=kind == "MISSION_REQUEST_INT"))]
        if kind == "MISSION_CLEAR_ALL":
            for t in _TYPES if mtype == ALL else (mtype,):
                self._store(t, [])
            return [(link, _ack(peer, ACCEPTED, mtype))]
        return []  # MISSION_ACK from a downloading GCS: nothing to do

    def update(self, now_us: int) -> list[Reply]:
        """Re-request a stalled upload item, or cancel the upload after 8 s of silence."""
        up = self._upload
        if up is None:
            return []
        if now_us - up.last_item_us > _UPLOAD_TIMEOUT_US * self.time_scale:
            self._upload = None
            return [(up.link, _ack(up.peer, OPERATION_CANCELLED, up.mission_type))]
        if now_us - up.last_request_us > _RESEND_US * self.time_scale:
            up.last_request_us = now_us
            return [(up.link, _request(up))]
        return []

    def _start_upload(self, msg: mav.MAVLink_message, link: int, peer: tuple[int, int],
                      now_us: int) -> list[Reply]:
        mtype = msg.mission_type
        if msg.count > _MAX_ITEMS:
            return [(link, _ack(peer, NO_SPACE, mtype))]
        if msg.count == 0:
            self._upload = None
            self._store(mtype, [])
            return [(link, _ack(peer, ACCEPTED, mtype))]
        self._upload = _Upload(mtype, msg.count, link, peer, [], now_us, now_us)
        return [(link, _request(self._upload))]

    def _receive_item(self, msg: mav.MAVLink_message, link: int, peer: tuple[int, int],
                      now_us: int) -> list[Reply]:
        up = self._upload
        if msg.current in (2, 3):
            return []  # guided / change-alt requests are the autopilot's, not ours
        if up is None or up.mission_type != msg.mission_type:
            return [(link, _ack(peer, DENIED if up else ERROR, msg.mission_type))]
        if msg.seq != len(up.items):
            # MissionItemProtocol::handle_mission_item(): a NAK, the upload carries on (the
            # resend timer asks for the wanted item again)
            return [(link, _ack(peer, INVALID_SEQUENCE, up.mission_type))]
        if peer != up.peer:
            return [(link, _ack(peer, DENIED, up.mission_type))]  # not the uploader
        item = MissionItem.from_msg(msg)
        problem = _check_item(item)
        if problem != ACCEPTED:
            self._upload = None
            return [(link, _ack(peer, problem, item.mission_type))]
        up.items.append(item)
        up.last_item_us = up.last_request_us = now_us
        if len(up.items) < up.count:
            return [(link, _request(up))]
        self._upload = None
        if up.mission_type == FENCE:
            shapes = parse_fence(up.items)
            if shapes is None:
                return [(link, _ack(peer, ERROR, FENCE))]
        self._store(up.mission_type, up.items)
        return [(link, _ack(peer, ACCEPTED, up.mission_type))]

    def _store(self, mission_type: int, items: list[MissionItem]) -> None:
        self._items[mission_type] = list(items)
        if mission_type == FENCE:
            self.fence = parse_fence(items) or FenceShapes()
        self.changed.add(mission_type)


def _check_item(item: MissionItem) -> int:
    if item.mission_type == FENCE:
        if item.command not in _FENCE_CMDS:
            return UNSUPPORTED
        return ACCEPTED if item.frame in GLOBAL_FRAMES else UNSUPPORTED_FRAME
    if item.mission_type == RALLY:
        return ACCEPTED if item.command in _RALLY_CMDS else UNSUPPORTED
    return ACCEPTED


def parse_fence(items: list[MissionItem]) -> FenceShapes | None:
    """Group fence items into shapes; None when a polygon's vertex count is inconsistent."""
    shapes: dict[int, list] = {_POLY_INC: [], _POLY_EXC: [], _CIRC_INC: [], _CIRC_EXC: []}
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in (_CIRC_INC, _CIRC_EXC):
            if it.params[0] <= 0:
                return None
            shapes[it.command].append((it.x / 1e7, it.y / 1e7, float(it.params[0])))
            i += 1
        elif it.command in (_POLY_INC, _POLY_EXC):
            n = int(it.params[0])
            group = items[i:i + n]
            if n < 3 or len(group) < n or any(
                g.command != it.command or int(g.params[0]) != n for g in group
            ):
                return None
            shapes[it.command].append(tuple((g.x / 1e7, g.y / 1e7) for g in group))
            i += n
        else:
            i += 1  # return point
    return FenceShapes(tuple(shapes[_POLY_EXC]), tuple(shapes[_POLY_INC]),
                       tuple(shapes[_CIRC_EXC]), tuple(shapes[_CIRC_INC]))


def _ack(peer: tuple[int, int], result: int, mission_type: int) -> mav.MAVLink_message:
    return mav.MAVLink_mission_ack_message(peer[0], peer[1], result, mission_type)


def _request(up: _Upload) -> mav.MAVLink_message:
    return mav.MAVLink_mission_request_int_message(up.peer[0], up.peer[1], len(up.items),
                                                   up.mission_type)
