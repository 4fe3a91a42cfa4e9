"""The map-scale part's timing: each step's least CPU time over identical rounds."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from usv_guidance.bench import map_scale


class _Planner:
    """Four steps, the second one starting an escape, then at the goal."""

    def __init__(self) -> None:
        self.k = 0

    def step(self, q: np.ndarray) -> SimpleNamespace:
        self.k += 1
        events = [SimpleNamespace(kind="trap_detected")] if self.k == 2 else []
        return SimpleNamespace(events=events, next_point=q + 1.0, reached=self.k == 4,
                               mode="goal")


def test_each_step_counts_its_least_time_and_searches_the_first_round(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # CPU ms per step, per round: a noise spike in each round at a different step.
    rounds = [[6.0, 40.0, 9.0, 1.0], [5.0, 20.0, 1.0, 1.0], [1.0, 30.0, 1.0, 7.0]]
    clock = itertools.accumulate(x for r in rounds for d in r for x in (0.0, d / 1e3))
    monkeypatch.setattr(map_scale.time, "thread_time", lambda: next(clock))
    out = map_scale._plan(lambda g: _Planner(), [(np.zeros(2), np.ones(2))], 10, 60.0,
                          rounds=3)
    assert out["rounds"] == 3 and out["steps"] == 3 and out["reached"] == 1
    assert out["step_median_ms"] == pytest.approx(1.0)  # min per step: 1, 1, 1
    assert out["step_median_first_round_ms"] == pytest.approx(6.0)  # 6, 9, 1
    assert out["step_p99_ms"] == pytest.approx(1.0)
    assert out["searches"] == 1 and out["search_max_ms"] == pytest.approx(40.0)


def test_the_goals_are_read_on_the_largest_chart() -> None:
    from usv_guidance.bench import report

    def rows(median: float, peak: float) -> dict:
        small = {"code": "new", "vertices": 300, "step_median_ms": 9.0, "step_p99_ms": 9.0,
                 "search_max_ms": 900.0, "peak_mb": 900.0, "load_s": 0.1}
        big = {"code": "new", "vertices": 110_000, "step_median_ms": median, "step_p99_ms": 0.4,
               "search_max_ms": 31.0, "peak_mb": peak, "load_s": 0.5}
        old = dict(big, code="old", step_median_ms=600.0)
        return {"map-scale": {"data": {"rows": [small, big, old]}}}

    goal = next(g for g in report.goals(rows(0.11, 284.0)) if g.name.startswith("map scale"))
    assert goal.met and "110,000 vertices: median 0.110 ms" in goal.measured
    goal = next(g for g in report.goals(rows(0.25, 310.0)) if g.name.startswith("map scale"))
    assert not goal.met and goal.gap == "median 0.050 ms over; peak 10.000 MB over"
