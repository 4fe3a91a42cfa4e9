"""``usv-guidance mission start``: fly one mission from the command line, then exit;
``usv-guidance mission assist``: AUTO-assist the autopilot's current mission to its end.

``--set-guided`` switches the autopilot to GUIDED and ``--arm`` arms it; without them the
operator does both (the command waits, bounded by ``service.ready_timeout_s`` when set). Exit 0
with a summary once every leg is reached (the boat is left in its ``end_action``: LOITER by
default), 1 on failure (a pilot took over, the link or a command failed, stopped by a signal), 2
on bad input.
"""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path

from ..scenario import load_mission
from ._session import add_common_arguments, fly, prepare, print_record

__all__ = ["register", "main", "assist_main"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("mission", help="one-shot missions (mission start M.yaml)")
    sub = p.add_subparsers(dest="mission_command", metavar="ACTION", required=True)
    s = sub.add_parser(
        "start",
        help="fly a mission file to its end, then exit",
        description="Fly M.yaml (scenario format: goal/goals, obstacles) with the guidance "
        "service and exit: 0 reached, 1 not (failed, or stopped by a signal), 2 bad input.",
    )
    s.add_argument("mission", type=Path, metavar="M.yaml",
                   help="mission file: scenario format .yaml, QGroundControl .plan or .waypoints")
    add_common_arguments(s)
    s.add_argument("--arm", action="store_true", help="arm the autopilot first")
    s.add_argument("--set-guided", action="store_true", help="switch the autopilot to GUIDED")
    s.set_defaults(func=main)
    a = sub.add_parser(
        "assist",
        help="AUTO-assist the autopilot's current mission to its last item, then exit",
        description="Leave the boat in AUTO on the autopilot's mission and steer only where "
        "the track ahead passes too close to an obstacle (the autopilot's fence exclusions, "
        "and those of --obstacles files), then hand back to AUTO at the right item. Exit 0 "
        "once the mission's last item is reached, 1 on failure or a pilot's mode change, 2 on "
        "bad input.",
    )
    add_common_arguments(a)
    a.add_argument("--obstacles", type=Path, nargs="+", default=[], metavar="FILE",
                   help="scenario or mission files whose obstacles to avoid (start and goals "
                   "ignored)")
    a.add_argument("--arm", action="store_true", help="arm the autopilot first")
    a.add_argument("--auto", action="store_true", help="select AUTO")
    a.set_defaults(func=assist_main)
    return p


def assist_main(args: argparse.Namespace) -> int:
    for f in args.obstacles:  # every file checked before anything connects
        load_mission(f)
    session = prepare(args, mission_path=None, name="mission-assist", connect=args.connect)
    report, paths = asyncio.run(fly(session, one_shot=True, arm=args.arm, auto=args.auto,
                                    assist_obstacles=list(args.obstacles),
                                    on_record=print_record))
    a = report.assist
    total, guided = a.get("duration_s", 0.0), a.get("guided_s", 0.0)
    print(f"mission assist: {report.outcome} ({report.reason}), "
          f"{a.get('takeovers', 0)} takeover(s), {a.get('handbacks', 0)} handback(s), "
          f"{total - guided:.0f} s in AUTO, {guided:.0f} s in GUIDED "
          f"({100 * a.get('guided_share', 0.0):.0f}% of {total:.0f} s); "
          f"log {paths.events if paths else '-'}")
    return 0 if report.reached else 1


def main(args: argparse.Namespace) -> int:
    session = prepare(args, mission_path=args.mission, name=f"mission-{args.mission.stem}",
                      connect=args.connect)
    assert session.endpoint is not None
    report, paths = asyncio.run(fly(session, one_shot=True,
                                    set_guided=args.set_guided, arm=args.arm,
                                    on_record=print_record))
    print(f"mission {args.mission.stem}: {report.outcome} ({report.reason}), "
          f"{report.legs_reached}/{report.legs} legs, {report.traps} traps, "
          f"{report.escapes} escapes, "
          f"{report.setpoints_sent} setpoints, {report.duration_s:.0f} s; log {paths.events}")
    return 0 if report.reached else 1
