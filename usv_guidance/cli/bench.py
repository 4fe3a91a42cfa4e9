"""``usv-guidance bench``: run the benchmarks and write the report (``docs/benchmarks.md``).

Parts: ``quality`` (every planner over the paper cases, the trap set and the random fields),
``speed`` (step time against obstacle count, the PSO search against pyswarms), ``closed-loop``
(the service flying the mock SITL), ``sweep`` (parameter sensitivity), ``encounters`` (the
Imazu cases and random traffic, the rules of the road against plain repulsion), ``map-scale``
(planner cost on real coastline charts of growing size, against the code before charts),
``assist`` (AUTO-assist: operator missions in AUTO, the service steering round obstacles, on
the mock and, with ``--sitl``, on the real SITL), ``coastline`` (real harbours and
archipelagos: start/goal pairs across land against the shortest path at the safety margin);
``all`` is every part. ``fidelity`` (never part of ``all``: it needs ArduPilot's SITL) flies
the same manoeuvres on the mock and on the real Rover motorboat SITL and writes
``docs/fidelity.md``.
Each part saves its results as JSON under ``<out dir>/bench/`` and the report is rendered from
every part saved there, so running one part refreshes only its section. ``--quick`` runs small
suites (1-2 minutes in all). ``--executor dask[:ADDRESS]`` runs the quality and sweep jobs on a
dask.distributed cluster instead of the local process pool. Exit 0 when the report was written,
2 on bad input.
"""

from __future__ import annotations

import argparse
import shlex
import time
from pathlib import Path
from typing import Any

from ..bench.parts import PARTS, RunOptions
from ..config import load_config
from ..errors import ConfigError
from ..planner.factory import PLANNERS

__all__ = ["register", "main"]

_REPO = Path(__file__).resolve().parents[2]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "bench",
        help="run the benchmarks and write docs/benchmarks.md",
        description="Benchmark planning quality, speed, the closed loop, parameter "
        "sensitivity and encounters with other vessels, and write a markdown report with "
        "plots.",
    )
    p.add_argument("--suite", nargs="+", choices=(*PARTS, "all", "fidelity"), default=["all"],
                   metavar="PART", help=f"parts to run: {', '.join(PARTS)} or all (default); "
                   "fidelity alone: mock against real ArduPilot SITL (docs/fidelity.md)")
    p.add_argument("--out", type=Path, default=Path("docs/benchmarks.md"),
                   help="report file (default docs/benchmarks.md); data and plots go in "
                   "its directory's bench/")
    p.add_argument("--quick", action="store_true", help="small suites, 1-2 minutes in all")
    p.add_argument("--config", type=Path, default=None, help="config file (default: packaged)")
    p.add_argument("--sitl", type=Path, default=None, metavar="PATH",
                   help="ArduPilot's real SITL, its start-boat or folder (default: "
                   "$USV_GUIDANCE_ARDUPILOT_SITL): closed loop also flies the paper's cases on it, "
                   "assist its missions (none: skipped with a note); fidelity needs it")
    p.add_argument("--workers", type=int, default=None,
                   help="processes for quality and sweep (default: every core)")
    p.add_argument("--executor", default="process", metavar="EXECUTOR",
                   help="where quality and sweep jobs run: process (a local process pool, "
                   "default), dask (a local dask.distributed cluster) or dask:ADDRESS (a "
                   "running scheduler, e.g. dask:tcp://10.0.0.5:8786)")
    p.add_argument("--planners", default=",".join(("improved", "improved-paper",
                                                   "traditional", "sa")),
                   help="comma-separated planners for the quality part")
    p.add_argument("--render-only", action="store_true",
                   help="run nothing; re-render the report from the saved results")
    p.add_argument("--mock-only", action="store_true",
                   help="fidelity: fly only the mock, against the saved real tracks")
    p.set_defaults(func=main)
    return p


def main(args: argparse.Namespace) -> int:
    if "fidelity" in args.suite:
        return _fidelity(args)
    from ..bench import report
    from ..bench.runner import executor

    parts = list(PARTS) if "all" in args.suite else list(dict.fromkeys(args.suite))
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    for p in planners:
        if p not in PLANNERS:
            raise ConfigError("<cli>", "--planners", f"unknown planner {p!r} "
                              f"(known: {', '.join(PLANNERS)})")
    if args.workers is not None and args.workers < 1:
        raise ConfigError("<cli>", "--workers", f"expected an integer >= 1, got {args.workers}")
    if args.sitl is not None:
        from ..api.ardupilot import ArduPilotSitlError, find_start_boat
        try:
            find_start_boat(args.sitl)
        except ArduPilotSitlError as exc:
            raise ConfigError("<cli>", "--sitl", str(exc)) from None
    try:
        pool = executor(args.executor, args.workers)
    except ValueError as exc:
        raise ConfigError("<cli>", "--executor", str(exc)) from None
    config = load_config(args.config)
    bench_dir = args.out.parent / "bench"
    command = "usv-guidance bench " + shlex.join(_argv(args))
    if args.render_only:
        parts = []
    with pool as mapper:
        options = RunOptions(config, quick=args.quick, mapper=mapper, planners=planners,
                             sitl=args.sitl, workers=args.workers, repo=_REPO,
                             progress=lambda s: print(f"  flying {s}", flush=True))
        for part in parts:
            started = time.time()
            print(f"bench: {part}{' (quick)' if args.quick else ''} ...", flush=True)
            result = PARTS[part].run(options)
            meta = report.part_meta(part, command, started, args.quick, _REPO)
            report.save_part(bench_dir, part, result.data, meta)
            print(f"bench: {part} done in {meta['duration_s']:.0f} s", flush=True)
    out = report.write_report(args.out, bench_dir)
    print(f"bench: wrote {out}")
    for g in report.goals(report.load_parts(bench_dir)):
        status = "not measured" if g.met is None else ("met" if g.met else f"MISSED ({g.gap})")
        print(f"  {g.name}: {g.measured} -> {status}")
    return 0


def _fidelity(args: argparse.Namespace) -> int:
    """The fidelity suite: its own doc (docs/fidelity.md, data in docs/fidelity/)."""
    from ..api.ardupilot import (
        ArduPilotSitlError,
        ardupilot_sitl,
        find_start_boat,
        instance_is_free,
    )
    from ..bench import fidelity

    if args.suite != ["fidelity"]:
        raise ConfigError("<cli>", "--suite", "fidelity runs alone (it needs ArduPilot SITL)")
    launch = None
    if not (args.mock_only or args.render_only):
        try:
            start_boat = find_start_boat(args.sitl)
        except ArduPilotSitlError as exc:
            raise ConfigError("<cli>", "--sitl", str(exc)) from None

        def launch(speedup: float, home: tuple[float, float, float, float]) -> Any:
            instance = next(i for i in range(120, 256) if instance_is_free(i))  # -I is one byte
            return ardupilot_sitl(start_boat, instance=instance, speedup=speedup, home=home)

    doc = fidelity.run(launch, names=[] if args.render_only else None,
                       progress=lambda s: print(s, flush=True))
    print(f"bench: wrote {doc}")
    return 0


def _argv(args: argparse.Namespace) -> list[str]:
    """The options as given, for the report's command line."""
    out = ["--suite", *args.suite, "--out", str(args.out)]
    if args.quick:
        out.append("--quick")
    if args.config is not None:
        out += ["--config", str(args.config)]
    if args.sitl is not None:
        out += ["--sitl", str(args.sitl)]
    if args.workers is not None:
        out += ["--workers", str(args.workers)]
    if args.executor != "process":
        out += ["--executor", args.executor]
    return out
