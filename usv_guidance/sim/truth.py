"""Ground truth, kept apart from the wire: the true track and every hull contact.

The hull is a circle of ``hull_radius_m`` around the true position. Between two ticks the hull
sweeps a capsule; it touches an obstacle when ``Obstacles.segment_clearance(prev, now)`` is at
most the radius. Each contact episode (clear -> touching) is one :class:`Collision`. The track
is sampled at ``truth_rate_hz``; a sample's ``collision`` is True when the hull touched an
obstacle (or a vessel, below) at any tick since the previous sample, so no contact is lost
between samples.

Vessels (the scenario's traffic, moving on their own tracks in sim time) are points with a hull
length: the hull comes into collision with one when it gets within the vessel's ``length_m`` of
the vessel's position (hull edge to that point). Between ticks both move in a straight line, so
the closest approach over the tick is exact; each episode is one :class:`VesselCollision`. Their
true positions are recorded with every sample.

Files: ``.jsonl`` (one JSON object per line) or ``.csv`` (header line first), flushed after
every row so a crashed or killed run still leaves its track. Without vessels the rows are the
:data:`TRACK_FIELDS`; with vessels they also carry :data:`VESSEL_FIELDS` and the vessels'
positions: in JSONL ``"vessels": {name: [n, e]}``, in CSV the columns ``vessel_<name>_n_m`` and
``vessel_<name>_e_m``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..errors import ConfigError
from ..planner.obstacles import Obstacles
from ..planner.traffic.tracks import Vessel, positions_at

__all__ = ["TruthSample", "Collision", "VesselCollision", "TruthRecorder", "TRACK_FIELDS",
           "VESSEL_FIELDS"]


@dataclass(frozen=True)
class TruthSample:
    """One row of the truth track (true state, not what the autopilot believes)."""

    t_s: float  # sim time since boot
    n_m: float  # north of the scenario origin
    e_m: float  # east of the scenario origin
    psi_deg: float  # heading, 0 = north, clockwise, [0, 360)
    u_m_s: float  # surge speed through the water
    r_deg_s: float  # yaw rate, + = starboard
    mode: str  # Rover mode name (HOLD, GUIDED, ...)
    armed: bool
    collision: bool  # hull touched an obstacle or a vessel since the previous sample
    clearance_m: float  # hull edge to nearest obstacle; inf when none (null in JSONL, inf in CSV)
    # With vessels only (and only then in the files):
    vessel_distance_m: float = math.inf  # hull centre to the nearest vessel's position
    vessel_collision: bool = False  # within a vessel's length since the previous sample
    vessels: tuple[tuple[float, float], ...] = ()  # each vessel's true (n, e), scenario order


VESSEL_FIELDS = ("vessel_distance_m", "vessel_collision")
TRACK_FIELDS = tuple(f.name for f in dataclasses.fields(TruthSample)
                     if f.name not in (*VESSEL_FIELDS, "vessels"))


@dataclass(frozen=True)
class Collision:
    """The start of one contact episode between the hull and an obstacle."""

    t_s: float
    n_m: float
    e_m: float
    obstacle: int  # index into the scenario's obstacles (circles first, then polygons)
    depth_m: float  # how far the hull edge is inside the obstacle at onset (>= 0)

    @property
    def text(self) -> str:
        """What the autopilot announces (STATUSTEXT)."""
        return f"Collision: hull hit obstacle {self.obstacle}"


@dataclass(frozen=True)
class VesselCollision:
    """The start of one episode of the hull within a vessel's length of it."""

    t_s: float
    n_m: float
    e_m: float
    vessel: str  # the vessel's name
    distance_m: float  # hull centre to the vessel's position at onset

    @property
    def text(self) -> str:
        return f"Collision: hull hit vessel {self.vessel}"


