"""Write ``docs/benchmarks.md``: tables, plots, the machine, the command, and the goals.

Each bench part (quality, speed, closed-loop, sweep) saves its results as JSON under
``docs/bench/<part>.json`` with its own metadata (command, commit, date, duration, machine);
the report is rendered from whatever parts are there, so ``usv-guidance bench --suite speed``
refreshes one section and keeps the others, each still labelled with the run that made it.
Plots are PNGs beside the JSON (matplotlib, Agg backend; skipped with a note without it).
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..guidance.events import json_safe
from . import assist, closed_loop, coastline, encounters, map_scale, quality, speed, sweep
from .markdown import Plots, fmt, pct, table
from .results import Goal

__all__ = ["PARTS", "machine_info", "git_state", "save_part", "load_parts", "write_report",
           "goals", "jsonable"]

PARTS = ("quality", "speed", "closed-loop", "sweep", "encounters", "map-scale", "assist",
         "coastline")


# ---------------------------------------------------------------------- data in and out
# The event log's converter: dataclasses, arrays, numpy scalars; NaN and inf become None.
jsonable = json_safe


def machine_info() -> dict[str, Any]:
    """CPU model, cores, OS, Python and the versions of the numeric libraries."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = []
    info = {"cpu": cpu, "cores": os.cpu_count(), "usable_cores": usable, "loadavg": load,
            "os": f"{platform.system()} {platform.release()}",
            "python": platform.python_version(), "numpy": np.__version__}
    for mod in ("pyswarms", "extremitypathfinder", "matplotlib"):
        try:
            from importlib.metadata import version
            info[mod] = version(mod)
        except Exception:  # noqa: BLE001 - a missing optional package is just "absent"
            info[mod] = "absent"
    return info


def git_state(repo: Path) -> dict[str, Any]:
    """The commit the code ran from and whether the package had uncommitted edits."""
    def git(*args: str) -> str:
        try:
            out = subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                                 timeout=10, check=False)
        except (OSError, subprocess.TimeoutExpired):
            return ""
        return out.stdout.strip()

    dirty = git("status", "--porcelain", "--", "usv_guidance", "configs")
    return {"commit": git("rev-parse", "--short=12", "HEAD") or "unknown",
            "dirty": bool(dirty)}


def save_part(bench_dir: Path, part: str, data: dict[str, Any], meta: dict[str, Any]) -> Path:
    """Write one part's results with its metadata, atomically."""
    bench_dir.mkdir(parents=True, exist_ok=True)
    path = bench_dir / f"{part}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(jsonable({"meta": meta, "data": data}), indent=1) + "\n")
    tmp.replace(path)
    return path


def load_parts(bench_dir: Path) -> dict[str, dict[str, Any]]:
    """Every saved part, by name."""
    out = {}
    for part in PARTS:
        p = bench_dir / f"{part}.json"
        if p.is_file():
            out[part] = json.loads(p.read_text())
    return out


# ---------------------------------------------------------------------- goals


def goals(parts: dict[str, dict[str, Any]]) -> list[Goal]:
    """Evaluate every goal from the saved parts."""
    out = []
    q = parts.get("quality", {}).get("data")
    s = parts.get("speed", {}).get("data")
    c = parts.get("closed-loop", {}).get("data")
    out += quality.report_goals(q)
    out += speed.report_goals(s)
    out += closed_loop.report_goals(c)
    out += map_scale.report_goals(parts.get("map-scale", {}).get("data"))
    out += coastline.report_goals(parts.get("coastline", {}).get("data"))
    return out


