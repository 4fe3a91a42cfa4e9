"""Draw an offline run like the paper's Fig. 5 (matplotlib, imported only when called).

Left: obstacles (filled) with their repulsion range rho0 (dashed), the path, the start (circle),
the goal (triangle) and every virtual target (stars); among vessels, each vessel's track over
the run (dotted, a square at its start) and the closest point of approach (a line joining own
ship and the vessel at that moment, labelled with the distance). Right: the heading-angle
curve. The plot is east to the right and north up, the way a chart is read.

:func:`plot_flight` draws a flown run (a :class:`FlightLog`, read from its logs) the same way:
obstacles as their outlines (patches, so any map size draws), the track coloured by the
autopilot's mode (AUTO, GUIDED, any other: :func:`split_by_mode`), the goals, each trap
(crosses, limit cycles in another colour) and its virtual target, AUTO-assist's take-overs and
hand-backs, and the heading over time.

Over a chart (a scenario with an ``origin``), both maps carry a scale bar and lat/lon ticks
(top and right); with ENC charts (:class:`~usv_guidance.scenario.charts.ChartLayers`) the depth
areas are shaded by depth band, as a paper chart is, and the water too shallow for the boat is
hatched apart from land.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import IO

import numpy as np

from ..geo import GeoOrigin, latlon_to_ned, ned_to_latlon
from ..planner.kinematic import RunResult
from ..planner.metrics import headings
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
from ..planner.traffic.run import TrafficRun
from ..scenario import Scenario
from ..scenario.charts import ChartLayers

__all__ = ["plot_run", "FlightLog", "plot_flight", "mode_class", "split_by_mode", "time_in_modes",
           "DEPTH_BANDS", "depth_band"]

# How a flown track is drawn per autopilot mode: AUTO (the autopilot's own mission), GUIDED
# (the service steering), anything else.
_MODE_STYLE = {"AUTO": ("tab:green", "AUTO"), "GUIDED": ("tab:blue", "GUIDED"),
               "other": ("0.55", "other modes")}

# Depth bands by least depth (m below chart datum), shaded as paper charts do: drying ground
# green, shallow water the darkest blue, deep water white; unknown depth grey.
DEPTH_BANDS = ((-np.inf, 0.0, "drying", "#c9dfb4"), (0.0, 2.0, "0-2 m", "#86b8e8"),
               (2.0, 5.0, "2-5 m", "#aacdf0"), (5.0, 10.0, "5-10 m", "#cde2f6"),
               (10.0, 20.0, "10-20 m", "#e5effa"), (20.0, np.inf, "20 m and deeper", "#ffffff"))
_UNKNOWN_DEPTH = "#dddddd"


def depth_band(depth_m: np.ndarray) -> np.ndarray:
    """The index into :data:`DEPTH_BANDS` of each least depth; -1 where it is unknown (NaN)."""
    d = np.asarray(depth_m, dtype=float)
    upper = np.array([b[1] for b in DEPTH_BANDS])
    return np.where(np.isnan(d), -1, np.searchsorted(upper, d, side="right"))


def plot_run(result: RunResult, scenario: Scenario, config: PlannerConfig, out: IO,
             layers: ChartLayers | None = None) -> None:
    """Render ``result`` on ``scenario`` as a PNG into the binary file ``out`` (over the ENC
    ``layers`` of its charts when given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_h) = plt.subplots(1, 2, figsize=(12, 5.5),
                                   gridspec_kw={"width_ratios": [1.15, 1]})
    try:
        _draw_map(ax, result, scenario, config, layers)
        _draw_heading(ax_h, result)
        fig.suptitle(f"{scenario.name}: {result.planner} planner, "
                     f"{'reached' if result.reached else 'not reached'}, "
                     f"{result.path_length:.0f} m, {result.escapes} escapes")
        fig.tight_layout()
        fig.savefig(out, format="png", dpi=110)
    finally:
        plt.close(fig)


