"""The vehicle interface the service drives, whatever speaks MAVLink underneath.

A backend is an async context manager (entering opens the link, leaving closes it and its
record). The service runs :meth:`VehicleBackend.receive_loop` as its receive task; every
decoded autopilot message updates ``backend.tracker`` and calls ``on_change(changed, state)``.
Sends (heartbeat, setpoint, text) never block; commands are awaitables that return on ACK and
raise :class:`CommandRejected` (MAV_RESULT name, or TIMEOUT) otherwise.
"""

from __future__ import annotations

import asyncio
import logging
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ...errors import CommandRejected
from ...mavlink.codec import mavlink
from ...mavlink.missions import MissionItem
from ..vehicle import Clock, VehicleState, VehicleTracker

__all__ = ["Setpoint", "LinkOptions", "VehicleBackend", "ChangeCallback", "TYPE_MASK_POSITION",
           "TYPE_MASK_VELOCITY"]

log = logging.getLogger(__name__)

ChangeCallback = Callable[[frozenset[str], VehicleState], None]

# type_mask bits as ArduPilot Rover tests them (Rover/defines.h): a group is ignored when any
# of its bits is set; Z bits are not part of the groups, so they are left clear.
_POS_IGNORE = 0x003  # X, Y
_VEL_IGNORE = 0x018  # VX, VY
_ACC_IGNORE = 0x0C0  # AX, AY (must be ignored, or Rover drops the whole message)
_YAW_IGNORE = 0x400
_YAW_RATE_IGNORE = 0x800
TYPE_MASK_POSITION = _VEL_IGNORE | _ACC_IGNORE | _YAW_IGNORE | _YAW_RATE_IGNORE  # 0x0CD8
TYPE_MASK_VELOCITY = _POS_IGNORE | _ACC_IGNORE | _YAW_IGNORE | _YAW_RATE_IGNORE  # 0x0CC3


@dataclass(frozen=True, eq=False)
class Setpoint:
    """One guided setpoint. ``position_ned`` (2,) [n, e] m from the EKF origin (the carrot);
    ``velocity_ned`` (2,) m/s (velocity mode); ``kind`` says which one Rover should use;
    ``frame`` picks SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT (lat/lon from the origin)."""

    kind: Literal["position", "velocity"]
    position_ned: np.ndarray
    velocity_ned: np.ndarray
    frame: Literal["local_ned", "global_int"] = "local_ned"

    @property
    def type_mask(self) -> int:
        return TYPE_MASK_POSITION if self.kind == "position" else TYPE_MASK_VELOCITY


@dataclass(frozen=True)
class LinkOptions:
    """Who is who on the link and how commands are retried: the same for every backend (a
    backend that cannot do one, e.g. MAVSDK and signing, refuses it)."""

    autopilot: tuple[int, int] = (1, 1)  # sysid, compid listened to and commanded
    source: tuple[int, int] = (1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)  # ours
    signing_key: bytes | None = None
    signing_required: bool = False  # refuse unsigned packets
    command_timeout_s: float = 1.0  # per try
    command_retries: int = 3
    connect_timeout_s: float = 5.0  # to open the transport

    @classmethod
    def from_service(cls, cfg: Any, signing_key: bytes | None = None) -> LinkOptions:
        """From the ``service:`` config section (its ids, timeouts and retries)."""
        return cls(autopilot=(cfg.autopilot_sysid, cfg.autopilot_compid),
                   source=(cfg.source_sysid, cfg.source_compid), signing_key=signing_key,
                   signing_required=cfg.signing_required,
                   command_timeout_s=cfg.command_timeout_s,
                   command_retries=cfg.command_retries, connect_timeout_s=cfg.connect_timeout_s)


