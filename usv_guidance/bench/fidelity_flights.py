"""Flying the fidelity manoeuvres: one pymavlink driver over MAVLink to either autopilot, the
mock SITL or ArduPilot's own Rover motorboat SITL, and each one's truth track (SIMSTATE on real
SITL, the truth record on the mock); the mission flown by the service on each, and the mock
flown open-loop by the setpoints the service sent to real SITL (``open_loop.py``).
"""

from __future__ import annotations

import asyncio
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..api.ardupilot import scenario_home
from ..geo import latlon_to_ned
from ..scenario import DEFAULT_ORIGIN, Scenario, load_scenario
from ..sim import SimConfig
from ..sim.server import MockSitl
from .manoeuvres import SCENARIO_DIR, Manoeuvre, Step, Track
from .open_loop import Setpoints, fly_open_loop, setpoints_from_tlog

__all__ = ["SPEEDUP", "Launcher", "mock_config", "fly_mock", "fly_mock_mission", "fly_mock_open",
           "fly_url", "fly_real", "fly_real_mission", "run_script"]

SPEEDUP = 25.0  # real SITL: fast enough, and not so fast its EKF loses GPS on a busy machine
GUIDED = 15
_VEL_ONLY = 0x0DE7  # SET_POSITION_TARGET type_mask: vx, vy used (position, accel, yaw ignored)
_POS_ONLY = 0x0DFC  # position x, y, z used
_SIMSTATE = 164
_ARMED = 0x80  # MAV_MODE_FLAG_SAFETY_ARMED
_REAL32 = 9  # MAV_PARAM_TYPE_REAL32


# ---------------------------------------------------------------------------------- the driver
class _Link:
    """One pymavlink connection; every message stamped with the last time_boot_ms seen."""

    def __init__(self, url: str) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.c = mavutil.mavlink_connection(url, source_system=255, source_component=190,
                                            robust_parsing=True)
        self.sim_s = 0.0
        self.armed = False
        self.mode = -1
        self.simstate: list[tuple[float, float, float, float]] = []  # (sim s, lat, lon, yaw)
        self.reached: list[float] = []  # sim times of MISSION_ITEM_REACHED
        self.local = (0.0, 0.0)  # LOCAL_POSITION_NED: the autopilot's own (EKF-origin) frame

    def pump(self, wall_s: float = 0.05) -> None:
        m = self.c.recv_match(blocking=True, timeout=wall_s)
        while m is not None:
            kind = m.get_type()
            if hasattr(m, "time_boot_ms"):
                self.sim_s = max(self.sim_s, m.time_boot_ms / 1000.0)
            if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.armed = bool(m.base_mode & _ARMED)
                self.mode = m.custom_mode
            elif kind == "MISSION_ITEM_REACHED":
                self.reached.append(self.sim_s)
            elif kind == "LOCAL_POSITION_NED":
                self.local = (m.x, m.y)
            elif kind == "SIMSTATE":
                self.simstate.append((self.sim_s, m.lat / 1e7, m.lng / 1e7, m.yaw))
            m = self.c.recv_match(blocking=False)

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.c.mav.command_long_send(1, 1, cmd, 0, *p)

    def interval(self, msg_id: int, hz: float) -> None:
        self.command(511, msg_id, 1e6 / hz)  # MAV_CMD_SET_MESSAGE_INTERVAL

    def wait_sim(self, until_s: float, wall_limit_s: float) -> None:
        end = time.monotonic() + wall_limit_s
        while self.sim_s < until_s:
            if time.monotonic() > end:
                raise TimeoutError(f"sim time stuck at {self.sim_s:.1f} s (wanted {until_s:.1f})")
            self.pump()

    def arm_guided(self, timeout_sim_s: float = 180.0) -> None:
        """GUIDED and armed, retried once a sim second until the autopilot's EKF lets it."""
        self.c.wait_heartbeat(timeout=30)
        self.interval(32, 10)  # LOCAL_POSITION_NED: a steady time_boot_ms, the EKF frame
        give_up = self.sim_s + timeout_sim_s
        wall_end = time.monotonic() + 120.0
        while not (self.armed and self.mode == GUIDED):
            if self.sim_s > give_up or time.monotonic() > wall_end:
                raise TimeoutError("the autopilot would not arm in GUIDED")
            self.command(176, 1, GUIDED)  # MAV_CMD_DO_SET_MODE, custom mode
            self.command(400, 1)  # MAV_CMD_COMPONENT_ARM_DISARM
            next_try = self.sim_s + 1.0
            while self.sim_s < next_try and time.monotonic() < wall_end:
                self.pump()

    def tide(self, speed_m_s: float, from_deg: float, timeout_s: float = 10.0) -> None:
        """SIM_TIDE_SPEED / SIM_TIDE_DIR set and echoed back (the same on real SITL and mock)."""
        for name, value in (("SIM_TIDE_SPEED", speed_m_s), ("SIM_TIDE_DIR", from_deg)):
            end = time.monotonic() + timeout_s
            while True:
                self.c.mav.param_set_send(1, 1, name.encode(), value, _REAL32)
                echo = self.c.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
                if (echo is not None and echo.param_id == name
                        and abs(echo.param_value - value) < 1e-4):
                    break
                if time.monotonic() > end:
                    raise TimeoutError(f"{name} {value} was not accepted")

    def send(self, step: Step, start: tuple[float, float]) -> None:
        """A step of a script; positions are relative to ``start`` (the EKF frame's position
        at the first command: real SITL's EKF origin is where the boat was at its GPS fix)."""
        if step[0] == "vel":
            self.c.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, _VEL_ONLY, 0, 0, 0, step[3], step[4], 0, 0, 0, 0, 0, 0)
        else:
            self.c.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, _POS_ONLY, start[0] + step[2], start[1] + step[3], 0,
                0, 0, 0, 0, 0, 0, 0, 0)

    def close(self) -> None:
        self.c.close()