def _draw_map(ax, result: RunResult, scenario: Scenario, config: PlannerConfig,
              layers: ChartLayers | None) -> None:
    obs = scenario.obstacles
    _draw_layers(ax, layers)
    traffic: TrafficRun | None = getattr(result, "traffic", None)
    pts = np.vstack([result.path, scenario.start[None, :], scenario.goals,
                     result.virtual_targets,
                     *([traffic.tracks.reshape(-1, 2)] if traffic is not None else [])])
    pad = config.apf.rho0_m + 60.0
    lo, hi = pts.min(0) - pad, pts.max(0) + pad
    if len(obs):
        ref, size = obs.reference_points(), obs.size()
        if not obs.indexed:  # a chart stays framed on the run, not on all its land
            lo = np.minimum(lo, (ref - size[:, None]).min(0) - 20.0)
            hi = np.maximum(hi, (ref + size[:, None]).max(0) + 20.0)
        seen = ((ref + size[:, None] >= lo - pad) & (ref - size[:, None] <= hi + pad)).all(1)
        _draw_obstacles(ax, obs, config.apf.rho0_m, seen)
    path = result.path
    ax.plot(path[:, 1], path[:, 0], "-", color="tab:blue", lw=1.6, label="path")
    ax.plot(scenario.start[1], scenario.start[0], "o", ms=10, mfc="none", mec="k", mew=2,
            label="start")
    ax.plot(scenario.goals[:, 1], scenario.goals[:, 0], "^", ms=11, color="tab:red",
            label="goal")
    if traffic is not None:
        _draw_traffic(ax, traffic)
    vt = result.virtual_targets
    if len(vt):
        ax.plot(vt[:, 1], vt[:, 0], "*", ms=14, color="gold", mec="k",
                label="virtual targets")
    _chart_axes(ax, lo, hi, scenario.origin)
    ax.set_title(f"dashed: repulsion range rho0 = {config.apf.rho0_m:g} m", fontsize=9)


def _chart_axes(ax, lo: np.ndarray, hi: np.ndarray, origin: GeoOrigin | None = None) -> None:
    """East to the right, north up, metres to scale, over [lo, hi] ([n, e]); about a geodetic
    ``origin``, a scale bar and lat/lon ticks too."""
    ax.set_xlim(lo[1], hi[1])
    ax.set_ylim(lo[0], hi[0])
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="lower right", fontsize=8)
    if origin is not None:
        _scale_bar(ax, float(hi[1] - lo[1]))
        _lat_lon_ticks(ax, origin)


