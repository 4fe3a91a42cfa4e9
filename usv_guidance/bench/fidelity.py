"""Mock against real: the same command sequences flown on the mock SITL and on ArduPilot's own
Rover motorboat SITL, tracks compared (``docs/fidelity.md``).

Manoeuvres are scripts in sim time, sent by one pymavlink driver over MAVLink to either
autopilot: velocity targets (GUIDED heading-and-speed, resent at 5 Hz) and position targets
(GUIDED waypoint, sent once). ``u_trap`` is the whole mission flown by the guidance service on
each autopilot (closed loop: the planner reacts to each boat, so the tracks may part for
reasons that are not the water); ``u_trap_open`` flies the mock open-loop with the setpoints
and speed commands the service sent to real SITL, at the same sim times (``open_loop.py``).
Truth is the simulator's own: SIMSTATE (message 164, asked for with SET_MESSAGE_INTERVAL) on
real SITL, the truth record on the mock. Per manoeuvre: the time its end condition took on each
(the same condition, judged on the truth track) and the RMS distance between the two tracks,
resampled by time and by arc length.

``usv-guidance bench --suite fidelity`` flies everything on both and rewrites the doc;
``--mock-only`` re-flies only the mock against the real tracks saved in ``results.json``.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..api.ardupilot import scenario_home
from ..errors import ConfigError
from ..geo import latlon_to_ned
from ..scenario import DEFAULT_ORIGIN, Scenario, load_scenario
from ..sim import SimConfig
from ..sim.server import MockSitl
from .open_loop import Setpoints, fly_open_loop, setpoints_from_tlog

__all__ = ["MANOEUVRES", "MISSION", "OPEN", "NAMES", "Launcher", "Manoeuvre", "Track",
           "fly_mock", "fly_mock_open", "fly_real", "fly_url", "compare", "by_time", "by_arc",
           "end_time", "run"]

_REPO = Path(__file__).resolve().parents[2]
SCENARIO_DIR = _REPO / "configs" / "scenarios"
SPEEDUP = 25.0  # real SITL: fast enough, and not so fast its EKF loses GPS on a busy machine
GUIDED = 15
_VEL_ONLY = 0x0DE7  # SET_POSITION_TARGET type_mask: vx, vy used (position, accel, yaw ignored)
_POS_ONLY = 0x0DFC  # position x, y, z used
_SIMSTATE = 164
_ARMED = 0x80  # MAV_MODE_FLAG_SAFETY_ARMED


@dataclass(frozen=True)
class Track:
    """A truth track: sim seconds from the first command, and [n, e] metres from the start."""

    t: np.ndarray
    ne: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {"t": np.round(self.t, 3).tolist(), "ne": np.round(self.ne, 3).tolist()}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Track:
        return cls(np.asarray(d["t"], float), np.asarray(d["ne"], float).reshape(-1, 2))

    def at(self, t: np.ndarray) -> np.ndarray:
        """Positions interpolated at sim times ``t``."""
        return np.column_stack([np.interp(t, self.t, self.ne[:, i]) for i in range(2)])

    def speed(self, window_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """(times, speed over ground m/s) from positions ``window_s`` apart."""
        t = np.arange(0.0, self.t[-1] - window_s, window_s)
        p = self.at(np.append(t, t[-1] + window_s) if len(t) else t)
        return t, np.hypot(*np.diff(p, axis=0).T) / window_s


# A step of a script: ("vel", t_from, t_to, vn, ve) resent at 5 Hz, or ("pos", t, n, e) once.
Step = tuple[Any, ...]


@dataclass(frozen=True)
class Manoeuvre:
    name: str
    title: str
    script: tuple[Step, ...]
    duration_s: float
    done: Callable[[np.ndarray, np.ndarray], np.ndarray]  # (t, [n, e]) -> bool: end reached
    resample: str = "time"  # how the track difference is judged: "time" or "arc"


def _within(n: float, e: float, r: float,
            after_s: float = 0.0) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    return lambda t, ne: (np.hypot(ne[:, 0] - n, ne[:, 1] - e) <= r) & (t >= after_s)


MANOEUVRES: dict[str, Manoeuvre] = {m.name: m for m in (
    Manoeuvre("speed_step", "speed step 0 -> 2 m/s (heading north)",
              (("vel", 0.0, 40.0, 2.0, 0.0),), 40.0, lambda t, ne: ne[:, 0] >= 40.0),
    Manoeuvre("turn_90", "90 degree turn at 2 m/s (north, then east)",
              (("vel", 0.0, 20.0, 2.0, 0.0), ("vel", 20.0, 50.0, 0.0, 2.0)), 50.0,
              lambda t, ne: ne[:, 1] >= 30.0),
    Manoeuvre("turn_180", "180 degree turn at 2 m/s (north, then south)",
              (("vel", 0.0, 20.0, 2.0, 0.0), ("vel", 20.0, 60.0, -2.0, 0.0)), 60.0,
              lambda t, ne: (ne[:, 0] <= 10.0) & (t > 20.0)),
    Manoeuvre("goto_100", "100 m goto from rest (one position target)",
              (("pos", 0.0, 100.0, 0.0),), 80.0, _within(100.0, 0.0, 2.0)),
    # 3 m to starboard of the start: 5 degrees off dead astern, so both boats turn the same way
    # (an exact one leaves no lateral error to turn on, in the mock or in Rover's own maths)
    Manoeuvre("astern", "target astern (north at 2 m/s, then back to 3 m east of the start)",
              (("vel", 0.0, 20.0, 2.0, 0.0), ("pos", 20.0, 0.0, 3.0)), 80.0,
              _within(0.0, 3.0, 2.0, after_s=20.0)),
)}
MISSION = "u_trap"
# The same mission judged on the water alone: the setpoints the service sent to real SITL,
# flown open-loop on the mock at the same sim times (bench/open_loop.py), compared by time.
OPEN = f"{MISSION}_open"
NAMES = (*MANOEUVRES, MISSION, OPEN)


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
    """Arm, fly ``m.script`` in sim time, disarm; the sim time of the first command."""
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
# (SERIAL0) and ``serial_url(n)``. The caller supplies it (usv_guidance.testing.ardupilot,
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


# ---------------------------------------------------------------------------------- metrics
def end_time(track: Track, done: Callable[[np.ndarray], np.ndarray]) -> float | None:
    hit = np.flatnonzero(done(track.t, track.ne))
    return float(track.t[hit[0]]) if len(hit) else None


def by_time(a: Track, b: Track, dt: float = 0.2) -> float:
    """RMS distance between the two tracks at the same sim times (over their common span)."""
    t = np.arange(0.0, min(a.t[-1], b.t[-1]), dt)
    pa, pb = a.at(t), b.at(t)
    return float(np.sqrt(np.mean(np.sum((pa - pb) ** 2, axis=1))))


def _arc(ne: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ne, axis=0).T))])


def by_arc(a: Track, b: Track, ds: float = 0.5) -> float:
    """RMS distance between points the same distance along each track (common length)."""
    sa, sb = _arc(a.ne), _arc(b.ne)
    s = np.arange(0.0, min(sa[-1], sb[-1]), ds)
    pa = np.column_stack([np.interp(s, sa, a.ne[:, i]) for i in range(2)])
    pb = np.column_stack([np.interp(s, sb, b.ne[:, i]) for i in range(2)])
    return float(np.sqrt(np.mean(np.sum((pa - pb) ** 2, axis=1))))


def _cut(track: Track, t_end: float | None) -> Track:
    if t_end is None:
        return track
    keep = track.t <= t_end + 1e-9
    return Track(track.t[keep], track.ne[keep])


def compare(name: str, mock: Track, real: Track) -> dict[str, Any]:
    """The row of the table: end times, their difference, track RMS by time and by arc."""
    if name in (MISSION, OPEN):
        sc = load_scenario(SCENARIO_DIR / f"{MISSION}.yaml")
        goal = sc.goal - sc.start
        done = _within(float(goal[0]), float(goal[1]), 5.0)
        resample = "arc" if name == MISSION else "time"
    else:
        done, resample = MANOEUVRES[name].done, MANOEUVRES[name].resample
    tm, tr = end_time(mock, done), end_time(real, done)
    mock_c, real_c = _cut(mock, tm), _cut(real, tr)
    diff = 100.0 * (tm - tr) / tr if tm is not None and tr else None
    return {"manoeuvre": name, "mock_s": tm, "real_s": tr, "diff_pct": diff,
            "rms_time_m": by_time(mock_c, real_c), "rms_arc_m": by_arc(mock_c, real_c),
            "judged_by": resample,
            "peak_speed_mock": float(mock.speed()[1].max()),
            "peak_speed_real": float(real.speed()[1].max())}


# ---------------------------------------------------------------------------------- report
COMMAND = "usv-guidance bench --suite fidelity"
_LABELS = ("before", "after")


def _rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for name in NAMES:
        real = results["real"].get(MISSION if name == OPEN else name)
        for label in _LABELS:
            mock = results["mock"].get(label, {}).get(name)
            if real and mock:
                row = compare(name, Track.from_json(mock), Track.from_json(real))
                rows.append({**row, "label": label})
    return rows


def _fmt(v: float | None, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def _goal(row: dict[str, Any]) -> str:
    """The goal is the water's; the closed-loop mission also shows the planner's choices."""
    rms = row["rms_arc_m"] if row["judged_by"] == "arc" else row["rms_time_m"]
    ok = row["diff_pct"] is not None and abs(row["diff_pct"]) <= 3.0 and rms <= 2.0
    if row["manoeuvre"] == MISSION:
        return f"closed loop: {'within' if ok else 'outside'} (not the water's test)"
    return "met" if ok else "missed"


def table(rows: list[dict[str, Any]]) -> str:
    head = ("| manoeuvre | mock | mock s | real s | diff % | track RMS by time m | "
            "by arc m | peak speed mock / real m/s | goal (3 %, 2 m) |\n"
            "|---|---|---:|---:|---:|---:|---:|---:|---|\n")
    lines = []
    for r in rows:
        lines.append(
            f"| {r['manoeuvre']} | {r['label']} | {_fmt(r['mock_s'], '.1f')} | "
            f"{_fmt(r['real_s'], '.1f')} | {_fmt(r['diff_pct'], '+.1f')} | "
            f"{r['rms_time_m']:.2f} | {r['rms_arc_m']:.2f} | "
            f"{r['peak_speed_mock']:.2f} / {r['peak_speed_real']:.2f} | {_goal(r)} |")
    return head + "\n".join(lines) + "\n"


def plot(results: dict[str, Any], out: Path) -> list[Path]:
    """One PNG per manoeuvre: the tracks on the same axes (and speed against time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    styles = {"real": ("k", "-", "real SITL"), "before": ("tab:red", ":", "mock before"),
              "after": ("tab:blue", "--", "mock after")}
    for name in NAMES:
        tracks = {"real": results["real"].get(MISSION if name == OPEN else name)}
        for label in _LABELS:
            tracks[label] = results["mock"].get(label, {}).get(name)
        tracks = {k: Track.from_json(v) for k, v in tracks.items() if v}
        if "real" not in tracks:
            continue
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
        for key, tr in tracks.items():
            colour, ls, text = styles[key]
            ax.plot(tr.ne[:, 1], tr.ne[:, 0], color=colour, ls=ls, label=text)
            t, v = tr.speed()
            bx.plot(t, v, color=colour, ls=ls, label=text)
        title = (MANOEUVRES[name].title if name in MANOEUVRES else
                 f"{MISSION}: the real run's setpoints, open-loop" if name == OPEN else
                 f"{name} flown by the service (closed loop)")
        ax.set(title=title, xlabel="east m", ylabel="north m", aspect="equal")
        bx.set(title="speed over ground", xlabel="sim s from the first command", ylabel="m/s")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        bx.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
    return files


def write_doc(results: dict[str, Any], out: Path, doc: Path) -> None:
    """Rewrite the table and the plot list between the markers of ``doc``."""
    rows = _rows(results)
    pngs = plot(results, out)
    rel = os.path.relpath(out, doc.parent)
    body = (f"<!-- fidelity:begin (generated by `{COMMAND}`) -->\n" + table(rows) + "\n"
            + "".join(f"![{p.stem}]({rel}/{p.name})\n" for p in pngs)
            + "<!-- fidelity:end -->")
    text = doc.read_text() if doc.exists() else "# Mock against real\n\n"
    start, end = text.find("<!-- fidelity:begin"), text.find("<!-- fidelity:end -->")
    if start >= 0 and end > start:
        text = text[:start] + body + text[end + len("<!-- fidelity:end -->"):]
    else:
        text = text.rstrip("\n") + "\n\n" + body + "\n"
    doc.write_text(text)
    (out / "table.json").write_text(json.dumps(rows, indent=1))


# ---------------------------------------------------------------------------------- running
def run(launch: Launcher | None, out: Path = _REPO / "docs" / "fidelity",
        doc: Path = _REPO / "docs" / "fidelity.md", names: list[str] | None = None,
        label: str = "after", speedup: float = SPEEDUP,
        progress: Callable[[str], None] = print) -> Path:
    """Fly ``names`` (default every manoeuvre and the mission) on the mock and, unless
    ``launch`` is None, on real SITL; merge them into ``out``/results.json (``label``: which
    mock column) and rewrite ``doc``. An empty ``names`` only redraws."""
    results_path = out / "results.json"
    results: dict[str, Any] = (json.loads(results_path.read_text())
                               if results_path.exists() else {"real": {}, "mock": {}})
    for name in NAMES if names is None else names:
        if name not in NAMES:
            raise ConfigError("<fidelity>", "manoeuvre", f"unknown {name!r} (known: "
                              f"{', '.join(NAMES)})")
        progress(f"fidelity: {name} ...")
        if launch is not None and name == MISSION:
            real, recorded = fly_real_mission(name, launch, speedup)
            results["real"][name] = real.to_json()
            results.setdefault("setpoints", {})[name] = recorded
        elif launch is not None and name in MANOEUVRES:
            results["real"][name] = fly_real(MANOEUVRES[name], launch, speedup).to_json()
        if name == OPEN:
            recorded = results.get("setpoints", {}).get(MISSION)
            if recorded is None:  # results saved before setpoints were recorded
                progress(f"fidelity: {name} skipped: no setpoints recorded on real SITL yet")
                continue
            mock = fly_mock_open(MISSION, recorded)
        else:
            mock = fly_mock_mission(name) if name == MISSION else fly_mock(MANOEUVRES[name])
        results["mock"].setdefault(label, {})[name] = mock.to_json()
    out.mkdir(parents=True, exist_ok=True)
    results_path.write_text(json.dumps(results))
    write_doc(results, out, doc)
    return doc
