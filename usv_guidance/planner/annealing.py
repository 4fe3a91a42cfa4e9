"""Simulated annealing on the potential field: the ``sa`` planner's escape (ref. [14], Zhao et
al. 2022), beside :mod:`.pso`'s swarm.

One Metropolis move per planner step: ``trials`` directions at uniform random angles, each a
step from q; the first whose potential rise dU passes the rule is taken (always when the
potential falls, dU <= 0, else with probability exp(-dU / T)); when none passes, the one of
least rise. A trial point inside an obstacle never passes (dU = inf). The caller cools T
(T <- ``sa.cooling`` T) after each move and gives up below ``sa.t_min``.

All randomness comes from the caller's ``numpy.random.Generator``, two draws of ``trials`` per
move (the angles, then the acceptance tests), so a seed gives a bit-identical walk.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["metropolis_move"]


def metropolis_move(rng: np.random.Generator, q: np.ndarray, step_m: float, u_q: float,
                    potential: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                    trials: int, temperature: float) -> np.ndarray:
    """The (2,) unit direction of one annealing move from q at ``temperature``.

    ``u_q`` is the potential at q; ``potential(points)`` gives, for trial points (T, 2), their
    potential (T,) and clearance (T,) (<= 0: inside an obstacle).
    """
    ang = rng.random(trials) * 2.0 * np.pi
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    u_t, clear = potential(q + step_m * dirs)
    du = np.where(clear > 0.0, u_t - u_q, np.inf)
    accept = (du <= 0.0) | (rng.random(trials) < np.exp(-du / temperature))
    pick = int(accept.argmax()) if accept.any() else int(du.argmin())
    return dirs[pick]