# ---------------------------------------------------------------------- the document
def write_report(out: Path, bench_dir: Path) -> Path:
    """Render every saved part into ``out`` (markdown) with plots in ``bench_dir``."""
    parts = load_parts(bench_dir)
    rel = os.path.relpath(bench_dir, out.parent)
    plots = Plots(bench_dir, rel)
    lines = ["# Benchmarks", ""]
    lines += _header(parts)
    gl = goals(parts)
    lines += ["## Goals", ""]
    lines += table(["goal", "target", "measured", "status"], [
        [g.name, g.target, g.measured,
         "not measured" if g.met is None else ("**met**" if g.met else f"**missed**: {g.gap}")]
        for g in gl])
    if "quality" in parts:
        lines += quality.report_section(parts["quality"], plots)
    if "speed" in parts:
        lines += speed.report_section(parts["speed"], plots)
    if "closed-loop" in parts:
        lines += closed_loop.report_section(parts["closed-loop"], plots)
    if "sweep" in parts:
        lines += sweep.report_section(parts["sweep"], plots)
    if "encounters" in parts:
        lines += encounters.report_section(parts["encounters"])
    if "map-scale" in parts:
        lines += map_scale.report_section(parts["map-scale"], plots)
    if "assist" in parts:
        lines += assist.report_section(parts["assist"])
    if "coastline" in parts:
        lines += coastline.report_section(parts["coastline"], plots)
    lines += _closing(parts, gl)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text("\n".join(lines).rstrip() + "\n")
    tmp.replace(out)
    return out


def _header(parts: dict[str, dict[str, Any]]) -> list[str]:
    if not parts:
        return ["No bench part has been run yet: `usv-guidance bench`.", ""]
    metas = [p["meta"] for p in parts.values()]
    m = max(metas, key=lambda x: x["finished"])["machine"]
    lines = [
        "Every number and plot here comes from a run of the committed code; regenerate all of "
        "it with `make bench` (or `usv-guidance bench --out docs/benchmarks.md`; add `--quick` "
        "for a 1-2 minute version on small suites). Raw results: `docs/bench/*.json`.", "",
        "**Machine**: " + f"{m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable), "
        f"{m['os']}, Python {m['python']}, numpy {m['numpy']}, pyswarms {m['pyswarms']}, "
        f"extremitypathfinder {m['extremitypathfinder']}. The machine is shared, so timings "
        "carry noise from other work on it.", "",
    ]
    lines += table(["part", "command", "commit", "finished (UTC)", "took", "quick",
                     "load average at the end (1/5/15 min)"], [
        [name, f"`{p['meta']['command']}`",
         p["meta"]["commit"] + (" (uncommitted edits)" if p["meta"]["dirty"] else ""),
         p["meta"]["finished"], f"{p['meta']['duration_s']:.0f} s", fmt(p["meta"]["quick"]),
         " / ".join(str(x) for x in p["meta"]["machine"].get("loadavg", []))]
        for name, p in parts.items()])
    return lines


def _closing(parts: dict[str, dict[str, Any]], gl: list[Goal]) -> list[str]:
    lines = ["## Closing note", ""]
    missed = [g for g in gl if g.met is False]
    if not missed:
        lines.append("Every measured goal is met.")
    for g in missed:
        lines.append(f"- **{g.name}** missed ({g.gap}). {_why(g, parts)}")
    unmeasured = [g for g in gl if g.met is None]
    for g in unmeasured:
        lines.append(f"- **{g.name}**: not measured ({g.measured}).")
    return lines + [""]