def run_script(link: _Link, m: Manoeuvre, speedup: float) -> float:
    """Set the tide, arm, fly ``m.script`` in sim time, disarm; the sim time of the first
    command."""
    link.c.wait_heartbeat(timeout=30)
    link.tide(*m.tide)
    link.arm_guided()
    t0, start = link.sim_s, link.local
    sent: set[int] = set()
    next_vel = t0
    wall = 20.0 + 3.0 * m.duration_s / max(speedup, 1.0)
    poll = 0.05 / max(speedup, 1.0)  # wall seconds per wait: 0.05 s of sim, the command timing
    end_wall = time.monotonic() + wall
    while link.sim_s < t0 + m.duration_s:
        if time.monotonic() > end_wall:
            raise TimeoutError(f"{m.name}: sim time stalled at {link.sim_s - t0:.1f} s")
        t = link.sim_s - t0
        for i, step in enumerate(m.script):
            if step[0] == "pos" and i not in sent and t >= step[1]:
                link.send(step, start)
                sent.add(i)
            elif step[0] == "vel" and step[1] <= t < step[2] and link.sim_s >= next_vel:
                link.send(step, start)
        if link.sim_s >= next_vel:
            next_vel = link.sim_s + 0.2
        link.pump(poll)
    link.command(400, 0)
    return t0


# ---------------------------------------------------------------------------------- the mock
def mock_config(sim: SimConfig | None = None) -> SimConfig:
    import dataclasses

    return dataclasses.replace(sim or SimConfig(), start_heading_deg=0.0, truth_rate_hz=10.0)


def _truth_track(sitl: MockSitl, t0: float) -> Track:
    rows = [(r.t_s - t0, r.n_m, r.e_m) for r in sitl.truth.track
            if r.t_s >= t0]
    a = np.asarray(rows, float).reshape(-1, 3)
    return Track(a[:, 0], a[:, 1:] - a[0, 1:])


def fly_mock(m: Manoeuvre, sim: SimConfig | None = None, speedup: float = SPEEDUP) -> Track:
    sitl = MockSitl(None, mock_config(sim), speedup=speedup,
                    endpoints=["tcpin:127.0.0.1:0"]).start()
    try:
        link = _Link(f"tcp:127.0.0.1:{sitl.addresses[0][1]}")
        try:
            t0 = run_script(link, m, speedup)
        finally:
            link.close()
    finally:
        sitl.stop()
    return _truth_track(sitl, t0)


