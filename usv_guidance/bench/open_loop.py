"""The service's setpoints, recorded on one autopilot, replayed open-loop on the mock.

In a closed loop the planner reacts to where the boat is, so two autopilots that differ by a
metre early on get different setpoints later, and their tracks part for reasons that are not
the water. To judge the mock's boat alone, :func:`setpoints_from_tlog` takes every
SET_POSITION_TARGET the service sent to real SITL (from the run's ``.tlog``, each stamped with
the autopilot's ``time_boot_ms`` it was sent at) and every speed command (DO_CHANGE_SPEED: the
service slows down to escape a trap, and GUIDED position targets run at that speed), and
:func:`fly_open_loop` sends the same messages to the mock's sans-I/O autopilot at the same sim
times, tick-exact, with the boat started where and how real SITL's was (its SIMSTATE) when the
first setpoint went out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from ..geo import latlon_to_ned, ned_to_latlon
from ..mavlink.tlog import read_tlog
from ..scenario import GeoOrigin
from ..sim import SimConfig
from ..sim.autopilot import Autopilot
from ..sim.dynamics import BoatState
from ..sim.mode_numbers import MODE_NUMBERS

__all__ = ["Setpoints", "setpoints_from_tlog", "fly_open_loop"]

_GCS = (255, 190)
# Commands that change how GUIDED flies a target, replayed with the setpoints.
_REPLAYED = frozenset({mav.MAV_CMD_DO_CHANGE_SPEED})
_SAMPLE_TICKS = 5  # the track at 10 Hz, as the truth records are


@dataclass(frozen=True)
class Setpoints:
    """Setpoints in the scenario frame: sim seconds since boot ``t`` (K,), type_mask (K,),
    position ``ne`` (K, 2) m and velocity ``vne`` (K, 2) m/s; the boat when the first was
    sent: ``start`` = (n m, e m, heading rad, surge m/s); ``commands`` (J, 9): sim seconds,
    MAV_CMD and its seven params, of the commands in ``_REPLAYED``."""

    t: np.ndarray
    mask: np.ndarray
    ne: np.ndarray
    vne: np.ndarray
    start: tuple[float, float, float, float]
    commands: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {"t": np.round(self.t, 3).tolist(), "mask": self.mask.astype(int).tolist(),
                "ne": np.round(self.ne, 3).tolist(), "vne": np.round(self.vne, 3).tolist(),
                "start": [round(float(x), 4) for x in self.start],
                "commands": np.round(self.commands, 4).tolist()}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Setpoints:
        s = d["start"]
        return cls(np.asarray(d["t"], float), np.asarray(d["mask"], int),
                   np.asarray(d["ne"], float).reshape(-1, 2),
                   np.asarray(d["vne"], float).reshape(-1, 2),
                   (float(s[0]), float(s[1]), float(s[2]), float(s[3])),
                   np.asarray(d.get("commands", []), float).reshape(-1, 9))


def setpoints_from_tlog(path: str | Path, frame: GeoOrigin, autopilot: tuple[int, int] = (1, 1)
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t_boot_s, type_mask, [n, e] in ``frame``, [vn, ve], commands) of every
    SET_POSITION_TARGET, and every command in ``_REPLAYED``, the service sent in a run's .tlog.
    Local NED targets are relative to the autopilot's own EKF origin (its GPS_GLOBAL_ORIGIN in
    the same log), which on real SITL is not ``frame``. A command carries no time of its own:
    its log stamp is turned into sim time by the messages around it that do."""
    dec = mav.MAVLink(None)
    dec.robust_parsing = True
    origin: tuple[float, float] | None = None
    rows: list[tuple[float, int, float, float, float, float, str]] = []
    clock: list[tuple[int, float]] = []  # (log usec, time_boot_s) of the autopilot's messages
    cmds: list[tuple[int, list[float]]] = []
    for usec, pkt in read_tlog(path):
        for m in dec.parse_buffer(pkt) or []:
            kind = m.get_type()
            if (m.get_srcSystem(), m.get_srcComponent()) == autopilot \
                    and hasattr(m, "time_boot_ms"):
                clock.append((usec, m.time_boot_ms / 1e3))
            if kind in ("COMMAND_LONG", "COMMAND_INT") and m.command in _REPLAYED:
                cmds.append((usec, [float(m.command), m.param1, m.param2, m.param3, m.param4,
                                    float(getattr(m, "param5", getattr(m, "x", 0))),
                                    float(getattr(m, "param6", getattr(m, "y", 0))),
                                    float(getattr(m, "param7", getattr(m, "z", 0)))]))
            elif kind == "GPS_GLOBAL_ORIGIN" and origin is None:
                origin = (m.latitude / 1e7, m.longitude / 1e7)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                rows.append((m.time_boot_ms / 1e3, m.type_mask, m.x, m.y, m.vx, m.vy, "l"))
            elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
                rows.append((m.time_boot_ms / 1e3, m.type_mask, m.lat_int / 1e7,
                             m.lon_int / 1e7, m.vx, m.vy, "g"))
    if not rows:
        raise ValueError(f"{path}: no SET_POSITION_TARGET in the log")
    if origin is None and any(r[6] == "l" for r in rows):
        raise ValueError(f"{path}: local setpoints but no GPS_GLOBAL_ORIGIN in the log")
    ne = np.empty((len(rows), 2))
    for i, r in enumerate(rows):
        lat, lon = ((r[2], r[3]) if r[6] == "g"
                    else ned_to_latlon(r[2], r[3], origin[0], origin[1]))  # type: ignore[index]
        ne[i] = latlon_to_ned(lat, lon, frame.lat, frame.lon)
    t = np.array([r[0] for r in rows])
    mask = np.array([r[1] for r in rows], dtype=int)
    vne = np.array([[r[4], r[5]] for r in rows])
    commands = np.zeros((len(cmds), 9))
    if cmds and clock:
        c = np.asarray(clock, float)
        commands[:, 0] = np.interp([u for u, _ in cmds], c[:, 0], c[:, 1])
        commands[:, 1:] = [p for _, p in cmds]
    return t, mask, ne, vne, commands


