"""The ``sa`` planner: the APF with a simulated-annealing escape after ref. [14] (Zhao et al.
2022)."""

from __future__ import annotations

import numpy as np

from .base import ApfPlanner, unit_vector
from .escape import Escape, EscapeEvent
from .potential import field_at
from .trap import enclosure_score

__all__ = ["SaPlanner"]


class SaPlanner(ApfPlanner):
    """APF with a simulated-annealing escape (ref. [14]): Metropolis moves on the potential.

    In a trap, each step draws ``sa.trials`` trial points one step away, accepts the first
    that passes the Metropolis rule (always when the potential falls, with probability
    exp(-dU/T) when it rises), and cools T by ``sa.cooling``; the walk ends like the PSO escape
    (force no longer toward the minimum), or fails when T falls below ``sa.t_min``.
    """

    name = "sa"
    improved = True

    def _on_trap(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        sa = self.config.sa
        s = enclosure_score(q, self.obstacles, self.config.apf.rho0_m,
                            reading=self.config.trap.enclosure_reading)
        self._enclosure = s
        esc = Escape(q, u, self._k, s, s > self.config.trap.severe_enclosure, sa.trials, 0,
                      self.config.step_m, None, None, 0.0, temperature=sa.t0)
        self._escape = esc
        return [self._event("trap_detected", q, t, esc, None)]

    def _direction(self, q: np.ndarray, f: np.ndarray, step: float) -> tuple[np.ndarray,
                                                                            np.ndarray]:
        esc = self._escape
        if esc is None:
            return unit_vector(f), f
        sa = self.config.sa
        if esc.temperature < sa.t_min:
            self._pending += self._end_escape(q, self._last_t, "failed")
            return unit_vector(f), f
        ang = self.rng.random(sa.trials) * 2.0 * np.pi
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        u_q = self._field(q)[0]
        u_t, _, clear = field_at(q + step * dirs, self.goal, self.obstacles, self.config.apf,
                                 improved=self.improved)
        if len(self._minima):
            u_t = u_t + self._minima_field(q + step * dirs)[0]
        du = np.where(clear > 0.0, u_t - u_q, np.inf)
        accept = (du <= 0.0) | (self.rng.random(sa.trials) < np.exp(-du / esc.temperature))
        pick = int(accept.argmax()) if accept.any() else int(du.argmin())
        esc.temperature *= sa.cooling
        esc.iterations += 1
        return dirs[pick], f