def fly_mock_mission(name: str, config: Any = None) -> Track:
    from ..api import replay_session, session

    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    holder: dict[str, MockSitl] = {}
    with tempfile.TemporaryDirectory(prefix="fidelity-") as logs:
        sess = session(config, mission=sc, name=f"fidelity-{name}", log_dir=logs)
        asyncio.run(replay_session(sess, sc,
                                   sitl_hook=lambda s, _svc: holder.setdefault("s", s)))
    sitl = holder["s"]
    rows = [(r.t_s, r.n_m, r.e_m) for r in sitl.truth.track]
    return _from_motion(np.asarray(rows, float), sc)


def _from_motion(rows: np.ndarray, sc: Scenario) -> Track:
    """Rows (sim s, n, e in the scenario frame) from the moment the boat gets under way (over
    0.5 m/s, a second's average: real SITL's boat creeps a few metres before it is armed),
    shifted to start there; mission time is judged to the goal within 5 m."""
    return _shifted(rows, sc, _under_way(rows))


def _shifted(rows: np.ndarray, sc: Scenario, t_start: float) -> Track:
    r = rows[rows[:, 0] >= t_start]
    return Track(r[:, 0] - t_start, r[:, 1:] - sc.start)


def _under_way(rows: np.ndarray) -> float:
    """The sim time the boat first makes 0.5 m/s over a second (``rows``: t, n, e)."""
    t = np.arange(rows[0, 0], rows[-1, 0] - 1.0, 0.1)
    p = np.column_stack([np.interp(t, rows[:, 0], rows[:, i]) for i in (1, 2)])
    q = np.column_stack([np.interp(t + 1.0, rows[:, 0], rows[:, i]) for i in (1, 2)])
    moving = np.flatnonzero(np.hypot(*(q - p).T) > 0.5)
    return float(t[moving[0]] if len(moving) else rows[0, 0])


# ---------------------------------------------------------------------------------- real SITL
# Starts a real SITL for (speedup, home=(lat, lon, alt, heading)); what it yields has ``url``
# (SERIAL0) and ``serial_url(n)``. The caller supplies it (usv_guidance.api.ardupilot,
# wired in by the command line), so this layer never launches processes itself.
Launcher = Callable[[float, tuple[float, float, float, float]], AbstractContextManager[Any]]


def _restamp(a: np.ndarray) -> np.ndarray:
    """SIMSTATE has no time of its own and is stamped with the last time_boot_ms seen, +-0.1 s
    off; it is sent on a fixed sim-time interval, so a line fitted through (index, stamp) is
    its time."""
    k = np.arange(len(a), dtype=float)
    slope, icpt = np.polyfit(k, a[:, 0], 1) if len(a) > 1 else (0.0, a[0, 0] if len(a) else 0)
    out = a.copy()
    out[:, 0] = icpt + slope * k
    return out


def _simstate_track(samples: list[tuple[float, float, float, float]], t0: float,
                    home: tuple[float, float]) -> Track:
    a = _restamp(np.asarray(samples, float).reshape(-1, 4))
    a = a[a[:, 0] >= t0]
    n, e = latlon_to_ned(a[:, 1], a[:, 2], home[0], home[1])
    ne = np.column_stack([n, e])
    return Track(a[:, 0] - t0, ne - ne[0])  # from where the first command found the boat


def fly_url(url: str, m: Manoeuvre, speedup: float,
            home: tuple[float, float] = (DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon)) -> Track:
    """Fly ``m`` on the real SITL listening at ``url`` (booted at ``home``, facing north)."""
    link = _Link(url)
    try:
        link.c.wait_heartbeat(timeout=30)
        link.interval(_SIMSTATE, 10)
        t0 = run_script(link, m, speedup)
        link.pump(0.2)
    finally:
        link.close()
    return _simstate_track(link.simstate, t0, home)


