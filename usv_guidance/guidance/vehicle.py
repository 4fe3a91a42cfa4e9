"""The vehicle as the service sees it: a state tracker fed by MAVLink messages, and its clock.

Pure: no I/O, no event loop except inside :class:`AutopilotClock` sleeps.

* :class:`VehicleTracker` ``update(msg, now) -> frozenset[str]`` digests one decoded message of
  the autopilot (HEARTBEAT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD,
  GPS_GLOBAL_ORIGIN, HOME_POSITION, SYS_STATUS, EKF_STATUS_REPORT, SYSTEM_TIME, STATUSTEXT...)
  and says what changed: ``"heartbeat"``, ``"mode"``, ``"armed"``, ``"position"`` (a new local
  position), ``"origin"``, ``"time"`` (an in-order boot time), ``"statustext"`` (the autopilot
  said something: ``state.statustext`` keeps the last text, e.g. why it disarmed; ``arm_text``
  the last ``PreArm:`` / ``Arm:`` one), ``"health"`` (the pre-arm bit of SYS_STATUS, the EKF
  flags or home changed: what :mod:`.readiness` reads), ``"reboot"``
  (the boot clock restarted: several consecutive messages far behind and young; the autopilot
  restarted, so its origin, mode and position are forgotten), ``"mission_current"``
  (MISSION_CURRENT's item or state changed: ``state.mission``), ``"mission_changed"`` (the
  autopilot has a new mission: MISSION_CURRENT's total changed, or it said "Flight plan
  received"), ``"mission_reached"``
  (MISSION_ITEM_REACHED; Rover sends only a DO item's number when a waypoint is followed by
  one, so MISSION_CURRENT is what to follow). Any other message older than the latest boot
  time is a late packet and is dropped, a burst of them included. ``tracker.state`` is the
  latest :class:`VehicleState`, a frozen snapshot safe to hand to other tasks.
* Local positions are [north, east] metres relative to the autopilot's **EKF origin**, as in
  LOCAL_POSITION_NED. When the autopilot sends only GLOBAL_POSITION_INT, positions are derived
  from lat/lon and the origin (GPS_GLOBAL_ORIGIN, or else learned from the first simultaneous
  local + global pair, or else the first fix) with ArduPilot's flat-earth model (:mod:`geo`).
* :class:`AutopilotClock` is the service's clock when it flies beside a simulator that may run
  faster than real time: it follows the autopilot's ``time_boot_ms`` (so rates, timeouts and
  staleness are measured in the autopilot's time at ``--speedup 0``), and never runs slower than
  the wall clock (so a silent link still times out). :class:`WallClock` is plain monotonic time.
  Both have ``now() -> float`` seconds and ``async sleep(seconds)``.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from ..geo import latlon_to_ned, ned_to_latlon
from ..mavlink.codec import mavlink

__all__ = [
    "RoverMode",
    "MODE_NAMES",
    "VehicleState",
    "MissionProgress",
    "VehicleTracker",
    "Clock",
    "WallClock",
    "AutopilotClock",
]


class RoverMode:
    """ArduPilot Rover custom_mode numbers (Rover/mode.h)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


MODE_NAMES = {
    v: k for k, v in vars(RoverMode).items() if not k.startswith("_") and isinstance(v, int)
}

_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
_ARM_TEXTS = ("PreArm:", "Arm:")  # ArduPilot's arming-check reports (AP_Arming)


@dataclass(frozen=True)
class MissionProgress:
    """MISSION_CURRENT as last heard: the current item, the item count, AP_Mission's state
    (MISSION_STATE: 0 unknown, 1 no mission, 2 not started, 3 active, 4 paused, 5 complete),
    and the last MISSION_ITEM_REACHED (-1 before one)."""

    seq: int = 0
    total: int = 0
    state: int = 0
    reached: int = -1

    @property
    def complete(self) -> bool:
        return self.state == mavlink.MISSION_STATE_COMPLETE


