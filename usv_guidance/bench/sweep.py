"""Parameter sensitivity, the paper's own stated weakness: success and path ratio over a grid.

One axis at a time around the config's defaults (the others held at their defaults): the
attraction gain K_att, the improved repulsion gain K_rep, the repulsion range rho0 and the PSO
size (particles and iterations scaled together, normal and severe). Each grid point runs the
chosen planner over the same sweep suite; the default is one of the points and is marked.

Every (grid point, scenario) case is an independent job handed to a mapper with
``concurrent.futures.Executor.map``'s signature (a process pool over every core by default, or
a Dask/Ray executor's map), so a cluster runs the same sweep without any change to the planner.

:func:`run_options` does the same for the on/off options (``OPTIONS``), each value over every
family of :func:`option_suites` (circle fields, polygon fields, dense circle fields, the trap
set, real coastlines), so a default is chosen on all of them together rather than on the one
it was tuned on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ..planner.settings import PlannerConfig
from ..scenario import Scenario
from ..schema import replace_nested
from .markdown import Plots, fmt, pct, table
from .quality import CaseResult, Job, clearance_for, evaluate, optimal_lengths
from .results import PartResults
from .runner import Mapper

__all__ = [
    "AXES", "SweepPoint", "SweepRow", "grid", "apply_point", "run_sweep", "sweep_suite",
    "bench_part", "SweepResults", "option_verdicts", "OPTIONS", "OptionRow", "apply_option",
    "option_suites", "run_options",
]

# Multipliers of the default for each axis (1.0 is the default itself).
AXES: dict[str, tuple[float, ...]] = {
    "k_att": (0.25, 0.5, 1.0, 2.0, 4.0),
    "k_rep": (0.25, 0.5, 1.0, 2.0, 4.0),
    "rho0_m": (0.5, 0.75, 1.0, 1.5, 2.0),
    "pso_size": (0.25, 0.5, 1.0, 2.0),
}
QUICK_AXES: dict[str, tuple[float, ...]] = {k: (0.5, 1.0, 2.0) for k in AXES}


@dataclass(frozen=True)
class SweepPoint:
    """One grid point: ``axis`` at ``factor`` x its default (``value`` for the report)."""

    axis: str
    factor: float
    value: str

    @property
    def is_default(self) -> bool:
        return self.factor == 1.0


@dataclass(frozen=True)
class SweepRow:
    """The planner's outcome at one grid point over the sweep suite."""

    axis: str
    factor: float
    value: str
    is_default: bool
    cases: int
    success_rate: float
    ratio_median: float
    ratio_mean: float
    collisions: int


def apply_point(config: PlannerConfig, axis: str, factor: float) -> PlannerConfig:
    """The config with one axis scaled by ``factor``."""
    apf, pso = config.apf, config.pso
    if axis == "k_att":
        return replace(config, apf=replace(apf, k_att=apf.k_att * factor))
    if axis == "k_rep":
        return replace(config, apf=replace(apf, k_rep=apf.k_rep * factor))
    if axis == "rho0_m":
        return replace(config, apf=replace(apf, rho0_m=apf.rho0_m * factor))
    if axis == "pso_size":
        def scale(n: int) -> int:
            return max(4, int(round(n * factor)))
        return replace(config, pso=replace(
            pso, particles=scale(pso.particles), iterations=max(1, scale(pso.iterations)),
            severe_particles=scale(pso.severe_particles),
            severe_iterations=max(1, scale(pso.severe_iterations))))
    raise ValueError(f"unknown sweep axis {axis!r} (known: {', '.join(AXES)})")


def _label(config: PlannerConfig, axis: str) -> str:
    a, p = config.apf, config.pso
    if axis == "k_att":
        return f"{a.k_att:g}"
    if axis == "k_rep":
        return f"{a.k_rep:g}"
    if axis == "rho0_m":
        return f"{a.rho0_m:g} m"
    return f"{p.particles}x{p.iterations} / {p.severe_particles}x{p.severe_iterations}"


def grid(config: PlannerConfig, axes: dict[str, tuple[float, ...]] = AXES) -> list[SweepPoint]:
    """Every grid point, axis by axis, with its value as text."""
    return [SweepPoint(axis, f, _label(apply_point(config, axis, f), axis))
            for axis, factors in axes.items() for f in factors]


