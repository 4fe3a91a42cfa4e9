"""A GCS script on one pymavlink connection, the same against the mock and the real SITL.

Every message received is kept (``log``) and stamped with the autopilot's sim time as last seen
on the wire (``m.sim_t``, from any time_boot_ms), so a test waits and measures in sim time,
whatever the speed-up, and can look back at what came before a reply (a STATUSTEXT arrives
before the COMMAND_ACK of the command that caused it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

Msg = Any
EKF_POS_HORIZ_ABS, EKF_CONST_POS_MODE = 0x10, 0x80
HOLD, GUIDED = 4, 15
ARMED = 0x80  # MAV_MODE_FLAG_SAFETY_ARMED
POS_ONLY = 0x0DFC  # SET_POSITION_TARGET type_mask: position only (wiki value)


class Wire:
    def __init__(self, mavutil: Any, url: str, speedup: float, sysid: int = 255,
                 compid: int = 190) -> None:
        self.c = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                            robust_parsing=True)
        self.mav = self.c.mav
        self.speedup = speedup
        self.log: list[Msg] = []
        self.sim_s = 0.0

    # ------------------------------------------------------------------ receiving
    def _pump(self, wall_timeout: float) -> Msg | None:
        m = self.c.recv_match(blocking=True, timeout=wall_timeout)
        if m is None or m.get_type() == "BAD_DATA":
            return None
        if hasattr(m, "time_boot_ms"):
            self.sim_s = m.time_boot_ms / 1000
        m.sim_t = self.sim_s
        self.log.append(m)
        return m

    def _wall(self, sim_s: float) -> float:
        """Wall-clock bound for ``sim_s`` of sim time: generous, the machine is shared."""
        return 5.0 + 4.0 * sim_s / self.speedup

    def mark(self) -> int:
        return len(self.log)

    def since(self, mark: int, kind: str | None = None) -> list[Msg]:
        return [m for m in self.log[mark:] if kind is None or m.get_type() == kind]

    def wait(self, kind: str, cond: Callable[[Msg], bool] = lambda m: True,
             sim_s: float = 10.0, mark: int | None = None) -> Msg:
        """The first ``kind`` message matching ``cond`` received after ``mark`` (default: from
        now), within ``sim_s`` of sim time."""
        return self.wait_any((kind,), cond, sim_s, mark)

    def wait_any(self, kinds: tuple[str, ...], cond: Callable[[Msg], bool] = lambda m: True,
                 sim_s: float = 10.0, mark: int | None = None) -> Msg:
        start = self.mark() if mark is None else mark
        for m in self.since(start):
            if m.get_type() in kinds and cond(m):
                return m
        t_end, wall_end = self.sim_s + sim_s, time.monotonic() + self._wall(sim_s)
        while self.sim_s <= t_end and time.monotonic() < wall_end:
            m = self._pump(0.2)
            if m is not None and m.get_type() in kinds and cond(m):
                return m
        raise AssertionError(f"no {'/'.join(kinds)} within {sim_s} s of sim time")

    def run(self, sim_s: float) -> list[Msg]:
        """Everything received during the next ``sim_s`` of sim time."""
        start, t_end = self.mark(), self.sim_s + sim_s
        wall_end = time.monotonic() + self._wall(sim_s)
        while self.sim_s < t_end:
            assert time.monotonic() < wall_end, f"sim time stuck at {self.sim_s}"
            self._pump(0.2)
        return self.since(start)

    # ------------------------------------------------------------------ sending
    def hello(self) -> Msg:
        """Our HEARTBEAT, then the autopilot's first one a second of sim time into the boot:
        real SITL acks a mode change made while it is still INITIALISING (16), then falls
        back to MANUAL when its setup ends (at time_boot_ms 0, before the first 1 Hz tick)."""
        self.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
        return self.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1
                         and m.custom_mode != 16 and m.sim_t >= 1.0)

    def command(self, cmd: int, *p: float, target: tuple[int, int] = (1, 1)) -> Msg:
        """COMMAND_LONG; returns its COMMAND_ACK."""
        params = list(p) + [0.0] * (7 - len(p))
        mark = self.mark()
        self.mav.command_long_send(*target, cmd, 0, *params)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd, mark=mark)

    def set_mode(self, number: int) -> int:
        return self.command(176, 1, number).result

    def arm(self) -> int:
        return self.command(400, 1).result

    def interval(self, msg_id: int, hz: float) -> None:
        assert self.command(511, msg_id, 1e6 / hz).result == 0

    def texts(self, mark: int) -> list[str]:
        return [m.text for m in self.since(mark, "STATUSTEXT")]

    def position_ready(self, sim_s: float = 120.0) -> Msg:
        """Until the EKF reports an absolute horizontal position (not constant-position mode)."""
        return self.wait("EKF_STATUS_REPORT", lambda m: m.flags & EKF_POS_HORIZ_ABS
                         and not m.flags & EKF_CONST_POS_MODE, sim_s=sim_s)

    def ready_to_fly(self, sim_s: float = 120.0) -> None:
        """Position ready, GUIDED and armed (retrying the arm while checks still fail, and
        while an accepted arm does not hold: under load real Rover has answered "Throttle
        armed" and then disarmed at once, leaving a test's boat adrift)."""
        self.position_ready(sim_s)
        assert self.set_mode(GUIDED) == 0
        t_end = self.sim_s + 30
        while not (self.arm() == 0 and self.stays_armed()):
            assert self.sim_s < t_end, f"still not armable: {self.texts(0)[-3:]}"
            self.run(1.0)

    def stays_armed(self, sim_s: float = 1.5) -> bool:
        """Whether the autopilot's heartbeats over the next ``sim_s`` all say armed."""
        beats = [m for m in self.run(sim_s) if m.get_type() == "HEARTBEAT"
                 and m.get_srcComponent() == 1]
        return bool(beats) and all(m.base_mode & ARMED for m in beats)

    def local(self) -> Msg:
        return self.wait("LOCAL_POSITION_NED")

    def close(self) -> None:
        self.c.close()
