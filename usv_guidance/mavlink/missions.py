"""The MAVLink mission protocol's download and upload, for any mission type (mission, fence,
rally).

:func:`download_items` runs MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT(seq) ->
MISSION_ITEM_INT ... -> MISSION_ACK for one mission type over any :class:`MessageExchange`
(``send(msg)`` and ``await expect(match, timeout_s)``), with a retry per item. The items come
back as :class:`MissionItem` in the protocol's units (lat/lon in degE7); turning them into goals
or a fence is the scenario layer's job (:mod:`usv_guidance.scenario.mission`).
:func:`upload_items` is a ground station's upload (MISSION_COUNT, then each item the peer
requests, to its MISSION_ACK), for the benches and tests that plan an operator's mission.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from ..errors import CommandRejected
from .codec import mavlink

__all__ = ["MissionItem", "GLOBAL_FRAMES", "MessageExchange", "download_items", "upload_items",
           "mission_result_name"]


# MISSION_ITEM (float degrees) carries lat/lon this way in these frames; local frames pass through
GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})


@dataclass(frozen=True)
class MissionItem:
    """One mission-protocol item, as MISSION_ITEM_INT carries it (x, y in degE7 for globals).

    The one item type of both ends of the protocol: the service's downloads and uploads, and the
    mock autopilot's store (sim/mission.py).
    """

    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION
    current: int = 0
    autocontinue: int = 1

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    @classmethod
    def from_msg(cls, msg: mavlink.MAVLink_message) -> MissionItem:
        """From MISSION_ITEM_INT, or MISSION_ITEM (float degrees in global frames, rounded)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM" and msg.frame in GLOBAL_FRAMES:
            x, y = round(x * 1e7), round(y * 1e7)
        params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
        return cls(int(msg.seq), int(msg.frame), int(msg.command), params, int(x), int(y),
                   float(msg.z), int(getattr(msg, "mission_type", 0)), int(msg.current),
                   int(msg.autocontinue))

    def to_msg(self, target: tuple[int, int], as_int: bool = True) -> mavlink.MAVLink_message:
        """As MISSION_ITEM_INT for ``target`` (sysid, compid), or as MISSION_ITEM."""
        x: float = self.x
        y: float = self.y
        cls = mavlink.MAVLink_mission_item_int_message
        if not as_int:
            cls = mavlink.MAVLink_mission_item_message
            if self.frame in GLOBAL_FRAMES:
                x, y = self.x / 1e7, self.y / 1e7
        return cls(target[0], target[1], self.seq, self.frame, self.command, self.current,
                   self.autocontinue, *self.params, x, y, self.z, self.mission_type)


class MessageExchange(Protocol):
    """What a mission transfer needs from a link to the autopilot."""

    target: tuple[int, int]

    def send(self, msg: mavlink.MAVLink_message) -> None: ...

    async def expect(
        self, match: Callable[[mavlink.MAVLink_message], bool], timeout_s: float
    ) -> mavlink.MAVLink_message | None: ...


async def download_items(
    link: MessageExchange,
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION,
    *,
    timeout_s: float = 1.5,
    retries: int = 3,
) -> list[MissionItem]:
    """Download every item of one mission type; raises CommandRejected when the peer fails."""
    mav = mavlink.MAVLink(None)
    ts, tc = link.target
    name = f"mission download (type {mission_type})"

    def is_count(m: mavlink.MAVLink_message) -> bool:
        return m.get_type() == "MISSION_COUNT" and getattr(m, "mission_type", 0) == mission_type

    count_msg = None
    for _ in range(retries):
        link.send(mav.mission_request_list_encode(ts, tc, mission_type))
        count_msg = await link.expect(is_count, timeout_s)
        if count_msg is not None:
            break
    if count_msg is None:
        raise CommandRejected(name, "TIMEOUT", "no MISSION_COUNT")
    items: list[MissionItem] = []
    for seq in range(int(count_msg.count)):
        items.append(await _fetch(link, mav, mission_type, seq, timeout_s, retries, name))
    link.send(mav.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mission_type))
    return items


async def _fetch(
    link: MessageExchange,
    mav: mavlink.MAVLink,
    mission_type: int,
    seq: int,
    timeout_s: float,
    retries: int,
    name: str,
) -> MissionItem:
    ts, tc = link.target

    def is_item(m: mavlink.MAVLink_message) -> bool:
        kind = m.get_type()
        if kind == "MISSION_ACK" and getattr(m, "mission_type", 0) == mission_type:
            return True  # the peer gave up on the transfer
        return (
            kind in ("MISSION_ITEM_INT", "MISSION_ITEM")
            and m.seq == seq
            and getattr(m, "mission_type", 0) == mission_type
        )

    for _ in range(retries):
        link.send(mav.mission_request_int_encode(ts, tc, seq, mission_type))
        msg = await link.expect(is_item, timeout_s)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            raise CommandRejected(name, mission_result_name(msg.type), f"at item {seq}")
        return MissionItem.from_msg(msg)
    raise CommandRejected(name, "TIMEOUT", f"no item {seq}")


async def upload_items(
    link: MessageExchange,
    items: Sequence[mavlink.MAVLink_message],
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION,
    *,
    timeout_s: float = 1.5,
    retries: int = 5,
) -> None:
    """Upload ``items`` (MISSION_ITEM_INT, in order); returns at the peer's MISSION_ACK
    accepted, raises CommandRejected on a refusal or ``retries`` silences in a row (the last
    message is sent again after each)."""
    mav = mavlink.MAVLink(None)
    name = f"mission upload (type {mission_type})"

    def is_reply(m: mavlink.MAVLink_message) -> bool:
        return (m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
                and getattr(m, "mission_type", 0) == mission_type)

    last = mav.mission_count_encode(*link.target, len(items), mission_type)
    silences = 0
    while True:
        link.send(last)
        msg = await link.expect(is_reply, timeout_s)
        if msg is None:
            silences += 1
            if silences > retries:
                raise CommandRejected(name, "TIMEOUT", "no request or ack")
            continue
        silences = 0
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                return
            if msg.type != mavlink.MAV_MISSION_INVALID_SEQUENCE:  # that one: a resent item
                raise CommandRejected(name, mission_result_name(msg.type), "refused")
            continue
        if not 0 <= msg.seq < len(items):
            raise CommandRejected(name, "INVALID_SEQUENCE", f"item {msg.seq} requested")
        last = items[msg.seq]


def mission_result_name(code: int) -> str:
    """The MAV_MISSION_RESULT name of ``code`` (e.g. MAV_MISSION_DENIED), or the number."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else str(code)