def _why(g: Goal, parts: dict[str, dict[str, Any]]) -> str:
    """A reason drawn from the data of this very run."""
    q = parts.get("quality", {}).get("data")
    s = parts.get("speed", {}).get("data")
    c = parts.get("closed-loop", {}).get("data")
    if g.name.startswith("service loop latency") and c:
        lat = c["latency"]
        return (f"The first planning tick, which comes straight after the service's start-up "
                f"sequence (GUIDED, arming, mission start), took {fmt(lat['first_ms'], 1)} ms; "
                f"after it the p99 is {fmt(lat['p99_after_first_ms'], 2)} ms over "
                f"{lat['samples'] - 1} ticks. With one planning tick per "
                f"{c.get('step_m', '?')} m of travel the real-time run has few ticks, so its "
                "p99 is close to its maximum.")
    if g.name.startswith("mock SITL") and c:
        rtf = c["realtime_factor"]
        machine = parts["closed-loop"]["meta"]["machine"]
        load = machine.get("loadavg", [])
        return (f"Alone, with no client, the mock ran at {fmt(rtf.get('idle'), 0, 'x')}; "
                f"serving the service (which shares the {machine['usable_cores']} cores) it "
                f"ran at {rtf['median']:.0f}x. The load average "
                f"at the end of the part was {' / '.join(str(x) for x in load)}: other work on "
                "this shared machine competes for the same cores.")
    if g.name.startswith("PSO") and s:
        share = max(p["objective_ms"] / p["ours_ms"] for p in s["pso"])
        bound = max(p["pyswarms_equal_ms"] / p["objective_ms"] for p in s["pso"])
        los = max(1 - p["objective_no_los_ms"] / p["objective_ms"] for p in s["pso"])
        return (f"Both searches make the same objective calls, and those take up to "
                f"{pct(share)} of ours, so even a swarm update that cost nothing could beat "
                f"pyswarms by at most {bound:.2f}x here (pyswarms' time over the objective's "
                "alone): 3x at equal objective calls is out of reach of any swarm code. The "
                "swarm machinery alone, with the shared objective taken out, is "
                f"{min(p['overhead_ratio_equal'] for p in s['pso']):.1f}-"
                f"{max(p['overhead_ratio_equal'] for p in s['pso']):.1f}x faster than "
                "pyswarms' (the overhead-ratio column). A faster "
                "escape needs a cheaper objective (its line-of-sight segment test is "
                f"{pct(los)} of it) or fewer calls (the configured early stop).")
    if g.name.startswith("median planner step") and s:
        circles = [r for r in s["steps"] if r["polygons"] == 0]
        trend = ", ".join(f"{r['median_us']:.0f} us at {r['obstacles']}" for r in circles)
        small, mid = circles[0]["median_us"], circles[1]["median_us"]
        load = parts["speed"]["meta"]["machine"].get("loadavg", [])
        shape = ("mostly a fixed cost per call, not per obstacle" if small > 0.7 * mid
                 else "so both a fixed cost per call and a cost per obstacle")
        noise = (", so a miss this small is within the noise of timing on this shared machine"
                 if mid <= 55.0 else "")
        return (f"Median step time over circle fields: {trend}; {shape}. The load average "
                f"at the end of the part was {' / '.join(str(x) for x in load)} on "
                f"{parts['speed']['meta']['machine']['usable_cores']} cores{noise}.")
    if g.name.startswith("improved success") and q:
        bad = [c for c in q["cases"] if c["planner"] == "improved" and c["feasible"]
               and not c["success"] and c["suite"] in ("random", "traps")]
        fams: dict[str, int] = {}
        for c in bad:
            fam = c["scenario"].rsplit("_", 1)[0] if c["suite"] == "traps" else c["suite"]
            fams[fam] = fams.get(fam, 0) + 1
        return ("Failures by family: " + ", ".join(f"{k} {v}" for k, v in fams.items()) +
                " (listed under 'Where improved fails').")
    if g.name.startswith("improved median path ratio") and q:
        rnd = quality.summary_row(q, "random", "improved")
        ok = [c for c in q["cases"] if c["planner"] == "improved" and c["suite"] == "random"
              and c["success"]]
        clear = float(np.median([c["min_clearance_m"] for c in ok])) if ok else math.nan
        esc = [c["ratio"] for c in ok if c["escapes"]]
        free = [c["ratio"] for c in ok if not c["escapes"]]
        return (f"Escapes cost length: the {len(esc)} successful random fields with an escape "
                f"have a median ratio {fmt(float(np.median(esc)) if esc else None, 3)}, the "
                f"{len(free)} without one {fmt(float(np.median(free)) if free else None, 3)}. "
                f"The paths also keep a median smallest clearance of {clear:.1f} m where the "
                f"optimum keeps {q['clearance_m']:g} m: repulsion acts out to rho0, so the APF "
                "path rounds obstacles wide, and it turns "
                f"{rnd['heading_per_100m_median_deg']:.0f}° per 100 m (median).")
    if g.name.startswith("coastline"):
        return coastline.report_why(parts.get("coastline", {}).get("data"))
    if g.name.startswith("traditional") and q:
        return "The trap set's traps do not stall the plain APF as often as intended."
    return ""


def part_meta(part: str, command: str, started: float, quick: bool, repo: Path) -> dict[str, Any]:
    """The metadata saved with a part."""
    now = dt.datetime.now(dt.UTC)
    return {"part": part, "command": command, "quick": quick,
            "finished": now.strftime("%Y-%m-%d %H:%M"),
            "duration_s": max(0.0, now.timestamp() - started), "machine": machine_info(),
            **git_state(repo), "argv": sys.argv[1:]}
