"""One AUTO-assist flight, flown the same way against the mock and a real Rover SITL.

The mission (home, WP1, DO_CHANGE_SPEED 3, WP3, DO_CHANGE_SPEED 2.5, WP5, RTL) is uploaded and
flown in AUTO. Half way along each of the two middle legs the client takes over in GUIDED,
drives to a detour point, sets the current item and selects AUTO again, as an assist companion
hands back: MISSION_SET_CURRENT 3 (the waypoint) the first time, MAV_CMD_DO_SET_MISSION_CURRENT
4 (the speed change before WP5, so that it applies again) the second. After the RTL item the
mission is complete; a DO_SET_MISSION_CURRENT sent then, still in AUTO, shows whether the
mission restarts. :func:`fly` records what the client saw, stamped with the autopilot's own
boot clock (GLOBAL_POSITION_INT.time_boot_ms at 10 Hz), so a mock run and a real run compare
in sim seconds whatever the real SITL's speedup.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import zip_longest
from typing import Protocol

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.geo import latlon_to_ned, ned_to_latlon

from .helpers import Gcs

HOME = (-35.363262, 149.165237, 584.0)  # SITL's default home (CMAC), the mock's default origin
WP1, WP3, WP5 = (60.0, 0.0), (60.0, 60.0), (0.0, 60.0)
DETOUR1, DETOUR2 = (72.0, 42.0), (22.0, 72.0)  # off the track of legs 1->3 and 3->5
SPEED2, SPEED4 = 3.0, 2.5  # the DO_CHANGE_SPEED items 2 and 4
AUTO, GUIDED, MANUAL = 10, 15, 0


class Link(Protocol):
    """A client's view of one autopilot link."""

    def send(self, msg: mav.MAVLink_message) -> None: ...
    def poll(self) -> list[mav.MAVLink_message]: ...  # what arrived; time moves on a little


class MockLink:
    """The in-memory mock through a wire-true GCS; each poll is 0.1 s of sim time."""

    def __init__(self, gcs: Gcs) -> None:
        self.gcs = gcs

    def send(self, msg: mav.MAVLink_message) -> None:
        self.gcs.send(msg)

    def poll(self) -> list[mav.MAVLink_message]:
        self.gcs.run(0.1)
        out, self.gcs.inbox = self.gcs.inbox, []
        return out


class SitlLink:
    """A real SITL's TCP port (pymavlink as an independent client); each poll waits up to
    50 ms of wall time for traffic."""

    def __init__(self, url: str) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190,
                                               dialect="ardupilotmega")

    def send(self, msg: mav.MAVLink_message) -> None:
        self.conn.mav.send(msg)

    def poll(self) -> list[mav.MAVLink_message]:
        out = []
        m = self.conn.recv_match(blocking=True, timeout=0.05)
        while m is not None:
            if m.get_type() != "BAD_DATA":
                out.append(m)
            m = self.conn.recv_match(blocking=False)
        return out

    def close(self) -> None:
        self.conn.close()


