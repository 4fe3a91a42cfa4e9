"""Write ``docs/benchmarks.md``: tables, plots, the machine, the command, and the goals.

Each bench part (quality, speed, closed-loop, sweep) saves its results as JSON under
``docs/bench/<part>.json`` with its own metadata (command, commit, date, duration, machine);
the report is rendered from whatever parts are there, so ``usv-guidance bench --suite speed``
refreshes one section and keeps the others, each still labelled with the run that made it.
Plots are PNGs beside the JSON (matplotlib, Agg backend; skipped with a note without it).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..guidance.events import json_safe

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


# ---------------------------------------------------------------------- formatting
def _f(x: Any, nd: int = 2, unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x}{unit}"
    return f"{x:.{nd}f}{unit}"


def _pct(x: Any) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out + [""]


# ---------------------------------------------------------------------- goals
@dataclasses.dataclass(frozen=True)
class Goal:
    """One benchmark goal: what, the target, what was measured, met or not, and by how much."""

    name: str
    target: str
    measured: str
    met: bool | None  # None: not measured in this report
    gap: str


def goals(parts: dict[str, dict[str, Any]]) -> list[Goal]:
    """Evaluate every goal from the saved parts."""
    out = []
    q = parts.get("quality", {}).get("data")
    s = parts.get("speed", {}).get("data")
    c = parts.get("closed-loop", {}).get("data")
    out += _quality_goals(q)
    out += _speed_goals(s)
    out += _loop_goals(c)
    out += _map_scale_goals(parts.get("map-scale", {}).get("data"))
    out += _coastline_goals(parts.get("coastline", {}).get("data"))
    return out


_MAP_GOAL = ("map scale, the largest real chart: median step <= 0.2 ms, p99 <= 5 ms, each "
             "escape search <= 100 ms, peak <= 300 MB, load <= 5 s")


def _map_scale_goals(d: dict[str, Any] | None) -> list[Goal]:
    """Issue 10's goals on the largest window's chart (the new code)."""
    rows = [] if d is None or "skipped" in d else [
        r for r in d["rows"] if r.get("code") == "new" and "step_median_ms" in r]
    if not rows:
        why = "not run" if d is None else d.get("skipped", "no row measured")
        return [Goal(_MAP_GOAL, "", why, None, "")]
    r = max(rows, key=lambda x: x["vertices"])
    checks = [("median", r["step_median_ms"], 0.2, " ms"), ("p99", r["step_p99_ms"], 5.0, " ms"),
              ("search", r["search_max_ms"], 100.0, " ms"), ("peak", r["peak_mb"], 300.0, " MB"),
              ("load", r["load_s"], 5.0, " s")]
    gaps = [f"{k} {_f(v - lim, 3)}{u} over" for k, v, lim, u in checks if v > lim]
    return [Goal(_MAP_GOAL, "0.2 ms, 5 ms, 100 ms, 300 MB, 5 s",
                 f"{r['vertices']:,} vertices: median {_f(r['step_median_ms'], 3)} ms, p99 "
                 f"{_f(r['step_p99_ms'], 2)} ms, search {_f(r['search_max_ms'], 1)} ms, peak "
                 f"{_f(r['peak_mb'], 0)} MB, load {_f(r['load_s'], 2)} s",
                 not gaps, "; ".join(gaps))]


def _summary(q: dict[str, Any], suite: str, planner: str) -> dict[str, Any] | None:
    for row in q["summary"]:
        if row["suite"] == suite and row["planner"] == planner:
            return row
    return None


def _quality_goals(q: dict[str, Any] | None) -> list[Goal]:
    names = ["improved success >= 0.98, zero collisions (random, traps)",
             "improved median path ratio <= 1.08 (random)",
             "traditional visibly worse on traps"]
    if q is None:
        return [Goal(n, "", "not run", None, "") for n in names]
    out = []
    rnd, trp = _summary(q, "random", "improved"), _summary(q, "traps", "improved")
    if rnd and trp:
        worst = min(rnd["success_rate"], trp["success_rate"])
        coll = rnd["collisions"] + trp["collisions"]
        met = worst >= 0.98 and coll == 0
        gap = "" if met else (f"success {_pct(0.98 - worst)} short" if worst < 0.98 else "") + (
            f"; {coll} colliding segments" if coll else "")
        out.append(Goal(names[0], ">= 98 % and 0 collisions",
                        f"random {_pct(rnd['success_rate'])}, traps {_pct(trp['success_rate'])},"
                        f" {coll} collisions", met, gap.strip("; ")))
    if rnd:
        r = rnd["ratio_median"]
        met = r is not None and r <= 1.08
        out.append(Goal(names[1], "<= 1.08", _f(r, 3), met,
                        "" if met or r is None else f"{_pct(r - 1.08)} over"))
    tt, ti = _summary(q, "traps", "traditional"), trp
    if tt and ti:
        diff = ti["success_rate"] - tt["success_rate"]
        met = diff >= 0.25  # "visibly": at least a quarter of the traps apart
        out.append(Goal(names[2], "improved - traditional >= 25 points on traps",
                        f"traditional {_pct(tt['success_rate'])} vs improved "
                        f"{_pct(ti['success_rate'])}", met,
                        "" if met else f"{_pct(0.25 - diff)} short"))
    return out


def _speed_goals(s: dict[str, Any] | None) -> list[Goal]:
    names = ["PSO >= 3x faster than pyswarms (equal settings)",
             "median planner step <= 50 us at 100 obstacles"]
    if s is None:
        return [Goal(n, "", "not run", None, "") for n in names]
    ratios = [p["ratio_equal"] for p in s["pso"]]
    worst = min(ratios)
    met = worst >= 3.0
    out = [Goal(names[0], ">= 3.0x at default and severe sizes",
                ", ".join(f"{p['size']} {p['ratio_equal']:.2f}x" for p in s["pso"]), met,
                "" if met else f"{3.0 - worst:.2f}x short (worst size)")]
    row = next(r for r in s["steps"] if r["obstacles"] == 100 and r["polygons"] == 0)
    med = row["median_us"]
    met = med <= 50.0
    out.append(Goal(names[1], "<= 50 us (100 circles)", f"{med:.1f} us", met,
                    "" if met else f"{med - 50.0:.1f} us ({_pct(med / 50.0 - 1)}) over"))
    return out


def _loop_goals(c: dict[str, Any] | None) -> list[Goal]:
    names = ["service loop latency p99 <= 5 ms", "mock SITL >= 100x real time"]
    if c is None or c.get("latency") is None or c["latency"].get("p99_ms") is None:
        why = "not run" if c is None else c.get("missing", "not measured")
        return [Goal(n, "", why, None, "") for n in names]
    lat = c["latency"]["p99_ms"]
    rtf = c["realtime_factor"]["median"]
    return [
        Goal(names[0], "<= 5 ms", f"{lat:.2f} ms (at 1x, {c['latency']['samples']} ticks)",
             lat <= 5.0,
             "" if lat <= 5.0 else f"{lat - 5.0:.2f} ms over"),
        Goal(names[1], ">= 100x", f"{rtf:.0f}x", rtf >= 100.0,
             "" if rtf >= 100.0 else f"{100.0 - rtf:.0f}x short"),
    ]


# ---------------------------------------------------------------------- the document
def write_report(out: Path, bench_dir: Path) -> Path:
    """Render every saved part into ``out`` (markdown) with plots in ``bench_dir``."""
    parts = load_parts(bench_dir)
    rel = os.path.relpath(bench_dir, out.parent)
    plots = _Plots(bench_dir, rel)
    lines = ["# Benchmarks", ""]
    lines += _header(parts)
    gl = goals(parts)
    lines += ["## Goals", ""]
    lines += _table(["goal", "target", "measured", "status"], [
        [g.name, g.target, g.measured,
         "not measured" if g.met is None else ("**met**" if g.met else f"**missed**: {g.gap}")]
        for g in gl])
    if "quality" in parts:
        lines += _quality_section(parts["quality"], plots)
    if "speed" in parts:
        lines += _speed_section(parts["speed"], plots)
    if "closed-loop" in parts:
        lines += _loop_section(parts["closed-loop"], plots)
    if "sweep" in parts:
        lines += _sweep_section(parts["sweep"], plots)
    if "encounters" in parts:
        lines += _encounter_section(parts["encounters"])
    if "map-scale" in parts:
        lines += _map_scale_section(parts["map-scale"], plots)
    if "assist" in parts:
        lines += _assist_section(parts["assist"])
    if "coastline" in parts:
        lines += _coastline_section(parts["coastline"], plots)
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
    lines += _table(["part", "command", "commit", "finished (UTC)", "took", "quick",
                     "load average at the end (1/5/15 min)"], [
        [name, f"`{p['meta']['command']}`",
         p["meta"]["commit"] + (" (uncommitted edits)" if p["meta"]["dirty"] else ""),
         p["meta"]["finished"], f"{p['meta']['duration_s']:.0f} s", _f(p["meta"]["quick"]),
         " / ".join(str(x) for x in p["meta"]["machine"].get("loadavg", []))]
        for name, p in parts.items()])
    return lines


# ---------------------------------------------------------------------- quality
_SUITE_TITLES = {"paper": "the paper's cases", "traps": "trap set",
                 "random": "random fields"}


def _quality_section(part: dict[str, Any], plots: _Plots) -> list[str]:
    q = part["data"]
    lines = ["## 1. Planning quality", ""]
    n = {k: len(v) for k, v in q["suites"].items()}
    lines += [
        f"Suites (`usv_guidance/bench/suites.py`): paper cases ({n['paper']}), trap set "
        f"({n['traps']}: U cups of 4 depths as polygons and 2 as circle groups, gates of "
        "30-110 m, walls of 300-700 m, a goal 10/25 m beside an obstacle, rings whose gap "
        "puts the Eq. (14) enclosure score at 0.45-0.75 at their centre), and "
        f"{n['random']} seeded random fields of 20-45 circles (odd seeds: 35 % star polygons) "
        "of 20-60 m between (0, 0) and (900, 900).", "",
        "A case **succeeds** when the goal is reached within the goal tolerance, inside the step "
        "budget, with no path segment entering an obstacle. The **path ratio** divides the path "
        "length by the shortest collision-free path keeping the safety margin "
        f"({q['clearance_m']:g} m): our own visibility graph (`usv_guidance/bench/optimal.py`: "
        "circles as circumscribed 32-gons, polygons offset with circumscribed corner arcs, "
        "tangent-pruned edges checked against the true obstacles in vectorised batches, "
        "Dijkstra on heapq), cross-checked in the tests against closed forms and against "
        "extremitypathfinder on the same outlines. Ratios are over successful cases only; a run "
        "stops within the goal tolerance, so a ratio can sit a fraction of a percent under 1. "
        "Path length and ratio are over successful cases; heading change counts every step's "
        "turn, per 100 m divides it by the path length.", "",
    ]
    if q.get("paper_random_limit"):  # results saved by an older bench
        lines += [f"`improved-paper` (the paper's method alone) runs on the first "
                  f"{q['paper_random_limit']} random fields only: it re-escapes until its step "
                  "budget in most of them, at several seconds each.", ""]
    for suite in ("paper", "traps", "random"):
        rows = [r for r in q["summary"] if r["suite"] == suite]
        lines += [f"### {_SUITE_TITLES[suite].capitalize()}", ""]
        lines += _table(
            ["planner", "cases", "success", "collisions (cases)", "path (median)",
             "ratio median / p90 / max",
             "heading sum (median)", "per 100 m", "max turn", "final error", "escapes (ok)",
             "time / case", "time / step"],
            [[r["planner"], str(r["cases"]) + (f" (+{r['infeasible']} infeasible)"
                                               if r["infeasible"] else ""),
              _pct(r["success_rate"]), f"{r['collisions']} ({r['cases_with_collisions']})",
              _f(r.get("path_median_m"), 0, " m"),
              f"{_f(r['ratio_median'], 3)} / {_f(r['ratio_p90'], 3)} / {_f(r['ratio_max'], 2)}",
              _f(r["heading_sum_median_deg"], 0, "°"), _f(r["heading_per_100m_median_deg"], 0,
                                                           "°"),
              _f(r["heading_max_median_deg"], 0, "°"), _f(r["final_error_median_m"], 1, " m"),
              f"{r['escapes']} ({r['escapes_succeeded']})",
              _f(r["compute_median_s"], 2, " s"), _f(r["step_median_ms"], 2, " ms")]
             for r in rows])
    lines += plots.add("quality_success.png", "Success rate by planner and suite",
                       lambda ax: _plot_success(ax, q))
    lines += plots.add("quality_ratio.png", "Path ratio to the optimum (successful cases)",
                       lambda ax: _plot_ratio(ax, q))
    for name, ex in q.get("examples", {}).items():
        lines += plots.add(f"path_{name}.png", f"Paths on `{name}` (dashed: the optimum)",
                           lambda ax, ex=ex: _plot_paths(ax, ex), size=(6.5, 6.5))
    lines += _failures(q)
    return lines


def _failures(q: dict[str, Any]) -> list[str]:
    bad = [c for c in q["cases"] if c["planner"] == "improved" and c["feasible"]
           and not c["success"]]
    lines = ["### Where `improved` fails", ""]
    if not bad:
        return lines + ["Nowhere: every feasible case succeeded.", ""]
    lines += [f"{len(bad)} case(s); re-run one with `usv-guidance plan` after saving it with "
              "`usv_guidance.bench.suites.scenario_to_dict`.", ""]
    rows = []
    for c in bad:
        why = []
        if not c["reached"]:
            why.append("goal not reached")
        if c["collisions"]:
            why.append(f"{c['collisions']} colliding segments")
        rows.append([c["suite"], f"`{c['scenario']}`", ", ".join(why) or "final error",
                     _f(c["final_error_m"], 1, " m"), str(c["steps"]),
                     f"{c['escapes']} ({c['escapes_succeeded']})"])
    return lines + _table(["suite", "scenario", "why", "final error", "steps", "escapes (ok)"],
                          rows)


def _plot_success(ax: Any, q: dict[str, Any]) -> None:
    suites = ["paper", "traps", "random"]
    planners = q["planners"]
    w = 0.8 / len(planners)
    for k, p in enumerate(planners):
        vals = [(_summary(q, s, p) or {}).get("success_rate") or 0.0 for s in suites]
        ax.bar(np.arange(3) + k * w, vals, w, label=p)
    ax.axhline(0.98, color="k", ls=":", lw=1, label="goal 0.98")
    ax.set_xticks(np.arange(3) + 0.4 - w / 2, suites)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)


def _plot_ratio(ax: Any, q: dict[str, Any]) -> None:
    planners = q["planners"]
    data = [[c["ratio"] for c in q["cases"] if c["planner"] == p and c["suite"] == "random"
             and c["success"] and c["ratio"] is not None] or [np.nan] for p in planners]
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(np.arange(1, len(planners) + 1), planners)
    ax.axhline(1.08, color="k", ls=":", lw=1, label="goal 1.08")
    ax.set_ylabel("path length / optimum (random fields)")
    ax.legend(fontsize=8)


def _plot_paths(ax: Any, ex: dict[str, Any]) -> None:
    from matplotlib.patches import Circle, Polygon

    for n, e, r in ex["circles"]:
        ax.add_patch(Circle((e, n), r, color="0.55"))
    for poly in ex["polygons"]:
        ax.add_patch(Polygon([(v[1], v[0]) for v in poly], color="0.55"))
    opt = np.array(ex["optimal"]).reshape(-1, 2)
    if len(opt):
        ax.plot(opt[:, 1], opt[:, 0], "k--", lw=1.2, label="optimum")
    for name, path in ex["paths"].items():
        p = np.array(path).reshape(-1, 2)
        ax.plot(p[:, 1], p[:, 0], lw=1.2, label=name)
        vt = np.array(ex["virtual_targets"].get(name, [])).reshape(-1, 2)
        if len(vt):
            ax.plot(vt[:, 1], vt[:, 0], "*", ms=7)
    ax.plot(ex["start"][1], ex["start"][0], "ko", ms=6)
    ax.plot(ex["goal"][1], ex["goal"][0], "k^", ms=7)
    ax.set_aspect("equal")
    ax.set_xlabel("east, m")
    ax.set_ylabel("north, m")
    ax.legend(fontsize=7, loc="upper left")


# ---------------------------------------------------------------------- speed
def _speed_section(part: dict[str, Any], plots: _Plots) -> list[str]:
    s = part["data"]
    lines = ["## 2. Speed", "", "### Planner step time", "",
             f"`improved` stepped up to {s['step_count']} times along its own path through "
             "seeded fields of small obstacles (2-6 m, so even 1000 leave the water mostly "
             "free), timing each `Planner.step` call, stopping early after 5 swarm searches or "
             "30 s per field. Steps that ran a swarm search are counted apart (\"search "
             "steps\"); the plain columns are the steps that did not.", ""]
    lines += _table(
        ["obstacles", "of which polygons", "steps", "median", "p99", "search steps",
         "search median", "p99 of all steps"],
        [[str(r["obstacles"]), str(r["polygons"]), str(r["steps"]), _f(r["median_us"], 1, " us"),
          _f(r["p99_us"], 1, " us"), str(r["search_steps"]),
          _f(None if r["search_median_us"] is None else r["search_median_us"] / 1e3, 1, " ms"),
          _f(r["all_p99_us"] / 1e3, 2, " ms")] for r in s["steps"]])
    lines += plots.add("speed_steps.png", "Median planner step time against obstacle count",
                       lambda ax: _plot_steps(ax, s))
    lines += ["### One PSO escape search against pyswarms", "",
              f"The first escape of `improved` on `{s['pso_case']}`: the same Eq. (15) "
              "objective (one vectorised call per swarm) and the same initial swarm, with early "
              "stopping off on both, so both make the same number of objective calls. *equal*: "
              "pyswarms `GlobalBestPSO` with the same particles, calls, velocity clamp, box "
              "bounds around our disc, inertia 0.9 -> 0.4 (its `lin_variation`; c1/c2 held at "
              "1.5 since its `optimize` cannot pass their end values). *user*: pyswarms as its "
              "docs show it (c1 0.5, c2 0.3, w 0.9, random start). *user, per-particle cost*: "
              "the same with the cost written for one point and looped over the swarm. "
              "*ours as configured*: with the configured early stop. pyswarms runs with "
              "verbose off, in a spawned worker whose working directory is a temporary "
              "directory (it writes report.log). Medians of repeated, interleaved runs.", ""]
    lines += _table(
        ["size", "particles x iters", "ours", "ours as configured", "objective alone",
         "of which line of sight", "pyswarms equal", "ratio", "swarm overhead ratio",
         "pyswarms user", "ratio",
         "user, per-particle cost", "ratio"],
        [[p["size"], f"{p['particles']} x {p['iterations']}", _f(p["ours_ms"], 1, " ms"),
          _f(p["ours_configured_ms"], 1, " ms"), _f(p["objective_ms"], 1, " ms"),
          _f(p["objective_ms"] - p["objective_no_los_ms"], 1, " ms"),
          _f(p["pyswarms_equal_ms"], 1, " ms"), _f(p["ratio_equal"], 2, "x"),
          _f(p["overhead_ratio_equal"], 2, "x"), _f(p["pyswarms_user_ms"], 1, " ms"),
          _f(p["ratio_user"], 2, "x"), _f(p["pyswarms_user_loop_ms"], 0, " ms"),
          _f(p["ratio_user_loop"], 1, "x")] for p in s["pso"]])
    lines += ["*objective alone*: the same number of objective calls on a fixed swarm. "
              "*swarm overhead ratio*: (pyswarms - objective) / (ours - objective), the two "
              "swarm implementations with the shared objective taken out. Best values found "
              "(equal settings): " + ", ".join(
                  f"{p['size']} ours {p['ours_value']:.4f} / pyswarms "
                  f"{p['pyswarms_equal_value']:.4f}" for p in s["pso"]) + ".", ""]
    lines += plots.add("speed_pso.png", "One escape search: ours against pyswarms",
                       lambda ax: _plot_pso(ax, s))
    return lines


def _plot_steps(ax: Any, s: dict[str, Any]) -> None:
    for share, label in ((False, "circles"), (True, "20 % polygons")):
        rows = [r for r in s["steps"] if bool(r["polygons"]) == share]
        ax.loglog([r["obstacles"] for r in rows], [r["median_us"] for r in rows], "o-",
                  label=f"{label}, median")
        ax.loglog([r["obstacles"] for r in rows], [r["p99_us"] for r in rows], "x:",
                  label=f"{label}, p99")
    ax.axhline(50.0, color="k", ls=":", lw=1, label="goal 50 us at 100")
    ax.set_xlabel("obstacles")
    ax.set_ylabel("step time, us")
    ax.legend(fontsize=8)


def _plot_pso(ax: Any, s: dict[str, Any]) -> None:
    keys = [("ours_ms", "ours"), ("objective_ms", "objective alone"),
            ("pyswarms_equal_ms", "pyswarms equal"), ("pyswarms_user_ms", "pyswarms user")]
    w = 0.8 / len(keys)
    for k, (key, label) in enumerate(keys):
        ax.bar(np.arange(len(s["pso"])) + k * w, [p[key] for p in s["pso"]], w, label=label)
    ax.set_xticks(np.arange(len(s["pso"])) + 0.4 - w / 2,
                  [f"{p['size']} ({p['particles']}x{p['iterations']})" for p in s["pso"]])
    ax.set_ylabel("ms per search")
    ax.legend(fontsize=8)


# ---------------------------------------------------------------------- map scale
def _map_scale_section(part: dict[str, Any], plots: _Plots) -> list[str]:
    m = part["data"]
    lines = ["## Map scale", ""]
    if "skipped" in m:
        return lines + [f"*Skipped: {m['skipped']}.*", ""]
    lat, lon = m["site"]
    lines += [f"Windows of growing size on a real coastline (GSHHG full resolution, the land "
              f"within a half-width of {lat:g} N, {lon:g} E), written as GeoJSON charts and "
              "loaded as scenarios (read, convert, cut into pieces); `improved` flies start/goal "
              "pairs about 2-3 km apart in open water across the centre, one fresh process per "
              "map. Step times are CPU time of `Planner.step` (the machine is shared), apart "
              "from the steps that ran an escape search (\"search\"); the pairs are flown "
              "in identical rounds (*rounds*) and each step counts its least time over them "
              "(the planner is deterministic; a shared machine's noise only adds), searches "
              "from the first round (later ones reuse its route graph). *numpy op*: the "
              "least time of one small numpy operation (a scalar minus 91 values) in that "
              "process, the machine's speed at what a step is made of (0.65-1.1 us when "
              "this machine is quiet; a busy host has doubled it). *load*: wall / CPU seconds "
              "of loading the scenario with its chart. *map MB*: the resident memory the "
              "loaded map adds (RSS after loading minus RSS just before, /proc/self/statm); "
              "*peak MB*: the process's high-water mark over load and planning (ru_maxrss, "
              "with the interpreter and its imports). *old*: the code "
              f"before charts (`{m['baseline'] or 'not available'}`) on the same land as plain "
              "polygons, up to where it stops being practical.", ""]
    lines += _table(
        ["half-width", "vertices", "code", "polygons", "load", "steps", "rounds", "median",
         "p99", "searches", "search max", "reached", "map MB", "peak MB", "numpy op"],
        [[f"{r['half_width_km']:g} km", str(r["vertices"]), r["code"], str(r.get("pieces", "")),
          _load(r), str(r.get("steps", "")), str(r.get("rounds", 1)),
          _f(r.get("step_median_ms"), 3, " ms"), _f(r.get("step_p99_ms"), 2, " ms"),
          str(r.get("searches", "")), _f(r.get("search_max_ms"), 1, " ms"),
          str(r.get("reached", r.get("failed", ""))), _f(r.get("map_mb"), 0),
          _f(r.get("peak_mb"), 0), _f(r.get("numpy_op_us"), 2, " us")] for r in m["rows"]])
    lines += plots.add("map_scale.png", "Planner cost against chart size (real coastline)",
                       lambda ax: _plot_map_scale(ax, m["rows"]), size=(10.0, 4.0), ncols=2)
    return lines


def _load(r: dict[str, Any]) -> str:
    if r.get("load_cpu_s") is None:
        return _f(r.get("load_s"), 2, " s")
    return f"{r['load_s']:.2f} / {r['load_cpu_s']:.2f} s"


def _plot_map_scale(axes: Any, rows: list[dict[str, Any]]) -> None:
    for code, mark in (("new", "o-"), ("old", "x--")):
        rs = [r for r in rows if r["code"] == code and "step_median_ms" in r]
        v = [r["vertices"] for r in rs]
        axes[0].loglog(v, [r["step_median_ms"] for r in rs], mark, label=f"{code}, median step")
        axes[0].loglog(v, [r["step_p99_ms"] for r in rs], mark, alpha=0.5,
                       label=f"{code}, p99 step")
        axes[1].loglog(v, [max(r["load_s"], 1e-3) for r in rs], mark, label=f"{code}, load s")
        axes[1].loglog(v, [max(r["map_mb"], 1.0) for r in rs], mark, alpha=0.5,
                       label=f"{code}, map MB")
    axes[0].axhline(0.2, color="k", ls=":", lw=1, label="goal: median 0.2 ms")
    for ax, unit in ((axes[0], "ms"), (axes[1], "s / MB")):
        ax.set_xlabel("chart vertices")
        ax.set_ylabel(unit)
        ax.legend(fontsize=7)


# ---------------------------------------------------------------------- coastline
_COAST_GOAL = "coastline: 100 % reached, no land touched, median path <= 1.05 x shortest"


def _coastline_goals(d: dict[str, Any] | None) -> list[Goal]:
    if d is None or "skipped" in d:
        return [Goal(_COAST_GOAL, "", "not run" if d is None else d["skipped"], None, "")]
    s = d["summary"]
    met = s["success_rate"] == 1.0 and s["land_touched"] == 0 and s["ratio_median"] <= 1.05
    gaps = [f"{s['cases'] - s['reached']} not reached" if s["reached"] < s["cases"] else "",
            f"{s['land_touched']} touched land" if s["land_touched"] else "",
            f"median {_pct(s['ratio_median'] - 1.05)} over" if s["ratio_median"] > 1.05 else ""]
    return [Goal(_COAST_GOAL, "100 %, 0, <= 1.05",
                 f"{s['reached']}/{s['cases']} reached, {s['land_touched']} touched land, "
                 f"median {_f(s['ratio_median'], 3)}", met, "; ".join(g for g in gaps if g))]


def _coastline_why(d: dict[str, Any] | None) -> str:
    """Where the length goes: escapes (route choice) against the stand-off of free runs."""
    if not d or "sites" not in d:
        return ""
    ok = [c for s in d["sites"] for c in s["cases"] if c["success"]]
    esc = [c["ratio"] for c in ok if c["escapes"]]
    free = [c["ratio"] for c in ok if not c["escapes"]]
    med = (lambda v: _f(float(np.median(v)), 3) if v else "–")  # noqa: E731
    return (f"The {len(esc)} reached pairs that needed an escape have a median ratio "
            f"{med(esc)}, the {len(free)} without one {med(free)}: where the field alone "
            "steers, the APF's stand-off (repulsion out to rho0) costs that little; the length "
            "is lost where the field leads the boat into a channel or bay that does not go "
            "through (the shortest path sees the whole map, the field only rho0 about the "
            "boat) and the escape backs out. The paths came to "
            f"{_f(d['summary']['min_clearance_m'], 1)} m of land at the closest; the shortest "
            f"path keeps {d['clearance_m']:g} m at every bend." + _unreached(d))


def _unreached(d: dict[str, Any]) -> str:
    bad = [c for s in d["sites"] for c in s["cases"] if not c["success"]]
    if not bad:
        return ""
    return (" Not reached: " + ", ".join(
        f"{c['scenario']} (stopped after {c['steps']} steps, {c['escapes']} escapes, shortest "
        f"path {_f(c['optimal_length_m'] / 1e3, 1)} km)" for c in bad) + ".")


def _coastline_section(part: dict[str, Any], plots: _Plots) -> list[str]:
    d = part["data"]
    lines = ["## Real coastlines", ""]
    if "skipped" in d:
        return lines + [f"*Skipped: {d['skipped']}.*", ""]
    s = d["summary"]
    lines += [f"Real harbours and archipelagos, GSHHG full resolution (the land within a "
              "square window about each site, cut into the planner's pieces as a chart is). "
              f"Start/goal pairs are drawn from a seeded generator (seed {d['seed']}): both "
              f"ends in open water, at least {d['clear_m']:g} m from land, at least half the "
              "window apart, their straight line crossing land, and a shortest path that stays "
              "in the window. *shortest*: the visibility-graph shortest path at the planner's "
              f"safety margin ({d['clearance_m']:g} m from land; `bench/optimal.py`), the "
              "yardstick of the quality suites. *ratio*: the planner's path over it. "
              "*touched*: path segments entering land. *load*: GSHHG window read, converted "
              "and cut (wall / CPU). *map MB*: resident memory after loading the map minus "
              "before (/proc/self/statm); *peak MB*: the site's process high-water mark "
              "(ru_maxrss; each site runs in a fresh process, so this includes the "
              "interpreter and its imports).", ""]
    lines += _table(
        ["site", "window", "vertices", "pieces", "pairs", "reached", "touched", "ratio median",
         "ratio max", "min clearance", "plan s (median)", "load s wall / CPU", "map MB",
         "peak MB"],
        [[f"{x['name']}: {x['what']}", f"{2 * x['half_km']:g} km", str(x["vertices"]),
          str(x["pieces"]), str(len(x["cases"])),
          f"{sum(c['success'] for c in x['cases'])}/{len(x['cases'])}",
          str(sum(c["collisions"] > 0 for c in x["cases"])),
          _f(_median([c["ratio"] for c in x["cases"] if c["success"]]), 3),
          _f(max((c["ratio"] for c in x["cases"] if c["success"]), default=None), 3),
          _f(min((c["min_clearance_m"] for c in x["cases"]), default=None), 1, " m"),
          _f(_median([c["compute_s"] for c in x["cases"]]), 1),
          f"{x['load_s']:.2f} / {x['load_cpu_s']:.2f}", _f(x["map_mb"], 1),
          _f(x["peak_mb"], 0)] for x in d["sites"]])
    lines += [f"All sites: {s['reached']}/{s['cases']} reached, {s['land_touched']} touched "
              f"land, path ratio median {_f(s['ratio_median'], 3)}, p90 "
              f"{_f(s['ratio_p90'], 3)}, max {_f(s['ratio_max'], 3)}; smallest clearance "
              f"{_f(s['min_clearance_m'], 1)} m.", ""]
    if s.get("searches"):  # results saved before the searches were timed have none
        lines += [f"Escape searches (CPU of each planner step that started an escape: a swarm "
                  f"search or a visibility route round the land; a site's cases share its "
                  f"route graph, as a mission's legs do): {s['searches']}, median "
                  f"{_f(s['search_median_ms'], 1)} ms, p90 {_f(s['search_p90_ms'], 1)} ms, max "
                  f"{_f(s['search_max_ms'], 1)} ms; {s['searches_over_100ms']} over 100 ms. "
                  "They run off the service's event loop.", ""]
    lines += _table(
        ["case", "straight", "shortest", "path", "ratio", "escapes", "steps", "plan s",
         "search max"],
        [[c["scenario"], _f(p["straight_m"], 0, " m"), _f(c["optimal_length_m"], 0, " m"),
          _f(c["path_length_m"], 0, " m"), _f(c["ratio"], 3), str(c["escapes"]),
          str(c["steps"]), _f(c["compute_s"], 1),
          _f(1e3 * max(c["search_s"]) if c.get("search_s") else None, 0, " ms")]
         for x in d["sites"] for p, c in zip(x["pairs"], x["cases"], strict=True)])
    return lines


def _median(values: Sequence[Any]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


# ---------------------------------------------------------------------- closed loop
def _loop_section(part: dict[str, Any], plots: _Plots) -> list[str]:
    c = part["data"]
    lines = ["## 3. Closed loop", ""]
    if c.get("missing"):
        return lines + [f"Not measured: {c['missing']}", ""]
    lines += [c.get("method", ""), ""]
    lines += _table(
        ["scenario", "reached", "hull contacts", "sim path", "offline path", "difference",
         "heading sum sim / offline", "final error sim", "max deviation from offline",
         "sim time", "wall time"],
        [[f"`{r['scenario']}`", _f(r["reached"]), str(r["collisions"]),
          _f(r["path_length_m"], 0, " m"), _f(r["offline_length_m"], 0, " m"),
          _pct(r["length_diff"]), f"{_f(r['heading_sum_deg'], 0, '°')} / "
          f"{_f(r['offline_heading_sum_deg'], 0, '°')}", _f(r["final_error_m"], 1, " m"),
          _f(r["max_deviation_m"], 1, " m"), _f(r["sim_s"], 0, " s"), _f(r["wall_s"], 1, " s")]
         for r in c["cases"]])
    lines += _real_section(c.get("real"))
    lat, rtf = c["latency"], c["realtime_factor"]
    fast = lat["fast"]
    lines += ["**Loop latency**, wall time in the service process, for every position that "
              "made the service plan (it plans once per planner step of travel, not per "
              "telemetry message) and send a new setpoint at once:", ""]
    lines += _table(
        ["run", "planning ticks", "received -> computed p50 / p99", "received -> sent p50",
         "p99", "max", "first tick", "p99 after the first"],
        [[name, str(x["samples"]),
          f"{_f(x['plan']['p50_ms'], 3)} / {_f(x['plan']['p99_ms'], 3)} ms",
          _f(x["p50_ms"], 3, " ms"), _f(x["p99_ms"], 3, " ms"), _f(x["max_ms"], 3, " ms"),
          _f(x.get("first_ms"), 3, " ms"), _f(x.get("p99_after_first_ms"), 3, " ms")]
         for name, x in ((f"`{lat['case']}` at 1x real time, {lat['wall_s']:.0f} s", lat),
                         ("the flights above, speedup 0", fast))])
    lines += ["The goal is judged on every tick of the real-time run, the first included; at "
              "speedup 0 the mock floods the service with telemetry at its full rate (a stress "
              "case), and those flights include the ticks that ran a swarm search.", "",
              f"**Mock SITL real-time factor** (sim seconds per wall second, as fast as "
              f"possible): median {rtf['median']:.0f}x, min {rtf['min']:.0f}x over the "
              f"{rtf['runs']} flights above, serving the service; "
              f"{_f(rtf.get('idle'), 0, 'x')} alone with no client.", ""]
    for name, ex in c.get("examples", {}).items():
        lines += plots.add(f"loop_{name}.png", f"`{name}`: sim truth against the offline plan",
                           lambda ax, ex=ex: _plot_paths(ax, ex), size=(6.5, 6.5))
    return lines


def _real_section(real: dict[str, Any] | None) -> list[str]:
    """Every shipped scenario on ArduPilot's real SITL, the mock's row beside each
    (mock / real)."""
    if real is None:  # results saved before the real autopilot was benched
        return []
    lines = ["**On the real autopilot**: ArduPilot's Rover SITL (motorboat), flown as "
             "`usv-guidance replay --autopilot real` flies it.", ""]
    if real.get("missing"):
        return lines + [f"Not measured: {real['missing']}.", ""]
    lines[0] += (f" It boots at the case's start facing the first goal, at speedup "
                 f"{real['speedup']:g}; the service connects at once, with no wait for the boot "
                 "(it follows the autopilot's own readiness; connect timeout "
                 f"{real['connect_timeout_s']:g} s, for the boot) and the truth is the "
                 "simulator's own state (SIMSTATE on a link of its own), judged with the "
                 "mock's hull radius and swept-hull rule. Each cell: mock / real.")
    rows = []
    for r in real["cases"]:
        m = r.get("mock") or {}
        note = r.get("note") or ""
        if "error" in r:
            rows.append([f"`{r['scenario']}`", f"{_f(m.get('reached'))} / failed: {r['error']}",
                         "", "", "", "", "", note])
            continue
        rows.append([f"`{r['scenario']}`", f"{_f(m.get('reached'))} / {_f(r['reached'])}",
                     f"{m.get('collisions', '–')} / {r['collisions']}",
                     f"{_f(m.get('min_clearance_m'), 1, ' m')} / "
                     f"{_f(r.get('min_clearance_m'), 1, ' m')}",
                     f"{_f(m.get('sim_s'), 0, ' s')} / {_f(r['sim_s'], 0, ' s')}",
                     f"{_f(m.get('path_length_m'), 0, ' m')} / {_f(r['path_length_m'], 0, ' m')}",
                     f"{_f(m.get('final_error_m'), 1, ' m')} / {_f(r['final_error_m'], 1, ' m')}",
                     note])
    lines += _table(["scenario", "reached", "hull contacts", "min clearance", "sim time",
                     "path length", "final error", "note"], rows)
    return lines + ["Real sim time counts the boot (Rover arms in GUIDED about 45 s in); the "
                    "mock is ready at once. *Min clearance*: the truth track's closest approach "
                    "to an obstacle's edge (the hull centre; the safety margin is the planner's "
                    "4 m). Real SITL cannot fly a scenario's vessels (its AIS simulator, "
                    "`SIM_AIS`, draws random vessels that never move), so a case with traffic "
                    "is flown on it without the traffic, as its note says.", ""]


# ---------------------------------------------------------------------- sweep
_AXIS_TITLES = {"k_att": "K_att (attraction gain)", "k_rep": "K_rep (improved repulsion gain)",
                "rho0_m": "rho0 (repulsion range)",
                "pso_size": "PSO size (particles x iterations, normal / severe)"}


def _sweep_section(part: dict[str, Any], plots: _Plots) -> list[str]:
    w = part["data"]
    lines = ["## 4. Parameter sensitivity", "",
             f"`{w['planner']}` over {len(w['scenarios'])} cases (the quick trap set and the "
             "first random fields), one axis at a time with the others at their defaults; "
             "**bold** is the default. Each (grid point, case) is a job for a process pool "
             "over every core; `usv_guidance.bench.sweep.run_sweep(..., mapper=...)` takes any "
             "`Executor.map` (Dask's `client.get_executor().map`, Ray's) instead.", ""]
    rows = []
    for r in w["rows"]:
        b = "**" if r["is_default"] else ""
        rows.append([_AXIS_TITLES[r["axis"]], f"{b}{r['value']}{b}", f"x{r['factor']:g}",
                     f"{b}{_pct(r['success_rate'])}{b}", f"{b}{_f(r['ratio_median'], 3)}{b}",
                     f"{b}{_f(r.get('ratio_mean'), 3)}{b}", str(r["collisions"])])
    lines += _table(["parameter", "value", "of default", "success", "median ratio",
                     "mean ratio", "collisions"], rows)
    lines += plots.add("sweep.png", "Sensitivity (filled marker: the default)",
                       lambda axes: _plot_sweep(axes, w), size=(10, 4), ncols=2)
    if w.get("options"):
        fams = w.get("option_families", {})
        lines += ["", "On/off options, each value with the others at their defaults, over "
                  + ", ".join(f"{n} {k}" for k, n in fams.items())
                  + " (success / median path ratio); **bold** is the default.", ""]
        orows = []
        for r in w["options"]:
            b = "**" if r["is_default"] else ""
            orows.append([r["option"], f"{b}{r['value']}{b}", r["suite"], str(r["cases"]),
                          f"{b}{_pct(r['success_rate'])}{b}", f"{b}{_f(r['ratio_median'], 3)}{b}",
                          _f(r["ratio_mean"], 3), str(r["collisions"])])
        lines += _table(["option", "value", "suite", "cases", "success", "median ratio",
                         "mean ratio", "collisions"], orows)
        lines += ["Over every family together (the `all` rows: success first, then the median "
                  "path ratio, then collisions):", ""]
        lines += [f"- {line}" for line in option_verdicts(w["options"])] + [""]
    return lines


def option_verdicts(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Per option, the value that does best on the ``all`` rows, and whether it is the
    default."""
    out = []
    for opt in dict.fromkeys(r["option"] for r in rows):
        every = [r for r in rows if r["option"] == opt and r["suite"] == "all"]
        if not every:
            continue

        def key(r: dict[str, Any]) -> tuple[float, float, int]:
            ratio = r["ratio_median"]
            return (-(r["success_rate"] or 0.0),
                    ratio if ratio is not None and math.isfinite(ratio) else math.inf,
                    r["collisions"])

        best = min(every, key=key)
        default = next(r for r in every if r["is_default"])
        tie = key(best) == key(default)
        out.append(f"`{opt}`: best `{best['value']}` ({_pct(best['success_rate'])}, "
                   f"{_f(best['ratio_median'], 3)}); "
                   + ("the default, kept." if tie else
                      f"the default `{default['value']}` gives "
                      f"{_pct(default['success_rate'])}, {_f(default['ratio_median'], 3)}."))
    return out