def fly_real(m: Manoeuvre, launch: Launcher, speedup: float = SPEEDUP) -> Track:
    home = (DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon, DEFAULT_ORIGIN.alt, 0.0)
    with launch(speedup, home) as sitl:
        return fly_url(sitl.url, m, speedup, home[:2])


@contextmanager
def _recorder(url: str) -> Iterator[_Link]:
    """A second link that records SIMSTATE in a thread while the service flies."""
    link = _Link(url)
    stop = threading.Event()

    def loop() -> None:
        link.c.wait_heartbeat(timeout=30)
        link.interval(_SIMSTATE, 10)
        link.interval(33, 10)
        while not stop.is_set():
            link.pump(0.1)

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    try:
        yield link
    finally:
        stop.set()
        th.join(10)
        link.close()


def fly_real_mission(name: str, launch: Launcher, speedup: float = SPEEDUP
                     ) -> tuple[Track, dict[str, Any]]:
    """The mission flown by the service on real SITL: its truth track, and the setpoints it
    sent (from its .tlog, in the scenario frame, with the boat's state at the first one and
    ``t0``, the recording's sim time where the track starts) for the open-loop replay."""
    path = SCENARIO_DIR / f"{name}.yaml"
    sc = load_scenario(path)
    o = sc.origin or DEFAULT_ORIGIN
    with tempfile.TemporaryDirectory(prefix="fidelity-") as tmp, \
            launch(speedup, scenario_home(sc)) as sitl, _recorder(sitl.serial_url(1)) as rec:
        config = Path(tmp) / "config.yaml"
        config.write_text("service:\n  connect_timeout_s: 120.0\n")
        proc = subprocess.run(
            [sys.executable, "-m", "usv_guidance.cli", "mission", "start", str(path),
             "--config", str(config), "--connect", sitl.url, "--arm", "--set-guided",
             "--log-dir", tmp], capture_output=True, text=True, timeout=1200)
        if proc.returncode != 0:
            raise RuntimeError(f"{name} on real SITL: {proc.stdout[-500:]}{proc.stderr[-500:]}")
        tlogs = sorted(Path(tmp).glob("*.tlog"))
        if not tlogs:
            raise RuntimeError(f"{name} on real SITL: the service wrote no .tlog")
        sp_t, sp_mask, sp_ne, sp_vne, sp_cmds = setpoints_from_tlog(tlogs[0], o)
    a = _restamp(np.asarray(rec.simstate, float).reshape(-1, 4))
    n, e = latlon_to_ned(a[:, 1], a[:, 2], o.lat, o.lon)
    rows = np.column_stack([a[:, 0], n, e])
    t0 = _under_way(rows)
    sp = Setpoints(sp_t, sp_mask, sp_ne, sp_vne, _state_at(a[:, 0], n, e, a[:, 3], sp_t[0]),
                   sp_cmds)
    return _shifted(rows, sc, t0), {**sp.to_json(), "t0": t0}


def _state_at(t: np.ndarray, n: np.ndarray, e: np.ndarray, yaw: np.ndarray, at: float
              ) -> tuple[float, float, float, float]:
    """(n, e, heading, surge) of a truth track at time ``at``; surge from 0.5 s either side."""
    pn, pe = (float(np.interp(at, t, n)), float(np.interp(at, t, e)))
    dn = np.interp(at + 0.5, t, n) - np.interp(at - 0.5, t, n)
    de = np.interp(at + 0.5, t, e) - np.interp(at - 0.5, t, e)
    k = int(np.clip(np.searchsorted(t, at), 0, len(t) - 1))
    psi = float(yaw[k])
    return pn, pe, psi, float(dn * math.cos(psi) + de * math.sin(psi))


def fly_mock_open(name: str, recorded: dict[str, Any], sim: SimConfig | None = None) -> Track:
    """The mock flown open-loop by the setpoints the service sent to real SITL on ``name``,
    at the same sim times: a track on the real track's clock (``t0``), from the start."""
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    rows = fly_open_loop(Setpoints.from_json(recorded), sc.origin or DEFAULT_ORIGIN, sim)
    return _shifted(rows, sc, float(recorded["t0"]))
