"""Planning quality: every planner over every suite, offline, against the optimum.

Each (scenario, planner) case is one run of the paper's kinematic simulation
(``usv_guidance.planner.kinematic.run``) with the config's planner section plus the scenario's own
overrides. A case *succeeds* when the goal is reached within the goal tolerance, inside the step
budget, with zero collisions (path segments entering an obstacle). The path ratio divides the
path length by the visibility-graph optimum at the configured clearance
(``planner.safety.margin_m``), see :mod:`usv_guidance.bench.optimal`; a scenario without any
collision-free path is reported as infeasible and left out of the rates.

Jobs run through a mapper (``map`` or a process pool, see :mod:`usv_guidance.bench.runner`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import partial
from typing import Any

import numpy as np

from ..planner.kinematic import run
from ..planner.metrics import min_clearance, path_length, smoothness
from ..planner.settings import PlannerConfig
from ..scenario import Scenario
from ..schema import replace_nested
from .markdown import Plots, fmt, pct, plot_paths, table
from .optimal import shortest_path
from .results import Goal, PartResults
from .runner import Mapper

__all__ = [
    "QualityResults",
    "CaseResult",
    "Summary",
    "PathMetrics",
    "path_metrics",
    "clearance_for",
    "scenario_config",
    "optimal_lengths",
    "Job",
    "evaluate",
    "run_quality",
    "summarize",
]


@dataclass(frozen=True)
class PathMetrics:
    """Geometry of one path (N, 2): lengths in m, heading changes in degrees."""

    length_m: float
    heading_sum_deg: float
    heading_max_deg: float
    heading_per_100m_deg: float
    min_clearance_m: float


def path_metrics(path: np.ndarray, obstacles: Any) -> PathMetrics:
    """Length, heading change (sum, max, per 100 m of path) and smallest clearance of a path."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    length = path_length(p)
    total, biggest = smoothness(p)
    return PathMetrics(
        length_m=length,
        heading_sum_deg=total,
        heading_max_deg=biggest,
        heading_per_100m_deg=100.0 * total / length if length > 0 else 0.0,
        min_clearance_m=min_clearance(p, obstacles),
    )


def clearance_for(config: PlannerConfig) -> float:
    """The clearance the optimum keeps: the planner's safety margin, m."""
    return float(config.safety.margin_m)


def scenario_config(config: PlannerConfig, sc: Scenario) -> PlannerConfig:
    """The config with the scenario's ``planner:`` overrides applied."""
    if not sc.planner_overrides:
        return config
    return replace_nested(config, sc.planner_overrides, source=sc.source, key="planner")


@dataclass(frozen=True)
class CaseResult:
    """One planner on one scenario (``ratio`` is NaN when the goal was not reached)."""

    suite: str
    scenario: str
    planner: str
    seed: int
    feasible: bool
    reached: bool
    collisions: int
    success: bool
    steps: int
    path_length_m: float
    optimal_length_m: float
    ratio: float
    heading_sum_deg: float
    heading_max_deg: float
    heading_per_100m_deg: float
    min_clearance_m: float
    final_error_m: float
    traps: int
    escapes: int
    escapes_succeeded: int
    compute_s: float
    search_s: tuple[float, ...] = ()  # CPU of each step that started an escape

    def to_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


def _optimum_job(job: tuple[Scenario, float]) -> float:
    sc, clearance = job
    return shortest_path(sc.obstacles, sc.start, sc.goal, clearance_m=clearance).length


def optimal_lengths(scenarios: Sequence[Scenario], clearance_m: float, *,
                    mapper: Mapper = map) -> list[float]:
    """The optimum of each single-leg scenario (multi-leg: the sum over legs)."""
    jobs = [(leg, clearance_m) for sc in scenarios for leg in _legs(sc)]
    lengths = list(mapper(_optimum_job, jobs))
    out, k = [], 0
    for sc in scenarios:
        n = len(sc.goals)
        out.append(float(sum(lengths[k:k + n])))
        k += n
    return out


def _legs(sc: Scenario) -> list[Scenario]:
    """One single-goal scenario per leg (the optimum of a mission is the sum of its legs)."""
    starts = np.vstack([sc.start, sc.goals[:-1]])
    return [Scenario(f"{sc.name}#{i}", g[None, :], sc.obstacles, start=s)
            for i, (s, g) in enumerate(zip(starts, sc.goals, strict=True))]