@dataclass
class Record:
    """What the client saw, in autopilot boot seconds."""

    t: float = 0.0  # latest boot time seen
    pos: tuple[float, float] = (math.nan, math.nan)  # latest n, e from home (GLOBAL_POSITION_INT)
    mode: int = -1
    armed: bool = False  # the latest heartbeat's MAV_MODE_FLAG_SAFETY_ARMED
    current: list[tuple[float, int, int, int, int]] = field(default_factory=list)  # changes
    current_times: list[float] = field(default_factory=list)  # every MISSION_CURRENT
    reached: list[tuple[float, int]] = field(default_factory=list)
    texts: list[tuple[float, str]] = field(default_factory=list)
    acks: list[tuple[float, int, int]] = field(default_factory=list)
    marks: dict[str, float] = field(default_factory=dict)  # named moments of the procedure
    track: list[tuple[float, float, float, int]] = field(default_factory=list)  # t, n, e, mode

    def observe(self, m: mav.MAVLink_message) -> None:
        kind = m.get_type()
        if kind == "GLOBAL_POSITION_INT":
            self.t = m.time_boot_ms / 1000
            n, e = latlon_to_ned(m.lat / 1e7, m.lon / 1e7, HOME[0], HOME[1])
            self.pos = (float(n), float(e))
            self.track.append((self.t, *self.pos, self.mode))
        elif kind == "HEARTBEAT" and m.type == mav.MAV_TYPE_SURFACE_BOAT:
            self.mode = m.custom_mode
            self.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "MISSION_CURRENT":
            self.current_times.append(self.t)
            now = (m.seq, m.total, m.mission_state, m.mission_mode)
            if not self.current or self.current[-1][1:] != now:
                self.current.append((self.t, *now))
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append((self.t, m.seq))
        elif kind == "STATUSTEXT":
            self.texts.append((self.t, m.text))
        elif kind == "COMMAND_ACK":
            self.acks.append((self.t, m.command, m.result))

    def settled_current(self) -> list[tuple[int, int, int, int]]:
        """The MISSION_CURRENT changes without AUTO's start-up state. Rover's ModeAuto::_enter()
        only sets ``waiting_to_start``; the mission starts on the next ModeAuto::update(), one
        loop later (Rover/mode_auto.cpp). A MISSION_CURRENT streamed in between reads
        NOT_STARTED in AUTO at the item before, then ACTIVE at the item resumed (the same) or
        started (the first NAV command, AP_Mission::start()): the real SITL shows it in about
        one flight of ten. AssertionError if such a state outlived one 1 Hz stream period."""
        out: list[tuple[int, int, int, int]] = []
        for (t, *now), nxt in zip_longest(self.current, self.current[1:]):
            seq, total, state, in_auto = now
            if (nxt is not None and state == mav.MISSION_STATE_NOT_STARTED and in_auto
                    and nxt[1] >= seq and tuple(nxt[2:]) == (total, mav.MISSION_STATE_ACTIVE, 1)):
                assert nxt[0] - t <= 1.1, f"AUTO waited {nxt[0] - t:.1f} s to start at {seq}"
                continue
            out.append((seq, total, state, in_auto))
        return out

    def seqs(self) -> list[int]:
        """The MISSION_CURRENT sequence as it changed (repeats collapsed)."""
        out: list[int] = []
        for _, seq, *_ in self.current:
            if not out or out[-1] != seq:
                out.append(seq)
        return out

    def reached_at(self, seq: int) -> float:
        return next(t for t, s in self.reached if s == seq)

    def min_dist(self, point: tuple[float, float], t0: float, t1: float) -> float:
        return min(math.hypot(n - point[0], e - point[1]) for t, n, e, _ in self.track
                   if t0 <= t <= t1)


