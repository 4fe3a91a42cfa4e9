"""Encounter benchmark: the 22 Imazu cases and seeded random traffic, rules against no rules.

**The Imazu cases.** Imazu's 22 encounter problems (H. Imazu, 1987: one own ship and one to
three target ships) are the usual reference of ship collision-avoidance papers. The original
figures are not at hand here; the cases are reconstructed after Sawada et al. (2021, J. Marine
Science and Technology) as the public TUD-RL code lays them out: own ship heads north, every
target ship's course is given relative to it, and every ship is aimed at one common collision
point, reached by all at the same time. That gives the target courses of each case:
1 head-on, 2 crossing from starboard, 3 overtaking, 4 crossing from port, 5-11 two ships,
12-22 three ships (overtaken ships are the slow ones). Cases 5 and 8 share their courses in that
reconstruction; here case 8's ships are faster (6 and 5 m/s) so that the two differ.

**Scaled to a USV.** Own ship 2 m/s, starting 300 m south of the collision point, TCPA 150 s,
goal 300 m beyond it; target ships 3-6 m/s (overtaken ones 1 m/s), so they start 150-900 m
away; hull length 20 m, no static obstacles. **Random traffic** (seeded): one to four vessels
of 1-6 m/s on random courses, each aimed within +-20 m of a point of own ship's straight track
at the time own ship gets there.

**Measured** for the rules (:class:`ColregsPlanner`) and the plain baseline
(:class:`PointRepulsionPlanner`: vessels as repulsive points, no rules), both around the
``improved`` planner: collisions (own ship within a vessel's length), the smallest distance to
any vessel, the share of encounters passed on the side the rules require, and the extra path
and time against the straight run. The required side comes from the situation at the start
(:func:`~usv_guidance.planner.traffic.colregs.situation`): head-on, the other vessel on own port
side at the closest approach (port to port, rule 14); crossing give-way, own ship astern of the
other at the closest approach (rule 15); crossing stand-on, no alteration to port of the initial
course before the closest approach (rule 17(c)). Overtaking leaves the side free (rule 13) and
does not count.

Regenerate ``docs/encounters.md`` with ``python -m usv_guidance.bench.encounters --out
docs/encounters.md``; the summary is also the ``encounters`` section of ``docs/benchmarks.md``
(``usv-guidance bench --suite encounters``, and ``make bench``).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..planner.geometry import bearing_deg, wrap_180
from ..planner.metrics import path_length
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
from ..planner.traffic.colregs import ColregsConfig, situation
from ..planner.traffic.run import AVOIDANCE, TrafficRun, run_with_traffic
from ..planner.traffic.tracks import Vessel, course_vector
from .markdown import Plots
from .results import PartResults

__all__ = [
    "OWN_SPEED",
    "START",
    "GOAL",
    "IMAZU_COURSES",
    "EncounterCase",
    "imazu_case",
    "imazu_cases",
    "random_case",
    "random_cases",
    "evaluate",
    "encounter_table",
    "summarize",
    "render_markdown",
    "summary_lines",
    "bench_part",
    "EncounterResults",
    "main",
]

OWN_SPEED = 2.0
START = np.array([0.0, 0.0])
COLLISION_POINT = np.array([300.0, 0.0])
GOAL = np.array([600.0, 0.0])
TCPA_S = 150.0
_SLOW = 1.0
_SPEEDS = (3.0, 4.0, 5.0)  # target ships 1, 2, 3 of a case
_PORT_TOLERANCE_DEG = 5.0

# Target ship courses per case, degrees relative to own course (north); "slow" ones are 1 m/s.
IMAZU_COURSES: dict[int, tuple[tuple[float, bool], ...]] = {
    1: ((180, False),),
    2: ((270, False),),
    3: ((0, True),),
    4: ((45, False),),
    5: ((180, False), (270, False)),
    6: ((350, False), (315, False)),
    7: ((0, True), (315, False)),
    8: ((180, False), (270, False)),
    9: ((330, False), (270, False)),
    10: ((270, False), (15, False)),
    11: ((90, False), (330, False)),
    12: ((180, False), (315, False), (350, False)),
    13: ((180, False), (10, False), (45, False)),
    14: ((350, False), (315, False), (270, False)),
    15: ((0, True), (315, False), (270, False)),
    16: ((45, False), (90, False), (270, False)),
    17: ((0, True), (10, False), (315, False)),
    18: ((225, False), (345, False), (330, False)),
    19: ((15, False), (345, False), (225, False)),
    20: ((0, True), (345, False), (270, False)),
    21: ((345, False), (15, False), (270, False)),
    22: ((0, True), (315, False), (270, False)),
}
_CASE8_SPEEDS = (6.0, 5.0)


@dataclass(frozen=True)
class EncounterCase:
    """One benchmark case: own ship from START to GOAL among ``vessels``."""

    name: str
    vessels: tuple[Vessel, ...]
    family: str  # "imazu" | "random"


def imazu_case(number: int) -> EncounterCase:
    """Imazu case ``number`` (1-22), scaled to USV speeds (see the module docstring)."""
    try:
        ships = IMAZU_COURSES[number]
    except KeyError:
        raise ValueError(f"Imazu cases are 1-22, got {number}") from None
    vessels = []
    for k, (course, slow) in enumerate(ships):
        speed = _SLOW if slow else (_CASE8_SPEEDS[k] if number == 8 else _SPEEDS[k])
        start = COLLISION_POINT - speed * TCPA_S * course_vector(course)
        vessels.append(Vessel(f"ts{k + 1}", start, course, speed))
    return EncounterCase(f"imazu-{number:02d}", tuple(vessels), "imazu")


def imazu_cases(numbers: Sequence[int] | None = None) -> list[EncounterCase]:
    """The Imazu cases (all 22 by default)."""
    return [imazu_case(n) for n in (numbers or sorted(IMAZU_COURSES))]


def random_case(seed: int) -> EncounterCase:
    """One to four vessels aimed at own ship's straight track, from ``seed``."""
    rng = np.random.default_rng(seed)
    track = GOAL - START
    length = float(np.hypot(*track))
    along = track / length
    vessels: list[Vessel] = []
    count = int(rng.integers(1, 5))
    while len(vessels) < count:
        s = float(rng.uniform(0.25, 0.75)) * length  # where on own track they would meet
        meet = START + s * along
        speed = float(rng.uniform(1.0, 6.0))
        course = float(rng.uniform(0.0, 360.0))
        rel = speed * course_vector(course) - OWN_SPEED * along
        if np.hypot(*rel) < 0.5:  # never closing: no encounter
            continue
        miss = float(rng.uniform(-20.0, 20.0))
        side = np.array([-along[1], along[0]])
        start = meet + miss * side - speed * (s / OWN_SPEED) * course_vector(course)
        if np.hypot(*(start - START)) < 100.0:
            continue
        vessels.append(Vessel(f"v{len(vessels) + 1}", start, course, speed))
    return EncounterCase(f"random-{seed:03d}", tuple(vessels), "random")