class VehicleBackend(ABC):
    """What the service needs from the autopilot link (see the module docstring)."""

    name = "base"
    records_tlog = True  # whether the backend can write the run's .tlog

    def __init__(self, clock: Clock, tracker: VehicleTracker, options: LinkOptions) -> None:
        self.clock = clock
        self.tracker = tracker
        self.options = options
        self.target = options.autopilot
        self.source = options.source
        self.command_timeout_s = options.command_timeout_s
        self.command_retries = options.command_retries
        self.connect_timeout_s = options.connect_timeout_s
        self.on_change: ChangeCallback | None = None
        self.on_message: Callable[[Any], None] | None = None  # every decoded message
        self.setpoints_sent = 0
        self._subscribers: list[asyncio.Event] = []

    @property
    def state(self) -> VehicleState:
        return self.tracker.state

    def _changed(self, changed: frozenset[str]) -> None:
        if not changed:
            return
        if self.on_change is not None:
            self.on_change(changed, self.tracker.state)
        for ready in self._subscribers:
            ready.set()

    async def states(self) -> AsyncIterator[VehicleState]:
        """Each new vehicle state, as an async generator (latest value: a slow consumer skips
        states, it never queues them); the subscription ends when the loop is left."""
        ready = asyncio.Event()
        self._subscribers.append(ready)
        try:
            while True:
                await ready.wait()
                ready.clear()
                yield self.tracker.state
        finally:
            self._subscribers.remove(ready)

    async def __aenter__(self) -> VehicleBackend:
        await self.open()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @abstractmethod
    async def open(self) -> None: ...

    @abstractmethod
    async def close(self) -> None: ...

    @abstractmethod
    async def receive_loop(self) -> None:
        """Receive forever, updating the tracker (the service's receive task)."""

    @abstractmethod
    async def wait_autopilot(self, timeout_s: float) -> VehicleState:
        """Return once the configured autopilot's heartbeat is heard; LinkError on timeout."""

    @abstractmethod
    async def request_telemetry(self, rate_hz: float) -> str:
        """Ask for position/attitude streams; return how ("interval" or "stream")."""

    async def request_origin(self) -> bool:
        """Ask once for GPS_GLOBAL_ORIGIN (MAV_CMD_REQUEST_MESSAGE(49)); the answer updates the
        tracker. False when refused or unanswered, which is no error: a just-booted autopilot
        has no origin yet and a lossy link loses the request or its answer (the service asks
        again while it waits, and the tracker may learn the origin from the positions)."""
        try:
            await self.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                               mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, name="REQUEST_MESSAGE(49)")
        except CommandRejected as exc:
            log.info("GPS_GLOBAL_ORIGIN not available: %s", exc)
            return False
        return True

    async def request_ais(self, rate_hz: float, telemetry_rate_hz: float) -> str:
        """Ask for AIS_VESSEL (message 301) at ``rate_hz``; return how, or "unsupported"
        (this backend cannot). ``telemetry_rate_hz``: a fallback that sets every stream at
        once must not slow the telemetry."""
        return "unsupported"

    @abstractmethod
    def send_heartbeat(self, system_status: int) -> None:
        """The companion's HEARTBEAT, ``system_status`` a MAV_STATE (supervisor's
        heartbeat_state)."""

    @abstractmethod
    def send_setpoint(self, sp: Setpoint) -> None: ...

    @abstractmethod
    def send_statustext(self, text: str, severity: int) -> None: ...

    @abstractmethod
    def send_named_value_float(self, name: str, value: float) -> None: ...

    @abstractmethod
    async def set_mode(self, mode: int) -> None: ...

    @abstractmethod
    async def arm(self) -> None: ...

    @abstractmethod
    async def set_speed(self, speed_m_s: float) -> None: ...

    @abstractmethod
    async def command(self, command: int, *params: float, name: str) -> None:
        """COMMAND_LONG; returns on ACCEPTED, raises CommandRejected otherwise."""

    @abstractmethod
    def send_mission_set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT (unacknowledged: the autopilot echoes MISSION_CURRENT)."""

    async def set_current(self, seq: int) -> str:
        """Make mission item ``seq`` current; which message did it.

        MAV_CMD_DO_SET_MISSION_CURRENT first (Rover 4.7 ACKs it); refused as unsupported or
        unanswered, MISSION_SET_CURRENT, which gets no ACK: it counts as done once a
        MISSION_CURRENT shows ``seq``. Out of AUTO either only moves the item; the mission
        resumes there when AUTO is selected."""
        try:
            await self.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq,
                               name=f"DO_SET_MISSION_CURRENT({seq})")
            return "DO_SET_MISSION_CURRENT"
        except CommandRejected as exc:
            if exc.result not in ("UNSUPPORTED", "TIMEOUT"):
                raise
        for _ in range(self.command_retries):
            self.send_mission_set_current(seq)
            deadline = self.clock.now() + self.command_timeout_s
            while self.clock.now() < deadline:
                m = self.state.mission
                if m is not None and m.seq == seq:
                    return "MISSION_SET_CURRENT"
                await self.clock.sleep(0.05)
        raise CommandRejected(f"MISSION_SET_CURRENT({seq})", "TIMEOUT",
                              "no MISSION_CURRENT showed the item")

    @abstractmethod
    async def download_mission(self) -> list[MissionItem]: ...

    @abstractmethod
    async def download_fence(self) -> list[MissionItem]: ...

    def counters(self) -> dict[str, int]:
        return {"setpoints_sent": self.setpoints_sent}