def _plot_sweep(axes: Any, w: dict[str, Any]) -> None:
    for axis in _AXIS_TITLES:
        rows = [r for r in w["rows"] if r["axis"] == axis]
        x = [r["factor"] for r in rows]
        for ax, key in zip(axes, ("success_rate", "ratio_mean"), strict=True):
            y = [np.nan if r.get(key) is None else r[key] for r in rows]
            line, = ax.semilogx(x, y, "o-", mfc="none", label=axis)
            d = [r for r in rows if r["is_default"]]
            if d and d[0].get(key) is not None:
                ax.plot([1.0], [d[0][key]], "o", color=line.get_color())
    axes[0].set_ylabel("success rate")
    axes[1].set_ylabel("mean path ratio (successful cases)")
    factors = sorted({r["factor"] for r in w["rows"]})
    for ax in axes:
        ax.minorticks_off()
        ax.set_xticks(factors, [f"x{f:g}" for f in factors])
        ax.set_xlabel("factor of the default")
        ax.legend(fontsize=8)


# ---------------------------------------------------------------------- closing note
# ---------------------------------------------------------------------- encounters
def _encounter_section(part: dict[str, Any]) -> list[str]:
    from .encounters import summary_lines

    e = part["data"]
    return ["## 5. Encounters: the rules of the road against plain repulsion", "",
            e["method"], "", *summary_lines(e["rows"]),
            "Per case: `docs/bench/encounters.json` (or `python -m "
            "usv_guidance.bench.encounters` for the markdown table).", ""]


