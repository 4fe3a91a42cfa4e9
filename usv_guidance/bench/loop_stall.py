"""The service's largest link gaps while it escapes on the 107,178-vertex real chart.

``python -m usv_guidance.bench.loop_stall [--out DIR] [--half-km 85] [--sim-s 240]`` writes the
map-scale part's chart (GSHHG, needs the bench extra) with a scenario that starts
``LEAD_STEPS`` planner steps before the first trap of the first map-scale pair that meets one,
flies it with ``usv-guidance replay --speedup 1`` for ``--sim-s`` seconds, and prints, from the
run's .tlog, the largest gap between the service's HEARTBEATs and between its
SET_POSITION_TARGETs. At speedup 1 sim time is wall time, so a step or search that blocked the
event loop would show as a gap longer than the configured period (1 s and 0.2 s by default).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from ..mavlink.tlog import read_tlog
from .map_scale import open_water, write_chart

__all__ = ["LEAD_STEPS", "escape_scenario", "link_gaps", "main"]

LEAD_STEPS = 40  # the start lies this many planner steps (5 m each) before the first trap


def escape_scenario(out: Path, half_km: float = 85.0) -> Path:
    """The chart of ``half_km`` and a scenario on it whose leg meets a trap after about
    LEAD_STEPS steps of the offline planner: the scenario's path."""
    import yaml

    from ..config import load_config
    from ..planner.factory import make_planner
    from ..scenario import load_scenario

    scen, _, _ = write_chart(out, half_km)
    obstacles = load_scenario(scen).obstacles
    cfg = load_config().planner
    # the map-scale part's pairs (the same generator and seed), for the same open water
    for start, goal in open_water(obstacles, 1500.0, np.random.default_rng(1), 120.0, 6):
        planner, path = make_planner("improved", cfg, obstacles, goal), [start]
        for _ in range(1500):
            st = planner.step(path[-1])
            if any(e.kind == "trap_detected" for e in st.events):
                doc = yaml.safe_load(scen.read_text())
                doc.update(start=[float(x) for x in path[max(0, len(path) - LEAD_STEPS)]],
                           goal=[float(x) for x in goal], name="loop_stall")
                scen.write_text(yaml.safe_dump(doc))
                return scen
            if st.reached:
                break
            path.append(st.next_point)
    raise RuntimeError("no map-scale pair meets a trap")


def _gaps(stamps_us: list[int]) -> dict[str, float]:
    gaps = np.diff(np.asarray(stamps_us, dtype=float)) / 1e6
    if not len(gaps):
        return {"count": len(stamps_us), "max_s": float("nan"), "p99_s": float("nan"),
                "median_s": float("nan")}
    return {"count": len(stamps_us), "max_s": float(gaps.max()),
            "p99_s": float(np.percentile(gaps, 99)), "median_s": float(np.median(gaps))}


def link_gaps(tlog: str | Path, autopilot: tuple[int, int] = (1, 1)) -> dict[str, Any]:
    """``{"heartbeat": ..., "setpoint": ...}``: count, largest, p99 and median gap (s, log
    time) between the HEARTBEATs of every sender but the autopilot, and between the
    SET_POSITION_TARGET_* messages, of a run's .tlog."""
    dec = mav.MAVLink(None)
    dec.robust_parsing = True
    beats: list[int] = []
    setpoints: list[int] = []
    for usec, pkt in read_tlog(tlog):
        for m in dec.parse_buffer(pkt) or []:
            kind = m.get_type()
            if kind == "HEARTBEAT" and (m.get_srcSystem(), m.get_srcComponent()) != autopilot:
                beats.append(usec)
            elif kind.startswith("SET_POSITION_TARGET_"):
                setpoints.append(usec)
    return {"heartbeat": _gaps(beats), "setpoint": _gaps(setpoints)}


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m usv_guidance.bench.loop_stall",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("loop_stall"),
                    help="where the chart, scenario and run logs go (default ./loop_stall)")
    ap.add_argument("--half-km", type=float, default=85.0)
    ap.add_argument("--sim-s", type=float, default=240.0, help="how long to fly (default 240)")
    args = ap.parse_args(argv)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        scen = escape_scenario(args.out, args.half_km)
    except (ModuleNotFoundError, RuntimeError, OSError) as exc:
        print(f"loop_stall: {exc}", file=sys.stderr)
        return 2
    logs = args.out / "logs"
    run = subprocess.run([sys.executable, "-m", "usv_guidance.cli", "replay", str(scen),
                          "--speedup", "1", "--max-sim-s", f"{args.sim_s:g}",
                          "--log-dir", str(logs)], check=False)
    if run.returncode == 2:
        return 2
    tlog = max(logs.glob("*.tlog"), key=lambda p: p.stat().st_mtime)
    events = [json.loads(line) for line in tlog.with_suffix(".events.jsonl").open()]
    print(json.dumps({"scenario": str(scen), "tlog": str(tlog),
                      "traps": sum(e.get("kind") == "trap_detected" for e in events),
                      **link_gaps(tlog)}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