def random_cases(count: int, seed: int = 0) -> list[EncounterCase]:
    """``count`` random cases from seeds ``seed``, ``seed + 1``, ..."""
    return [random_case(seed + i) for i in range(count)]


# ---------------------------------------------------------------------- measuring
def _run(case: EncounterCase, avoidance: str, config: PlannerConfig,
         colregs: ColregsConfig) -> TrafficRun:
    return run_with_traffic("improved", config, Obstacles(), START, [GOAL], case.vessels,
                            colregs=colregs, avoidance=avoidance)


def _side_ok(sit: str, run: TrafficRun, i: int) -> bool | None:
    """Whether own ship passed vessel i as the rule of ``sit`` requires (None: no side)."""
    path, track = run.result.path, run.tracks[i]
    rel = track - path
    k = int(np.linalg.norm(rel, axis=1).argmin())
    if sit == "head_on":
        j = min(max(k, 1), len(path) - 1)
        h = path[j] - path[j - 1]
        starboard = np.array([-h[1], h[0]])
        return bool(rel[k] @ starboard < 0.0)  # the other on own port side
    if sit == "crossing_give_way":
        v = run.vessels[i].state_at(float(run.t[k]))[1]
        return bool(-(rel[k] @ v) < 0.0)  # own ship behind the other's bow
    if sit == "crossing_stand_on":
        course0 = float(bearing_deg(GOAL - START))
        legs = np.diff(path[: k + 1], axis=0)
        legs = legs[np.linalg.norm(legs, axis=1) > 1e-9]
        if not len(legs):
            return True
        port = wrap_180(bearing_deg(legs) - course0)
        return bool(port.min() >= -_PORT_TOLERANCE_DEG)
    return None


