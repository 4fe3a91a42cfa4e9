"""``usv-guidance plot LOG``: draw a flown run from the files ``run``, ``replay`` and ``mission``
write: its ``.events.jsonl`` and (given, or found beside it) its ``.tlog``.

The track comes from the tlog's LOCAL_POSITION_NED (or GLOBAL_POSITION_INT, placed in the local
frame through a record that holds both a lat/lon and a local position), else from the positions
stamped on every event record. The picture is the offline plot's: obstacles of ``--scenario``
(or the circles and polygons the ``mission_start`` record carries: the service logs them up to
20,000 polygon vertices), the track coloured by the autopilot's mode (its ``mode_change``
records: AUTO, GUIDED, other), the goals, every trap and its virtual target, AUTO-assist's
take-overs and hand-backs, and the heading panel; the line printed for an assist flight gives
its time in AUTO and in GUIDED. Exit 0 when written, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..config import load_config
from ..errors import ConfigError
from ..geo import latlon_to_ned
from ..guidance.events import read_events
from ..mavlink.tlog import read_tlog
from ..planner.obstacles import Obstacles
from ..scenario import load_chart_layers, load_scenario
from .figures import FlightLog, plot_flight

__all__ = ["register", "main", "load_flight", "track_from_tlog", "track_from_events",
           "modes_along"]

_EVENTS_SUFFIX = ".events.jsonl"


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "plot",
        help="draw a flown run (its .events.jsonl / .tlog) over its scenario",
        description="Draw the track, obstacles, traps, virtual targets and heading of a run "
        "that run, replay or mission start logged. LOG is the .events.jsonl (its .tlog beside "
        "it is used when present) or the .tlog (its .events.jsonl beside it likewise).",
    )
    p.add_argument("log", type=Path, metavar="LOG", help="the run's .events.jsonl or .tlog")
    p.add_argument("--tlog", type=Path, default=None,
                   help="the run's .tlog (default: the one beside LOG, if any)")
    p.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                   help="scenario or mission file whose obstacles to draw")
    p.add_argument("--config", type=Path, default=None,
                   help="config file whose boat section sets the depth an ENC chart's water "
                   "must have (default: packaged)")
    p.add_argument("-o", "--out", type=Path, default=None, metavar="OUT.png",
                   help="picture file (default: LOG's name with .png)")
    p.set_defaults(func=main)
    return p


def main(args: argparse.Namespace) -> int:
    try:
        import matplotlib  # noqa: F401
    except ModuleNotFoundError:
        raise ConfigError("<cli>", "plot", "drawing needs matplotlib; install it with "
                          "`pip install usv-guidance[plot]`") from None
    events_path, tlog_path = _paths(args.log, args.tlog)
    depth = load_config(args.config).boat
    scenario = load_scenario(args.scenario, depth) if args.scenario is not None else None
    layers = load_chart_layers(args.scenario, depth) if args.scenario is not None else None
    flight = load_flight(events_path, tlog_path)
    if scenario is not None:
        flight = flight.with_scenario(scenario.obstacles, scenario.start, scenario.goals,
                                      scenario.name)
    out = args.out or args.log.with_name(_stem(args.log) + ".png")
    with open(out, "wb") as f:
        plot_flight(flight, f, layers)
    times = flight.mode_times() if flight.assist_from_s is not None else {}
    assist = (f"; assisted: AUTO {times['AUTO']:.0f} s, GUIDED {times['GUIDED']:.0f} s, "
              f"{len(flight.takeovers)} take-over(s), {len(flight.handbacks)} hand-back(s)"
              if times else "")
    print(f"{out}: {flight.name}, {len(flight.track)} track points "
          f"({flight.track_source}), {len(flight.traps)} traps{assist}")
    return 0


# ---------------------------------------------------------------------- reading the run
def _stem(path: Path) -> str:
    name = path.name
    if name.endswith(_EVENTS_SUFFIX):
        return name[: -len(_EVENTS_SUFFIX)]
    return path.stem


def _paths(log: Path, tlog: Path | None) -> tuple[Path | None, Path | None]:
    """(events, tlog): LOG is either; the other is taken from beside it when it exists."""
    if not log.is_file():
        raise ConfigError(str(log), "", "no such file")
    if tlog is not None and not tlog.is_file():
        raise ConfigError(str(tlog), "", "no such file")
    if log.suffix == ".tlog":
        beside = log.with_name(_stem(log) + _EVENTS_SUFFIX)
        return (beside if beside.is_file() else None), log
    beside = log.with_name(_stem(log) + ".tlog")
    return log, tlog or (beside if beside.is_file() else None)


def load_flight(events_path: Path | None, tlog_path: Path | None) -> FlightLog:
    """The run as a :class:`FlightLog`; ConfigError (naming the file) when it is not a run log."""
    records: list[dict[str, Any]] = []
    if events_path is not None:
        try:
            records = read_events(events_path)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(str(events_path), "", f"not an event log ({exc})") from None
        if not records or not all(isinstance(r, dict) and "type" in r for r in records):
            raise ConfigError(str(events_path), "type", "not an event log (records without "
                              "a type)")
    track = t = heading = None
    source = "events"
    if tlog_path is not None:
        track, t, heading = track_from_tlog(read_tlog(tlog_path), records)
        if track is None and events_path is None:
            raise ConfigError(str(tlog_path), "", "not a tlog with positions (no "
                              "LOCAL_POSITION_NED or GLOBAL_POSITION_INT)")
        source = "tlog" if track is not None else source
    if track is None:
        track, t = track_from_events(records)
        if not len(track):
            raise ConfigError(str(events_path), "position_ned", "no positions to draw (and no "
                              "tlog beside it)")
    start = next((r for r in records if r.get("type") in ("mission_start", "assist_start")), {})
    downloaded = next((r for r in records if r.get("type") == "mission_downloaded"), {})
    escapes = [r for r in records if r.get("type") == "escape"]
    goals = np.asarray(start.get("goals") or downloaded.get("goals") or np.zeros((0, 2)),
                       dtype=float).reshape(-1, 2)
    assist = start.get("type") == "assist_start"
    return FlightLog(
        name=str(start.get("mission") or _stem(events_path or tlog_path)),  # type: ignore[arg-type]
        track=track, t=t, heading_deg=heading, track_source=source,
        obstacles=_obstacles_of(start.get("obstacle_shapes")),
        start=track[0] if len(track) else None, goals=goals,
        traps=np.array([r["position"] for r in escapes if r.get("kind") == "trap_detected"],
                       dtype=float).reshape(-1, 2),
        virtual_targets=np.array([r["virtual_target"] for r in escapes
                                  if r.get("kind") == "trap_detected"
                                  and r.get("virtual_target") is not None],
                                 dtype=float).reshape(-1, 2),
        causes=tuple(str(r.get("cause") or "local_minimum") for r in escapes
                     if r.get("kind") == "trap_detected"),
        outcome=next((str(r.get("outcome")) for r in reversed(records)
                      if r.get("type") == "stop"), None),
        modes=tuple(modes_along(t, records)),
        takeovers=_positions(records, "assist_takeover"),
        handbacks=_positions(records, "assist_handback"),
        assist_from_s=float(start.get("time_boot_s") or 0.0) if assist else None,
    )


def modes_along(t: np.ndarray, records: Sequence[Mapping[str, Any]]) -> list[str]:
    """The autopilot's mode at each time of ``t`` (s, autopilot clock), from the log's
    ``mode_change`` records (the last one at or before it; before the first, that one's);
    empty when the log has none."""
    changes = sorted(((float(r.get("time_boot_s") or 0.0), str(r["to"])) for r in records
                      if r.get("type") == "mode_change" and r.get("to")), key=lambda c: c[0])
    if not changes:
        return []
    at = np.array([c[0] for c in changes])
    idx = np.clip(np.searchsorted(at, np.asarray(t, dtype=float), side="right") - 1, 0,
                  len(changes) - 1)
    return [changes[i][1] for i in idx]


def _positions(records: Sequence[Mapping[str, Any]], kind: str) -> np.ndarray:
    return np.array([r["position_ned"] for r in records if r.get("type") == kind
                     and _is_point(r.get("position_ned"))], dtype=float).reshape(-1, 2)


def track_from_events(records: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """(track (N, 2), t (N,) s) the local positions stamped on the records, repeats dropped."""
    rows = [(*r["position_ned"], float(r.get("time_boot_s") or 0.0)) for r in records
            if _is_point(r.get("position_ned"))]
    arr = np.array(rows, dtype=float).reshape(-1, 3)
    if len(arr) > 1:
        arr = arr[np.r_[True, np.any(np.diff(arr[:, :2], axis=0) != 0.0, axis=1)]]
    return arr[:, :2], arr[:, 2]


def track_from_tlog(packets: Iterable[tuple[int, bytes]],
                    records: Sequence[Mapping[str, Any]] = ()) -> tuple[Any, Any, Any]:
    """(track (N, 2) [n, e] m, t (N,) s, heading (N,) deg or None) from a tlog's packets, or
    (None, None, None) when it holds no position.

    LOCAL_POSITION_NED when the autopilot sent it; else GLOBAL_POSITION_INT placed in the
    local frame by a record holding both a lat/lon and a local position. The heading is the
    nearest earlier GLOBAL_POSITION_INT ``hdg`` (the autopilot's own), else the track's.
    """
    from ..mavlink.codec import MavlinkCodec

    codec = MavlinkCodec(255, 0)
    local: list[tuple[float, float, float]] = []
    glob: list[tuple[float, float, float, float]] = []
    for _, packet in packets:
        for msg in codec.receive_data(packet):
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                local.append((msg.time_boot_ms, msg.x, msg.y))
            elif kind == "GLOBAL_POSITION_INT":
                glob.append((msg.time_boot_ms, msg.lat * 1e-7, msg.lon * 1e-7,
                             math.nan if msg.hdg == 65535 else msg.hdg / 100.0))
    g = np.array(glob, dtype=float).reshape(-1, 4)
    if local:
        arr = np.array(local, dtype=float)
        track = arr[:, 1:]
        t = arr[:, 0]
    else:
        ref = next((r for r in records if _is_point(r.get("position_ned"))
                    and r.get("lat") is not None and r.get("lon") is not None), None)
        if not len(g) or ref is None:
            return None, None, None
        # The origin whose NED offset of (lat, lon) is the record's local position.
        n0, e0 = latlon_to_ned(g[:, 1], g[:, 2], float(ref["lat"]), float(ref["lon"]))
        track = np.stack([n0, e0], axis=-1) + np.asarray(ref["position_ned"], dtype=float)
        t = g[:, 0]
    if len(g) and np.isfinite(g[:, 3]).any():
        idx = np.clip(np.searchsorted(g[:, 0], t, side="right") - 1, 0, len(g) - 1)
        return track, t / 1000.0, g[idx, 3]
    return track, t / 1000.0, None


def _is_point(value: Any) -> bool:
    return isinstance(value, Sequence) and len(value) == 2 and all(
        isinstance(v, (int, float)) for v in value)


def _obstacles_of(value: Any) -> Obstacles:
    """The obstacles a ``mission_start`` record carries (``{center, radius}`` / ``{polygon}``
    entries, as in a scenario file); none when it carries none."""
    if not isinstance(value, list):
        return Obstacles()
    circles = [e for e in value if isinstance(e, Mapping) and "center" in e]
    polys = tuple(np.asarray(e["polygon"], dtype=float) for e in value
                  if isinstance(e, Mapping) and "polygon" in e)
    return Obstacles(np.array([c["center"] for c in circles], dtype=float).reshape(-1, 2),
                     np.array([c["radius"] for c in circles], dtype=float), polys)
