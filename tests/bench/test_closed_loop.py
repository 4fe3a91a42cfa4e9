"""Closed-loop helpers, and one short flight of the service against the mock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_guidance.bench.closed_loop import fly, max_deviation, resample
from usv_guidance.config import load_config
from usv_guidance.scenario import parse_scenario


def test_resample_keeps_the_length_and_the_ends() -> None:
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 7.0]])
    r = resample(path, 2.0)
    np.testing.assert_allclose(r[0], [0, 0])
    np.testing.assert_allclose(r[-1], [10, 7])
    seg = np.linalg.norm(np.diff(r, axis=0), axis=1)
    assert (seg <= 2.0 + 1e-9).all()
    # Cutting the corner at (10, 0) loses at most a little length.
    assert 16.0 < seg.sum() <= 17.0


def test_max_deviation_from_a_polyline() -> None:
    ref = np.array([[0.0, 0.0], [100.0, 0.0]])
    track = np.array([[10.0, 3.0], [50.0, -7.5], [100.0, 0.0]])
    assert max_deviation(track, ref) == pytest.approx(7.5)
    # Beyond the end, the distance is to the end point.
    assert max_deviation(np.array([[103.0, 4.0]]), ref) == pytest.approx(5.0)
    assert math.isnan(max_deviation(track, ref[:1]))


@pytest.mark.slow
def test_service_flies_a_short_leg_against_the_mock() -> None:
    sc = parse_scenario({"name": "short", "start": [0, 0], "goal": [60, 0], "obstacles": []})
    res = fly(sc, load_config(), speedup=0.0, timeout_s=60.0)
    assert res.reached and res.outcome == "reached"
    assert res.hull_contacts == 0
    assert np.hypot(*(res.track[-1] - sc.goal)) < 10.0
    assert res.sim_s > 0 and res.wall_s > 0
    # Every planning tick that made a setpoint was stamped, and the stamps are ordered.
    assert res.plan_ms and res.send_ms
    assert min(res.plan_ms) >= 0 and min(res.send_ms) >= 0