@dataclass(frozen=True, eq=False)
class VehicleState:
    """One snapshot of the vehicle.

    position_ned: (2,) [n, e] m from the EKF origin, or None before the first fix.
    velocity_ned: (2,) m/s. heading_deg: 0..360, 0 = north. speed_m_s: horizontal speed.
    lat/lon: degrees (None before a fix). mode: Rover custom_mode (None before a heartbeat).
    time_boot_s: the autopilot's boot clock at its last timestamped message.
    heard: service-clock time each kind was last heard ("heartbeat", "position", "global").
    statustext: the autopilot's last STATUSTEXT (None before one).
    arm_text: its last "PreArm: ..." / "Arm: ..." text; arm_text_seq counts them (a text
    newer than a command is the one that answers it).
    origin_reported: the origin came from GPS_GLOBAL_ORIGIN (not learned or taken from a fix).
    prearm_ok: SYS_STATUS's pre-arm check bit (None: not reported). ekf_flags:
    EKF_STATUS_REPORT flags (None: not reported). home: HOME_POSITION lat/lon (None: none yet).
    """

    position_ned: np.ndarray | None = None
    velocity_ned: np.ndarray = field(default_factory=lambda: np.zeros(2))
    heading_deg: float | None = None
    speed_m_s: float = 0.0
    lat: float | None = None
    lon: float | None = None
    alt_m: float = 0.0
    mode: int | None = None
    armed: bool = False
    system_status: int = 0
    vehicle_type: int = 0
    origin: tuple[float, float] | None = None
    time_boot_s: float = 0.0
    position_seq: int = 0
    heard: dict[str, float] = field(default_factory=dict)
    statustext: str | None = None
    mission: MissionProgress | None = None  # None before a MISSION_CURRENT
    arm_text: str | None = None
    arm_text_seq: int = 0
    origin_reported: bool = False
    prearm_ok: bool | None = None
    ekf_flags: int | None = None
    home: tuple[float, float] | None = None

    @property
    def mode_name(self) -> str:
        return "NONE" if self.mode is None else MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def guided(self) -> bool:
        return self.mode == RoverMode.GUIDED

    def age(self, kind: str, now: float) -> float:
        """Seconds since ``kind`` was last heard (inf if never)."""
        t = self.heard.get(kind)
        return math.inf if t is None else max(0.0, now - t)


# A reboot restarts the boot clock near zero and the old clock never comes back. A link that
# stalls then reorders delivers a burst of packets seconds late (seen: 2.6 s of sim time behind,
# three messages of one tick in one late datagram, under CI load at 20x). So a reboot is this
# many consecutive messages of a clock running forwards, each more than _REBOOT_JUMP_S behind
# the latest boot time and younger than _REBOOT_YOUNG of it (a late burst is seconds old, a
# fresh boot's clock a fraction of the old one); anything else behind is a late packet, dropped.
_REBOOT_JUMP_S = 2.0
_REBOOT_YOUNG = 0.5
_REBOOT_VOTES = 3


