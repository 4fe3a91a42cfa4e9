"""Fly a scenario with ``usv-guidance mission start --arm --set-guided`` on a real ArduPilot
Rover SITL (motorboat) started just before, with no wait, booted at the scenario's start.

Real SITL has no collision truth, so a flight is judged from the autopilot's own
GLOBAL_POSITION_INT in the run's .tlog, converted to the scenario frame through lat/lon (SITL's
local frame is relative to where it booted). ``python tests/guidance/real_sitl_flights.py``
flies every scenario in configs/scenarios/ and prints the table for sitl/README.md.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usv_guidance.geo import latlon_to_ned, ned_to_latlon
from usv_guidance.guidance.events import read_events
from usv_guidance.mavlink.codec import MavlinkCodec
from usv_guidance.mavlink.tlog import read_tlog
from usv_guidance.scenario import DEFAULT_ORIGIN, Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
SPEEDUP = 30  # steady on the shared 2-core machine (40 once lost GPS health mid-run)
HULL_RADIUS_M = 1.0


def scenario_home(sc: Scenario) -> tuple[float, float, float, float]:
    """SITL's --home: the scenario's start (origin + start offset), facing the first goal."""
    o = sc.origin or DEFAULT_ORIGIN
    lat, lon = ned_to_latlon(sc.start[0], sc.start[1], o.lat, o.lon)
    d = sc.goals[0] - sc.start
    return float(lat), float(lon), o.alt, math.degrees(math.atan2(d[1], d[0])) % 360


def autopilot_track(tlog: Path, sc: Scenario) -> np.ndarray:
    """The autopilot's GLOBAL_POSITION_INT positions in the scenario's frame (N, E metres).
    Before its first GPS fix, SITL sends lat = lon = 0: those are not positions."""
    origin = sc.origin or DEFAULT_ORIGIN
    codec = MavlinkCodec(255, 190)
    track = []
    for _, pkt in read_tlog(tlog):
        for m in codec.receive_data(pkt):
            if (m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcComponent() == 1
                    and (m.lat, m.lon) != (0, 0)):
                n, e = latlon_to_ned(m.lat / 1e7, m.lon / 1e7, origin.lat, origin.lon)
                track.append((float(n), float(e)))
    return np.array(track).reshape(-1, 2)


@dataclass
class Flight:
    """One fresh-boat flight: the command's result, its records, the autopilot's track."""

    scenario: Scenario
    returncode: int
    output: str
    records: list[dict[str, Any]]
    track: np.ndarray

    def first(self, record_type: str) -> dict[str, Any] | None:
        return next((r for r in self.records if r["type"] == record_type), None)

    @property
    def reached(self) -> bool:
        return self.returncode == 0 and self.first("mission_complete") is not None

    @property
    def clearance_m(self) -> float:
        """The least distance from the autopilot's positions to an obstacle's edge."""
        return float(self.scenario.obstacles.clearance(self.track).min()) if len(self.track) \
            else math.nan

    @property
    def final_error_m(self) -> float:
        return float(np.hypot(*(self.track[-1] - self.scenario.goal))) if len(self.track) \
            else math.nan

    def row(self) -> str:
        done, armed = self.first("mission_complete"), self.first("armed")
        refused = sum(r["type"] == "arm_refused" for r in self.records)
        arm_s = f"{armed['time_boot_s']:.0f}" if armed else "-"
        mission_s = f"{done['duration_s']:.0f}" if done else "-"
        hit = "yes" if self.clearance_m < HULL_RADIUS_M else "no"
        return (f"| {self.scenario.name} | {'yes' if self.reached else 'NO'} | {arm_s} | "
                f"{refused} | {mission_s} | {self.final_error_m:.1f} | {self.clearance_m:.1f} "
                f"| {hit} |")


TABLE_HEAD = ("| scenario | reached | armed at (s after boot) | arm refusals | mission time (s) "
              "| final error (m) | least clearance (m) | hull contact |\n"
              "|---|---|---|---|---|---|---|---|")


def fly_fresh(path: Path, url: str, log_dir: Path, *extra: str,
              timeout_s: float = 900) -> Flight:
    """Run the command at once against the autopilot at ``url`` (or a router in front of it)."""
    sc = load_scenario(path)
    proc = subprocess.run(
        [sys.executable, "-m", "usv_guidance.cli", "mission", "start", str(path),
         "--connect", url, "--arm", "--set-guided", "--log-dir", str(log_dir), *extra],
        capture_output=True, text=True, timeout=timeout_s)
    events = next(log_dir.glob("*.events.jsonl"))
    tlog = events.with_name(events.name.replace(".events.jsonl", ".tlog"))
    return Flight(sc, proc.returncode, proc.stdout + proc.stderr, list(read_events(events)),
                  autopilot_track(tlog, sc))


def main(argv: list[str] | None = None) -> int:
    import tempfile

    from usv_guidance.api.ardupilot import ENV_VAR, ardupilot_sitl, instance_is_free

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", type=Path,
                    default=sorted(SCENARIOS.glob("*.yaml")))
    ap.add_argument("--speedup", type=float, default=SPEEDUP)
    ap.add_argument("--instance", type=int, default=70)
    ap.add_argument("--sitl", type=Path, help="start-boat or its folder (default: "
                    "$USV_GUIDANCE_ARDUPILOT_SITL, else ardupilot-sitl beside the repository)")
    args = ap.parse_args(argv)
    sitl_dir = args.sitl or os.environ.get(ENV_VAR) or SCENARIOS.parents[2] / "shared" / \
        "ardupilot-sitl"
    print(TABLE_HEAD, flush=True)
    failed = 0
    for path in args.scenarios:
        instance = next(i for i in range(args.instance, 100) if instance_is_free(i))
        home = scenario_home(load_scenario(path))
        with tempfile.TemporaryDirectory(prefix="fresh-boat-") as tmp, ardupilot_sitl(
                sitl_dir, instance=instance, speedup=args.speedup, home=home,
                workdir=Path(tmp) / "sitl") as sitl:
            flight = fly_fresh(path, sitl.url, Path(tmp) / "logs")
        print(flight.row(), flush=True)
        failed += not flight.reached or flight.clearance_m < HULL_RADIUS_M
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
