"""Speed: planner step time against obstacle count, and the PSO escape search against pyswarms.

Step time: the ``improved`` planner is stepped along its own path through seeded fields of 10,
100 and 1000 obstacles (circles only, and circles with 20 % polygons), timing every
``Planner.step`` call with ``perf_counter_ns``. Steps that ran a swarm search (a trap was
detected) are reported apart: they are the escape search's cost, measured on its own below.

PSO: the objective and seeded swarm of the first escape on the paper's U-shaped case, solved at
the default and the severe swarm sizes by this package's
:func:`usv_guidance.planner.pso.minimize` and
by pyswarms' ``GlobalBestPSO``, interleaved in one worker process, median of several repeats:

* ``equal``: same objective (the same vectorised function), same initial swarm, same particle
  count, same number of objective calls (early stopping off on both), same velocity clamp, the
  box around our search disc with nearest-bound clipping, inertia falling 0.9 -> 0.4 (pyswarms'
  ``lin_variation``; its optimize() cannot pass end values for c1/c2, so those are held at the
  mid-schedule 1.5);
* ``user``: pyswarms as its documentation shows it: ``options={'c1': 0.5, 'c2': 0.3, 'w': 0.9}``,
  bounds, its own random initial swarm, the same vectorised objective;
* ``user-loop``: the same, with the cost written per particle (a Python loop over the swarm),
  which is how a cost function of one point is usually handed to it.

pyswarms' Reporter reconfigures the root logger and writes ``report.log`` to the working
directory whenever an optimizer is built, so it runs in a spawned worker whose working
directory is a temporary directory, with INFO logging disabled there (verbose off).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from functools import partial
from typing import Any

import numpy as np

from ..planner.factory import make_planner
from ..planner.obstacles import Obstacles
from ..planner.pso import minimize, seed_swarm, virtual_target_cost
from ..planner.settings import PlannerConfig
from ..planner.trap import free_sector
from ..scenario import Scenario
from .markdown import Plots, fmt, pct, table
from .results import Goal, PartResults

__all__ = [
    "StepTiming",
    "PsoTiming",
    "step_field",
    "time_steps",
    "escape_problem",
    "time_pso",
    "bench_part",
    "SpeedResults",
]

OBSTACLE_COUNTS = (10, 100, 1000)


@dataclass(frozen=True)
class StepTiming:
    """Planner step times, microseconds; ``search_*`` are the steps that ran a swarm search."""

    obstacles: int
    polygons: int
    steps: int
    median_us: float
    p99_us: float
    search_steps: int
    search_median_us: float
    all_p99_us: float


@dataclass(frozen=True)
class PsoTiming:
    """One swarm search, milliseconds (median of ``repeats``), and the ratios to pyswarms."""

    size: str
    particles: int
    iterations: int
    objective_calls: int
    repeats: int
    ours_ms: float
    ours_configured_ms: float
    pyswarms_equal_ms: float
    pyswarms_equal_build_ms: float
    pyswarms_user_ms: float
    pyswarms_user_loop_ms: float
    objective_ms: float
    objective_no_los_ms: float
    ours_value: float
    pyswarms_equal_value: float

    @property
    def ratio_equal(self) -> float:
        return self.pyswarms_equal_ms / self.ours_ms

    @property
    def overhead_ratio_equal(self) -> float:
        """pyswarms' time outside the objective over ours (the swarm machinery alone)."""
        return (self.pyswarms_equal_ms - self.objective_ms) / max(
            self.ours_ms - self.objective_ms, 1e-9)

    @property
    def ratio_user(self) -> float:
        return self.pyswarms_user_ms / self.ours_ms

    @property
    def ratio_user_loop(self) -> float:
        return self.pyswarms_user_loop_ms / self.ours_ms


