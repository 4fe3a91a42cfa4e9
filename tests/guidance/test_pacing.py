"""The planner's step pacing, shared by GUIDED missions and AUTO-assist's take-overs."""

from __future__ import annotations

import numpy as np

from usv_guidance.guidance.pacing import StepPacer


def test_steps_a_step_length_apart() -> None:
    p = StepPacer(5.0)
    assert p.due(np.array([0.0, 0.0]), 0.0, 2.0)  # the first position steps at once
    assert not p.due(np.array([3.0, 0.0]), 1.0, 2.0)
    assert p.due(np.array([5.5, 0.0]), 2.0, 2.0)  # 5.5 m since the last step
    assert not p.due(np.array([6.0, 0.0]), 2.5, 2.0)


def test_a_stalled_boat_still_steps_at_half_speed_interval() -> None:
    p = StepPacer(5.0)
    p.due(np.array([0.0, 0.0]), 0.0, 2.0)
    assert not p.due(np.array([0.1, 0.0]), 4.9, 2.0)  # 5 m at 1 m/s: 5 s
    assert p.due(np.array([0.2, 0.0]), 5.0, 2.0)


def test_at_once_and_now_override_the_way_covered() -> None:
    p = StepPacer(5.0)
    p.due(np.array([0.0, 0.0]), 0.0, 2.0)
    assert p.due(np.array([0.1, 0.0]), 0.1, 2.0, at_once=True)
    p.now()
    assert p.due(np.array([0.2, 0.0]), 0.2, 2.0)
