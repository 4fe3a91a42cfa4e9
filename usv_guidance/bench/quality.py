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
from typing import Any

import numpy as np

from ..planner.kinematic import run
from ..planner.metrics import min_clearance, path_length, smoothness
from ..planner.settings import PlannerConfig
from ..scenario import Scenario
from ..schema import replace_nested
from .optimal import shortest_path
from .runner import Mapper

__all__ = [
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


def bench_part(config: PlannerConfig, *, quick: bool = False, mapper: Mapper = map,
               planners: Sequence[str] = QUALITY_PLANNERS, seed: int = 0) -> dict[str, Any]:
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
    return {
        "suites": {k: [s.name for s in v] for k, v in scs.items()},
        "planners": list(planners),
        "clearance_m": clearance_for(config),
        "cases": [c.to_dict() for c in cases],
        "summary": [asdict(s) for s in summarize(cases)],
        "examples": examples,
    }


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