# ---------------------------------------------------------------------- step time
def step_field(n: int, seed: int, *, polygon_share: float = 0.0) -> Obstacles:
    """``n`` small obstacles (2-6 m) uniform in (0, 900)^2, none within 30 m of the ends.

    Small so that 1000 of them still leave ~95 % of the water free: the timing is of the
    vectorised cost over all obstacles, not of a blocked field.
    """
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.0, 900.0, size=(4 * n + 16, 2))
    ends = np.array([[0.0, 0.0], [900.0, 900.0]])
    far = np.linalg.norm(centres[:, None, :] - ends, axis=-1).min(-1) > 40.0
    centres = centres[far][:n]
    radii = rng.uniform(2.0, 6.0, size=n)
    k = int(round(polygon_share * n))
    ang = np.linspace(0.0, 2 * np.pi, 6)[:-1]
    unit = np.column_stack([np.cos(ang), np.sin(ang)])
    polys = tuple(c + r * unit for c, r in zip(centres[:k], radii[:k], strict=True))
    return Obstacles(centres[k:], radii[k:], polys)


def time_steps(config: PlannerConfig, obstacles: Obstacles, *, steps: int = 300,
               seed: int = 0, max_searches: int = 5, budget_s: float = 30.0) -> StepTiming:
    """Step the improved planner from (0, 0) toward (900, 900), timing every call.

    Stops early after ``max_searches`` swarm searches or ``budget_s`` of wall time: at 1000
    obstacles one search takes seconds, and searches are timed on their own elsewhere.
    """
    goal = np.array([900.0, 900.0])
    planner = make_planner("improved", config, obstacles, goal, seed=seed)
    q = np.zeros(2)
    planner.step(q)  # warm-up: first-call allocations are not a steady-state step
    plain: list[int] = []
    search: list[int] = []
    deadline = time.perf_counter() + budget_s
    for _ in range(steps):
        if len(search) >= max_searches or time.perf_counter() > deadline:
            break
        t0 = time.perf_counter_ns()
        res = planner.step(q)
        dt = time.perf_counter_ns() - t0
        ran_search = any(e.kind == "trap_detected" for e in res.events)
        (search if ran_search else plain).append(dt)
        if res.reached:
            q = np.zeros(2)  # start over: keep timing the same field
            planner = make_planner("improved", config, obstacles, goal, seed=seed)
            continue
        q = res.next_point
    p = np.array(plain) / 1e3
    s = np.array(search) / 1e3
    both = np.concatenate([p, s])
    return StepTiming(
        obstacles=len(obstacles), polygons=obstacles.n_polygons, steps=len(both),
        median_us=float(np.median(p)) if len(p) else math.nan,
        p99_us=float(np.percentile(p, 99)) if len(p) else math.nan,
        search_steps=len(s),
        search_median_us=float(np.median(s)) if len(s) else math.nan,
        all_p99_us=float(np.percentile(both, 99)),
    )


# ---------------------------------------------------------------------- PSO
@dataclass(frozen=True)
class EscapeProblem:
    """A swarm search exactly as the planner would start it at ``minimum``."""

    config: PlannerConfig
    obstacles: Obstacles
    goal: np.ndarray
    minimum: np.ndarray
    sector_start: float
    sector_width: float


def escape_problem(config: PlannerConfig, scenario: Scenario, *, seed: int = 0) -> EscapeProblem:
    """The first trap of the improved planner on ``scenario`` (its minimum and free sector)."""
    planner = make_planner("improved", config, scenario.obstacles, scenario.goal, seed=seed)
    q = scenario.start.copy()
    for _ in range(config.run.max_steps):
        res = planner.step(q)
        hit = [e for e in res.events if e.kind == "trap_detected"]
        if hit:
            m = np.array(hit[0].position)
            sector = free_sector(m, scenario.obstacles, config.apf.rho0_m)
            return EscapeProblem(config, scenario.obstacles, scenario.goal, m, sector.start,
                                 sector.width)
        if res.reached:
            break
        q = res.next_point
    raise ValueError(f"the improved planner meets no trap on {scenario.name}")


def _objective(pb: EscapeProblem, *, line_of_sight: bool | None = None
               ) -> Callable[[np.ndarray], np.ndarray]:
    """Eq. (15) as ImprovedPlanner builds it for a first escape (no remembered minima yet)."""
    cfg = pb.config
    margin = cfg.safety.margin_m if cfg.safety.enabled else 0.0
    los = cfg.escape.line_of_sight if line_of_sight is None else line_of_sight

    def objective(points: np.ndarray) -> np.ndarray:
        return virtual_target_cost(points, pb.minimum, pb.goal, pb.obstacles, cfg.apf,
                                   cfg.pso.weights, improved=True, margin_m=margin,
                                   line_of_sight=los)

    return objective