class TruthRecorder:
    """Collects the truth; optionally writes the track to ``path`` as it goes."""

    def __init__(self, obstacles: Obstacles, hull_radius_m: float, sample_every: int,
                 path: str | Path | None = None, vessels: Sequence[Vessel] = ()) -> None:
        self.obstacles = obstacles
        self.vessels = tuple(vessels)
        self.vessel_collisions: list[VesselCollision] = []
        # hull centre to vessel distance at which each vessel counts as hit
        self._reach = np.array([v.length_m + hull_radius_m for v in self.vessels])
        self._vessel_touching = np.zeros(len(self.vessels), dtype=bool)
        self._vessel_touched_since_sample = False
        self._vessel_pos: np.ndarray | None = None  # (V, 2) at the last tick
        self.hull_radius_m = hull_radius_m
        self.sample_every = max(int(sample_every), 1)
        self.track: list[TruthSample] = []
        self.collisions: list[Collision] = []
        self._touching = False
        self._touched_since_sample = False
        self._anchor = (0.0, 0.0, -1.0)  # (n, e, free radius): nothing proven free yet
        self._file: IO[str] | None = None
        self._csv: csv.DictWriter | None = None
        self._jsonl = False
        if path is not None:
            self._open(Path(path))

    def _open(self, path: Path) -> None:
        suffix = path.suffix.lower()
        if suffix not in (".jsonl", ".csv"):
            raise ConfigError("<sim>", "truth_path", f"expected a .jsonl or .csv file, got {path}")
        try:
            self._file = path.open("w", encoding="utf-8", newline="")
        except OSError as exc:
            raise ConfigError("<sim>", "truth_path",
                              f"cannot write {path}: {exc.strerror}") from None
        if suffix == ".csv":
            columns = list(TRACK_FIELDS)
            if self.vessels:
                columns += [*VESSEL_FIELDS, *(f"vessel_{v.name}_{axis}" for v in self.vessels
                                              for axis in ("n_m", "e_m"))]
            self._csv = csv.DictWriter(self._file, fieldnames=columns)
            self._csv.writeheader()
            self._file.flush()
        else:
            self._jsonl = True

    @property
    def has_obstacles(self) -> bool:
        return len(self.obstacles) > 0

    def observe(self, tick: int, t_us: int, prev: tuple[float, float], n: float, e: float,
                psi: float, u: float, r: float, mode: str,
                armed: bool) -> list[Collision | VesselCollision]:
        """Check contact over the last tick's motion and sample the track; the contact
        episodes that start in this tick are returned (and recorded).

        Exact but cheap: a clearance computed at an anchor point proves the whole ball of that
        radius (less the hull) free, so the swept segment is only tested once the boat leaves
        the ball (a ball is convex: both ends inside means the segment is inside)."""
        events: list[Collision | VesselCollision] = []
        clearance = math.inf
        sample = tick % self.sample_every == 0
        if self.has_obstacles:
            if sample:
                clearance = self._anchor_at(n, e) - self.hull_radius_m
            an, ae, free = self._anchor
            if math.hypot(n - an, e - ae) >= free or math.hypot(prev[0] - an, prev[1] - ae) >= free:
                seg = float(self.obstacles.segment_clearance(np.array(prev), np.array((n, e))))
                touching = seg <= self.hull_radius_m
                if not sample:
                    self._anchor_at(n, e)
            else:
                touching = False
            if touching:
                self._touched_since_sample = True
                if not self._touching:
                    events.append(self._onset(t_us, n, e))
            self._touching = touching
        if self.vessels:
            events.extend(self._watch_vessels(t_us, prev, n, e))
        if sample:
            self._sample(t_us, n, e, psi, u, r, mode, armed, clearance)
        return events

    def _watch_vessels(self, t_us: int, prev: tuple[float, float], n: float,
                       e: float) -> list[VesselCollision]:
        """Closest approach to each vessel over the last tick (both moving linearly)."""
        now = positions_at(self.vessels, t_us / 1e6)
        last = now if self._vessel_pos is None else self._vessel_pos
        self._vessel_pos = now
        a = last - np.asarray(prev, dtype=float)  # relative positions at the tick's two ends
        b = now - np.array((n, e))
        ab = b - a
        s = np.clip(-(a * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
        touching = np.linalg.norm(a + s[:, None] * ab, axis=1) <= self._reach
        onsets = np.flatnonzero(touching & ~self._vessel_touching)
        self._vessel_touching = touching
        if touching.any():
            self._vessel_touched_since_sample = True
        events = [VesselCollision(t_us / 1e6, n, e, self.vessels[k].name,
                                  float(np.hypot(*b[k]))) for k in onsets]
        self.vessel_collisions.extend(events)
        return events

    def _anchor_at(self, n: float, e: float) -> float:
        """Clearance of the hull centre at (n, e); remembers the provably free ball there."""
        c = float(self.obstacles.clearance(np.array((n, e))))
        self._anchor = (n, e, c - self.hull_radius_m)
        return c

    def _onset(self, t_us: int, n: float, e: float) -> Collision:
        d = self.obstacles.distance(np.array((n, e)))
        k = int(np.argmin(d))
        ev = Collision(t_us / 1e6, n, e, k, max(0.0, self.hull_radius_m - float(d[k])))
        self.collisions.append(ev)
        return ev

    def _sample(self, t_us: int, n: float, e: float, psi: float, u: float, r: float, mode: str,
                armed: bool, clearance: float) -> None:
        hit_vessel = self._vessel_touched_since_sample or bool(self._vessel_touching.any())
        vessels: tuple[tuple[float, float], ...] = ()
        distance = math.inf
        if self._vessel_pos is not None:
            vessels = tuple((float(p[0]), float(p[1])) for p in self._vessel_pos)
            distance = float(np.hypot(*(self._vessel_pos - np.array((n, e))).T).min())
        row = TruthSample(t_us / 1e6, n, e, math.degrees(psi) % 360.0, u, math.degrees(r), mode,
                          armed, self._touched_since_sample or self._touching or hit_vessel,
                          clearance, distance, hit_vessel, vessels)
        self._touched_since_sample = False
        self._vessel_touched_since_sample = False
        self.track.append(row)
        if self._file is not None:
            self._write(row)

    def _write(self, row: TruthSample) -> None:
        assert self._file is not None
        data: dict[str, Any] = {k: getattr(row, k) for k in TRACK_FIELDS}
        if self.vessels:
            data.update({k: getattr(row, k) for k in VESSEL_FIELDS})
        if self._jsonl:
            if not math.isfinite(row.clearance_m):
                data["clearance_m"] = None  # JSON has no infinity
            if self.vessels:
                data["vessels"] = {v.name: list(p) for v, p in zip(self.vessels, row.vessels,
                                                                   strict=True)}
            self._file.write(json.dumps(data) + "\n")
        else:
            assert self._csv is not None
            for v, p in zip(self.vessels, row.vessels, strict=True):
                data[f"vessel_{v.name}_n_m"], data[f"vessel_{v.name}_e_m"] = p
            self._csv.writerow(data)
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
