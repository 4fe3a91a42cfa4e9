"""Scenario and mission files: start, goal(s), obstacles, optional geodetic origin.

The format (other tools read it too, so the keys are a contract)::

    name: u_trap
    start: [0, 0]            # metres, [north, east] in the local frame
    goal: [900, 900]         # or  goals: [[n, e], ...]  for a multi-leg mission
    obstacles:
      - {center: [450, 450], radius: 20}      # circle; radius 0 = point obstacle
      - {polygon: [[n, e], [n, e], [n, e]]}   # simple polygon
    origin: {lat: -35.363262, lon: 149.165237}  # optional geodetic origin of the frame
    planner: {}              # optional overrides of the config's planner section
    vessels: []              # optional other vessels that move (see scenario/vessels.py)
    charts: [coast.geojson]  # optional land (GeoJSON, .shp, .gpkg; S-57 .000 cells or folders
                             # of them, docs/charts.md), paths relative to this file; needs
                             # origin. start/goal/goals may then be {lat: .., lon: ..}
    chart_margin_m: 3000     # charts are clipped to the box around start and goals grown by
                             # this much (0: not clipped)

The keys are described by :class:`ScenarioFile` and its entry types and checked by
:mod:`usv_guidance.schema`, as config files are; what spans keys (goal or goals, start and goals
outside the obstacles, the planner overrides against the planner's schema) is checked here.
Every problem is a :class:`ConfigError` naming the file and the key. An ENC chart's shallow
water is judged against ``depth`` (the config's ``boat`` section; its defaults when not given).

A :class:`Scenario` is a :class:`Mission` with a start: ``plan``, ``sim`` and the benches fly it
from its start; the service flies the mission part (:func:`load_mission`) from wherever the boat
is.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from ..errors import ConfigError
from ..geo import DEFAULT_ORIGIN, GeoOrigin, latlon_to_ned
from ..planner.geometry import self_intersects, signed_area2
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
from ..planner.traffic.tracks import Vessel
from ..schema import Convert, from_mapping, load_yaml, replace_nested, show, to_float
from .charts import ChartLayers, chart_land, chart_layers
from .enc import DepthRules
from .gcs_files import SUFFIXES as GCS_SUFFIXES
from .gcs_files import load_gcs_mission
from .mission import Mission
from .vessels import parse_vessels

__all__ = [
    "Scenario",
    "Mission",
    "GeoOrigin",
    "DEFAULT_ORIGIN",
    "ScenarioFile",
    "load_scenario",
    "parse_scenario",
    "load_mission",
    "mission_from_scenario",
    "load_chart_layers",
]

# Coordinates beyond this many metres from the frame origin are rejected as absurd: a local
# tangent-plane frame is not meant for more than a few tens of kilometres.
MAX_COORD_M = 100_000.0


@dataclass(frozen=True, eq=False)
class Scenario(Mission):
    """A mission flown from a given start (2,) [n, e] m, among ``vessels`` (none by default)."""

    start: np.ndarray = field(kw_only=True)
    vessels: tuple[Vessel, ...] = field(default=(), kw_only=True)

    def moved(self, f: Callable[[np.ndarray], np.ndarray]) -> Scenario:
        moved = tuple(replace(v, position=f(v.position),
                              route=None if v.route is None else f(v.route))
                      for v in self.vessels)
        return replace(super().moved(f), start=f(self.start), vessels=moved)


# ---------------------------------------------------------------------- the file's keys
def _to_point(value: Any, meta: Mapping[str, Any], source: str, key: str) -> np.ndarray:
    """[north, east] in metres, within MAX_COORD_M of the origin."""
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ConfigError(source, key, f"expected [north, east] in metres, got {show(value)}")
    if len(value) != 2:
        raise ConfigError(source, key, f"expected 2 coordinates [north, east], got {len(value)}")
    p = np.array([to_float(v, {}, source, f"{key}[{i}]") for i, v in enumerate(value)])
    if np.any(np.abs(p) > MAX_COORD_M):
        raise ConfigError(
            source, key, f"coordinate {p.tolist()} is more than {MAX_COORD_M:.0f} m from the origin"
        )
    return p


def _to_polygon(value: Any, meta: Mapping[str, Any], source: str, key: str) -> np.ndarray:
    """A simple polygon: at least 3 [north, east] vertices, some area, no crossing edges."""
    if not isinstance(value, list):
        raise ConfigError(source, key, "expected a list of [north, east] vertices")
    if len(value) < 3:
        raise ConfigError(source, key, f"expected at least 3 vertices, got {len(value)}")
    pts = np.array([_to_point(v, meta, source, f"{key}[{i}]") for i, v in enumerate(value)])
    if abs(signed_area2(pts)) < 1e-9:
        raise ConfigError(source, key, "polygon has zero area")
    if self_intersects(pts):
        raise ConfigError(source, key, "polygon is self-intersecting (expected a simple polygon)")
    return pts


def _as_given(value: Any, meta: Mapping[str, Any], source: str, key: str) -> Any:
    """Taken as written: checked later by a parser that needs other keys (the origin)."""
    return value


Point = Annotated[np.ndarray, Convert(_to_point)]
Polygon = Annotated[np.ndarray, Convert(_to_polygon)]


@dataclass(frozen=True)
class CircleEntry:
    """``{center: [n, e], radius: r}``: a circle obstacle; radius 0 is a point obstacle."""

    center: Point
    radius: float = field(metadata={"min": 0.0, "max": MAX_COORD_M})


@dataclass(frozen=True)
class PolygonEntry:
    """``{polygon: [[n, e], ...]}``: a simple polygon obstacle."""

    polygon: Polygon


def _to_chart(value: Any, meta: Mapping[str, Any], source: str, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(source, key, f"expected a chart file path, got {show(value)}")
    return value


Chart = Annotated[str, Convert(_to_chart)]


@dataclass(frozen=True)
class ScenarioFile:
    """The keys of a scenario or mission file, as written."""

    start: Point = field(metadata={"help": "expected [north, east] in metres"})
    name: str = field(default="", metadata={"nonempty": True})  # "" = the file's stem
    goal: Point | None = None
    goals: tuple[Point, ...] | None = field(
        default=None, metadata={"min_items": 1, "items": "[north, east] points"})
    obstacles: tuple[CircleEntry | PolygonEntry, ...] | None = field(
        default=None, metadata={"items": "{center, radius} or {polygon}"})
    origin: GeoOrigin | None = None
    planner: dict[str, Any] | None = None
    vessels: Annotated[Any, Convert(_as_given)] = None  # parse_vessels checks it
    charts: tuple[Chart, ...] | None = field(
        default=None, metadata={"items": "chart paths (GeoJSON, .shp, .gpkg, S-57 cells)"})
    chart_margin_m: float = field(default=3000.0, metadata={
        "min": 0.0, "max": MAX_COORD_M, "help": "clip charts to start/goals grown by this, m"})


# ---------------------------------------------------------------------- loading
def load_scenario(path: str | Path, depth: DepthRules | None = None) -> Scenario:
    """Read and validate a scenario file (ENC depths judged against ``depth``)."""
    return parse_scenario(load_yaml(path), source=str(path), depth=depth)


def load_mission(path: str | Path, depth: DepthRules | None = None) -> Mission:
    """A mission file as the :class:`Mission` the service flies: the scenario format (YAML), or
    a ground station's QGroundControl ``.plan`` or ``.waypoints`` (QGC WPL 110) file; a YAML
    file's ENC charts are judged against ``depth``."""
    if Path(path).suffix.lower() in GCS_SUFFIXES:
        return load_gcs_mission(path)
    return mission_from_scenario(load_scenario(path, depth))