# ---------------------------------------------------------------------- AUTO-assist
def _assist_rows(rows: list[dict[str, Any]]) -> list[list[str]]:
    out = []
    for r in rows:
        if "error" in r:
            out.append([f"`{r['mission']}`", f"failed: {r['error']}", *[""] * 7])
            continue
        out.append([f"`{r['mission']}`", _f(r["reached"]), str(r["hull_contacts"]),
                    _pct(r["guided_share"]), str(r["takeovers"]), str(r["handbacks"]),
                    _f(r["least_clearance_m"], 1, " m"),
                    f"{_f(r['distance_m'], 0, ' m')} / {_f(r['baseline_m'], 0, ' m')}",
                    _pct(r["extra_distance"])])
    return out


def _assist_section(part: dict[str, Any]) -> list[str]:
    a = part["data"]
    header = ["mission", "reached", "hull contacts", "GUIDED share", "take-overs",
              "hand-backs", "least hull clearance", "distance / plain AUTO", "extra distance"]
    lines = ["## AUTO-assist", "", a["method"], ""]
    lines += _table(["mission", "waypoints", "obstacles", "track length", "DO_CHANGE_SPEED",
                     "RTL at the end"],
                    [[f"`{m['name']}`", str(m["waypoints"]), str(m["obstacles"]),
                      _f(m["length_m"], 0, " m"), _f(m["speed"], 1, " m/s"), _f(m["rtl"])]
                     for m in a["missions"]])
    lines += ["**On the mock**:", ""] + _table(header, _assist_rows(a["rows"]))
    real = a["real"]
    if real.get("missing"):
        return lines + [f"**On the real autopilot**: not measured: {real['missing']}.", ""]
    lines += [f"**On the real autopilot** (ArduPilot Rover SITL, motorboat, speedup "
              f"{real['speedup']:g}; truth from SIMSTATE):", ""]
    return lines + _table(header, _assist_rows(real["rows"]))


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
                f"sequence (GUIDED, arming, mission start), took {_f(lat['first_ms'], 1)} ms; "
                f"after it the p99 is {_f(lat['p99_after_first_ms'], 2)} ms over "
                f"{lat['samples'] - 1} ticks. With one planning tick per "
                f"{c.get('step_m', '?')} m of travel the real-time run has few ticks, so its "
                "p99 is close to its maximum.")
    if g.name.startswith("mock SITL") and c:
        rtf = c["realtime_factor"]
        machine = parts["closed-loop"]["meta"]["machine"]
        load = machine.get("loadavg", [])
        return (f"Alone, with no client, the mock ran at {_f(rtf.get('idle'), 0, 'x')}; "
                f"serving the service (which shares the {machine['usable_cores']} cores) it "
                f"ran at {rtf['median']:.0f}x. The load average "
                f"at the end of the part was {' / '.join(str(x) for x in load)}: other work on "
                "this shared machine competes for the same cores.")
    if g.name.startswith("PSO") and s:
        share = max(p["objective_ms"] / p["ours_ms"] for p in s["pso"])
        bound = max(p["pyswarms_equal_ms"] / p["objective_ms"] for p in s["pso"])
        los = max(1 - p["objective_no_los_ms"] / p["objective_ms"] for p in s["pso"])
        return (f"Both searches make the same objective calls, and those take up to "
                f"{_pct(share)} of ours, so even a swarm update that cost nothing could beat "
                f"pyswarms by at most {bound:.2f}x here (pyswarms' time over the objective's "
                "alone): 3x at equal objective calls is out of reach of any swarm code. The "
                "swarm machinery alone, with the shared objective taken out, is "
                f"{min(p['overhead_ratio_equal'] for p in s['pso']):.1f}-"
                f"{max(p['overhead_ratio_equal'] for p in s['pso']):.1f}x faster than "
                "pyswarms' (the overhead-ratio column). A faster "
                "escape needs a cheaper objective (its line-of-sight segment test is "
                f"{_pct(los)} of it) or fewer calls (the configured early stop).")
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
        rnd = _summary(q, "random", "improved")
        ok = [c for c in q["cases"] if c["planner"] == "improved" and c["suite"] == "random"
              and c["success"]]
        clear = float(np.median([c["min_clearance_m"] for c in ok])) if ok else math.nan
        esc = [c["ratio"] for c in ok if c["escapes"]]
        free = [c["ratio"] for c in ok if not c["escapes"]]
        return (f"Escapes cost length: the {len(esc)} successful random fields with an escape "
                f"have a median ratio {_f(float(np.median(esc)) if esc else None, 3)}, the "
                f"{len(free)} without one {_f(float(np.median(free)) if free else None, 3)}. "
                f"The paths also keep a median smallest clearance of {clear:.1f} m where the "
                f"optimum keeps {q['clearance_m']:g} m: repulsion acts out to rho0, so the APF "
                "path rounds obstacles wide, and it turns "
                f"{rnd['heading_per_100m_median_deg']:.0f}° per 100 m (median).")
    if g.name.startswith("coastline"):
        return _coastline_why(parts.get("coastline", {}).get("data"))
    if g.name.startswith("traditional") and q:
        return "The trap set's traps do not stall the plain APF as often as intended."
    return ""


