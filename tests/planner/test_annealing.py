"""The simulated-annealing move (:mod:`usv_guidance.planner.annealing`) and the escape record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_guidance.planner.annealing import metropolis_move
from usv_guidance.planner.escape import Escape

Q = np.zeros(2)


def _bowl(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Potential = distance north of q (downhill to the south); everything free."""
    return points[:, 0].copy(), np.ones(len(points))


def test_move_is_a_unit_step_and_seeded() -> None:
    a = metropolis_move(np.random.default_rng(3), Q, 5.0, 0.0, _bowl, 16, 10.0)
    b = metropolis_move(np.random.default_rng(3), Q, 5.0, 0.0, _bowl, 16, 10.0)
    assert math.hypot(*a) == pytest.approx(1.0)
    np.testing.assert_array_equal(a, b)


def test_cold_walk_takes_the_first_downhill_trial() -> None:
    def steep_north(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # a rise northward no cold walk accepts, a fall southward gentle enough for exp()
        n = points[:, 0]
        return np.where(n > 0.0, 1e3 * n, 1e-6 * n), np.ones(len(points))

    rng = np.random.default_rng(7)
    ang = np.random.default_rng(7).random(16) * 2.0 * np.pi
    d = metropolis_move(rng, Q, 5.0, 0.0, steep_north, 16, 1e-3)
    first_down = int(np.argmax(np.cos(ang) <= 0.0))
    np.testing.assert_allclose(d, [np.cos(ang[first_down]), np.sin(ang[first_down])])


def test_blocked_trials_never_pass_and_least_rise_wins() -> None:
    def uphill_half_blocked(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # every trial rises by 100 + its north (none passes when cold); the south half is land
        return 100.0 + points[:, 0], np.where(points[:, 0] < 0.0, -1.0, 1.0)

    ang = np.random.default_rng(11).random(32) * 2.0 * np.pi
    d = metropolis_move(np.random.default_rng(11), Q, 5.0, 0.0, uphill_half_blocked, 32, 1e-12)
    free = np.cos(ang) >= 0.0
    best = np.flatnonzero(free)[np.argmin(np.cos(ang[free]))]
    assert d[0] >= 0.0
    np.testing.assert_allclose(d, [np.cos(ang[best]), np.sin(ang[best])])


def test_escape_is_built_by_keyword_only() -> None:
    e = Escape(minimum=Q, u_min=1.0, start_step=4, enclosure=0.5, severe=False, follow_side=1)
    assert (e.particles, e.iterations, e.radius, e.target, e.score, e.route) == (
        0, 0, 0.0, None, None, None)
    with pytest.raises(TypeError):
        Escape(Q, 1.0, 4, 0.5, False)  # type: ignore[misc]