def fly_open_loop(sp: Setpoints, frame: GeoOrigin, sim: SimConfig | None = None, *,
                  lead_s: float = 1.0, tail_s: float = 60.0) -> np.ndarray:
    """The mock flown open-loop by ``sp``: armed in GUIDED ``lead_s`` before the first setpoint
    (at the recorded start), each setpoint handed over at the first tick at or after its
    time; rows (sim seconds on the recording's clock, n, e) at 10 Hz until ``tail_s`` after
    the last one."""
    n0, e0, psi0, u0 = sp.start
    ap = Autopilot(sim or SimConfig(), origin=frame, start_ne=(n0, e0), start_heading_rad=psi0)
    ap.plant.state = BoatState(n0, e0, psi0 % (2 * math.pi), u0, 0.0)
    link = ap.add_link()
    enc = mav.MAVLink(None, srcSystem=_GCS[0], srcComponent=_GCS[1])
    dec = mav.MAVLink(None)

    def send(msg: mav.MAVLink_message) -> None:
        for m in dec.parse_buffer(msg.pack(enc)) or []:
            ap.handle(m, link)

    send(mav.MAVLink_command_long_message(ap.sysid, 1, 176, 0, 1, MODE_NUMBERS["GUIDED"],
                                          0, 0, 0, 0, 0))
    send(mav.MAVLink_command_long_message(ap.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    if not (ap.armed and ap.mode == MODE_NUMBERS["GUIDED"]):
        raise RuntimeError(f"the mock would not arm in GUIDED ({ap.mode_name}, armed "
                           f"{ap.armed}): {[s.text for s in ap.statustexts][-3:]}")
    offset = float(sp.t[0]) - lead_s  # recording clock at the mock's t = 0
    end = float(sp.t[-1]) + tail_s
    rows: list[tuple[float, float, float]] = []
    k = j = 0
    while True:
        now = offset + ap.t_us / 1e6
        if now > end:
            break
        while k < len(sp.t) and sp.t[k] <= now + 1e-9:
            send(_message(sp, k, ap.sysid))
            k += 1
        while j < len(sp.commands) and sp.commands[j, 0] <= now + 1e-9:
            cmd, *params = sp.commands[j, 1:]
            send(mav.MAVLink_command_long_message(ap.sysid, 1, int(cmd), 0, *params))
            j += 1
        if ap.tick % _SAMPLE_TICKS == 0:
            s = ap.state
            rows.append((now, s.n, s.e))
        ap.step()
        for _ in ap.outgoing(link):  # nobody listens; keep the queue from growing
            pass
    return np.asarray(rows, float)


def _message(sp: Setpoints, k: int, sysid: int) -> mav.MAVLink_message:
    """Setpoint ``k`` as a LOCAL_NED target in the mock's frame (its EKF origin is the
    scenario's, so the scenario frame is its local frame)."""
    n, e = sp.ne[k]
    vn, ve = sp.vne[k]
    return mav.MAVLink_set_position_target_local_ned_message(
        int(sp.t[k] * 1e3), sysid, 1, mav.MAV_FRAME_LOCAL_NED, int(sp.mask[k]), float(n),
        float(e), 0.0, float(vn), float(ve), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
