"""The service's own clearance watch: the reported position against the map, so that
"reached" never hides a contact or a pass under the margin (issue 19)."""

from __future__ import annotations

import numpy as np
import pytest

from usv_guidance.guidance.clearance import ClearanceWatch
from usv_guidance.planner.obstacles import Obstacles

ONE = Obstacles.from_shapes(circles=[((0.0, 0.0), 10.0)])


def walk(watch: ClearanceWatch, east: list[float]) -> list[tuple[str, float]]:
    out = []
    for e in east:
        ch = watch.observe(np.array([0.0, e]))
        if ch is not None:
            out.append((ch.zone, round(ch.clearance_m, 2)))
    return out


def test_a_pass_under_the_margin_is_one_event_each_way_and_counted():
    w = ClearanceWatch(ONE, hull_radius_m=1.0, margin_m=3.0)
    # in to 2 m off the boundary, jitter on the line, out again
    changes = walk(w, [20.0, 14.0, 12.9, 13.1, 12.9, 12.0, 13.2, 13.6, 20.0])
    assert changes == [("under_margin", 2.9), ("clear", 3.6)]
    assert w.passes_under_margin == 1 and w.contacts == 0
    assert w.closest_m == pytest.approx(2.0)
    assert w.summary() == "1 pass(es) under the 3 m margin (closest 2.0 m)"


def test_a_contact_counts_and_is_what_the_summary_says():
    w = ClearanceWatch(ONE, hull_radius_m=1.0, margin_m=3.0)
    changes = walk(w, [20.0, 12.0, 10.5, 8.0, 10.5, 12.0, 20.0])
    assert [z for z, _ in changes] == ["under_margin", "contact", "under_margin", "clear"]
    assert w.contacts == 1 and w.passes_under_margin == 1
    assert w.closest_m == pytest.approx(-2.0)
    assert w.summary().startswith("the hull touched an obstacle 1 time(s)")


def test_clear_water_says_nothing():
    w = ClearanceWatch(ONE, hull_radius_m=1.0, margin_m=3.0)
    assert walk(w, [30.0, 20.0, 14.0]) == []
    assert w.summary() is None
    assert ClearanceWatch(Obstacles(), 1.0, 3.0).observe(np.zeros(2)) is None


def test_only_a_contact_fails_unless_the_crew_asks_for_the_margin_too():
    w = ClearanceWatch(ONE, hull_radius_m=1.0, margin_m=3.0)
    walk(w, [20.0, 12.0, 20.0])
    assert not w.fails(under_margin_fails=False) and w.fails(under_margin_fails=True)
    walk(w, [10.2])
    assert w.fails(under_margin_fails=False)
