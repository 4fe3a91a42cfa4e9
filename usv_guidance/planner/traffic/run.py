"""The offline run with traffic: the kinematic run of ``run_planner``, with vessels in time.

Own ship is the paper's point vessel, one ``step_m`` per step at ``run.nominal_speed_mps``, so
path point k is at t = k * step_m / nominal_speed_mps; the vessels move on their own tracks at
the same times. :func:`run_with_traffic` wraps the named planner in :class:`ColregsPlanner`
(``avoidance="colregs"``) or in the plain baseline :class:`PointRepulsionPlanner`
(``"points"``), and returns the run with ``t``, ``vessel_tracks`` and the encounter events;
:meth:`TrafficRun.plan_result` is the same run as a kinematic ``RunResult``
(:class:`TrafficResult`), so whatever reads an offline run reads this one too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..factory import make_planner
from ..kinematic import RunResult, run_planner
from ..obstacles import Obstacles
from ..settings import PlannerConfig
from .avoidance import ColregsPlanner, PointRepulsionPlanner
from .colregs import ColregsConfig
from .tracks import Vessel, closest_approach, closest_approach_at, positions_at

__all__ = ["AVOIDANCE", "TrafficRun", "TrafficResult", "run_with_traffic", "vessel_tracks"]

AVOIDANCE = ("colregs", "points")


@dataclass(frozen=True, eq=False)
class TrafficRun:
    """An offline run among vessels.

    result : the kinematic run (its events include the encounter records); t (N,) s for every
    path point; tracks (V, N, 2) the vessels at those times, in the order of ``vessels``.
    """

    result: RunResult
    t: np.ndarray
    vessels: tuple[Vessel, ...]
    tracks: np.ndarray

    @property
    def vessel_tracks(self) -> dict[str, list[list[float]]]:
        """{name: [[n, e], ...]} at the times ``t``."""
        return {v.name: self.tracks[i].tolist() for i, v in enumerate(self.vessels)}

    @property
    def encounters(self) -> list[Any]:
        """The encounter records among the events."""
        return [e for e in self.result.events if e.kind.startswith("encounter")]

    def closest(self) -> dict[str, float]:
        """Smallest distance own ship came to each vessel, m (exact between path points)."""
        return {v.name: closest_approach(self.result.path, self.tracks[i])[0]
                for i, v in enumerate(self.vessels)}

    def collisions(self) -> list[str]:
        """The vessels own ship came within a hull length of."""
        near = self.closest()
        return [v.name for v in self.vessels if near[v.name] < v.length_m]

    def to_dict(self) -> dict[str, Any]:
        """The run's JSON document plus ``t`` and ``vessel_tracks``."""
        out = self.result.to_dict()
        out["t"] = self.t.tolist()
        out["vessel_tracks"] = self.vessel_tracks
        return out

    def closest_points(self) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
        """Per vessel: own position, the vessel's position (both (2,) m) and the time (s) of
        the closest approach, exact between path points."""
        out = {}
        path = self.result.path
        for i, v in enumerate(self.vessels):
            _, k, s = closest_approach_at(path, self.tracks[i])
            j = min(k + 1, len(path) - 1)
            out[v.name] = (path[k] + s * (path[j] - path[k]),
                           self.tracks[i][k] + s * (self.tracks[i][j] - self.tracks[i][k]),
                           float(self.t[k] + s * (self.t[j] - self.t[k])))
        return out

    def plan_result(self) -> TrafficResult:
        """This run as the offline planner's :class:`RunResult`, with the traffic attached."""
        base = {f.name: getattr(self.result, f.name) for f in fields(RunResult)}
        return TrafficResult(**base, traffic=self)


@dataclass(frozen=True)
class TrafficResult(RunResult):
    """A :class:`RunResult` among vessels: ``traffic`` is the :class:`TrafficRun`; the JSON
    document gains ``t`` and ``vessel_tracks``."""

    traffic: TrafficRun | None = field(default=None, kw_only=True)

    def to_dict(self) -> dict[str, Any]:
        return self.traffic.to_dict() if self.traffic is not None else super().to_dict()


def vessel_tracks(vessels: Sequence[Vessel], t: np.ndarray) -> np.ndarray:
    """(V, N, 2) every vessel at the times t (N,)."""
    return np.moveaxis(positions_at(vessels, np.asarray(t, dtype=float)), -2, 0).reshape(
        len(vessels), -1, 2)


def run_with_traffic(name: str, config: PlannerConfig, obstacles: Obstacles, start: Any,
                     goals: Any, vessels: Sequence[Vessel], *,
                     colregs: ColregsConfig | None = None, avoidance: str = "colregs",
                     seed: int = 0) -> TrafficRun:
    """Plan from ``start`` through ``goals`` with planner ``name`` among ``vessels``."""
    if avoidance not in AVOIDANCE:
        raise ValueError(f"unknown avoidance {avoidance!r} (known: {', '.join(AVOIDANCE)})")
    g = np.asarray(goals, dtype=float).reshape(-1, 2)
    base = make_planner(name, config, obstacles, g[0], seed=seed)
    wrap = ColregsPlanner if avoidance == "colregs" else PointRepulsionPlanner
    planner = wrap(base, vessels, colregs)
    result = run_planner(planner, config, obstacles, start, g)  # type: ignore[arg-type]
    t = np.arange(len(result.path)) * (config.step_m / config.run.nominal_speed_mps)
    vs = tuple(vessels)
    return TrafficRun(result, t, vs, vessel_tracks(vs, t))
