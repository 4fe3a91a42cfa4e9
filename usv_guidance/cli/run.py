"""``usv-guidance run``: the long-running guidance service beside an autopilot.

With ``--mission M.yaml`` it flies that mission once the operator has the boat in GUIDED and
armed. Without one (and with ``service.start_on_guided``, the default) it waits for the operator
to select GUIDED, downloads the autopilot's mission (and fence) and flies it; then waits for the
next GUIDED. SIGINT/SIGTERM: stop streaming, HOLD (``service.exit_action``), flush the logs,
exit 0. Exit 1 when the link or the autopilot fails, 2 on bad input.
"""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path

from ..errors import ConfigError
from ._session import add_common_arguments, fly, prepare, print_record

__all__ = ["register", "main"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "run",
        help="run the guidance service beside an autopilot (long-running)",
        description="Connect to the autopilot, stream planner setpoints while it is GUIDED and "
        "armed, log every escape. Exit 0 on SIGINT/SIGTERM or a finished mission, 1 on a link "
        "or autopilot failure, 2 on bad input.",
    )
    add_common_arguments(p)
    p.add_argument("--mission", type=Path, default=None, metavar="M.yaml",
                   help="mission file (scenario format .yaml, QGroundControl .plan or "
                   ".waypoints); default: the autopilot's mission")
    p.add_argument("--assist", action="store_true",
                   help="AUTO-assist: leave the boat in AUTO on the autopilot's mission, steer "
                   "only where the track ahead is blocked, hand back to AUTO")
    p.set_defaults(func=main)
    return p


def main(args: argparse.Namespace) -> int:
    name = f"run-{args.mission.stem}" if args.mission is not None else "run"
    session = prepare(args, mission_path=args.mission, name=name, connect=args.connect)
    assert session.endpoint is not None
    if args.assist and args.mission is not None:
        raise ConfigError("<cli>", "--assist", "assists the autopilot's mission: no --mission")
    if args.mission is None and not args.assist and not session.config.service.start_on_guided:
        raise ConfigError(session.config.source, "service.start_on_guided",
                          "is false and no --mission was given: nothing to fly")
    report, paths = asyncio.run(fly(session, one_shot=False, assist=args.assist,
                                    on_record=print_record))
    print(f"run: {report.outcome} ({report.reason}), {report.legs_reached}/{report.legs} legs, "
          f"{report.setpoints_sent} setpoints; log {paths.events}")
    return 0 if report.outcome in ("reached", "stopped") else 1