@dataclass(frozen=True)
class Job:
    """One case to run: a planner with a config on a scenario whose optimum is known."""

    suite: str
    scenario: Scenario
    planner: str
    config: PlannerConfig
    seed: int
    optimal_length_m: float


def evaluate(job: Job) -> CaseResult:
    """Run one case and measure it (a top-level function, so process pools can pickle it)."""
    sc = job.scenario
    cfg = scenario_config(job.config, sc)
    res = run(job.planner, cfg, sc.obstacles, sc.start, sc.goals, seed=job.seed)
    m = path_metrics(res.path, sc.obstacles)
    opt = job.optimal_length_m
    ended = [e for e in res.events if e.kind == "escape_ended"]
    success = bool(res.reached and res.collisions == 0 and res.final_error <= cfg.goal_tolerance_m)
    return CaseResult(
        suite=job.suite,
        scenario=sc.name,
        planner=job.planner,
        seed=job.seed,
        feasible=math.isfinite(opt),
        reached=bool(res.reached),
        collisions=int(res.collisions),
        success=success,
        steps=int(res.steps),
        path_length_m=m.length_m,
        optimal_length_m=opt,
        ratio=m.length_m / opt if res.reached and math.isfinite(opt) and opt > 0 else math.nan,
        heading_sum_deg=m.heading_sum_deg,
        heading_max_deg=m.heading_max_deg,
        heading_per_100m_deg=m.heading_per_100m_deg,
        min_clearance_m=m.min_clearance_m,
        final_error_m=float(res.final_error),
        traps=sum(e.kind == "trap_detected" for e in res.events),
        escapes=len(ended),
        escapes_succeeded=sum(e.outcome != "failed" for e in ended),
        compute_s=float(res.compute_s),
        search_s=res.search_s,
    )


def run_quality(
    suites: Mapping[str, Sequence[Scenario]],
    planners: Sequence[str],
    config: PlannerConfig,
    *,
    seed: int = 0,
    mapper: Mapper = map,
) -> list[CaseResult]:
    """Every planner on every scenario of every suite, in suite, scenario, planner order."""
    flat = [(name, sc) for name, scs in suites.items() for sc in scs]
    optima = optimal_lengths([sc for _, sc in flat], clearance_for(config), mapper=mapper)
    jobs = [Job(name, sc, p, config, seed, opt)
            for (name, sc), opt in zip(flat, optima, strict=True) for p in planners]
    return list(mapper(evaluate, jobs))


@dataclass(frozen=True)
class Summary:
    """One planner on one suite; rates over the feasible scenarios, ratios over successes."""

    suite: str
    planner: str
    cases: int
    infeasible: int
    success_rate: float
    successes: int
    collisions: int
    cases_with_collisions: int
    path_median_m: float
    ratio_median: float
    ratio_p90: float
    ratio_max: float
    heading_sum_median_deg: float
    heading_max_median_deg: float
    heading_per_100m_median_deg: float
    final_error_median_m: float
    traps: int
    escapes: int
    escapes_succeeded: int
    compute_median_s: float
    compute_total_s: float
    step_median_ms: float


def summarize(results: Sequence[CaseResult]) -> list[Summary]:
    """Aggregate per (suite, planner), in first-seen order."""
    keys = list(dict.fromkeys((r.suite, r.planner) for r in results))
    return [_summary(s, p, [r for r in results if (r.suite, r.planner) == (s, p)])
            for s, p in keys]


def _summary(suite: str, planner: str, rows: list[CaseResult]) -> Summary:
    feas = [r for r in rows if r.feasible]
    ok = [r for r in feas if r.success]
    ratios = np.array([r.ratio for r in ok])
    steps = np.array([r.compute_s / r.steps for r in feas if r.steps])

    def med(values: Sequence[float]) -> float:
        return float(np.median(values)) if len(values) else math.nan

    return Summary(
        suite=suite,
        planner=planner,
        cases=len(feas),
        infeasible=len(rows) - len(feas),
        success_rate=len(ok) / len(feas) if feas else math.nan,
        successes=len(ok),
        collisions=sum(r.collisions for r in feas),
        cases_with_collisions=sum(r.collisions > 0 for r in feas),
        path_median_m=med([r.path_length_m for r in ok]),
        ratio_median=med(ratios),
        ratio_p90=float(np.percentile(ratios, 90)) if len(ratios) else math.nan,
        ratio_max=float(ratios.max()) if len(ratios) else math.nan,
        heading_sum_median_deg=med([r.heading_sum_deg for r in feas]),
        heading_max_median_deg=med([r.heading_max_deg for r in feas]),
        heading_per_100m_median_deg=med([r.heading_per_100m_deg for r in feas]),
        final_error_median_m=med([r.final_error_m for r in feas]),
        traps=sum(r.traps for r in feas),
        escapes=sum(r.escapes for r in feas),
        escapes_succeeded=sum(r.escapes_succeeded for r in feas),
        compute_median_s=med([r.compute_s for r in feas]),
        compute_total_s=float(sum(r.compute_s for r in feas)),
        step_median_ms=1e3 * med(steps),
    )