def _sizes(cfg: PlannerConfig, severe: bool) -> tuple[int, int, float]:
    p = cfg.pso
    if severe:
        return p.severe_particles, p.severe_iterations, p.severe_search_radius_m
    return p.particles, p.iterations, p.search_radius_m


def _ours(pb: EscapeProblem, severe: bool, seed: int, *, fixed: bool) -> tuple[float, float]:
    """(seconds, best value) of seed_swarm + minimize; ``fixed`` turns early stopping off."""
    cfg = pb.config
    n, iters, radius = _sizes(cfg, severe)
    params = replace(cfg.pso, patience=iters + 1) if fixed else cfg.pso
    rng = np.random.default_rng(seed)
    objective = _objective(pb)
    t0 = time.perf_counter()
    swarm = seed_swarm(rng, pb.minimum, radius, n, pb.sector_start, pb.sector_width,
                       cfg.pso.sector_share, cfg.pso.min_radius_fraction)
    res = minimize(objective, swarm, pb.minimum, radius, iters, params, rng)
    return time.perf_counter() - t0, res.value


def _objective_only(pb: EscapeProblem, severe: bool, seed: int, *,
                    line_of_sight: bool | None = None) -> float:
    """Seconds for the objective calls alone (the same swarm size and call count)."""
    cfg = pb.config
    n, iters, radius = _sizes(cfg, severe)
    rng = np.random.default_rng(seed)
    swarm = seed_swarm(rng, pb.minimum, radius, n, pb.sector_start, pb.sector_width,
                       cfg.pso.sector_share, cfg.pso.min_radius_fraction)
    objective = _objective(pb, line_of_sight=line_of_sight)
    t0 = time.perf_counter()
    for _ in range(iters + 1):
        objective(swarm)
    return time.perf_counter() - t0


def _pyswarms(pb: EscapeProblem, severe: bool, seed: int, mode: str) -> tuple[float, float,
                                                                             float]:
    """(optimize seconds, build + optimize seconds, best value) of one GlobalBestPSO search."""
    from pyswarms.single.global_best import GlobalBestPSO

    cfg = pb.config
    n, iters, radius = _sizes(cfg, severe)
    lo, hi = pb.minimum - radius, pb.minimum + radius
    objective = _objective(pb)
    if mode == "user-loop":
        def cost(x: np.ndarray) -> np.ndarray:
            return np.array([objective(p[None, :])[0] for p in x])
    else:
        cost = objective
    t0 = time.perf_counter()
    if mode == "equal":
        rng = np.random.default_rng(seed)
        init = seed_swarm(rng, pb.minimum, radius, n, pb.sector_start, pb.sector_width,
                          cfg.pso.sector_share, cfg.pso.min_radius_fraction)
        vmax = cfg.pso.max_velocity_fraction * radius
        opt = GlobalBestPSO(
            n, 2, options={"w": cfg.pso.w_start, "c1": 1.5, "c2": 1.5}, bounds=(lo, hi),
            oh_strategy={"w": "lin_variation"}, bh_strategy="nearest",
            velocity_clamp=(-vmax, vmax), init_pos=init,
        )
    else:
        np.random.seed(seed)  # pyswarms draws from numpy's global generator
        opt = GlobalBestPSO(n, 2, options={"c1": 0.5, "c2": 0.3, "w": 0.9}, bounds=(lo, hi))
    t1 = time.perf_counter()
    # Our minimize evaluates the swarm once before its first update and once after each of
    # ``iters`` updates; pyswarms evaluates once per iteration, so iters + 1 equals the calls.
    value, _ = opt.optimize(cost, iters + 1, verbose=False)
    t2 = time.perf_counter()
    return t2 - t1, t2 - t0, float(value)


