"""``usv-guidance replay``: fly a scenario on the built-in mock SITL (or on ArduPilot's real
SITL, ``--autopilot real``), over real loopback MAVLink.

The mock (:class:`~usv_guidance.sim.server.MockSitl`) and the service run as two tasks of one
event loop and talk only through UDP on 127.0.0.1, exactly as they would with a real autopilot.
At ``--speedup 0`` the mock steps as fast as it can and yields to the loop after every 20 ms
tick; the service's clock follows the mock's time_boot_ms, so its setpoint rate, staleness
timeout and planner cadence are those of sim time.

The report is the sim's truth (the boat's true track, not what the service believes): reached,
collisions, path, path_length, escapes, events, duration_s, setpoints_sent. Exit status as
``plan``: 0 reached (every goal, in order, by the true track), 1 not, 2 bad input. Output files
are written atomically at the end; the run's event log and .tlog go to ``--log-dir``.

``--autopilot real`` boots ArduPilot's Rover SITL (``--sitl PATH``: its ``start-boat`` or the
folder holding it; else $USV_GUIDANCE_ARDUPILOT_SITL) at the scenario's start, facing the first
goal, at ``--speedup`` (default 20), and flies it the same way; the truth is the simulator's own
state (SIMSTATE on a link of its own), judged with the mock's hull radius. The report has the
same keys and the same summary line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..api.ardupilot import ENV_VAR, ArduPilotSitlError, find_start_boat
from ..api.replay import AUTOPILOTS, REAL_SPEEDUP, replay_real_session, replay_session
from ..errors import ConfigError
from ..planner.escape import EscapeEvent
from ..scenario import load_scenario
from ._flags import require_matplotlib, write_atomic
from ._session import add_common_arguments, prepare, print_record, stop_on_signals

__all__ = ["register", "main"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "replay",
        help="fly a scenario with the service on the built-in mock SITL (loopback MAVLink)",
        description="Start the mock SITL (or ArduPilot's real SITL) for SCENARIO.yaml and the "
        "guidance service against it over loopback, fly the mission to the end and report the "
        "sim's truth. Exit 0 reached, 1 not, 2 bad input.",
    )
    p.add_argument("scenario", type=Path, help="scenario file (YAML)")
    p.add_argument("--autopilot", choices=AUTOPILOTS, default="mock",
                   help="mock: the built-in mock SITL (default); real: ArduPilot's Rover SITL, "
                   "booted at the scenario's start, truth from its SIMSTATE")
    p.add_argument("--sitl", type=Path, default=None, metavar="PATH",
                   help=f"with --autopilot real: its start-boat, or the folder holding it "
                   f"(default: ${ENV_VAR})")
    p.add_argument("--speedup", type=float, default=None,
                   help="sim seconds per wall second; mock: 0 = as fast as possible (default), "
                   f"real: (0, 1000], default {REAL_SPEEDUP:g}")
    add_common_arguments(p, connect=False)
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the report")
    p.add_argument("--events", type=Path, default=None, metavar="OUT.jsonl",
                   help="write the escape events, one JSON object a line")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png",
                   help="draw the true track like the paper's Fig. 5 (needs matplotlib)")
    p.add_argument("--max-sim-s", type=float, default=None, metavar="S",
                   help="give up after this much sim time (default: 4x the straight-line "
                   "time plus 300 s)")
    p.set_defaults(func=main)
    return p


def main(args: argparse.Namespace) -> int:
    import asyncio

    real = args.autopilot == "real"
    if args.speedup is None:
        args.speedup = REAL_SPEEDUP if real else 0.0
    if not math.isfinite(args.speedup) or args.speedup < 0:
        raise ConfigError("<cli>", "--speedup", f"expected a number >= 0, got {args.speedup}")
    if args.sitl is not None and not real:
        raise ConfigError("<cli>", "--sitl", "only with --autopilot real")
    start_boat = _start_boat(args) if real else None
    if args.max_sim_s is not None and not (args.max_sim_s > 0 and math.isfinite(args.max_sim_s)):
        raise ConfigError("<cli>", "--max-sim-s", f"expected a number > 0, got {args.max_sim_s}")
    if args.plot is not None:
        require_matplotlib("--plot")
    scenario = load_scenario(args.scenario)
    session = prepare(args, mission_path=args.scenario, name=f"replay-{scenario.name}",
                      connect=None)
    if session.backend == "mavsdk" and args.speedup == 0 and not real:
        # MAVSDK answers commands from its own threads: a mock racing at full speed outruns
        # them (measured: a DO_SET_MODE took 50 s of sim time). 20x keeps them in step.
        print(f"usv-guidance replay: --backend mavsdk runs the mock at {_MAVSDK_SPEEDUP:g}x, "
              "not as fast as possible", file=sys.stderr)
        args.speedup = _MAVSDK_SPEEDUP
    if real:  # a SITL that is there but will not start: its error and output, exit 1
        result = asyncio.run(replay_real_session(
            session, scenario, sitl=start_boat, speedup=args.speedup,
            max_sim_s=args.max_sim_s, on_record=print_record, guard=stop_on_signals))
    else:
        result = asyncio.run(replay_session(session, scenario, speedup=args.speedup,
                                            max_sim_s=args.max_sim_s, on_record=print_record,
                                            guard=stop_on_signals))
    if args.json is not None:
        write_atomic(args.json, lambda f: json.dump(result, f, indent=1))
    if args.events is not None:
        write_atomic(args.events, lambda f: f.writelines(
            json.dumps(e) + "\n" for e in result["events"]))
    if args.plot is not None:
        from .figures import plot_run

        run_result = _as_run_result(result)
        cfg = session.planner_config
        write_atomic(args.plot, lambda f: plot_run(run_result, scenario, cfg, f), binary=True)
    print(_summary(result))
    sys.stdout.flush()
    return 0 if result["reached"] else 1


_MAVSDK_SPEEDUP = 20.0


def _start_boat(args: argparse.Namespace) -> Path:
    """The real SITL's launcher, checked before anything starts (bad input: exit 2)."""
    if args.speedup == 0 or args.speedup > 1000:
        raise ConfigError("<cli>", "--speedup", "the real SITL needs a number in (0, 1000], "
                          f"got {args.speedup:g}")
    try:
        return find_start_boat(args.sitl)
    except ArduPilotSitlError as exc:
        raise ConfigError("<cli>", "--sitl", str(exc)) from None