# ---------------------------------------------------------------------- the bench part
QUALITY_PLANNERS = ("improved", "improved-paper", "traditional", "sa")
EXAMPLES = ("collinear", "u_trap", "cup_poly_d180", "ring_S0.68_gap88m")


_GOALS = ("improved success >= 0.98, zero collisions (random, traps)",
          "improved median path ratio <= 1.08 (random)",
          "traditional visibly worse on traps")


@dataclass(frozen=True)
class QualityResults(PartResults):
    """The quality part: every case, the summaries per suite and planner, example paths."""

    GOALS = _GOALS

    def goals(self) -> list[Goal]:
        return _goals(self.data)

    def section(self, plots: Plots) -> list[str]:
        return _section(self.data, plots)


def bench_part(config: PlannerConfig, *, quick: bool = False, mapper: Mapper = map,
               planners: Sequence[str] = QUALITY_PLANNERS, seed: int = 0) -> QualityResults:
    """The quality section of the report: every case, the summaries and example paths."""
    from . import suites as suite_mod

    scs = {name: suite_mod.get_suite(name, quick=quick) for name in ("paper", "traps", "random")}
    flat = [(name, sc) for name, group in scs.items() for sc in group]
    optima = optimal_lengths([sc for _, sc in flat], clearance_for(config), mapper=mapper)
    jobs = [Job(name, sc, p, config, seed, opt)
            for (name, sc), opt in zip(flat, optima, strict=True) for p in planners]
    cases = list(mapper(evaluate, jobs))
    examples = {sc.name: example_paths(sc, planners, config, seed=seed)
                for _, sc in flat if sc.name in EXAMPLES}
    return QualityResults({
        "suites": {k: [s.name for s in v] for k, v in scs.items()},
        "planners": list(planners),
        "clearance_m": clearance_for(config),
        "cases": [c.to_dict() for c in cases],
        "summary": [asdict(s) for s in summarize(cases)],
        "examples": examples,
    })


