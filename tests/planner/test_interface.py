"""Every planner and wrapper is a :class:`Planner`: what the kinematic run, the service and
AUTO-assist step, with the one ``step`` signature."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from usv_guidance.planner.factory import PLANNERS, make_planner
from usv_guidance.planner.interface import Planner, PlannerStep
from usv_guidance.planner.kinematic import run_planner
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.settings import PlannerConfig
from usv_guidance.planner.traffic.avoidance import ColregsPlanner, PointRepulsionPlanner
from usv_guidance.planner.traffic.tracks import Vessel

CFG = PlannerConfig()
GOALS = np.array([[200.0, 0.0], [200.0, 150.0]])
VESSELS = (Vessel("a", (300.0, 60.0), 270.0, 2.0),)


def planners() -> list[Planner]:
    out: list[Planner] = [make_planner(n, CFG, Obstacles(), GOALS[0]) for n in PLANNERS]
    out += [ColregsPlanner(make_planner("improved", CFG, Obstacles(), GOALS[0]), VESSELS),
            PointRepulsionPlanner(make_planner("improved", CFG, Obstacles(), GOALS[0]),
                                  VESSELS)]
    return out


@pytest.mark.parametrize("planner", planners(), ids=lambda p: p.name)
def test_each_planner_is_a_planner_with_the_one_step_signature(planner: Planner) -> None:
    assert isinstance(planner, Planner)
    assert inspect.signature(type(planner).step) == inspect.signature(Planner.step)
    assert inspect.signature(type(planner).set_goal) == inspect.signature(Planner.set_goal)


@pytest.mark.parametrize("planner", planners(), ids=lambda p: p.name)
def test_the_kinematic_run_drives_any_planner_through_both_legs(planner: Planner) -> None:
    res = run_planner(planner, CFG, Obstacles(), (0.0, 0.0), GOALS)
    assert res.reached and res.legs_reached == 2 and res.planner == planner.name


def test_a_step_is_a_planner_step() -> None:
    for p in planners():
        assert isinstance(p.step(np.zeros(2), heading=0.0, speed=2.0, t=0.0), PlannerStep)


def test_something_without_a_step_is_not_a_planner() -> None:
    class NoStep:
        name = "x"

        def set_goal(self, goal: object) -> None: ...

    assert not isinstance(NoStep(), Planner)
