"""The fidelity suite's manoeuvres and how two truth tracks of one are compared.

A manoeuvre is a script in sim time (velocity targets resent at 5 Hz, position targets sent
once) and the end condition judged on each truth track; :func:`compare` gives the time each
track took to reach it and the RMS distance between the two tracks, resampled by time and by
arc length (``docs/fidelity.md``). Flying them is ``fidelity_flights``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..scenario import load_scenario

__all__ = ["MANOEUVRES", "MISSION", "OPEN", "NAMES", "SCENARIO_DIR", "Manoeuvre", "Step",
           "Track", "compare", "by_time", "by_arc", "end_time"]

_REPO = Path(__file__).resolve().parents[2]
SCENARIO_DIR = _REPO / "configs" / "scenarios"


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
    # SIM_TIDE_SPEED (m/s) and SIM_TIDE_DIR (deg, where it comes FROM), set over MAVLink on
    # both autopilots before arming: the same parameters, so the same water if the mock is right
    tide: tuple[float, float] = (0.0, 0.0)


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
    # In a tide (issue 19): the water moving under both boats, the same commands
    Manoeuvre("speed_step_tide", "speed step 0 -> 2 m/s north into a 1.0 m/s tide from the north",
              (("vel", 0.0, 60.0, 2.0, 0.0),), 60.0, lambda t, ne: ne[:, 0] >= 40.0,
              tide=(1.0, 0.0)),
    Manoeuvre("goto_100_tide", "100 m goto north across a 0.5 m/s tide from the east",
              (("pos", 0.0, 100.0, 0.0),), 90.0, _within(100.0, 0.0, 2.0), tide=(0.5, 90.0)),
    Manoeuvre("goto_100_tide_1", "100 m goto north across a 1.0 m/s tide from the west",
              (("pos", 0.0, 100.0, 0.0),), 100.0, _within(100.0, 0.0, 2.0),
              tide=(1.0, 270.0)),
    Manoeuvre("turn_90_tide", "90 degree turn at 2 m/s (north, then east) in a 0.5 m/s tide "
              "from the south-east", (("vel", 0.0, 20.0, 2.0, 0.0), ("vel", 20.0, 50.0, 0.0, 2.0)),
              50.0, lambda t, ne: ne[:, 1] >= 30.0, tide=(0.5, 135.0)),
)}
MISSION = "u_trap"
# The same mission judged on the water alone: the setpoints the service sent to real SITL,
# flown open-loop on the mock at the same sim times (bench/open_loop.py), compared by time.
OPEN = f"{MISSION}_open"
NAMES = (*MANOEUVRES, MISSION, OPEN)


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


