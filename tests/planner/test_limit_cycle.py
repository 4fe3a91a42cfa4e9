"""Limit cycles (orbits and slow oscillations step 1 never sees) and long detours offline.

The random fields are the seeded ``bench.suites`` generator; the seeds below were found by a
seeded search over dense circle fields (50-80 circles) where the run orbited an obstacle next
to the goal until the offline budget gave up.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from usv_guidance.bench import suites
from usv_guidance.config import load_config
from usv_guidance.planner.kinematic import run
from usv_guidance.planner.trap import CycleWatch, is_trapped

STEP = 5.0
GOAL = np.array([0.0, 1000.0])


@pytest.fixture(scope="module")
def cfg():  # type: ignore[no-untyped-def]
    return load_config().planner


def _fires(path: np.ndarray, goal: np.ndarray = GOAL, window: int = 200,
           min_lag: int = 12) -> list[int]:
    watch = CycleWatch(window, min_lag)
    return [k for k, q in enumerate(path)
            if watch.update(q, float(np.hypot(*(goal - q))), STEP, STEP)]


def _orbit(radius: float, laps: float, centre=(0.0, 0.0)) -> np.ndarray:
    n = int(laps * 2 * math.pi * radius / STEP)
    a = np.arange(n) * STEP / radius
    return np.asarray(centre) + radius * np.stack([np.cos(a), np.sin(a)], axis=-1)


def test_a_steady_orbit_fires_within_two_laps_where_step_1_never_does() -> None:
    path = _orbit(40.0, 3.0)
    lap = 2 * math.pi * 40.0 / STEP
    fired = _fires(path)
    # The first lap still came closer to the goal (its closest point, a quarter lap in); the
    # second passes that point without coming closer.
    assert fired and lap <= fired[0] <= 1.5 * lap
    assert not any(is_trapped(path[k - 4:k], path[k], STEP, 1.0) for k in range(4, len(path)))


def test_a_slow_oscillation_fires() -> None:
    leg = np.stack([np.arange(10) * STEP, np.zeros(10)], axis=-1)
    path = np.vstack([leg, leg[::-1], leg, leg[::-1]])
    assert _fires(path)


def test_a_long_detour_and_progress_do_not_fire() -> None:
    # 2 km away from the goal along a wall and back: never its own wake.
    out = np.stack([np.arange(400) * -STEP, np.zeros(400)], axis=-1)
    across = out[-1] + np.stack([np.zeros(40), np.arange(40) * STEP], axis=-1)
    back = across[-1] + np.stack([np.arange(400) * STEP, np.zeros(400)], axis=-1)
    assert not _fires(np.vstack([out, across, back]))
    # Back through the way in after the closest approach (a cup's way out): progress was made.
    inn = np.stack([np.zeros(40), np.arange(40) * STEP], axis=-1)
    assert not _fires(np.vstack([inn, inn[::-1]]))
    # An orbit round the goal itself that spirals in makes progress each lap.
    a = np.arange(300) * 0.15
    spiral = GOAL + (200.0 - 0.5 * np.arange(300))[:, None] * np.stack(
        [np.cos(a), np.sin(a)], axis=-1)
    assert not _fires(spiral)


def _every_step(track: np.ndarray, rho: np.ndarray, window: int, min_lag: int,
                radius: float, progress: float, clear_at: set[int]) -> list[bool]:
    """The cycle test computed in full at every step: the reference for CycleWatch's bound."""
    fired = []
    best_now, seen = math.inf, []  # (k, position, best goal distance up to k)
    for n, (q, r) in enumerate(zip(track, rho, strict=True)):
        if n in clear_at:
            best_now, seen = math.inf, []
        best_now = min(best_now, r)
        old = [(p, b) for k, p, b in seen[-window:] if k <= n - min_lag]
        fired.append(any(np.hypot(*(p - q)) ** 2 <= radius ** 2 and b - best_now < progress
                         for p, b in old))
        seen.append((n, q, best_now))
    return fired


