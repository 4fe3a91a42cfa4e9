"""The ``sa`` planner: the APF with a simulated-annealing escape after ref. [14] (Zhao et al.
2022)."""

from __future__ import annotations

import numpy as np

from .annealing import metropolis_move
from .base import ApfPlanner, unit_vector
from .escape import Escape, EscapeEvent
from .potential import field_at
from .trap import enclosure_score

__all__ = ["SaPlanner"]


class SaPlanner(ApfPlanner):
    """APF with a simulated-annealing escape (ref. [14]): Metropolis moves on the potential.

    In a trap, each step is one :func:`~.annealing.metropolis_move` over ``sa.trials`` trial
    points one step away, then T is cooled by ``sa.cooling``; the walk ends like the PSO escape
    (force no longer toward the minimum), or fails when T falls below ``sa.t_min``.
    """

    name = "sa"
    improved = True

    def _on_trap(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        sa = self.config.sa
        s = enclosure_score(q, self.obstacles, self.config.apf.rho0_m,
                            reading=self.config.trap.enclosure_reading)
        self._enclosure = s
        esc = Escape(minimum=q, u_min=u, start_step=self._k, enclosure=s,
                     severe=s > self.config.trap.severe_enclosure, particles=sa.trials,
                     radius=self.config.step_m, temperature=sa.t0)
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
        direction = metropolis_move(self.rng, q, step, self._field(q)[0], self._trial_potential,
                                    sa.trials, esc.temperature)
        esc.temperature *= sa.cooling
        esc.iterations += 1
        return direction, f

    def _trial_potential(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Potential (with the remembered minima's bumps) and clearance at trial points."""
        u, _, clear = field_at(points, self.goal, self.obstacles, self.config.apf,
                               improved=self.improved)
        if len(self._minima):
            u = u + self._minima_field(points)[0]
        return u, clear