class Pilot:
    """Drives one link through the procedure, recording everything it hears."""

    def __init__(self, link: Link, rec: Record, sysid: int = 1,
                 wall_timeout_s: float = 600.0) -> None:
        self.link = link
        self.sysid = sysid
        self.rec = rec
        self.origin = (0.0, 0.0)  # where the mission's offsets start, n, e from HOME
        self._wall_deadline = time.monotonic() + wall_timeout_s

    def pump(self) -> list[mav.MAVLink_message]:
        got = self.link.poll()
        for m in got:
            self.rec.observe(m)
        return got

    def wait(self, what: str, until: Callable[[], bool], sim_s: float) -> None:
        """Poll until ``until()``; AssertionError after ``sim_s`` autopilot seconds."""
        t_end = self.rec.t + sim_s
        while not until():
            if time.monotonic() > self._wall_deadline:
                raise AssertionError(f"wall-clock timeout waiting for {what}")
            self.pump()
            if self.rec.t > t_end:
                raise AssertionError(f"no {what} within {sim_s} s (t={self.rec.t:.1f})")

    def command(self, cmd: int, *params: float, retries_s: float = 0.0) -> int:
        """COMMAND_LONG and its ACK's result; retried once a second while it FAILS, up to
        ``retries_s`` (arming before the EKF is ready)."""
        t_end = self.rec.t + retries_s
        while True:
            p = list(params) + [0.0] * (7 - len(params))
            result = self._command_once(cmd, p)
            if result != mav.MAV_RESULT_FAILED or self.rec.t >= t_end:
                return result
            self.sleep(1.0)

    def _command_once(self, cmd: int, params: list[float]) -> int:
        n_acks = len(self.rec.acks)
        self.link.send(mav.MAVLink_command_long_message(self.sysid, 1, cmd, 0, *params))
        self.wait(f"COMMAND_ACK {cmd}", lambda: any(
            c == cmd for _, c, _ in self.rec.acks[n_acks:]), 10)
        return next(r for _, c, r in self.rec.acks[n_acks:] if c == cmd)

    def sleep(self, sim_s: float) -> None:
        """Listen for ``sim_s`` autopilot seconds."""
        t_end = self.rec.t + sim_s
        self.wait(f"{sim_s} s", lambda: self.rec.t >= t_end, sim_s + 10)

    def arm(self, tries: int = 5) -> None:
        """Arm (retried while the EKF is not ready), until the arm holds for 1.5 s: under load
        real Rover has answered "Throttle armed" and disarmed at once, leaving AUTO idle."""
        for _ in range(tries):
            assert self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                                retries_s=120) == mav.MAV_RESULT_ACCEPTED
            self.sleep(1.5)
            if self.rec.armed:
                return
        raise AssertionError(f"the arm never held: {[t for _, t in self.rec.texts][-4:]}")

    def set_mode(self, mode: int, retries_s: float = 0.0) -> int:
        return self.command(mav.MAV_CMD_DO_SET_MODE, 1, mode, retries_s=retries_s)

    def upload(self, items: list[tuple[int, int, float, float, float, float]]) -> int:
        """MISSION_COUNT, then each item as requested; the MISSION_ACK's result."""
        acks: list[int] = []
        requested: list[int] = []

        def handle() -> None:
            for m in self.pump():
                if m.get_type() == "MISSION_ACK":
                    acks.append(m.type)
                elif m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    requested.append(m.seq)
                    frame, cmd, p1, p2, n, e = items[m.seq]
                    x, y = (0, 0)
                    if frame != mav.MAV_FRAME_MISSION:
                        lat, lon = ned_to_latlon(self.origin[0] + n, self.origin[1] + e,
                                                 *HOME[:2])
                        x, y = round(float(lat) * 1e7), round(float(lon) * 1e7)
                    self.link.send(mav.MAVLink_mission_item_int_message(
                        self.sysid, 1, m.seq, frame, cmd, 0, 1, p1, p2, 0, 0, x, y, 0.0, 0))

        self.link.send(mav.MAVLink_mission_count_message(self.sysid, 1, len(items), 0))
        t_end = self.rec.t + 20
        while not acks:
            handle()
            if self.rec.t > t_end:
                raise AssertionError("mission upload: no MISSION_ACK")
        return acks[0]

    def here(self) -> tuple[float, float]:
        """The boat's position from the procedure's origin."""
        return (self.rec.pos[0] - self.origin[0], self.rec.pos[1] - self.origin[1])

    def goto(self, ne: tuple[float, float]) -> None:
        """A GUIDED position target at ``ne`` from the origin."""
        lat, lon = ned_to_latlon(self.origin[0] + ne[0], self.origin[1] + ne[1], *HOME[:2])
        self.link.send(mav.MAVLink_set_position_target_global_int_message(
            0, self.sysid, 1, mav.MAV_FRAME_GLOBAL_INT, 0x0DFC, round(float(lat) * 1e7),
            round(float(lon) * 1e7), 0, 0, 0, 0, 0, 0, 0, 0, 0))

    def near(self, ne: tuple[float, float], radius: float) -> bool:
        n, e = self.here()
        return math.hypot(n - ne[0], e - ne[1]) < radius


MISSION_ITEMS = [
    (mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0.0, 0.0),  # 0: home
    (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, *WP1),
    (mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, 1, SPEED2, 0, 0),
    (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, *WP3),
    (mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, 1, SPEED4, 0, 0),
    (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, *WP5),
    (mav.MAV_FRAME_MISSION, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0),
]