def evaluate(case: EncounterCase, avoidance: str, *, config: PlannerConfig | None = None,
             colregs: ColregsConfig | None = None) -> dict[str, Any]:
    """One row: the case flown with ``avoidance`` ("colregs" or "points") and its measures."""
    cfg = config or PlannerConfig()
    rules = colregs or ColregsConfig()
    t0 = time.perf_counter()
    run = _run(case, avoidance, cfg, rules)
    course0 = float(bearing_deg(GOAL - START))
    closest = run.closest()
    sides: list[bool] = []
    situations = []
    for i, v in enumerate(case.vessels):
        sit = situation(START, course0, v.position, v.course_deg, head_on_deg=rules.head_on_deg)
        situations.append(sit)
        ok = _side_ok(sit, run, i)
        if ok is not None:
            sides.append(ok)
    straight = float(np.hypot(*(GOAL - START)))
    return {
        "case": case.name,
        "family": case.family,
        "ships": len(case.vessels),
        "situations": situations,
        "planner": avoidance,
        "reached": bool(run.result.reached),
        "collisions": len(run.collisions()),
        "min_distance_m": min(closest.values()),
        "rule_side_ok": sum(sides),
        "rule_side_n": len(sides),
        "extra_path_m": path_length(run.result.path) - straight,
        "extra_time_s": float(run.t[-1]) - straight / OWN_SPEED,
        "encounter_events": len([e for e in run.encounters if e.kind == "encounter"]),
        "compute_s": time.perf_counter() - t0,
    }