def example_paths(sc: Scenario, planners: Sequence[str], config: PlannerConfig, *,
                  seed: int = 0) -> dict[str, Any]:
    """Obstacles, the optimum and each planner's path on one scenario (for the report's plots)."""
    cfg = scenario_config(config, sc)
    opt = shortest_path(sc.obstacles, sc.start, sc.goal, clearance_m=clearance_for(config))
    out: dict[str, Any] = {
        "start": sc.start.tolist(), "goal": sc.goal.tolist(),
        "circles": [[*c.tolist(), float(r)] for c, r in
                    zip(sc.obstacles.centers, sc.obstacles.radii, strict=True)],
        "polygons": [p.tolist() for p in sc.obstacles.polygons],
        "optimal": opt.path.tolist(), "paths": {}, "virtual_targets": {},
    }
    for p in planners:
        res = run(p, cfg, sc.obstacles, sc.start, sc.goals, seed=seed)
        out["paths"][p] = res.path[:: max(1, len(res.path) // 2000)].tolist()
        out["virtual_targets"][p] = res.virtual_targets.tolist()
    return out


# ---------------------------------------------------------------------- the report's section
_SUITE_TITLES = {"paper": "the paper's cases", "traps": "trap set",
                 "random": "random fields"}


def _summary_row(q: dict[str, Any], suite: str, planner: str) -> dict[str, Any] | None:
    for row in q["summary"]:
        if row["suite"] == suite and row["planner"] == planner:
            return row
    return None


def _goals(q: dict[str, Any]) -> list[Goal]:
    names = _GOALS
    out = []
    rnd, trp = _summary_row(q, "random", "improved"), _summary_row(q, "traps", "improved")
    if rnd and trp:
        worst = min(rnd["success_rate"], trp["success_rate"])
        coll = rnd["collisions"] + trp["collisions"]
        met = worst >= 0.98 and coll == 0
        gap = "" if met else (f"success {pct(0.98 - worst)} short" if worst < 0.98 else "") + (
            f"; {coll} colliding segments" if coll else "")
        out.append(Goal(names[0], ">= 98 % and 0 collisions",
                        f"random {pct(rnd['success_rate'])}, traps {pct(trp['success_rate'])},"
                        f" {coll} collisions", met, gap.strip("; "),
                        why=partial(_why_success, q)))
    if rnd:
        r = rnd["ratio_median"]
        met = r is not None and r <= 1.08
        out.append(Goal(names[1], "<= 1.08", fmt(r, 3), met,
                        "" if met or r is None else f"{pct(r - 1.08)} over",
                        why=partial(_why_ratio, q, rnd)))
    tt, ti = _summary_row(q, "traps", "traditional"), trp
    if tt and ti:
        diff = ti["success_rate"] - tt["success_rate"]
        met = diff >= 0.25  # "visibly": at least a quarter of the traps apart
        out.append(Goal(names[2], "improved - traditional >= 25 points on traps",
                        f"traditional {pct(tt['success_rate'])} vs improved "
                        f"{pct(ti['success_rate'])}", met,
                        "" if met else f"{pct(0.25 - diff)} short", why=_why_traps))
    return out


def _why_success(q: dict[str, Any]) -> str:
    bad = [c for c in q["cases"] if c["planner"] == "improved" and c["feasible"]
           and not c["success"] and c["suite"] in ("random", "traps")]
    fams: dict[str, int] = {}
    for c in bad:
        fam = c["scenario"].rsplit("_", 1)[0] if c["suite"] == "traps" else c["suite"]
        fams[fam] = fams.get(fam, 0) + 1
    return ("Failures by family: " + ", ".join(f"{k} {v}" for k, v in fams.items()) +
            " (listed under 'Where improved fails').")


def _why_ratio(q: dict[str, Any], rnd: dict[str, Any]) -> str:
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


def _why_traps() -> str:
    return "The trap set's traps do not stall the plain APF as often as intended."


def _section(q: dict[str, Any], plots: Plots) -> list[str]:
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
        lines += table(
            ["planner", "cases", "success", "collisions (cases)", "path (median)",
             "ratio median / p90 / max",
             "heading sum (median)", "per 100 m", "max turn", "final error", "escapes (ok)",
             "time / case", "time / step"],
            [[r["planner"], str(r["cases"]) + (f" (+{r['infeasible']} infeasible)"
                                               if r["infeasible"] else ""),
              pct(r["success_rate"]), f"{r['collisions']} ({r['cases_with_collisions']})",
              fmt(r.get("path_median_m"), 0, " m"),
              f"{fmt(r['ratio_median'], 3)} / {fmt(r['ratio_p90'], 3)} / {fmt(r['ratio_max'], 2)}",
              fmt(r["heading_sum_median_deg"], 0, "°"), fmt(r["heading_per_100m_median_deg"], 0,
                                                           "°"),
              fmt(r["heading_max_median_deg"], 0, "°"), fmt(r["final_error_median_m"], 1, " m"),
              f"{r['escapes']} ({r['escapes_succeeded']})",
              fmt(r["compute_median_s"], 2, " s"), fmt(r["step_median_ms"], 2, " ms")]
             for r in rows])
    lines += plots.add("quality_success.png", "Success rate by planner and suite",
                       lambda ax: _plot_success(ax, q))
    lines += plots.add("quality_ratio.png", "Path ratio to the optimum (successful cases)",
                       lambda ax: _plot_ratio(ax, q))
    for name, ex in q.get("examples", {}).items():
        lines += plots.add(f"path_{name}.png", f"Paths on `{name}` (dashed: the optimum)",
                           lambda ax, ex=ex: plot_paths(ax, ex), size=(6.5, 6.5))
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
                     fmt(c["final_error_m"], 1, " m"), str(c["steps"]),
                     f"{c['escapes']} ({c['escapes_succeeded']})"])
    return lines + table(["suite", "scenario", "why", "final error", "steps", "escapes (ok)"],
                          rows)


def _plot_success(ax: Any, q: dict[str, Any]) -> None:
    suites = ["paper", "traps", "random"]
    planners = q["planners"]
    w = 0.8 / len(planners)
    for k, p in enumerate(planners):
        vals = [(_summary_row(q, s, p) or {}).get("success_rate") or 0.0 for s in suites]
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
