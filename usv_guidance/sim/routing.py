"""MAVLink routing between the mock's links, as ArduPilot's GCS_MAVLink does it
(libraries/GCS_MAVLink/MAVLink_routing.cpp, ``MAVLink_routing::check_and_forward``).

Every link learns the (sysid, compid) it hears from. A message without a target, or with a
broadcast one, is forwarded unchanged (the sender's bytes, ids and sequence) to every other link
that has a route; a message for another system or component goes only to the links where that
target was heard; HEARTBEAT goes to every other link but those its sender is heard on, so a
ground station learns the companion exists; RADIO, RADIO_STATUS and ADSB_VEHICLE are never
forwarded. So a ground station on one link sees the companion on another, and commands meant for
the companion reach it, as they would through a real autopilot. Sans-I/O: the caller sends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mav

__all__ = ["Router"]

_NOT_FORWARDED = frozenset({"RADIO", "RADIO_STATUS", "ADSB_VEHICLE"})
_MAX_ROUTES = 20  # MAVLINK_MAX_ROUTES


@dataclass
class Router:
    """The routing table of one autopilot (``sysid``/``compid``) over its numbered links."""

    sysid: int
    compid: int = 1
    routes: list[tuple[int, int, int]] = field(default_factory=list)  # (sysid, compid, link)

    def reset(self) -> None:
        """Forget every route (a reboot: the table is RAM)."""
        self.routes.clear()

    def check_and_forward(self, link: int, msg: mav.MAVLink_message,
                          links: list[int]) -> tuple[bool, list[int]]:
        """(process locally?, the links to forward ``msg`` to) for ``msg`` heard on ``link``;
        ``links`` are the autopilot's open links."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (self.sysid, self.compid):
            return True, []  # our own messages looped back
        self._learn(link, src)
        kind = msg.get_type()
        if kind in _NOT_FORWARDED:
            return True, []
        if kind == "HEARTBEAT":
            sources = {r_link for s, c, r_link in self.routes if (s, c) == src}
            return True, [k for k in links if k != link and k not in sources]
        ts = getattr(msg, "target_system", -1)
        tc = getattr(msg, "target_component", -1)
        broadcast_system, broadcast_component = ts in (0, -1), tc in (0, -1)
        match_system = broadcast_system or ts == self.sysid
        local = match_system and (broadcast_component or tc == self.compid)
        if local and not broadcast_system and not broadcast_component:
            return True, []  # it can only be for us
        out: list[int] = []
        for s, c, r_link in self.routes:
            if r_link == link or r_link in out:
                continue
            if broadcast_system or (ts == s and (broadcast_component or tc == c
                                                 or not match_system)):
                out.append(r_link)
        return local or (not out and match_system), out

    def _learn(self, link: int, src: tuple[int, int]) -> None:
        if src[0] == 0 or (*src, link) in self.routes or len(self.routes) >= _MAX_ROUTES:
            return
        self.routes.append((*src, link))