def encounter_table(cases: Sequence[EncounterCase] | None = None,
                    planners: Sequence[str] = AVOIDANCE, *, random_count: int = 20,
                    seed: int = 0, config: PlannerConfig | None = None,
                    colregs: ColregsConfig | None = None) -> list[dict[str, Any]]:
    """Rows for every case and planner (the 22 Imazu cases and ``random_count`` random ones
    by default)."""
    todo = list(cases) if cases is not None else (imazu_cases()
                                                  + random_cases(random_count, seed))
    return [evaluate(c, p, config=config, colregs=colregs) for c in todo for p in planners]


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per family and planner: cases, collisions, the smallest distance, rule-side share,
    mean extra path and time."""
    out = []
    keys = sorted({(r["family"], r["planner"]) for r in rows}, key=lambda k: (k[0], k[1]))
    for fam, plan in keys:
        rs = [r for r in rows if r["family"] == fam and r["planner"] == plan]
        n_side = sum(r["rule_side_n"] for r in rs)
        out.append({
            "family": fam, "planner": plan, "cases": len(rs),
            "reached": sum(r["reached"] for r in rs),
            "cases_with_collision": sum(r["collisions"] > 0 for r in rs),
            "min_distance_m": min(r["min_distance_m"] for r in rs),
            "median_min_distance_m": float(np.median([r["min_distance_m"] for r in rs])),
            "rule_side_share": (sum(r["rule_side_ok"] for r in rs) / n_side) if n_side
            else math.nan,
            "rule_side_n": n_side,
            "mean_extra_path_m": float(np.mean([r["extra_path_m"] for r in rs])),
            "mean_extra_time_s": float(np.mean([r["extra_time_s"] for r in rs])),
        })
    return out


METHOD = (
    "`colregs` is the planner with the rules (COLREGs 13-17); `points` the plain baseline "
    "(vessels as repulsive points at their present positions, no rules); both around the "
    "`improved` planner. Own ship 2 m/s; a collision is own ship within a vessel's length "
    "(20 m). Rule side: head-on passed port to port, crossing give-way passed astern, "
    "crossing stand-on without a heading more than 5 deg to port of the initial course before "
    "the closest approach (strict: a return toward the goal after giving way to another "
    "vessel counts against it); overtaking leaves the side free.")
CASES_NOTE = (
    "The Imazu cases are reconstructed, not copied: every target ship aimed at one "
    "collision point that all reach at TCPA 150 s, after Sawada et al. (2021) as the "
    "public TUD-RL code lays them out; speeds are scaled to a USV (targets 3-6 m/s, "
    "overtaken ones 1 m/s). Random traffic: one to four vessels of 1-6 m/s aimed "
    "within 20 m of own track, seeded.")


def summary_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The per-family table (ours against the baseline), the note on the cases and where the
    rules planner fell short, as markdown lines."""
    lines = [
        "| family | planner | cases | reached | cases with collision | smallest distance m "
        "| median smallest m | rule side | extra path m | extra time s |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in summarize(rows):
        share = ("n/a" if not s["rule_side_n"]
                 else f"{100 * s['rule_side_share']:.0f}% of {s['rule_side_n']}")
        lines.append(
            f"| {s['family']} | {s['planner']} | {s['cases']} | {s['reached']} | "
            f"{s['cases_with_collision']} | {s['min_distance_m']:.1f} | "
            f"{s['median_min_distance_m']:.1f} | {share} | {s['mean_extra_path_m']:.1f} | "
            f"{s['mean_extra_time_s']:.1f} |")
    lines += ["", CASES_NOTE, ""]
    misses = [r for r in rows if r["planner"] == "colregs"
              and (not r["reached"] or r["rule_side_ok"] < r["rule_side_n"] or r["collisions"])]
    if misses:
        lines += ["Where the rules planner fell short: " + "; ".join(
            f"{r['case']} ({'not reached, ' if not r['reached'] else ''}"
            f"{r['rule_side_ok']}/{r['rule_side_n']} on the rule side"
            f"{', collision' if r['collisions'] else ''})" for r in misses) + ".", ""]
    return lines


def render_markdown(rows: Sequence[dict[str, Any]], *, command: str = "") -> str:
    """The summary and the per-case table as markdown."""
    lines = ["# Encounters: the rules of the road against plain repulsion", ""]
    if command:
        lines += [f"Regenerate with `{command}`.", ""]
    lines += [METHOD, "", *summary_lines(rows)]
    lines += ["## Per case", "",
              "| case | situations | planner | reached | collisions | smallest distance m "
              "| rule side | extra path m | extra time s |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        side = f"{r['rule_side_ok']}/{r['rule_side_n']}" if r["rule_side_n"] else "-"
        lines.append(
            f"| {r['case']} | {', '.join(r['situations'])} | {r['planner']} | "
            f"{'yes' if r['reached'] else 'no'} | {r['collisions']} | "
            f"{r['min_distance_m']:.1f} | {side} | {r['extra_path_m']:.1f} | "
            f"{r['extra_time_s']:.1f} |")
    return "\n".join(lines) + "\n"


def bench_part(config: Any, *, quick: bool = False) -> EncounterResults:
    """The ``encounters`` part of ``usv-guidance bench``: every Imazu case and the random
    traffic (4 Imazu cases and 5 random ones with ``quick``), with the config's planner and
    colregs sections."""
    cases = (imazu_cases([1, 2, 5, 12]) + random_cases(5)) if quick else None
    rows = encounter_table(cases, config=config.planner, colregs=config.colregs)
    return EncounterResults({"rows": rows, "summary": summarize(rows), "method": METHOD})


def main(argv: Sequence[str] | None = None) -> int:
    """Run the suite and print (or write) the markdown."""
    ap = argparse.ArgumentParser(prog="python -m usv_guidance.bench.encounters",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=20, help="random traffic cases (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="first random seed (default 0)")
    ap.add_argument("--out", type=Path, help="write the markdown here instead of stdout")
    args = ap.parse_args(argv)
    rows = encounter_table(random_count=args.random, seed=args.seed)
    cmd = "python -m usv_guidance.bench.encounters"
    if args.random != 20 or args.seed != 0:
        cmd += f" --random {args.random} --seed {args.seed}"
    text = render_markdown(rows, command=cmd + (f" --out {args.out}" if args.out else ""))
    if args.out:
        args.out.write_text(text)
    else:
        print(text, end="")
    return 0



# ---------------------------------------------------------------------- the report's section
@dataclass(frozen=True)
class EncounterResults(PartResults):
    """The encounters part: every case with both planners, and the summary per family."""

    def section(self, plots: Plots) -> list[str]:
        return _section(self.data)


def _section(e: dict[str, Any]) -> list[str]:
    return ["## 5. Encounters: the rules of the road against plain repulsion", "",
            e["method"], "", *summary_lines(e["rows"]),
            "Per case: `docs/bench/encounters.json` (or `python -m "
            "usv_guidance.bench.encounters` for the markdown table).", ""]


if __name__ == "__main__":
    raise SystemExit(main())