def load_chart_layers(path: str | Path, depth: DepthRules | None = None) -> ChartLayers | None:
    """For drawing: the depth areas and no-go water of a scenario file's ENC charts (none for
    other charts) about its origin; None when it has no origin to place a chart by."""
    source = str(path)
    f = from_mapping(ScenarioFile, _latlon_points(load_yaml(path), source), source=source)
    if f.origin is None:
        return None
    base = Path(source).parent
    try:
        return chart_layers([base / c for c in f.charts or ()], f.origin, depth)
    except ConfigError as exc:
        raise ConfigError(source, "charts", str(exc)) from None


def mission_from_scenario(sc: Scenario) -> Mission:
    """The mission part of a scenario: all but its start (the boat is where it is)."""
    return Mission(**{f.name: getattr(sc, f.name) for f in fields(Mission)})


def parse_scenario(data: Any, *, source: str = "<memory>", depth: DepthRules | None = None
                   ) -> Scenario:
    """Validate a scenario mapping (as loaded from YAML)."""
    if not isinstance(data, Mapping):
        raise ConfigError(source, "", "expected a mapping at the top level")
    f = from_mapping(ScenarioFile, _latlon_points(data, source), source=source)
    goals, goal_keys = _goals(f, source)
    entries = f.obstacles or ()
    obstacles = Obstacles.from_shapes(
        [(e.center, e.radius) for e in entries if isinstance(e, CircleEntry)],
        [e.polygon for e in entries if isinstance(e, PolygonEntry)]
        + _chart_polygons(f, goals, source, depth),
    )
    overrides = f.planner or {}
    # Checked now against the planner's defaults, though applied later over the config's
    # planner section: a typo or a bad value is refused before any command starts work.
    replace_nested(PlannerConfig(), overrides, source=source, key="planner")
    for p, key in [(f.start, "start"), *zip(goals, goal_keys, strict=True)]:
        if len(obstacles) and bool(obstacles.contains(p)):
            raise ConfigError(source, key, f"{p.tolist()} is inside an obstacle")
    vessels = parse_vessels(f.vessels, source, f.origin)
    return Scenario(f.name or Path(source).stem, goals, obstacles, source, overrides, f.origin,
                    start=f.start, vessels=vessels)