def _as_run_result(r: dict[str, Any]) -> Any:
    from ..planner.kinematic import RunResult

    events = tuple(
        EscapeEvent(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in e.items()
                       if k in EscapeEvent.__dataclass_fields__})
        for e in r["events"]
    )
    path = np.array(r["path"], dtype=float).reshape(-1, 2)
    sm = r["smoothness"]
    return RunResult(r["planner"], r["reached"], path, (), events, len(path), r["legs_reached"],
                     r["final_error"], r["path_length"], r["collisions"],
                     sm["heading_change_sum_deg"], sm["heading_change_max_deg"], r["wall_s"])


def _summary(r: dict[str, Any]) -> str:
    return (
        f"{r['scenario']}: {r['planner']} over MAVLink ({r['backend']}) "
        f"{'reached' if r['reached'] else 'did NOT reach'} the goal "
        f"({r['legs_reached']}/{r['legs']} legs, service: {r['service_outcome']}), truth path "
        f"{r['path_length']:.1f} m, final error {r['final_error']:.2f} m, {r['collisions']} "
        f"collisions, {r['traps']} traps, {r['escapes']} escapes, {r['setpoints_sent']} "
        f"setpoints, {r['duration_s']:.0f} s sim in {r['wall_s']:.1f} s wall; "
        f"log {r['log']['events']}"
    )
