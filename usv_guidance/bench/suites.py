"""Seeded benchmark suites: named, deterministic lists of :class:`Scenario` objects.

Three families, all in the paper's frame (start (0, 0), goal (900, 900), metres [n, e]):

* ``paper``  -- the paper's two cases (``collinear``, ``u_trap``), read from the shipped scenario
  files when present, else rebuilt here;
* ``traps``  -- hand-shaped local-minimum generators: U-shaped cups of several depths (polygon
  and circle-group walls), narrow gates, long walls, a goal beside an obstacle, and rings with
  one gap whose width sweeps the enclosure score (Eq. 14) across the 0.6 escalation threshold;
* ``random`` -- seeded random fields of 20-45 circles (and star polygons) of 20-60 m.

The same name and arguments always give the same scenarios, bit for bit: every random draw comes
from ``np.random.default_rng(seed)``. Every scenario goes through :func:`parse_scenario`, so it is
validated exactly like a file a user would write (start and goal outside every obstacle).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..scenario import Scenario, load_scenario, parse_scenario

__all__ = [
    "SUITES",
    "START",
    "GOAL",
    "get_suite",
    "paper_cases",
    "random_field",
    "random_suite",
    "trap_set",
    "u_cup",
    "u_cup_circles",
    "gate",
    "long_wall",
    "goal_beside",
    "ring_with_gap",
    "ring_enclosure_score",
    "scenario_to_dict",
]

START = (0.0, 0.0)
GOAL = (900.0, 900.0)
_SCENARIO_DIR = Path(__file__).resolve().parents[1] / "data" / "scenarios"
_PAPER_NAMES = ("collinear", "u_trap")


# ---------------------------------------------------------------------- suites
def get_suite(name: str, *, quick: bool = False) -> list[Scenario]:
    """The named suite (``paper``, ``traps``, ``random``); ``quick`` gives a small subset."""
    try:
        build = SUITES[name]
    except KeyError:
        raise ValueError(f"unknown suite {name!r} (known: {', '.join(SUITES)})") from None
    return build(quick)


def paper_cases(quick: bool = False) -> list[Scenario]:
    """The paper's two cases: the shipped ``collinear.yaml`` / ``u_trap.yaml`` when present.

    A case whose file is missing is rebuilt from the paper's description (section 3 of
    docs/algorithm.md): obstacle on the start-goal line, or a U-shaped circle group opening toward
    the vessel, each with an obstacle inside the goal's repulsion range. ``quick`` is accepted
    for a uniform signature; both cases are always kept.
    """
    del quick
    out = []
    for name in _PAPER_NAMES:
        path = _SCENARIO_DIR / f"{name}.yaml"
        out.append(load_scenario(path) if path.is_file() else _paper_fallback(name))
    return out


def trap_set(quick: bool = False, *, ring_radius_m: float = 70.0) -> list[Scenario]:
    """Every trap family at several sizes; ``quick`` keeps one or two of each."""
    cups = [u_cup(d) for d in (40.0, 100.0, 180.0, 280.0)]
    cups += [u_cup_circles(d) for d in (80.0, 160.0)]
    gates = [gate(w, o) for w in (30.0, 45.0, 70.0, 110.0) for o in (0.0, 80.0)]
    walls = [long_wall(length, o) for length in (300.0, 500.0, 700.0) for o in (0.0, 120.0)]
    beside = [goal_beside(d, side) for d in (10.0, 25.0) for side in ("before", "side", "behind")]
    rings = [ring_with_gap(s, ring_radius_m=ring_radius_m) for s in _RING_SCORES]
    if quick:
        return [cups[1], cups[4], gates[2], walls[2], beside[0], rings[1], rings[-2]]
    return cups + gates + walls + beside + rings


def random_suite(quick: bool = False, *, count: int = 120, first_seed: int = 0) -> list[Scenario]:
    """``count`` random fields (``quick``: 6); odd seeds add polygons, even seeds are circles only.

    Fields are not filtered for feasibility here (that needs the visibility graph, which is
    slower than the planner's tests want); the quality bench computes the optimum of each and
    reports any field without a collision-free path as infeasible rather than as a failure.
    """
    n = 6 if quick else count
    return [random_field(s, polygons=s % 2 == 1) for s in range(first_seed, first_seed + n)]


SUITES: dict[str, Callable[[bool], list[Scenario]]] = {
    "paper": paper_cases,
    "traps": trap_set,
    "random": random_suite,
}


# ---------------------------------------------------------------------- random fields
def random_field(
    seed: int,
    n_min: int = 20,
    n_max: int = 45,
    r_min: float = 20.0,
    r_max: float = 60.0,
    polygons: bool = True,
    *,
    polygon_share: float = 0.35,
    margin_m: float = 30.0,
    start: Sequence[float] = START,
    goal: Sequence[float] = GOAL,
    box: tuple[float, float] = (0.0, 900.0),
) -> Scenario:
    """A seeded random field of ``n_min..n_max`` obstacles of size ``r_min..r_max`` m.

    Centres are uniform in ``box`` x ``box``. With ``polygons`` about ``polygon_share`` of them
    are star-shaped simple polygons (3-7 vertices at 0.5-1.0 of the size from the centre), the
    rest circles. Obstacles may overlap (that makes clusters and walls), but none comes within
    ``margin_m`` of the start or the goal.
    """
    rng = np.random.default_rng(seed)
    s = np.asarray(start, dtype=float)
    g = np.asarray(goal, dtype=float)
    n = int(rng.integers(n_min, n_max + 1))
    circles: list[tuple[list[float], float]] = []
    polys: list[list[list[float]]] = []
    attempts = 0
    while len(circles) + len(polys) < n:
        attempts += 1
        if attempts > 100 * n:  # a box too small for the margin; keep what fits
            break
        c = rng.uniform(box[0], box[1], size=2)
        size = float(rng.uniform(r_min, r_max))
        is_poly = polygons and rng.random() < polygon_share
        shape = _star_polygon(rng, c, size) if is_poly else None
        # The circle or the polygon's circumscribed disc must stay margin_m from both ends.
        reach = size if shape is None else float(np.max(np.linalg.norm(shape - c, axis=1)))
        if min(np.linalg.norm(c - s), np.linalg.norm(c - g)) < reach + margin_m:
            continue
        if shape is None:
            circles.append((c.tolist(), size))
        else:
            polys.append(shape.tolist())
    kind = "mixed" if polygons else "circles"
    return _build(
        f"random_{kind}_{seed:03d}", s, g, circles, polys, source=f"suites.random_field({seed})"
    )


def _star_polygon(rng: np.random.Generator, center: np.ndarray, size: float) -> np.ndarray:
    """A simple polygon: vertices at sorted angles around ``center`` (star-shaped, so simple)."""
    k = int(rng.integers(3, 8))
    # Even spacing plus jitter below half a spacing keeps the angles sorted and distinct.
    base = np.arange(k) * (2 * np.pi / k) + rng.uniform(0, 2 * np.pi)
    ang = base + rng.uniform(-0.35, 0.35, size=k) * (2 * np.pi / k)
    rad = size * rng.uniform(0.5, 1.0, size=k)
    return center + rad[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])


# ---------------------------------------------------------------------- trap families
def _frame(start: Sequence[float] = START, goal: Sequence[float] = GOAL) -> Callable[..., Any]:
    """Map local (along, across) metres on the start->goal line to [n, e]."""
    s = np.asarray(start, dtype=float)
    u = np.asarray(goal, dtype=float) - s
    u = u / np.linalg.norm(u)
    v = np.array([-u[1], u[0]])

    def to_ne(along: Any, across: Any) -> np.ndarray:
        a = np.asarray(along, dtype=float)[..., None]
        c = np.asarray(across, dtype=float)[..., None]
        return s + a * u + c * v

    return to_ne


def _line_length() -> float:
    return float(np.hypot(GOAL[0] - START[0], GOAL[1] - START[1]))


def _rect(a0: float, a1: float, c0: float, c1: float) -> tuple[list[float], list[float]]:
    """An axis-aligned rectangle in the local frame: its (along, across) vertices."""
    return [a0, a1, a1, a0], [c0, c0, c1, c1]


def _trap(name: str, *, centres: tuple[Any, Any] | None = None, radius_m: float = 0.0,
          polygons: Sequence[tuple[Any, Any]] = ()) -> Scenario:
    """The one builder of the trap families, from shapes in the local (along, across) frame
    of the start-goal line: circles of one radius at ``centres`` (along, across arrays) and
    polygons given as (along, across) vertex sequences."""
    to_ne = _frame()
    circles = [] if centres is None else [(p.tolist(), radius_m) for p in to_ne(*centres)]
    return _build(name, START, GOAL, circles, [to_ne(a, c).tolist() for a, c in polygons])


def u_cup(
    depth_m: float, *, width_m: float = 160.0, wall_m: float = 20.0, bottom_along_m: float = 720.0
) -> Scenario:
    """A U-shaped polygon on the start-goal line, opening toward the start.

    ``width_m`` is the inside width, ``depth_m`` the inside depth, ``bottom_along_m`` where the
    inside of the bottom wall sits along the line. The vessel is drawn straight into the cup.
    """
    b, d, w, t = bottom_along_m, depth_m, width_m / 2, wall_m
    a = [b - d, b + t, b + t, b - d, b - d, b, b, b - d]
    c = [-w - t, -w - t, w + t, w + t, w, w, -w, -w]
    return _trap(f"cup_poly_d{depth_m:.0f}", polygons=[(a, c)])


def u_cup_circles(depth_m: float, *, width_m: float = 160.0, radius_m: float = 20.0,
                  spacing_m: float = 30.0, bottom_along_m: float = 720.0) -> Scenario:
    """The paper's kind of U: a group of overlapping circles along a U outline.

    ``spacing_m`` < 2 ``radius_m`` makes the wall solid, so the only way out is back.
    """
    half = width_m / 2 + radius_m
    n_bottom = max(2, math.ceil(2 * half / spacing_m) + 1)
    n_arm = max(1, math.ceil(depth_m / spacing_m))
    across = np.linspace(-half, half, n_bottom)
    arm_along = bottom_along_m - np.arange(1, n_arm + 1) * (depth_m / n_arm)
    a = np.concatenate([np.full(n_bottom, bottom_along_m), arm_along, arm_along])
    c = np.concatenate([across, np.full(n_arm, -half), np.full(n_arm, half)])
    return _trap(f"cup_circles_d{depth_m:.0f}", centres=(a + radius_m, c), radius_m=radius_m)


def gate(width_m: float, offset_m: float = 0.0, *, along_m: float = 640.0,
         half_length_m: float = 420.0, wall_m: float = 20.0) -> Scenario:
    """A wall across the line with one gate of ``width_m``, its centre ``offset_m`` to the side.

    The wall's ends leave the long way round open, so a path always exists; the gate is the
    short way.
    """
    lo, hi = offset_m - width_m / 2, offset_m + width_m / 2
    left = _rect(along_m, along_m + wall_m, -half_length_m, lo)
    right = _rect(along_m, along_m + wall_m, hi, half_length_m)
    return _trap(f"gate_w{width_m:.0f}_o{offset_m:.0f}", polygons=[left, right])


def long_wall(
    length_m: float, offset_m: float = 0.0, *, along_m: float = 640.0, wall_m: float = 20.0
) -> Scenario:
    """A solid wall across the line, ``length_m`` long, its centre ``offset_m`` to the side."""
    rect = _rect(along_m, along_m + wall_m, offset_m - length_m / 2, offset_m + length_m / 2)
    return _trap(f"wall_l{length_m:.0f}_o{offset_m:.0f}", polygons=[rect])


def goal_beside(gap_m: float, side: str = "before", *, radius_m: float = 40.0) -> Scenario:
    """A circle whose boundary is ``gap_m`` from the goal: before it on the line, beside, behind.

    This is the goal-non-reachable-with-obstacle-nearby case that Eq. (8) exists for.
    """
    length = _line_length()
    dist = radius_m + gap_m
    offsets = {"before": (-dist, 0.0), "side": (0.0, dist), "behind": (dist, 0.0)}
    if side not in offsets:
        raise ValueError(f"side must be one of {sorted(offsets)}, got {side!r}")
    da, dc = offsets[side]
    return _trap(f"goal_beside_{side}_g{gap_m:.0f}", centres=([length + da], [dc]),
                 radius_m=radius_m)


# Enclosure scores (Eq. 14, at the ring centre) swept across the 0.6 escalation threshold.
_RING_SCORES = (0.45, 0.52, 0.58, 0.62, 0.68, 0.75)


def ring_enclosure_score(gap_rad: float) -> float:
    """Eq. (14) at a ring's centre when every ring obstacle repels: (2 pi - gap) / 2 pi."""
    return (2 * math.pi - gap_rad) / (2 * math.pi)


def ring_with_gap(score: float, *, ring_radius_m: float = 70.0, radius_m: float = 15.0,
                  centre_along_m: float = 700.0) -> Scenario:
    """A ring of overlapping circles on the line with one gap facing the start.

    The gap's angular width g is chosen so that the enclosure score at the ring centre,
    Eq. (14) with every ring circle repelling (true when rho0 >= ``ring_radius_m - radius_m``),
    is ``score``: g = 2 pi (1 - score). The circle centres next to the gap sit at bearings
    exactly g apart seen from the centre; the rest are spaced evenly and overlap, so the gap is
    the only opening. The name records the score and the gap's chord in metres.
    """
    if not 0.0 < score < 1.0:
        raise ValueError(f"score must be in (0, 1), got {score}")
    gap = 2 * math.pi * (1.0 - score)
    # Adjacent circles overlap (chord <= 1.8 r) so no second gap opens.
    step_max = 2 * math.asin(min(1.0, 0.9 * radius_m / ring_radius_m))
    n = math.ceil((2 * math.pi - gap) / step_max) + 1
    if n < 2 or (2 * math.pi - gap) / (n - 1) >= gap:
        raise ValueError(f"score {score} gives no single largest gap with these sizes")
    # Bearing pi (in the local frame) faces the start; the gap is centred on it.
    phi = math.pi + gap / 2 + np.arange(n) * ((2 * math.pi - gap) / (n - 1))
    across = ring_radius_m * np.sin(phi)
    along = centre_along_m + ring_radius_m * np.cos(phi)
    chord = 2 * ring_radius_m * math.sin(gap / 2) - 2 * radius_m
    name = f"ring_S{ring_enclosure_score(gap):.2f}_gap{chord:.0f}m"
    return _trap(name, centres=(along, across), radius_m=radius_m)


# ---------------------------------------------------------------------- paper fallbacks
def _paper_fallback(name: str) -> Scenario:
    """The paper's case rebuilt from its description, for when the shipped file is missing."""
    to_ne = _frame()
    near_goal = (to_ne(_line_length() - 45.0, 20.0).tolist(), 20.0)
    if name == "collinear":
        circles = [(to_ne(_line_length() / 2, 0.0).tolist(), 30.0), near_goal]
        return _build("collinear", START, GOAL, circles, [], source="suites.paper_fallback")
    cup = u_cup_circles(120.0, bottom_along_m=640.0)
    obs = cup.obstacles
    circles = [(c.tolist(), r) for c, r in zip(obs.centers, obs.radii, strict=True)]
    return _build("u_trap", START, GOAL, [*circles, near_goal], [], source="suites.paper_fallback")


# ---------------------------------------------------------------------- building
def _build(
    name: str,
    start: Sequence[float],
    goal: Sequence[float],
    circles: Sequence[tuple[Sequence[float], float]],
    polygons: Sequence[Sequence[Sequence[float]]],
    *,
    source: str | None = None,
) -> Scenario:
    data = {
        "name": name,
        "start": [float(x) for x in start],
        "goal": [float(x) for x in goal],
        "obstacles": [{"center": [float(x) for x in c], "radius": float(r)} for c, r in circles]
        + [{"polygon": [[float(x) for x in v] for v in p]} for p in polygons],
    }
    return parse_scenario(data, source=source or f"suites.{name}")


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """The scenario in the file format (so a failing case can be saved and re-run with plan)."""
    obstacles: list[dict[str, Any]] = [
        {"center": c.tolist(), "radius": float(r)}
        for c, r in zip(sc.obstacles.centers, sc.obstacles.radii, strict=True)
    ]
    obstacles += [{"polygon": p.tolist()} for p in sc.obstacles.polygons]
    out: dict[str, Any] = {"name": sc.name, "start": sc.start.tolist()}
    if len(sc.goals) == 1:
        out["goal"] = sc.goal.tolist()
    else:
        out["goals"] = sc.goals.tolist()
    out["obstacles"] = obstacles
    if sc.planner_overrides:
        out["planner"] = dict(sc.planner_overrides)
    return out