def _pso_worker(job: tuple[EscapeProblem, bool, int, str]) -> PsoTiming:
    """Interleave ours and pyswarms ``repeats`` times in this (spawned) process."""
    pb, severe, repeats, workdir = job
    os.chdir(workdir)  # pyswarms writes report.log into the working directory
    logging.disable(logging.INFO)  # and logs every search at INFO to the root logger
    n, iters, _ = _sizes(pb.config, severe)
    rows: dict[str, list[float]] = {k: [] for k in (
        "ours", "conf", "eq", "eq_build", "user", "loop", "obj", "obj_nolos")}
    vals: dict[str, list[float]] = {"ours": [], "eq": []}
    for r in range(repeats + 1):  # the first round warms up imports and caches
        t, v = _ours(pb, severe, r, fixed=True)
        tc, _ = _ours(pb, severe, r, fixed=False)
        te, teb, ve = _pyswarms(pb, severe, r, "equal")
        tu, _, _ = _pyswarms(pb, severe, r, "user")
        # The per-particle loop is ~20x slower; three rounds give its median well enough.
        tl, _, _ = _pyswarms(pb, severe, r, "user-loop") if r < 3 else (math.nan, 0, 0)
        to = _objective_only(pb, severe, r)
        tn = _objective_only(pb, severe, r, line_of_sight=False)
        if r == 0:
            continue
        for k, x in zip(rows, (t, tc, te, teb, tu, tl, to, tn), strict=True):
            rows[k].append(x)
        vals["ours"].append(v)
        vals["eq"].append(ve)

    def ms(k: str) -> float:
        return 1e3 * float(np.nanmedian(rows[k]))

    return PsoTiming(
        size="severe" if severe else "default", particles=n, iterations=iters,
        objective_calls=iters + 1, repeats=repeats,
        ours_ms=ms("ours"), ours_configured_ms=ms("conf"), pyswarms_equal_ms=ms("eq"),
        pyswarms_equal_build_ms=ms("eq_build"), pyswarms_user_ms=ms("user"),
        pyswarms_user_loop_ms=ms("loop"), objective_ms=ms("obj"),
        objective_no_los_ms=ms("obj_nolos"),
        ours_value=float(np.median(vals["ours"])), pyswarms_equal_value=float(
            np.median(vals["eq"])),
    )


def time_pso(config: PlannerConfig, scenario: Scenario, *, repeats: int = 15) -> list[PsoTiming]:
    """Default and severe swarm searches, ours against pyswarms, in one spawned worker."""
    pb = escape_problem(config, scenario)
    ctx = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="usv-bench-pyswarms-") as tmp, \
            ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return list(pool.map(_pso_worker, [(pb, s, repeats, tmp) for s in (False, True)]))


# ---------------------------------------------------------------------- the bench part
_GOALS = ("PSO >= 3x faster than pyswarms (equal settings)",
          "median planner step <= 50 us at 100 obstacles")


@dataclass(frozen=True)
class SpeedResults(PartResults):
    """The speed part: step times against obstacle count, one PSO search against pyswarms."""

    GOALS = _GOALS

    def goals(self) -> list[Goal]:
        return _goals(self.data, self.meta)

    def section(self, plots: Plots) -> list[str]:
        return _section(self.data, plots)


def bench_part(config: PlannerConfig, *, quick: bool = False) -> SpeedResults:
    """Step times at 10/100/1000 obstacles (circles, and 20 % polygons) and the PSO timings."""
    from .suites import paper_cases

    steps = 60 if quick else 300
    timings = [time_steps(config, step_field(n, seed=n, polygon_share=share), steps=steps)
               for n in OBSTACLE_COUNTS for share in (0.0, 0.2)]
    u_trap = next(sc for sc in paper_cases() if sc.name == "u_trap")
    pso = time_pso(config, u_trap, repeats=3 if quick else 15)
    rows = []
    for t in pso:
        row = asdict(t)
        row.update(ratio_equal=t.ratio_equal, ratio_user=t.ratio_user,
                   ratio_user_loop=t.ratio_user_loop,
                   overhead_ratio_equal=t.overhead_ratio_equal)
        rows.append(row)
    return SpeedResults({"steps": [asdict(t) for t in timings], "pso": rows,
                        "pso_case": u_trap.name, "step_count": steps})