@pytest.mark.parametrize("seed", range(6))
def test_the_distance_bound_skips_only_steps_that_cannot_fire(seed: int) -> None:
    """Orbits, oscillations, straight runs and jumps: CycleWatch, which runs its vectorised
    test only when its lower bound comes within the radius, fires exactly where the full test
    run every step does."""
    rng = np.random.default_rng(seed)
    parts, q = [], np.zeros(2)
    for _ in range(12):
        kind, n = rng.integers(3), int(rng.integers(20, 120))
        if kind == 0:  # an orbit of some radius
            c, r0 = q + rng.normal(0, 30, 2), rng.uniform(10, 60)
            a = np.linspace(0, rng.uniform(2, 15), n)
            seg = c + r0 * np.c_[np.cos(a), np.sin(a)]
        elif kind == 1:  # back and forth
            seg = q + np.outer(np.sin(np.linspace(0, rng.uniform(3, 20), n)), rng.normal(0, 40, 2))
        else:  # a straight run with noise
            seg = q + np.cumsum(rng.normal(0, 5, (n, 2)) + rng.normal(0, 4, 2), axis=0)
        parts.append(seg)
        q = seg[-1]
    track = np.vstack(parts)
    rho = np.hypot(*(track - [500.0, 500.0]).T)
    clear_at = set(rng.integers(0, len(track), 3).tolist())
    watch = CycleWatch(200, 12)
    got = []
    for n, (p, r) in enumerate(zip(track, rho, strict=True)):
        if n in clear_at:
            watch.clear()
        got.append(watch.update(p, float(r), 5.0, 5.0))
    want = _every_step(track, rho, 200, 12, 5.0, 5.0, clear_at)
    assert got == want
    assert sum(want) > 0  # the tracks do close cycles


def test_clear_forgets() -> None:
    watch = CycleWatch(50, 5)
    for q in _orbit(20.0, 0.9):
        assert not watch.update(q, 500.0, STEP, STEP)
    watch.clear()
    assert not any(watch.update(q, 500.0, STEP, STEP) for q in _orbit(20.0, 0.3))


@pytest.mark.parametrize("seed", [248])
def test_dense_field_orbit_near_the_goal_is_escaped(cfg, seed: int) -> None:  # type: ignore[no-untyped-def]
    # The seed was found with repeats judged by radius (escape.repeat_scope: radius); with the
    # default (any trap after the leg's first is a repeat) the route gets there before any orbit.
    cfg = replace(cfg, escape=replace(cfg.escape, repeat_scope="radius"))
    sc = suites.random_field(seed, 50, 80, polygons=False)
    r = run("improved", cfg, sc.obstacles, sc.start, sc.goals)
    assert r.reached and r.collisions == 0
    cycles = [e for e in r.events if e.kind == "trap_detected" and e.cause == "limit_cycle"]
    assert cycles and cycles[-1].to_dict()["cause"] == "limit_cycle"
    ended = [e for e in r.events if e.kind == "escape_ended" and e.cause == "limit_cycle"]
    assert ended[-1].outcome == "reached"
    # Without the test the same run orbits until the offline run gives up.
    off = replace(cfg, trap=replace(cfg.trap, limit_cycle=False))
    r_off = run("improved", off, sc.obstacles, sc.start, sc.goals)
    assert not r_off.reached and r_off.steps < off.run.max_steps
    assert not any(e.cause == "limit_cycle" for e in r_off.events)


def test_shipped_cases_see_no_limit_cycle(cfg) -> None:  # type: ignore[no-untyped-def]
    for sc in suites.paper_cases():
        r = run("improved", cfg, sc.obstacles, sc.start, sc.goals)
        assert r.reached and all(e.cause == "local_minimum" for e in r.events)


@pytest.mark.parametrize("length_m", [4000.0, 5000.0])
def test_offline_run_goes_on_along_a_long_detour(cfg, length_m: float) -> None:  # type: ignore[no-untyped-def]
    # The way round a 4-5 km wall runs 2-2.5 km away from the goal: 400-500 steps without
    # a closer approach to it, then as many back; the route's vertices are approached all along.
    sc = suites.long_wall(length_m)
    r = run("improved", cfg, sc.obstacles, sc.start, sc.goals)
    assert r.reached and r.collisions == 0
    assert r.steps > cfg.run.no_progress_steps
