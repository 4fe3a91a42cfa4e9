"""Write ``docs/benchmarks.md``: tables, plots, the machine, the command, and the goals.

Each bench part (``parts.PARTS``) saves its results as JSON under ``docs/bench/<part>.json``
with its own metadata (command, commit, date, duration, machine); the report is rendered from
whatever parts are there, each read back as its part's result type, which judges its goals
(with the reason for a miss) and renders its section, so ``usv-guidance bench --suite speed``
refreshes one section and keeps the others, each still labelled with the run that made it.
Plots are PNGs beside the JSON (matplotlib, Agg backend; skipped with a note without it).
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..guidance.events import json_safe
from .markdown import Plots, fmt, table
from .parts import PARTS
from .results import Goal, PartResults

__all__ = ["machine_info", "git_state", "save_part", "load_parts", "read_results",
           "write_report", "goals", "jsonable", "part_meta"]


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
def read_results(parts: Mapping[str, Mapping[str, Any]]) -> dict[str, PartResults]:
    """Each saved part (as :func:`load_parts` returns them) as its part's result type."""
    return {name: PARTS[name].results.from_json(saved) for name, saved in parts.items()}


def goals(parts: Mapping[str, Mapping[str, Any]]) -> list[Goal]:
    """Every part's goals, judged on the saved parts; a part not saved has them unmeasured."""
    results = read_results(parts)
    return [g for name, part in PARTS.items()
            for g in (results[name].goals() if name in results else part.results.not_run())]


# ---------------------------------------------------------------------- the document
def write_report(out: Path, bench_dir: Path) -> Path:
    """Render every saved part into ``out`` (markdown) with plots in ``bench_dir``."""
    parts = load_parts(bench_dir)
    results = read_results(parts)
    rel = os.path.relpath(bench_dir, out.parent)
    plots = Plots(bench_dir, rel)
    lines = ["# Benchmarks", ""]
    lines += _header(results)
    gl = goals(parts)
    lines += ["## Goals", ""]
    lines += table(["goal", "target", "measured", "status"], [
        [g.name, g.target, g.measured,
         "not measured" if g.met is None else ("**met**" if g.met else f"**missed**: {g.gap}")]
        for g in gl])
    for result in results.values():
        lines += result.section(plots)
    lines += _closing(gl)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text("\n".join(lines).rstrip() + "\n")
    tmp.replace(out)
    return out


def _header(results: Mapping[str, PartResults]) -> list[str]:
    if not results:
        return ["No bench part has been run yet: `usv-guidance bench`.", ""]
    m = max((r.meta for r in results.values()), key=lambda x: x["finished"])["machine"]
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
        [name, f"`{r.meta['command']}`",
         r.meta["commit"] + (" (uncommitted edits)" if r.meta["dirty"] else ""),
         r.meta["finished"], f"{r.meta['duration_s']:.0f} s", fmt(r.meta["quick"]),
         " / ".join(str(x) for x in r.meta["machine"].get("loadavg", []))]
        for name, r in results.items()])
    return lines


def _closing(gl: list[Goal]) -> list[str]:
    lines = ["## Closing note", ""]
    missed = [g for g in gl if g.met is False]
    if not missed:
        lines.append("Every measured goal is met.")
    for g in missed:
        lines.append(f"- **{g.name}** missed ({g.gap}). {g.why()}")
    unmeasured = [g for g in gl if g.met is None]
    for g in unmeasured:
        lines.append(f"- **{g.name}**: not measured ({g.measured}).")
    return lines + [""]


def part_meta(part: str, command: str, started: float, quick: bool, repo: Path) -> dict[str, Any]:
    """The metadata saved with a part."""
    now = dt.datetime.now(dt.UTC)
    return {"part": part, "command": command, "quick": quick,
            "finished": now.strftime("%Y-%m-%d %H:%M"),
            "duration_s": max(0.0, now.timestamp() - started), "machine": machine_info(),
            **git_state(repo), "argv": sys.argv[1:]}
