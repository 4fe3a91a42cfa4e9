"""Scenario behaviour: the paper's cases, the shipped scenarios, and random fields."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usv_guidance.bench.suites import random_suite
from usv_guidance.planner.kinematic import run
from usv_guidance.planner.metrics import min_clearance
from usv_guidance.planner.settings import PlannerConfig
from usv_guidance.scenario import load_scenario

SCENARIOS = sorted((Path(__file__).parents[2] / "usv_guidance/data/scenarios").glob("*.yaml"))
PAPER = ["collinear", "u_trap"]
CFG = PlannerConfig()


def _load(name: str):
    return load_scenario(Path(__file__).parents[2] / f"usv_guidance/data/scenarios/{name}.yaml")


def test_shipped_scenarios_include_the_required_ones() -> None:
    names = {p.stem for p in SCENARIOS}
    assert {"collinear", "u_trap", "goal_beside_obstacle", "narrow_gate",
            "cluttered_field"} <= names


@pytest.mark.parametrize("name", PAPER)
def test_traditional_stalls_in_the_paper_cases(name: str) -> None:
    sc = _load(name)
    r = run("traditional", CFG, sc.obstacles, sc.start, sc.goals)
    assert not r.reached
    assert any(e.kind == "trap_detected" for e in r.events)
    assert r.final_error > 300.0  # stuck in front of the obstacle group, not near the goal
    assert r.modes[-1] == "stalled"


@pytest.mark.parametrize("name", PAPER)
def test_improved_escapes_and_reaches_in_the_paper_cases(name: str) -> None:
    sc = _load(name)
    r = run("improved", CFG, sc.obstacles, sc.start, sc.goals)
    assert r.reached and r.collisions == 0
    assert r.final_error <= CFG.goal_tolerance_m
    assert r.escapes >= 1
    assert any(e.virtual_target is not None for e in r.events)
    assert r.path_length < 1.6 * np.hypot(*(sc.goal - sc.start))


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_improved_reaches_every_shipped_scenario_safely(path: Path) -> None:
    sc = load_scenario(path)
    r = run("improved", CFG, sc.obstacles, sc.start, sc.goals)
    assert r.reached and r.collisions == 0
    assert min_clearance(r.path, sc.obstacles) > 0.0


def test_goal_beside_an_obstacle_needs_the_improved_repulsion() -> None:
    """Eq. (8): plain APF stops short of a goal inside an obstacle's range; improved arrives."""
    sc = _load("goal_beside_obstacle")
    trad = run("traditional", CFG, sc.obstacles, sc.start, sc.goals)
    imp = run("improved", CFG, sc.obstacles, sc.start, sc.goals)
    assert not trad.reached and trad.final_error > CFG.goal_tolerance_m
    assert imp.reached and imp.escapes == 0


@pytest.mark.parametrize("name", PAPER)
def test_same_seed_same_path_bit_for_bit(name: str) -> None:
    sc = _load(name)
    a = run("improved", CFG, sc.obstacles, sc.start, sc.goals, seed=11)
    b = run("improved", CFG, sc.obstacles, sc.start, sc.goals, seed=11)
    assert a.path.tobytes() == b.path.tobytes()


def test_paper_variant_and_sa_escape_the_collinear_case() -> None:
    sc = _load("collinear")
    for name in ("improved-paper", "sa"):
        r = run(name, CFG, sc.obstacles, sc.start, sc.goals)
        assert r.reached and r.escapes >= 1, name


def test_multi_leg_mission() -> None:
    sc = _load("cluttered_field")
    goals = np.array([[600.0, 100.0], [900.0, 900.0]])
    r = run("improved", CFG, sc.obstacles, sc.start, goals)
    assert r.reached and r.legs_reached == 2
    assert np.linalg.norm(r.path - goals[0], axis=1).min() <= CFG.goal_tolerance_m


def test_random_fields() -> None:
    """24 seeded fields of 20-45 obstacles of 20-60 m: all reached, no collision, and a median
    path within 8 % of the shortest collision-free one (the issue's target)."""
    from usv_guidance.bench.optimal import shortest_path

    fields = random_suite(count=24, first_seed=200)
    results = [run("improved", CFG, sc.obstacles, sc.start, sc.goals) for sc in fields]
    failed = [sc.name for sc, r in zip(fields, results, strict=True) if not r.reached]
    collided = [sc.name for sc, r in zip(fields, results, strict=True) if r.collisions]
    assert not failed and not collided
    ratio = [r.path_length / shortest_path(sc.obstacles, sc.start, sc.goal, sides=16).length
             for sc, r in zip(fields, results, strict=True)]
    assert np.median(ratio) <= 1.08


@pytest.mark.parametrize("fallback", ["visibility", "boundary"])
def test_repeat_trap_falls_back(fallback: str) -> None:
    """A second trap where the first was means the swarm's target failed: fall back."""
    from dataclasses import replace

    cfg = replace(CFG, escape=replace(CFG.escape, fallback=fallback))
    sc = _load("deep_cup")
    r = run("improved", cfg, sc.obstacles, sc.start, sc.goals)
    traps = [e for e in r.events if e.kind == "trap_detected"]
    assert r.reached and r.collisions == 0
    assert traps[0].particles > 0  # the paper's swarm first
    assert any(e.particles == 0 for e in traps[1:])  # then the fallback, no swarm
    ends = [e.outcome for e in r.events if e.kind == "escape_ended"]
    assert ends[-1] in ("reached", "force_turned")