class VehicleTracker:
    """Fold the autopilot's messages into a :class:`VehicleState`."""

    def __init__(self) -> None:
        self.state = VehicleState()
        self._last_global: tuple[float, float, float] | None = None  # boot_s, lat, lon
        self._last_local: tuple[float, np.ndarray] | None = None  # boot_s, [n, e]
        self._provisional_origin = False
        # Consecutive messages of a clock restarted (a reboot), and the last one's boot time.
        self._votes = 0
        self._vote_boot_s = 0.0
        self._handlers = {
            "HEARTBEAT": self._heartbeat,
            "GLOBAL_POSITION_INT": self._global,
            "LOCAL_POSITION_NED": self._local,
            "ATTITUDE": self._attitude,
            "VFR_HUD": self._vfr_hud,
            "GPS_GLOBAL_ORIGIN": self._origin,
            "STATUSTEXT": self._statustext,
            "MISSION_CURRENT": self._mission_current,
            "MISSION_ITEM_REACHED": self._mission_reached,
            "SYS_STATUS": self._sys_status,
            "EKF_STATUS_REPORT": self._ekf_status,
            "HOME_POSITION": self._home,
        }

    def update(self, msg: mavlink.MAVLink_message, now: float) -> frozenset[str]:
        changed: set[str] = set()
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            boot_s = boot_ms / 1000.0
            last = self.state.time_boot_s
            if boot_s < last:
                if not self._reboot_vote(boot_s, last):
                    return frozenset()  # late: older than what we know (it would move us back)
                self._reset()
                changed.add("reboot")
            self._votes = 0
            self.state = replace(self.state, time_boot_s=boot_s)
            changed.add("time")
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            changed |= handler(msg, now)
        return frozenset(changed)

    def _reboot_vote(self, boot_s: float, last: float) -> bool:
        """True once the messages behind ``last`` show a restarted clock (see _REBOOT_VOTES)."""
        restarted = boot_s + _REBOOT_JUMP_S < last and boot_s < _REBOOT_YOUNG * last
        if not restarted or (self._votes and boot_s < self._vote_boot_s):
            self._votes = 0
            return False
        self._votes += 1
        self._vote_boot_s = boot_s
        return self._votes >= _REBOOT_VOTES

    def _reset(self) -> None:
        self.state = VehicleState(heard=dict(self.state.heard))
        self._last_global = None
        self._last_local = None
        self._provisional_origin = False

    def _heard(self, now: float, *kinds: str) -> dict[str, float]:
        heard = dict(self.state.heard)
        for k in kinds:
            heard[k] = now
        return heard

    def _heartbeat(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        s = self.state
        armed = bool(msg.base_mode & _ARMED)
        changed = {"heartbeat"}
        if msg.custom_mode != s.mode:
            changed.add("mode")
        if armed != s.armed:
            changed.add("armed")
        self.state = replace(
            s,
            mode=int(msg.custom_mode),
            armed=armed,
            system_status=int(msg.system_status),
            vehicle_type=int(msg.type),
            heard=self._heard(now, "heartbeat"),
        )
        return changed

    def _global(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        lat, lon = msg.lat / 1e7, msg.lon / 1e7
        if lat == 0.0 and lon == 0.0:
            return set()  # no fix yet (ArduPilot sends zeros before its first position)
        s = self.state
        vel = np.array([msg.vx, msg.vy], dtype=float) / 100.0
        heading = None if msg.hdg == 65535 else (msg.hdg / 100.0) % 360.0
        self._last_global = (s.time_boot_s, lat, lon)
        changes: dict[str, object] = {
            "lat": lat,
            "lon": lon,
            "alt_m": msg.alt / 1000.0,
            "heading_deg": heading if heading is not None else s.heading_deg,
            "heard": self._heard(now, "global"),
        }
        changed = {"global"}
        origin = s.origin
        if origin is None and "local" not in s.heard:
            # No better origin known: take the first fix, as the EKF does. Provisional: a
            # GPS_GLOBAL_ORIGIN or a local + global pair replaces it.
            origin = (lat, lon)
            self._provisional_origin = True
            changes["origin"] = origin
            changed.add("origin")
        if "local" not in s.heard and origin is not None:
            # Only GLOBAL_POSITION_INT arrives: derive the local position from it.
            n, e = latlon_to_ned(lat, lon, origin[0], origin[1])
            changes.update(
                position_ned=np.array([float(n), float(e)]),
                velocity_ned=vel,
                speed_m_s=float(np.hypot(*vel)),
                position_seq=s.position_seq + 1,
            )
            changes["heard"] = self._heard(now, "global", "position")
            changed.add("position")
        elif self._last_local is not None:
            changed |= self._learn_origin(changes, lat, lon, *self._last_local)
        self.state = replace(s, **changes)
        return changed

    def _local(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        s = self.state
        pos = np.array([msg.x, msg.y], dtype=float)
        vel = np.array([msg.vx, msg.vy], dtype=float)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            return set()
        changes: dict[str, object] = {
            "position_ned": pos,
            "velocity_ned": vel,
            "speed_m_s": float(np.hypot(*vel)),
            "position_seq": s.position_seq + 1,
            "heard": self._heard(now, "local", "position"),
        }
        changed = {"position"}
        self._last_local = (s.time_boot_s, pos)
        if self._last_global is not None:
            boot_s, lat, lon = self._last_global
            changed |= self._learn_origin(changes, lat, lon, boot_s, pos)
        self.state = replace(s, **changes)
        return changed

    def _learn_origin(self, changes: dict[str, object], lat: float, lon: float,
                      other_boot_s: float, pos: np.ndarray) -> set[str]:
        """Learn the EKF origin from a local + global pair of the same instant (within a
        tick or two), whichever of the two came last: the pair's order depends on the
        streams' phases. ``other_boot_s``: the boot time of the earlier of the two."""
        if not (self.state.origin is None or self._provisional_origin):
            return set()
        if abs(other_boot_s - self.state.time_boot_s) >= 0.05:
            return set()
        lat0, lon0 = ned_to_latlon(-pos[0], -pos[1], lat, lon)
        changes["origin"] = (float(lat0), float(lon0))
        self._provisional_origin = False
        return {"origin"}

    def _attitude(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        self.state = replace(self.state, heading_deg=math.degrees(msg.yaw) % 360.0)
        return set()

    def _vfr_hud(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        if self.state.heading_deg is None:
            self.state = replace(self.state, heading_deg=float(msg.heading) % 360.0)
        return set()

    def _statustext(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        text = msg.text
        if isinstance(text, bytes):
            text = text.decode("utf-8", "replace")
        text = text.rstrip("\x00")
        s = self.state
        if text.startswith(_ARM_TEXTS):
            self.state = replace(s, statustext=text, arm_text=text, arm_text_seq=s.arm_text_seq + 1)
        else:
            self.state = replace(s, statustext=text)
        if text.startswith("Flight plan received"):  # Rover's word for a new mission
            return {"statustext", "mission_changed"}
        return {"statustext"}

    def _sys_status(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        prearm: bool | None = None
        if msg.onboard_control_sensors_present & _PREARM:
            prearm = bool(msg.onboard_control_sensors_health & _PREARM)
        return self._health(prearm_ok=prearm)

    def _ekf_status(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        return self._health(ekf_flags=int(msg.flags))

    def _home(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        # Home follows a disarmed ArduPilot's estimate: information, never the frame.
        home = (msg.latitude / 1e7, msg.longitude / 1e7)
        return self._health(home=None if home == (0.0, 0.0) else home)

    def _health(self, **changes: object) -> set[str]:
        if all(getattr(self.state, k) == v for k, v in changes.items()):
            return set()
        self.state = replace(self.state, **changes)
        return {"health"}

    def _mission_current(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        old = self.state.mission
        new = MissionProgress(int(msg.seq), int(getattr(msg, "total", 0) or 0),
                              int(getattr(msg, "mission_state", 0) or 0),
                              -1 if old is None else old.reached)
        if new == old:
            return set()
        changed = {"mission_current"}
        if old is not None and new.total != old.total:
            changed.add("mission_changed")
        self.state = replace(self.state, mission=new)
        return changed

    def _mission_reached(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        old = self.state.mission or MissionProgress()
        self.state = replace(self.state, mission=replace(old, reached=int(msg.seq)))
        return {"mission_reached"}

    def _origin(self, msg: mavlink.MAVLink_message, now: float) -> set[str]:
        origin = (msg.latitude / 1e7, msg.longitude / 1e7)
        self._provisional_origin = False
        if origin == self.state.origin and self.state.origin_reported:
            return set()
        self.state = replace(self.state, origin=origin, origin_reported=True)
        return {"origin"}


# ====================================================================== clocks
class Clock(Protocol):
    def now(self) -> float: ...

    async def sleep(self, seconds: float) -> None: ...


class WallClock:
    """Monotonic wall time (``time.monotonic`` by default, injectable)."""

    def __init__(self, monotonic: Callable[[], float] = time.monotonic) -> None:
        self._monotonic = monotonic

    def now(self) -> float:
        return self._monotonic()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))


class AutopilotClock:
    """Service time that follows the autopilot's boot clock, and never lags the wall clock.

    ``now() = max(previous now, boot_s + offset + wall seconds since that boot time arrived)``,
    the offset set by the first boot time heard so that the clock goes on from where it was.
    Fed by :meth:`advance` with every ``time_boot_ms`` received. When the simulator runs faster
    than real time, boot time arrives faster than the wall clock moves and the service's rates
    and timeouts scale with it; when the link is silent, the clock keeps moving at wall speed,
    so a staleness timeout still fires. The first boot time and a reboot (boot time going back)
    re-base the offset: the clock never jumps, it only changes pace.
    """

    def __init__(self, monotonic: Callable[[], float] = time.monotonic) -> None:
        self._monotonic = monotonic
        self._base = 0.0  # service time at the last advance
        self._base_wall = monotonic()
        self._offset = 0.0
        self._last_boot: float | None = None  # None until the first boot time is heard
        self._sleepers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._ids = itertools.count()

    def now(self) -> float:
        return self._base + (self._monotonic() - self._base_wall)

    def advance(self, boot_s: float, *, rebooted: bool = False) -> None:
        """Feed an in-order boot time (the tracker decides what is in order and a reboot)."""
        if rebooted or self._last_boot is None:
            # Continue from where we are: a client that joins an autopilot booted long ago
            # (behind a router) must not see its clock jump and every pending wait time out.
            self._offset = self.now() - boot_s
        self._last_boot = boot_s
        current = self.now()
        target = boot_s + self._offset
        if target <= current:
            return
        self._base, self._base_wall = target, self._monotonic()
        self._wake(target)

    def _wake(self, now: float) -> None:
        while self._sleepers and self._sleepers[0][0] <= now:
            _, _, fut = heapq.heappop(self._sleepers)
            if not fut.done():
                fut.set_result(None)

    async def sleep(self, seconds: float) -> None:
        target = self.now() + max(0.0, seconds)
        loop = asyncio.get_running_loop()
        while True:
            remaining = target - self.now()
            if remaining <= 0:
                return
            fut: asyncio.Future[None] = loop.create_future()
            heapq.heappush(self._sleepers, (target, next(self._ids), fut))
            # The clock never runs slower than wall time, so this wall timer is a sure bound.
            handle = loop.call_later(remaining, _resolve, fut)
            try:
                await fut
            finally:
                handle.cancel()
                if not fut.done():
                    fut.cancel()


def _resolve(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