def _scale_bar(ax, width_m: float) -> None:
    """A bar of a round length (1, 2 or 5 x 10^k m) about a fifth of the map's width."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    k = 10.0 ** np.floor(np.log10(max(width_m, 1.0) / 5))
    length = max(m * k for m in (1, 2, 5) if m * k <= max(width_m, 1.0) / 5 * 1.5)
    label = f"{length / 1000:g} km" if length >= 1000 else f"{length:g} m"
    ax.add_artist(AnchoredSizeBar(ax.transData, length, label, "lower left", pad=0.4,
                                  frameon=True, size_vertical=0, fontproperties={"size": 8}))


def _lat_lon_ticks(ax, origin: GeoOrigin) -> None:
    """Longitude along the top, latitude along the right (ArduPilot's arithmetic, about the
    origin's parallel and meridian)."""
    from matplotlib.ticker import FormatStrFormatter

    lat0, lon0 = origin.lat, origin.lon
    top = ax.secondary_xaxis("top", functions=(
        lambda e: ned_to_latlon(np.zeros_like(e), e, lat0, lon0)[1],
        lambda lon: latlon_to_ned(np.full_like(lon, lat0), lon, lat0, lon0)[1]))
    right = ax.secondary_yaxis("right", functions=(
        lambda n: ned_to_latlon(n, np.zeros_like(n), lat0, lon0)[0],
        lambda lat: latlon_to_ned(lat, np.full_like(lat, lon0), lat0, lon0)[0]))
    for axis, name in ((top.xaxis, "lon (deg)"), (right.yaxis, "lat (deg)")):
        axis.set_major_formatter(FormatStrFormatter("%.4f"))
        axis.set_label_text(name, fontsize=8)
    top.tick_params(labelsize=7)
    right.tick_params(labelsize=7)


def _draw_layers(ax, layers: ChartLayers | None) -> None:
    """Depth areas by band under everything, and the no-go water hatched over the obstacles."""
    from matplotlib.collections import PatchCollection

    if layers is None:
        return
    band = depth_band(layers.depth_m)
    for k, (_, _, label, colour) in [(-1, (0, 0, "depth unknown", _UNKNOWN_DEPTH)),
                                     *enumerate(DEPTH_BANDS)]:
        shapes = [patch for a, b in zip(layers.areas, band, strict=True) if b == k
                  for patch in _patches(a)]
        if shapes:
            ax.add_collection(PatchCollection(shapes, facecolor=colour, edgecolor="#7a9cc0",
                                              lw=0.3, zorder=0))
            ax.fill([], [], facecolor=colour, edgecolor="#7a9cc0", lw=0.3, label=label)
    shapes = [patch for g in layers.nogo for patch in _patches(g)]
    if shapes:
        ax.add_collection(PatchCollection(shapes, facecolor="none", edgecolor="tab:red",
                                          hatch="////", lw=0.6, zorder=3))
        ax.fill([], [], facecolor="none", edgecolor="tab:red", hatch="////", lw=0.6,
                label=f"too shallow (< {layers.limit_m:g} m)")


def _patches(geom) -> list:
    """Patches (east, north) of a polygon or multipolygon, holes cut out."""
    import shapely
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    out = []
    for poly in shapely.get_parts(geom):
        if poly.geom_type != "Polygon" or poly.is_empty:
            continue
        poly = shapely.geometry.polygon.orient(poly)  # holes wound against the outline
        rings = [np.asarray(r.coords)[:, ::-1] for r in (poly.exterior, *poly.interiors)]
        out.append(PathPatch(MplPath.make_compound_path(*(MplPath(r, closed=True)
                                                          for r in rings))))
    return out


def _draw_traffic(ax, traffic: TrafficRun) -> None:
    cpas = traffic.closest_points()
    for i, v in enumerate(traffic.vessels):
        track = traffic.tracks[i]
        line, = ax.plot(track[:, 1], track[:, 0], ":", lw=1.4, label=f"vessel {v.name}")
        ax.plot(track[0, 1], track[0, 0], "s", ms=7, color=line.get_color())
        own, other, t = cpas[v.name]
        ax.plot([own[1], other[1]], [own[0], other[0]], "-", color=line.get_color(), lw=1.0)
        ax.plot([own[1], other[1]], [own[0], other[0]], "x", color=line.get_color(), ms=7)
        ax.annotate(f"CPA {np.hypot(*(other - own)):.0f} m @ {t:.0f} s",
                    ((own[1] + other[1]) / 2, (own[0] + other[0]) / 2), fontsize=7,
                    xytext=(4, 4), textcoords="offset points", color=line.get_color())


def _draw_obstacles(ax, obs, rho0: float, seen: np.ndarray) -> None:
    """The obstacles in view (``seen`` (K,)) as drawn shapes, their repulsion range dashed:
    the cost is the shapes' vertices, not a distance grid over every edge."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    from matplotlib.patches import Polygon as PolygonPatch

    # Rows are north, columns east: patches take (east, north).
    nc = obs.n_circles
    circles = [(c, r) for c, r, v in zip(obs.centers, obs.radii, seen[:nc], strict=True) if v]
    polygons = [p for p, v in zip(obs.polygons, seen[nc:], strict=True) if v]
    shapes = [Circle((c[1], c[0]), r) for c, r in circles]
    shapes += [PolygonPatch(p[:, ::-1], closed=True) for p in polygons]
    ax.add_collection(PatchCollection(shapes, facecolor="0.35", edgecolor="0.35", lw=0.3))
    rings = [Circle((c[1], c[0]), r + rho0) for c, r in circles]
    if rings:
        ax.add_collection(PatchCollection(rings, facecolor="none", edgecolor="0.55",
                                          linestyle="dashed", lw=0.8))
    if polygons:
        import shapely

        grown = shapely.buffer(shapely.union_all([shapely.Polygon(p) for p in polygons]), rho0,
                               quad_segs=4)
        for g in getattr(grown, "geoms", [grown]):
            for ring in [g.exterior, *g.interiors]:
                xy = np.asarray(ring.coords)
                ax.plot(xy[:, 1], xy[:, 0], "--", color="0.55", lw=0.8)


def _draw_heading(ax, result: RunResult) -> None:
    # Unwrapped, so a turn through north reads as the turn it is, not a 360 deg jump.
    h = np.degrees(np.unwrap(headings(result.path)))
    ax.plot(np.arange(len(h)), h, "-", color="tab:blue", lw=1.2)
    ax.set_xlabel("step")
    ax.set_ylabel("heading (deg from north, unwrapped)")
    ax.set_title(f"heading change: sum {result.heading_change_sum_deg:.0f} deg, "
                 f"max {result.heading_change_max_deg:.1f} deg", fontsize=9)
    ax.grid(True, alpha=0.3)


# ---------------------------------------------------------------------- flown runs
@dataclass(frozen=True)
class FlightLog:
    """A flown run as read from its logs: [n, e] m in the autopilot's local frame.

    track (N, 2), t (N,) s of the autopilot's clock, heading_deg (N,) the autopilot's heading
    or None (then the track's is drawn); traps (T, 2) where each trap was detected, causes (T,)
    why; virtual_targets (V, 2); outcome the service's stop outcome, if it logged one.
    """

    name: str
    track: np.ndarray
    t: np.ndarray
    heading_deg: np.ndarray | None
    track_source: str
    obstacles: Obstacles
    start: np.ndarray | None
    goals: np.ndarray
    traps: np.ndarray
    virtual_targets: np.ndarray
    causes: tuple[str, ...] = ()
    outcome: str | None = None
    modes: tuple[str, ...] = ()  # the autopilot's mode at each track point (() unknown)
    takeovers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    handbacks: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    assist_from_s: float | None = None  # an assist flight: when it started (autopilot time)

    def mode_times(self) -> dict[str, float]:
        """Seconds in AUTO, GUIDED and other modes: of an assist flight from its start."""
        if not self.modes:
            return {}
        keep = (np.ones(len(self.t), dtype=bool) if self.assist_from_s is None
                else self.t >= self.assist_from_s)
        return time_in_modes(self.t[keep], [m for m, k in zip(self.modes, keep, strict=True)
                                            if k])

    def with_scenario(self, obstacles: Obstacles, start: np.ndarray, goals: np.ndarray,
                      name: str) -> FlightLog:
        """The flight over a scenario's obstacles (its goals when the log named none)."""
        return replace(self, obstacles=obstacles, name=self.name or name,
                       start=start if self.start is None else self.start,
                       goals=self.goals if len(self.goals) else goals)


def mode_class(mode: str) -> str:
    """AUTO, GUIDED or other: how a mode is drawn."""
    return mode if mode in ("AUTO", "GUIDED") else "other"


def split_by_mode(track: np.ndarray, modes: Sequence[str]) -> list[tuple[str, np.ndarray]]:
    """The track cut where the mode's class (:func:`mode_class`) changes: (class, points)
    per stretch, in order; each stretch ends on the next one's first point, so the drawn line
    is unbroken. One stretch of "other" when ``modes`` is empty."""
    track = np.asarray(track, dtype=float).reshape(-1, 2)
    if not len(modes):
        return [("other", track)] if len(track) else []
    if len(modes) != len(track):
        raise ValueError(f"{len(modes)} modes for {len(track)} track points")
    cls = [mode_class(m) for m in modes]
    cuts = [i for i in range(1, len(cls)) if cls[i] != cls[i - 1]]
    out = []
    for a, b in zip([0, *cuts], [*cuts, len(cls)], strict=True):
        out.append((cls[a], track[a:min(b + 1, len(track))]))
    return out


def time_in_modes(t: np.ndarray, modes: Sequence[str]) -> dict[str, float]:
    """Seconds in each mode class: every interval between track points counts for the mode
    at its start."""
    t = np.asarray(t, dtype=float).reshape(-1)
    out = {"AUTO": 0.0, "GUIDED": 0.0, "other": 0.0}
    for i in range(len(t) - 1):
        out[mode_class(modes[i])] += float(t[i + 1] - t[i])
    return out


def plot_flight(flight: FlightLog, out: IO, layers: ChartLayers | None = None) -> None:
    """Render ``flight`` as a PNG into the binary file ``out`` (over the ENC ``layers`` of its
    scenario's charts when given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_h) = plt.subplots(1, 2, figsize=(12, 5.5),
                                   gridspec_kw={"width_ratios": [1.15, 1]})
    try:
        _draw_flight_map(ax, flight, layers)
        _draw_flight_heading(ax_h, flight)
        times = flight.mode_times() if flight.assist_from_s is not None else {}
        assist = (f", AUTO {times['AUTO']:.0f} s, GUIDED {times['GUIDED']:.0f} s, "
                  f"{len(flight.takeovers)} take-overs" if times else "")
        fig.suptitle(f"{flight.name}: flown, {len(flight.traps)} traps{assist}"
                     + (f", {flight.outcome}" if flight.outcome else ""))
        fig.tight_layout()
        fig.savefig(out, format="png", dpi=110)
    finally:
        plt.close(fig)


def _draw_outlines(ax, obs: Obstacles) -> None:
    """Circles and polygons as filled patches: cost grows with vertices, not with the area."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Polygon

    patches = [Circle((c[1], c[0]), r) for c, r in zip(obs.centers, obs.radii, strict=True)]
    patches += [Polygon(p[:, ::-1], closed=True) for p in obs.polygons]
    if patches:
        ax.add_collection(PatchCollection(patches, facecolor="0.35", edgecolor="0.2", lw=0.5))


def _draw_flight_map(ax, flight: FlightLog, layers: ChartLayers | None) -> None:
    _draw_layers(ax, layers)
    tr = flight.track
    if flight.modes:
        labelled: set[str] = set()
        for cls, pts in split_by_mode(tr, flight.modes):
            colour, name = _MODE_STYLE[cls]
            ax.plot(pts[:, 1], pts[:, 0], "-", color=colour, lw=1.6,
                    label=None if cls in labelled else f"track in {name}")
            labelled.add(cls)
    else:
        ax.plot(tr[:, 1], tr[:, 0], "-", color="tab:blue", lw=1.4,
                label=f"track ({flight.track_source})")
    for pts, marker, colour, label in ((flight.takeovers, "v", "tab:red", "assist take-over"),
                                       (flight.handbacks, "P", "tab:green",
                                        "assist hand-back")):
        if len(pts):
            ax.plot(pts[:, 1], pts[:, 0], marker, ms=9, color=colour, mec="k", label=label)
    if flight.start is not None:
        ax.plot(flight.start[1], flight.start[0], "o", ms=10, mfc="none", mec="k", mew=2,
                label="start")
    if len(flight.goals):
        ax.plot(flight.goals[:, 1], flight.goals[:, 0], "^", ms=11, color="tab:red",
                label="goal")
    cycle = np.array([c == "limit_cycle" for c in flight.causes], dtype=bool)
    if len(cycle) != len(flight.traps):
        cycle = np.zeros(len(flight.traps), dtype=bool)
    for mask, colour, label in ((~cycle, "tab:orange", "trap"),
                                (cycle, "tab:purple", "limit cycle")):
        pts = flight.traps[mask]
        if len(pts):
            ax.plot(pts[:, 1], pts[:, 0], "x", ms=9, mew=2, color=colour, label=label)
    vt = flight.virtual_targets
    if len(vt):
        ax.plot(vt[:, 1], vt[:, 0], "*", ms=14, color="gold", mec="k", label="virtual targets")
    _draw_outlines(ax, flight.obstacles)
    pts = np.vstack([tr, flight.goals, vt])
    if len(flight.obstacles):
        ref, size = flight.obstacles.reference_points(), flight.obstacles.size()
        pts = np.vstack([pts, ref - size[:, None], ref + size[:, None]])
    _chart_axes(ax, pts.min(0) - 20.0, pts.max(0) + 20.0,
                layers.origin if layers is not None else None)


def _draw_flight_heading(ax, flight: FlightLog) -> None:
    if flight.heading_deg is not None:
        h, t, what = flight.heading_deg, flight.t, "autopilot heading"
    else:
        d = np.diff(flight.track, axis=0)
        moved = np.hypot(d[:, 0], d[:, 1]) > 1e-9
        h = np.degrees(np.arctan2(d[moved, 1], d[moved, 0]))
        t, what = flight.t[1:][moved], "track course"
    ok = np.isfinite(h)
    # Unwrapped, so a turn through north reads as the turn it is, not a 360 deg jump.
    ax.plot(t[ok], np.degrees(np.unwrap(np.radians(h[ok]))), "-", color="tab:blue", lw=1.2)
    ax.set_xlabel("autopilot time (s)")
    ax.set_ylabel("heading (deg from north, unwrapped)")
    ax.set_title(what, fontsize=9)
    ax.grid(True, alpha=0.3)