def run_sweep(
    config: PlannerConfig,
    scenarios: Sequence[Scenario],
    *,
    planner: str = "improved",
    axes: dict[str, tuple[float, ...]] = AXES,
    seed: int = 0,
    mapper: Mapper = map,
) -> tuple[list[SweepRow], list[CaseResult]]:
    """Run the grid over ``scenarios``; returns one row per grid point and every case."""
    points = grid(config, axes)
    optima = optimal_lengths(scenarios, clearance_for(config), mapper=mapper)
    jobs = [Job(f"sweep:{p.axis}={p.factor:g}", sc, planner, apply_point(config, p.axis,
                                                                          p.factor), seed, opt)
            for p in points for sc, opt in zip(scenarios, optima, strict=True)]
    results = list(mapper(evaluate, jobs))
    n = len(scenarios)
    rows = [SweepRow(axis=p.axis, factor=p.factor, value=p.value, is_default=p.is_default,
                     **_outcome(results[k * n:(k + 1) * n]))
            for k, p in enumerate(points)]
    return rows, results


def _outcome(results: Sequence[CaseResult]) -> dict[str, Any]:
    """cases, success_rate, ratio_median, ratio_mean, collisions over the feasible cases."""
    chunk = [r for r in results if r.feasible]
    ratios = [r.ratio for r in chunk if r.success]
    return {
        "cases": len(chunk),
        "success_rate": sum(r.success for r in chunk) / len(chunk) if chunk else math.nan,
        "ratio_median": float(np.median(ratios)) if ratios else math.nan,
        "ratio_mean": float(np.mean(ratios)) if ratios else math.nan,
        "collisions": sum(r.collisions for r in chunk),
    }


SWEEP_RANDOM = 12  # random fields in the sweep suite (with the quick trap set)


def sweep_suite(quick: bool = False) -> list[Scenario]:
    """The sweep's cases: one or two of each trap family and the first random fields."""
    from .suites import random_suite, trap_set

    traps = trap_set(quick=True)
    return (traps[:3] + random_suite(True)[:2]) if quick else (
        traps + random_suite(count=SWEEP_RANDOM))


def bench_part(config: PlannerConfig, *, quick: bool = False, mapper: Mapper = map,
               planner: str = "improved") -> SweepResults:
    """The sensitivity section of the report, with the on/off options' table."""
    scs = sweep_suite(quick)
    rows, _ = run_sweep(config, scs, planner=planner, axes=QUICK_AXES if quick else AXES,
                        mapper=mapper)
    families = option_suites(quick, config=config)
    options = run_options(config, families, planner=planner, mapper=mapper)
    return SweepResults({"planner": planner, "scenarios": [s.name for s in scs],
                         "rows": [asdict(r) for r in rows],
                         "option_families": {k: len(v) for k, v in families.items()},
                         "options": [asdict(r) for r in options]})


# ---------------------------------------------------------------------- on/off options
# Planner options chosen over every family together: dotted key -> the values tried.
OPTIONS: dict[str, tuple[Any, ...]] = {
    "escape.boundary_fallback": (True, False),
    "escape.fallback": ("visibility", "boundary"),
    "trap.limit_cycle": (True, False),
    # The route's A* budget: real coastlines' long ways round need more than random fields
    # (4000 chosen by this table over 400, the earlier default).
    "escape.route_max_expansions": (4000, 400),
    # Which trap is a repeat (the fallback's cue): any after the leg's first, or one near an
    # earlier one (the earlier rule; real coasts' next trap was often kilometres on).
    "escape.repeat_scope": ("leg", "radius"),
}


@dataclass(frozen=True)
class OptionRow:
    """One option value over one suite family (the other options at their defaults)."""

    option: str
    value: str
    is_default: bool
    suite: str
    cases: int
    success_rate: float
    ratio_median: float
    ratio_mean: float
    collisions: int


def apply_option(config: PlannerConfig, option: str, value: Any) -> PlannerConfig:
    """The config with the dotted ``option`` (``escape.boundary_fallback``) set to ``value``."""
    section, _, key = option.partition(".")
    return replace_nested(config, {section: {key: value}}, source="<options>")


