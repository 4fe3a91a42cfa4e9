"""The bench parts, in report order: the one list that ``usv-guidance bench`` runs and
``report`` renders.

A part is a name (its ``--suite`` choice and ``<bench dir>/<name>.json``), its run (what the
command line gives every part, :class:`RunOptions`, to the part module's ``bench_part``) and its
result type, which reads the saved JSON back, judges the part's goals and renders its section.
A new part is one entry here and one module with its ``bench_part`` and result type.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..config import Config
from . import assist, closed_loop, coastline, encounters, map_scale, quality, speed, sweep
from .results import PartResults
from .runner import Mapper

__all__ = ["RunOptions", "Part", "PARTS"]


@dataclass(frozen=True)
class RunOptions:
    """What a part's run may use, from the command line."""

    config: Config
    quick: bool = False
    mapper: Mapper = map  # where quality and sweep jobs run (``runner.executor``)
    planners: Sequence[str] = quality.QUALITY_PLANNERS  # the quality part's planners
    sitl: Path | None = None  # ArduPilot's real SITL (closed loop and assist fly it if given)
    workers: int | None = None  # processes for the coastline sites (default: every core)
    repo: Path | None = None  # the checkout, for map scale's baseline from git
    progress: Callable[[str], None] | None = None  # one line per flight started


@dataclass(frozen=True)
class Part:
    """One bench part: its name, its run and the type of its results."""

    name: str
    results: type[PartResults]
    run: Callable[[RunOptions], PartResults]


PARTS: dict[str, Part] = {p.name: p for p in (
    Part("quality", quality.QualityResults,
         lambda o: quality.bench_part(o.config.planner, quick=o.quick, mapper=o.mapper,
                                      planners=o.planners)),
    Part("speed", speed.SpeedResults, lambda o: speed.bench_part(o.config.planner, quick=o.quick)),
    Part("closed-loop", closed_loop.ClosedLoopResults,
         lambda o: closed_loop.bench_part(o.config, quick=o.quick, sitl=o.sitl,
                                          progress=o.progress)),
    Part("sweep", sweep.SweepResults,
         lambda o: sweep.bench_part(o.config.planner, quick=o.quick, mapper=o.mapper)),
    Part("encounters", encounters.EncounterResults,
         lambda o: encounters.bench_part(o.config, quick=o.quick)),
    Part("map-scale", map_scale.MapScaleResults,
         lambda o: map_scale.bench_part(quick=o.quick, repo=o.repo)),
    Part("assist", assist.AssistResults,
         lambda o: assist.bench_part(o.config, quick=o.quick, sitl=o.sitl, progress=o.progress)),
    Part("coastline", coastline.CoastlineResults,
         lambda o: coastline.bench_part(o.config.planner, quick=o.quick, workers=o.workers)),
)}
