"""The public Python API: what a user embeds in a few lines (re-exported by ``usv_guidance``).

>>> import usv_guidance
>>> result = usv_guidance.plan("configs/scenarios/u_trap.yaml")   # doctest: +SKIP
>>> result.reached, round(result.path_length), result.escapes      # doctest: +SKIP
(True, 1605, 2)

Every function takes a path or an already loaded object, so scripts can load once and vary
the rest; bad files raise :class:`~usv_guidance.errors.ConfigError` naming the file and key.
"""

from __future__ import annotations

from pathlib import Path

from ..config import Config, load_config
from ..planner.factory import PLANNERS
from ..planner.kinematic import RunResult, run
from ..planner.settings import PlannerConfig
from ..planner.traffic.colregs import ColregsConfig
from ..planner.traffic.run import run_with_traffic
from ..scenario import Scenario, load_scenario
from ..scenario.enc import DepthRules
from ..schema import replace_nested

__all__ = ["PlanResult", "plan", "as_config", "as_scenario"]

# reached, path, path_length, escapes, events, ... (see RunResult); among vessels a
# TrafficResult (its ``traffic`` has the vessels' tracks, its JSON ``t`` and ``vessel_tracks``).
PlanResult = RunResult


def as_scenario(scenario: str | Path | Scenario, depth: DepthRules | None = None) -> Scenario:
    """A loaded scenario: a :class:`Scenario` as is, else the file at that path (its ENC
    charts' depths judged against ``depth``, the config's ``boat`` section)."""
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario, depth)


def as_config(config: str | Path | Config | None) -> Config:
    """A loaded config: a :class:`Config` as is, None = the packaged defaults, else a file."""
    return config if isinstance(config, Config) else load_config(config)


def plan(
    scenario: str | Path | Scenario,
    planner: str = "improved",
    config: str | Path | Config | PlannerConfig | None = None,
    seed: int = 0,
) -> PlanResult:
    """Plan ``scenario`` offline (the paper's kinematic run) and return the result.

    ``planner`` is one of :data:`~usv_guidance.planner.factory.PLANNERS`; ``config`` a config
    file, a loaded :class:`Config`, or just its planner section; the scenario's own
    ``planner:`` overrides apply on top. The same inputs and seed give the same path.

    A scenario with ``vessels`` is planned among them, moving in time with own ship, by the
    rules of the road (the config's ``colregs`` section; its defaults with a bare planner
    section): the result's events include the encounters.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r} (known: {', '.join(PLANNERS)})")
    full = None if isinstance(config, PlannerConfig) else as_config(config)
    sc = as_scenario(scenario, full.boat if full is not None else None)
    base = full.planner if full is not None else config
    planner_cfg = replace_nested(base, sc.planner_overrides, source=sc.source, key="planner")
    if sc.vessels:
        colregs = full.colregs if full is not None else ColregsConfig()
        return run_with_traffic(planner, planner_cfg, sc.obstacles, sc.start, sc.goals,
                                sc.vessels, colregs=colregs, seed=seed).plan_result()
    return run(planner, planner_cfg, sc.obstacles, sc.start, sc.goals, seed=seed)