def _get(config: PlannerConfig, option: str) -> Any:
    section, _, key = option.partition(".")
    return getattr(getattr(config, section), key)


def option_suites(quick: bool = False, *, count: int = 40, config: PlannerConfig | None = None,
                  coast_pairs: int = 2) -> dict[str, list[Scenario]]:
    """The families the options are judged on: ``count`` fields of each kind, the trap set and
    real coastlines.

    Circle fields are the random suite's even seeds, polygon fields its odd ones (about a third
    star polygons); dense fields have 50-80 circles (where orbits near the goal were found);
    coastlines are the first ``coast_pairs`` pairs of each site of the coastline suite (one of
    each quick site with ``quick``; none without the GSHHG data).
    """
    from .coastline import coastline_scenarios
    from .suites import random_field, trap_set

    n = 3 if quick else count
    families = {
        "circles": [random_field(2 * s, polygons=False) for s in range(n)],
        "polygons": [random_field(2 * s + 1, polygons=True) for s in range(n)],
        "dense": [random_field(s, 50, 80, polygons=False) for s in range(n)],
        "traps": trap_set(quick=quick),
    }
    coast = coastline_scenarios(config or PlannerConfig(), quick=quick,
                                pairs=1 if quick else coast_pairs)
    if coast:
        families["coastline"] = coast
    return families


def run_options(
    config: PlannerConfig,
    families: dict[str, Sequence[Scenario]],
    *,
    options: dict[str, tuple[Any, ...]] = OPTIONS,
    planner: str = "improved",
    seed: int = 0,
    mapper: Mapper = map,
) -> list[OptionRow]:
    """Every option value over every family; one row per (option, value, family) and an
    ``all`` row per (option, value) over the families together."""
    flat = [(fam, sc) for fam, scs in families.items() for sc in scs]
    optima = optimal_lengths([sc for _, sc in flat], clearance_for(config), mapper=mapper)
    values = [(opt, v) for opt, vs in options.items() for v in vs]
    # Each option's default value is the same config: run every distinct config once.
    configs = list(dict.fromkeys(apply_option(config, opt, v) for opt, v in values))
    jobs = [Job(fam, sc, planner, c, seed, o)
            for c in configs for (fam, sc), o in zip(flat, optima, strict=True)]
    results = list(mapper(evaluate, jobs))
    rows = []
    n = len(flat)
    for opt, v in values:
        k = configs.index(apply_option(config, opt, v))
        chunk = results[k * n:(k + 1) * n]
        default = _get(config, opt) == v
        for fam in (*families, "all"):
            sel = [r for r in chunk if fam in ("all", r.suite)]
            rows.append(OptionRow(option=opt, value=str(v).lower(), is_default=default,
                                  suite=fam, **_outcome(sel)))
    return rows


# ---------------------------------------------------------------------- the report's section
_AXIS_TITLES = {"k_att": "K_att (attraction gain)", "k_rep": "K_rep (improved repulsion gain)",
                "rho0_m": "rho0 (repulsion range)",
                "pso_size": "PSO size (particles x iterations, normal / severe)"}


@dataclass(frozen=True)
class SweepResults(PartResults):
    """The sweep part: one axis at a time, and the on/off options."""

    def section(self, plots: Plots) -> list[str]:
        return _section(self.data, plots)


def _section(w: dict[str, Any], plots: Plots) -> list[str]:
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
                     f"{b}{pct(r['success_rate'])}{b}", f"{b}{fmt(r['ratio_median'], 3)}{b}",
                     f"{b}{fmt(r.get('ratio_mean'), 3)}{b}", str(r["collisions"])])
    lines += table(["parameter", "value", "of default", "success", "median ratio",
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
                          f"{b}{pct(r['success_rate'])}{b}", f"{b}{fmt(r['ratio_median'], 3)}{b}",
                          fmt(r["ratio_mean"], 3), str(r["collisions"])])
        lines += table(["option", "value", "suite", "cases", "success", "median ratio",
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
        out.append(f"`{opt}`: best `{best['value']}` ({pct(best['success_rate'])}, "
                   f"{fmt(best['ratio_median'], 3)}); "
                   + ("the default, kept." if tie else
                      f"the default `{default['value']}` gives "
                      f"{pct(default['success_rate'])}, {fmt(default['ratio_median'], 3)}."))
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