def _goals(f: ScenarioFile, source: str) -> tuple[np.ndarray, list[str]]:
    """(L, 2) goal legs and the key that names each one."""
    if f.goal is not None and f.goals is not None:
        raise ConfigError(source, "goals", "give either goal or goals, not both")
    if f.goal is not None:
        return f.goal[None, :], ["goal"]
    if f.goals is not None:
        return np.array(f.goals), [f"goals[{i}]" for i in range(len(f.goals))]
    raise ConfigError(source, "goal", "missing (expected goal: [n, e] or goals: [[n, e], ...])")


# ---------------------------------------------------------------------- charts, lat/lon
def _origin_of(data: Mapping[str, Any], source: str, key: str) -> GeoOrigin:
    if data.get("origin") is None:
        raise ConfigError(source, key, "needs origin: {lat: .., lon: ..} to place it in the frame")
    return from_mapping(GeoOrigin, data["origin"], source=source, key="origin")


def _latlon_points(data: Mapping[str, Any], source: str) -> Mapping[str, Any]:
    """``data`` with every {lat, lon} start/goal/goals point as [north, east] about origin."""
    def convert(value: Any, key: str) -> Any:
        if not isinstance(value, Mapping):
            return value
        ll = from_mapping(GeoOrigin, value, source=source, key=key)
        origin = _origin_of(data, source, key)
        n, e = latlon_to_ned(ll.lat, ll.lon, origin.lat, origin.lon)
        return [float(n), float(e)]

    out = dict(data)
    for key in ("start", "goal"):
        if key in out:
            out[key] = convert(out[key], key)
    if isinstance(out.get("goals"), list):
        out["goals"] = [convert(g, f"goals[{i}]") for i, g in enumerate(out["goals"])]
    return out


def _chart_polygons(f: ScenarioFile, goals: np.ndarray, source: str,
                    depth: DepthRules | None) -> list[np.ndarray]:
    """The charts' land as pieces in the frame, clipped around start and goals."""
    if not f.charts:
        return []
    if f.origin is None:
        raise ConfigError(source, "charts", "needs origin: {lat: .., lon: ..} to place the "
                                            "charts in the frame")
    base = Path(source).parent
    around = np.vstack([f.start[None, :], goals])
    out: list[np.ndarray] = []
    for i, chart in enumerate(f.charts):
        try:
            land = chart_land([base / chart], f.origin, around, f.chart_margin_m, depth)
        except ConfigError as exc:  # named from the scenario, then the chart and its feature
            raise ConfigError(source, f"charts[{i}]", str(exc)) from None
        out.extend(land)
    return out
