"""One readable console line per event of a run, for the people watching it: what happened,
where and when, in rounded figures with units. The JSON Lines log keeps every field; this is
only what a crew reads on the companion's console or in the journal.

``describe(record)`` is pure (a record dict in, a line or None out), so the wording is tested
without a flight.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..planner.geometry import bearing_deg

__all__ = ["describe"]


def _at(rec: dict[str, Any], key: str = "position_ned") -> str:
    p = rec.get(key)
    if not p or any(v is None or not math.isfinite(v) for v in p[:2]):
        return ""
    return f" at {p[0]:.0f} N {p[1]:.0f} E m"


def _t(rec: dict[str, Any]) -> str:
    t = rec.get("time_boot_s")
    return f"[{t:7.1f} s] " if isinstance(t, (int, float)) and math.isfinite(t) else "[    -    ] "


def _bearing(frm: Any, to: Any) -> str:
    if not frm or not to:
        return ""
    d = np.subtract(to[:2], frm[:2])
    return f"{math.hypot(*d):.0f} m @ {float(bearing_deg(d)):03.0f}"


def _escape(r: dict[str, Any]) -> str:
    if r.get("kind") == "trap_detected":
        vt = r.get("virtual_target")
        to = f"virtual target {_bearing(r.get('position_ned'), vt)}" if vt else "no virtual target"
        return (f"trap ({r.get('cause', 'local_minimum')}){_at(r)}, enclosure "
                f"{r.get('enclosure', 0):.2f}: {to}")
    return f"escape ended: {r.get('outcome')}{_at(r)}"


def _clearance(r: dict[str, Any]) -> str:
    zone = r.get("zone")
    c = r.get("clearance_m")
    if zone == "contact":
        return f"WARNING hull contact: {c:.1f} m from an obstacle{_at(r)}"
    if zone == "under_margin":
        return f"WARNING under the margin: {c:.1f} m from an obstacle{_at(r)}"
    return f"clear of obstacles again ({c:.1f} m; closest {r.get('closest_m', c):.1f} m)"


_LINES: dict[str, Callable[[dict[str, Any]], str]] = {
    "connected": lambda r: f"connected to the autopilot, {r.get('mode')}",
    "waiting": lambda r: f"waiting: {r.get('reason')}",
    "mode_change": lambda r: f"mode {r.get('to')} (by {r.get('by')})"
                             + (f": {r['action']}" if r.get("action") else ""),
    "armed": lambda r: f"armed ({r.get('tries', 1)} tr{'y' if r.get('tries', 1) == 1 else 'ies'})",
    "mission_downloaded": lambda r: f"mission downloaded: {r.get('legs')} leg(s)",
    "fence_downloaded": lambda r: "fence downloaded: "
                                  + ", ".join(f"{k} {v}" for k, v in r.items()
                                              if k in ("exclusions", "inclusions", "items")),
    "mission_start": lambda r: f"mission {r.get('mission')}: {r.get('legs')} leg(s), "
                               f"{r.get('obstacles')} obstacle(s), planner {r.get('planner')}",
    "escape": _escape,
    "clearance": _clearance,
    "leg_reached": lambda r: f"leg {r.get('leg')} of {r.get('of')} reached{_at(r)}",
    "mission_complete": lambda r: f"mission complete: {r.get('legs')} leg(s) in "
                                  f"{r.get('duration_s', 0):.0f} s",
    "no_progress": lambda r: f"WARNING no progress toward leg {r.get('leg')} for "
                             f"{r.get('for_s', 0):.0f} s (closest {r.get('closest_m', 0):.0f} m)",
    "telemetry_stale": lambda r: "WARNING telemetry stale: "
                                 + str(r.get("action") or "setpoints stopped"),
    "telemetry_fresh": lambda r: "telemetry back: " + str(r.get("action") or ""),
    "hold_failed": lambda r: f"WARNING HOLD failed: {r.get('reason')}",
    "autopilot_reboot": lambda r: "WARNING the autopilot rebooted",
    "exit_action": lambda r: f"exit action: {r.get('action')}",
    "assist_start": lambda r: "assisting AUTO",
    "assist_takeover": lambda r: f"takeover before WP{r.get('waypoint')}{_at(r)}",
    "assist_handback": lambda r: f"handed back to AUTO at item {r.get('seq', r.get('item'))}",
    "assist_skip": lambda r: f"assist: {r.get('reason', 'skipped')}",
    "assist_ended": lambda r: f"assist ended: {r.get('reason', '')}",
    "stop": lambda r: f"stopped: {r.get('outcome')}, {r.get('reason')}",
}


def describe(rec: dict[str, Any]) -> str | None:
    """The console line for ``rec`` (None: not shown; the log still has it)."""
    line = _LINES.get(str(rec.get("type")))
    if line is None:
        return None
    try:
        return _t(rec) + line(rec)
    except (TypeError, ValueError, KeyError, IndexError):  # a field of an unexpected shape
        return _t(rec) + str(rec.get("type"))