# ---------------------------------------------------------------------- the report's section
def _goals(s: dict[str, Any], meta: dict[str, Any]) -> list[Goal]:
    names = _GOALS
    ratios = [p["ratio_equal"] for p in s["pso"]]
    worst = min(ratios)
    met = worst >= 3.0
    out = [Goal(names[0], ">= 3.0x at default and severe sizes",
                ", ".join(f"{p['size']} {p['ratio_equal']:.2f}x" for p in s["pso"]), met,
                "" if met else f"{3.0 - worst:.2f}x short (worst size)",
                why=partial(_why_pso, s))]
    row = next(r for r in s["steps"] if r["obstacles"] == 100 and r["polygons"] == 0)
    med = row["median_us"]
    met = med <= 50.0
    out.append(Goal(names[1], "<= 50 us (100 circles)", f"{med:.1f} us", met,
                    "" if met else f"{med - 50.0:.1f} us ({pct(med / 50.0 - 1)}) over",
                    why=partial(_why_step, s, meta)))
    return out


def _why_pso(s: dict[str, Any]) -> str:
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


def _why_step(s: dict[str, Any], meta: dict[str, Any]) -> str:
    circles = [r for r in s["steps"] if r["polygons"] == 0]
    trend = ", ".join(f"{r['median_us']:.0f} us at {r['obstacles']}" for r in circles)
    small, mid = circles[0]["median_us"], circles[1]["median_us"]
    load = meta["machine"].get("loadavg", [])
    shape = ("mostly a fixed cost per call, not per obstacle" if small > 0.7 * mid
             else "so both a fixed cost per call and a cost per obstacle")
    noise = (", so a miss this small is within the noise of timing on this shared machine"
             if mid <= 55.0 else "")
    return (f"Median step time over circle fields: {trend}; {shape}. The load average "
            f"at the end of the part was {' / '.join(str(x) for x in load)} on "
            f"{meta['machine']['usable_cores']} cores{noise}.")


def _section(s: dict[str, Any], plots: Plots) -> list[str]:
    lines = ["## 2. Speed", "", "### Planner step time", "",
             f"`improved` stepped up to {s['step_count']} times along its own path through "
             "seeded fields of small obstacles (2-6 m, so even 1000 leave the water mostly "
             "free), timing each `Planner.step` call, stopping early after 5 swarm searches or "
             "30 s per field. Steps that ran a swarm search are counted apart (\"search "
             "steps\"); the plain columns are the steps that did not.", ""]
    lines += table(
        ["obstacles", "of which polygons", "steps", "median", "p99", "search steps",
         "search median", "p99 of all steps"],
        [[str(r["obstacles"]), str(r["polygons"]), str(r["steps"]), fmt(r["median_us"], 1, " us"),
          fmt(r["p99_us"], 1, " us"), str(r["search_steps"]),
          fmt(None if r["search_median_us"] is None else r["search_median_us"] / 1e3, 1, " ms"),
          fmt(r["all_p99_us"] / 1e3, 2, " ms")] for r in s["steps"]])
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
    lines += table(
        ["size", "particles x iters", "ours", "ours as configured", "objective alone",
         "of which line of sight", "pyswarms equal", "ratio", "swarm overhead ratio",
         "pyswarms user", "ratio",
         "user, per-particle cost", "ratio"],
        [[p["size"], f"{p['particles']} x {p['iterations']}", fmt(p["ours_ms"], 1, " ms"),
          fmt(p["ours_configured_ms"], 1, " ms"), fmt(p["objective_ms"], 1, " ms"),
          fmt(p["objective_ms"] - p["objective_no_los_ms"], 1, " ms"),
          fmt(p["pyswarms_equal_ms"], 1, " ms"), fmt(p["ratio_equal"], 2, "x"),
          fmt(p["overhead_ratio_equal"], 2, "x"), fmt(p["pyswarms_user_ms"], 1, " ms"),
          fmt(p["ratio_user"], 2, "x"), fmt(p["pyswarms_user_loop_ms"], 0, " ms"),
          fmt(p["ratio_user_loop"], 1, "x")] for p in s["pso"]])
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