# ---------------------------------------------------------------------- plots
class _Plots:
    """Draws figures into ``bench_dir`` and returns the markdown lines that embed them."""

    def __init__(self, bench_dir: Path, rel: str) -> None:
        self.dir = bench_dir
        self.rel = rel
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            self.plt: Any = plt
        except ModuleNotFoundError:
            self.plt = None

    def add(self, name: str, title: str, draw: Callable[[Any], None],
            size: tuple[float, float] = (7.0, 4.0), ncols: int = 1) -> list[str]:
        if self.plt is None:
            return [f"*({title}: plot skipped, matplotlib is not installed.)*", ""]
        fig, ax = self.plt.subplots(1, ncols, figsize=size)
        try:
            draw(ax)
            fig.suptitle(title, fontsize=10)
            fig.tight_layout()
            fig.savefig(self.dir / name, dpi=90)
        finally:
            self.plt.close(fig)
        return [f"![{title}]({self.rel}/{name})", ""]


def part_meta(part: str, command: str, started: float, quick: bool, repo: Path) -> dict[str, Any]:
    """The metadata saved with a part."""
    now = dt.datetime.now(dt.UTC)
    return {"part": part, "command": command, "quick": quick,
            "finished": now.strftime("%Y-%m-%d %H:%M"),
            "duration_s": max(0.0, now.timestamp() - started), "machine": machine_info(),
            **git_state(repo), "argv": sys.argv[1:]}
