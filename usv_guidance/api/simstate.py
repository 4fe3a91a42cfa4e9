"""Truth on the real autopilot: the simulator's own state (SIMSTATE, message 164).

ArduPilot's SITL reports its physics state (true position and attitude, not the EKF's
estimate) as SIMSTATE, on a link that asks for it with MAV_CMD_SET_MESSAGE_INTERVAL. The replay
asks on a link of its own (SERIAL1), not on the service's, so the service sees exactly what it
would see on a boat. :class:`SimstateTruth` turns those messages into the mock's truth: the
positions go, in the scenario's frame, through the mock's
:class:`~usv_guidance.sim.truth.TruthRecorder`, whose swept-hull check between consecutive
samples judges the hull contacts with the same hull radius. SIMSTATE carries no time: each one is
stamped with the latest ``time_boot_ms`` heard on the link (SYSTEM_TIME is asked for at the same
rate), and it carries no velocity: ``u_m_s`` is the speed over ground between samples (the same
as through the water in ``sitl/boat.parm``'s calm water).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable
from typing import Any

from ..errors import LinkError, UsvGuidanceError
from ..geo import latlon_to_ned
from ..guidance.vehicle import MODE_NAMES
from ..mavlink.codec import MavlinkCodec, mavlink
from ..mavlink.connection import Transport, open_transport
from ..scenario import DEFAULT_ORIGIN, Scenario
from ..sim.truth import Collision, TruthRecorder, TruthSample

__all__ = ["SimstateTruth", "TruthLinkError", "follow_simstate", "interval_requests",
           "TRUTH_INTERVAL_US"]

# Rover 4.7 denies 20 ms (its 50 Hz loop) and accepts 50 ms: 20 Hz of sim time, 10 cm of travel
# at 2 m/s between the swept-hull checks.
TRUTH_INTERVAL_US = 50_000
_SIMSTATE = mavlink.MAVLINK_MSG_ID_SIMSTATE
_SYSTEM_TIME = mavlink.MAVLINK_MSG_ID_SYSTEM_TIME
_SET_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
_REASK_S = 5.0  # wall seconds between repeats of the SIMSTATE interval request
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
# Our own ids on the truth link: not the service's, so ArduPilot routes no reply of its to us.
TRUTH_SOURCE = (1, 192)


class TruthLinkError(UsvGuidanceError):
    """The truth link could not be opened, or the autopilot refused to stream SIMSTATE."""


class SimstateTruth:
    """The truth track and hull contacts, fed one decoded message at a time (sans-I/O)."""

    def __init__(self, scenario: Scenario, hull_radius_m: float,
                 autopilot: tuple[int, int] = (1, 1)) -> None:
        self.recorder = TruthRecorder(scenario.obstacles, hull_radius_m, sample_every=1)
        self._origin = scenario.origin or DEFAULT_ORIGIN
        self._autopilot = autopilot
        self.t_s = 0.0  # latest time_boot_ms heard, s
        self._mode, self._armed = "NONE", False
        self._last: tuple[float, float, float] | None = None  # (t, n, e) of the last sample
        self._u = 0.0

    @property
    def track(self) -> list[TruthSample]:
        return self.recorder.track

    @property
    def collisions(self) -> list[Collision]:
        return self.recorder.collisions

    def feed(self, msg: Any) -> list[Any]:
        """Take one message from the autopilot; the contact episodes it starts."""
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self._autopilot:
            return []
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is not None:
            self.t_s = max(self.t_s, t_ms / 1000.0)
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._mode = MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode))
            self._armed = bool(msg.base_mode & _ARMED)
        elif kind == "SIMSTATE":
            return self._sample(msg)
        return []

    def _sample(self, msg: Any) -> list[Any]:
        n, e = (float(v) for v in latlon_to_ned(msg.lat / 1e7, msg.lng / 1e7,
                                                  self._origin.lat, self._origin.lon))
        if self._last is None:
            prev = (n, e)
        else:
            t0, n0, e0 = self._last
            prev = (n0, e0)
            if self.t_s > t0:
                self._u = math.hypot(n - n0, e - e0) / (self.t_s - t0)
        self._last = (self.t_s, n, e)
        return self.recorder.observe(len(self.track), round(self.t_s * 1e6), prev, n, e,
                                     float(msg.yaw), self._u, float(msg.zgyro), self._mode,
                                     self._armed)


def interval_requests(codec: MavlinkCodec, target: tuple[int, int],
                      interval_us: int = TRUTH_INTERVAL_US) -> bytes:
    """SET_MESSAGE_INTERVAL for SIMSTATE and SYSTEM_TIME (its clock), as one write."""
    return codec.encode_all(
        codec.mav.command_long_encode(*target, _SET_INTERVAL, 0, float(msg_id),
                                      float(interval_us), 0, 0, 0, 0, 0)
        for msg_id in (_SIMSTATE, _SYSTEM_TIME))


async def _open(url: str, timeout_s: float) -> Transport:
    """SITL's SERIAL1 listens only once SERIAL0 has a client: retry until it does."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            return await open_transport(url, connect_timeout_s=max(end - time.monotonic(), 0.1))
        except LinkError as exc:
            if time.monotonic() >= end:
                raise TruthLinkError(f"truth link {url}: {exc}") from None
            await asyncio.sleep(0.1)


async def follow_simstate(url: str, truth: SimstateTruth, *,
                          autopilot: tuple[int, int] = (1, 1),
                          on_message: Callable[[SimstateTruth], None] | None = None,
                          connect_timeout_s: float = 10.0,
                          before: Callable[[Transport, MavlinkCodec], Awaitable[None]]
                          | None = None) -> None:
    """Open ``url``, ask the autopilot for SIMSTATE and feed ``truth`` until cancelled.

    ``on_message(truth)`` runs after every message (the replay's sim-time budget);
    ``before(transport, codec)`` once the link is open, first (a ground station's work on this
    link, e.g. uploading the operator's mission: SERIAL1 opens only once SERIAL0 has the
    service). Raises :class:`TruthLinkError` if the link does not open or the request is
    refused."""
    transport = await _open(url, connect_timeout_s)
    codec = MavlinkCodec(*TRUTH_SOURCE)
    try:
        if before is not None:
            await before(transport, codec)
        request = interval_requests(codec, autopilot)
        transport.send(request)
        asked = time.monotonic()
        while True:
            data = await transport.recv()
            if time.monotonic() - asked > _REASK_S:
                # Asked again now and then: a request taken while Rover is still booting can
                # be undone when its stream rates are set up (one real run got SIMSTATE at
                # 1 Hz for the whole flight).
                transport.send(request)
                asked = time.monotonic()
            for msg in codec.receive_data(data):
                if (msg.get_type() == "COMMAND_ACK" and msg.command == _SET_INTERVAL
                        and msg.result != mavlink.MAV_RESULT_ACCEPTED):
                    raise TruthLinkError(f"truth link {url}: SET_MESSAGE_INTERVAL refused "
                                         f"(result {msg.result})")
                truth.feed(msg)
                if on_message is not None:
                    on_message(truth)
    finally:
        transport.close()