def fly(link: Link, rec: Record, sysid: int = 1, wall_timeout_s: float = 600.0) -> Record:
    """The whole procedure, recorded into ``rec`` (AssertionError when a step never happens;
    ``rec`` then holds what was seen up to there). Waypoints are offsets from where the boat
    is once the EKF uses GPS (``rec.marks["origin_n"/"origin_e"]``): a real SITL's estimate
    drifts a few metres before that."""
    p = Pilot(link, rec, sysid, wall_timeout_s)
    p.wait("the EKF using GPS", lambda: any("is using GPS" in t for _, t in rec.texts), 120)
    # 10 Hz positions for the clock and the track; every other stream at its default
    p.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
    t_settle = rec.t + 2
    p.wait("a settled position", lambda: rec.t >= t_settle, 10)
    p.origin = rec.pos
    rec.marks["origin_n"], rec.marks["origin_e"] = rec.pos
    assert p.upload(MISSION_ITEMS) == mav.MAV_MISSION_ACCEPTED
    rec.marks["uploaded"] = rec.t
    t_idle = rec.t + 3
    p.wait("idle MISSION_CURRENT", lambda: rec.t >= t_idle, 10)
    p.arm()
    # armed, a mode that navigates also needs the EKF's position
    assert p.set_mode(AUTO, retries_s=60) == mav.MAV_RESULT_ACCEPTED
    rec.marks["auto"] = rec.t
    p.wait("WP1 passed", lambda: 3 in rec.seqs(), 120)
    # take-over 1, half way along WP1 -> WP3: detour, MISSION_SET_CURRENT 3, AUTO
    p.wait("half way to WP3", lambda: p.here()[1] >= WP3[1] / 2, 120)
    assert p.set_mode(GUIDED) == mav.MAV_RESULT_ACCEPTED
    rec.marks["guided1"] = rec.t
    p.goto(DETOUR1)
    p.wait("detour 1", lambda: p.near(DETOUR1, 2.5), 120)
    rec.marks["detour1"] = rec.t
    n_cur = len(rec.current_times)
    p.link.send(mav.MAVLink_mission_set_current_message(sysid, 1, 3))
    p.wait("MISSION_CURRENT after MISSION_SET_CURRENT", lambda: len(rec.current_times) > n_cur, 5)
    rec.marks["set_current1"] = rec.t
    assert p.set_mode(AUTO) == mav.MAV_RESULT_ACCEPTED
    rec.marks["resume1"] = rec.t
    p.wait("WP3 passed", lambda: 5 in rec.seqs(), 120)
    # take-over 2, half way along WP3 -> WP5: detour, DO_SET_MISSION_CURRENT 4, AUTO
    p.wait("half way to WP5", lambda: p.here()[0] <= WP5[0] + (WP3[0] - WP5[0]) / 2, 120)
    assert p.set_mode(GUIDED) == mav.MAV_RESULT_ACCEPTED
    rec.marks["guided2"] = rec.t
    p.goto(DETOUR2)
    p.wait("detour 2", lambda: p.near(DETOUR2, 2.5), 120)
    rec.marks["detour2"] = rec.t
    rec.marks["set_current2_ack"] = p.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 4)
    rec.marks["set_current2"] = rec.t
    assert p.set_mode(AUTO) == mav.MAV_RESULT_ACCEPTED
    rec.marks["resume2"] = rec.t
    p.wait("Mission Complete", lambda: any(t == "Mission Complete" for _, t in rec.texts), 200)
    rec.marks["complete"] = rec.t
    t_after = rec.t + 10
    p.wait("ten seconds after the end", lambda: rec.t >= t_after, 20)
    rec.marks["end_pos_n"], rec.marks["end_pos_e"] = rec.pos
    # after the end, still in AUTO: does setting item 1 restart the mission?
    rec.marks["restart_ack"] = p.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 1)
    rec.marks["restart_sent"] = rec.t
    t_after = rec.t + 8
    p.wait("eight seconds after the restart request", lambda: rec.t >= t_after, 20)
    rec.marks["restart_moved_m"] = math.hypot(rec.pos[0] - rec.marks["end_pos_n"],
                                              rec.pos[1] - rec.marks["end_pos_e"])
    p.set_mode(MANUAL)
    t_after = rec.t + 3
    p.wait("MANUAL", lambda: rec.t >= t_after, 10)
    return rec


_MISSION_TEXTS = ("Mission", "Reached", "speed:", "Flight plan", "Skipping")


def mission_texts(rec: Record) -> list[str]:
    """The STATUSTEXTs the mission itself causes, in order."""
    return [t for _, t in rec.texts if t.startswith(_MISSION_TEXTS)]


def text_time(rec: Record, text: str) -> float:
    return next(t for t, x in rec.texts if x == text)


def leg_times(rec: Record) -> dict[str, float]:
    """Seconds for each stretch of the procedure: AUTO legs end at "Reached waypoint #N"."""
    m = rec.marks
    wp1, wp3, wp5 = (text_time(rec, f"Reached waypoint #{n}") for n in (1, 3, 5))
    return {"start->WP1": wp1 - m["auto"], "GUIDED->detour1": m["detour1"] - m["guided1"],
            "resume->WP3": wp3 - m["resume1"], "GUIDED->detour2": m["detour2"] - m["guided2"],
            "resume->WP5": wp5 - m["resume2"],
            "WP5->home (RTL item)": text_time(rec, "Mission Complete") - wp5}
