"""AUTO-assist, closed loop: operator missions flown in AUTO with the service steering only
around what blocks them, on the mock and (``--sitl``) on ArduPilot's real Rover SITL.

Each mission of :data:`~usv_guidance.api.assist_flight.MISSIONS` (3-4 waypoints, legs across
circles, a polygon, a chart's islet; a DO_CHANGE_SPEED, an RTL) is uploaded by the mission
protocol and flown twice per autopilot: assisted (:func:`~usv_guidance.api.assist_flight.
fly_assist`, the service arming and selecting AUTO) and as the baseline, plain AUTO with the
obstacles removed. The figures: the last item reached, hull contacts on the simulator's
truth, the share of the assisted flight spent in GUIDED, take-overs, hand-backs, the least hull
clearance, and the extra distance against the baseline.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..api.ardupilot import ArduPilotSitlError, find_start_boat
from ..api.assist_flight import MISSIONS, AssistResult, extra_distance, fly_assist
from ..config import Config
from ..errors import UsvGuidanceError
from .markdown import Plots, fmt, pct, table
from .results import PartResults

__all__ = ["bench_part", "row", "AssistResults"]

REAL_SPEEDUP = 30.0  # the test suite's real-SITL speed (steady on 2 shared cores)


def row(flown: AssistResult, baseline: AssistResult) -> dict[str, Any]:
    """One table row: the assisted flight against its baseline."""
    return {"mission": flown.mission, "autopilot": flown.autopilot, "reached": flown.reached,
            "outcome": flown.outcome, "reason": flown.reason,
            "hull_contacts": flown.hull_contacts, "guided_share": flown.guided_share,
            "takeovers": flown.takeovers, "handbacks": flown.handbacks,
            "least_clearance_m": min((s.clearance_m for s in flown.track), default=None),
            "distance_m": flown.distance_m, "baseline_m": baseline.distance_m,
            "baseline_reached": baseline.reached,
            "extra_distance": extra_distance(flown, baseline),
            "sim_s": flown.sim_s, "wall_s": flown.wall_s + baseline.wall_s}


def _fly_pair(mission: Any, config: Config, **kw: Any) -> dict[str, Any]:
    flown = asyncio.run(fly_assist(mission, config, **kw))
    baseline = asyncio.run(fly_assist(mission, config, with_obstacles=False, **kw))
    return row(flown, baseline)


def bench_part(config: Config, *, quick: bool = False,
               sitl: str | os.PathLike[str] | None = None,
               progress: Callable[[str], None] | None = None) -> AssistResults:
    """The AUTO-assist section: every mission on the mock, and on the real SITL when found
    (``sitl``, else $USV_GUIDANCE_ARDUPILOT_SITL); ``quick``: the first mission only."""
    missions = MISSIONS[:1] if quick else MISSIONS
    rows = []
    for m in missions:
        if progress:
            progress(f"assist {m.name} on the mock")
        rows.append(_fly_pair(m, config))
    real: dict[str, Any]
    try:
        start_boat = find_start_boat(sitl)
    except ArduPilotSitlError as exc:
        real = {"missing": f"the real ArduPilot SITL was not found ({exc})", "rows": []}
    else:
        real_rows = []
        for m in missions:
            if progress:
                progress(f"assist {m.name} on the real autopilot at {REAL_SPEEDUP:g}x")
            try:
                real_rows.append(_fly_pair(m, config, autopilot="real", sitl=start_boat,
                                           speedup=REAL_SPEEDUP))
            except (TimeoutError, UsvGuidanceError) as exc:  # one failing is a result too
                real_rows.append({"mission": m.name, "autopilot": "real",
                                  "error": str(exc).splitlines()[0] or repr(exc)})
        real = {"speedup": REAL_SPEEDUP, "rows": real_rows}
    svc = config.service
    return AssistResults({
        "method": (
            "Each mission is uploaded by the mission protocol (to the mock's core; to the real "
            "SITL over SERIAL1, the truth link) and flown with `Companion.assist(..., arm=True, "
            "auto=True)`, as `usv-guidance mission assist --arm --auto` flies it: margin "
            f"{svc.assist_margin_m:g} m, look-ahead {svc.assist_lookahead_m:g} m or "
            f"{svc.assist_lookahead_s:g} s at the boat's speed. The baseline is the same "
            "mission in plain AUTO with the obstacles neither in the water nor given to the "
            "service. *GUIDED share*: the service's time steering over the assisted flight "
            "(AUTO start to the mission's end); *hull contacts* and *least clearance* (hull "
            f"edge, radius {config.sim.hull_radius_m:g} m) on the simulator's truth (the "
            "mock's recorder; SIMSTATE on the real SITL); *extra distance*: truth distance "
            "flown while armed over the baseline's."),
        "missions": [{"name": m.name, "waypoints": len(m.waypoints),
                      "obstacles": len(m.scenario().obstacles), "length_m": m.length_m,
                      "speed": m.speed, "rtl": m.rtl} for m in missions],
        "rows": rows,
        "real": real,
    })


# ---------------------------------------------------------------------- the report's section
def _assist_rows(rows: list[dict[str, Any]]) -> list[list[str]]:
    out = []
    for r in rows:
        if "error" in r:
            out.append([f"`{r['mission']}`", f"failed: {r['error']}", *[""] * 7])
            continue
        out.append([f"`{r['mission']}`", fmt(r["reached"]), str(r["hull_contacts"]),
                    pct(r["guided_share"]), str(r["takeovers"]), str(r["handbacks"]),
                    fmt(r["least_clearance_m"], 1, " m"),
                    f"{fmt(r['distance_m'], 0, ' m')} / {fmt(r['baseline_m'], 0, ' m')}",
                    pct(r["extra_distance"])])
    return out


@dataclass(frozen=True)
class AssistResults(PartResults):
    """The AUTO-assist part: each mission assisted against plain AUTO, on the mock and on
    real SITL."""

    def section(self, plots: Plots) -> list[str]:
        return _section(self.data)


def _section(a: dict[str, Any]) -> list[str]:
    header = ["mission", "reached", "hull contacts", "GUIDED share", "take-overs",
              "hand-backs", "least hull clearance", "distance / plain AUTO", "extra distance"]
    lines = ["## AUTO-assist", "", a["method"], ""]
    lines += table(["mission", "waypoints", "obstacles", "track length", "DO_CHANGE_SPEED",
                     "RTL at the end"],
                    [[f"`{m['name']}`", str(m["waypoints"]), str(m["obstacles"]),
                      fmt(m["length_m"], 0, " m"), fmt(m["speed"], 1, " m/s"), fmt(m["rtl"])]
                     for m in a["missions"]])
    lines += ["**On the mock**:", ""] + table(header, _assist_rows(a["rows"]))
    real = a["real"]
    if real.get("missing"):
        return lines + [f"**On the real autopilot**: not measured: {real['missing']}.", ""]
    lines += [f"**On the real autopilot** (ArduPilot Rover SITL, motorboat, speedup "
              f"{real['speedup']:g}; truth from SIMSTATE):", ""]
    return lines + table(header, _assist_rows(real["rows"]))
