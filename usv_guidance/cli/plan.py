"""``usv-guidance plan``: the paper's offline kinematic simulation of one scenario.

Exit status 0 when the (last) goal is reached, 1 when it is not, 2 on bad input. Every output
file is written to a temporary file beside it and renamed, so none is ever half-written.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..api import plan
from ..config import load_config
from ..planner.factory import PLANNERS
from ..planner.kinematic import RunResult
from ..scenario import load_chart_layers, load_scenario
from ..schema import replace_nested
from ._flags import require_matplotlib, write_atomic

__all__ = ["register", "main"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "plan",
        help="plan a scenario offline (the paper's kinematic simulation)",
        description="Run a planner on SCENARIO.yaml offline: q <- q + step * F/|F| until the "
        "goal tolerance is met or the step budget runs out. A scenario's vessels move in time "
        "with the boat and are avoided by the rules of the road (the config's colregs section). "
        "Exit 0 reached, 1 not, 2 bad input.",
    )
    p.add_argument("scenario", type=Path, help="scenario file (YAML)")
    p.add_argument("--planner", choices=PLANNERS, default="improved", help="default: improved")
    p.add_argument("--config", type=Path, default=None, help="config file (default: packaged)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the PSO/SA (default 0)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the result")
    p.add_argument("--events", type=Path, default=None, metavar="OUT.jsonl",
                   help="write the escape and encounter events, one JSON object a line")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png",
                   help="draw the path like the paper's Fig. 5 (needs matplotlib)")
    p.set_defaults(func=main)
    return p


def main(args: argparse.Namespace) -> int:
    if args.plot is not None:
        require_matplotlib("--plot")
    config = load_config(args.config)
    scenario = load_scenario(args.scenario, depth=config.boat)
    result = plan(scenario, args.planner, config, seed=args.seed)
    if args.json is not None:
        write_atomic(args.json, lambda f: json.dump(result.to_dict(), f, indent=1))
    if args.events is not None:
        write_atomic(args.events, lambda f: f.writelines(
            json.dumps(e.to_dict()) + "\n" for e in result.events))
    if args.plot is not None:
        from .figures import plot_run

        planner_cfg = replace_nested(config.planner, scenario.planner_overrides,
                                     source=scenario.source, key="planner")
        layers = load_chart_layers(args.scenario, config.boat)
        write_atomic(args.plot, lambda f: plot_run(result, scenario, planner_cfg, f, layers),
                      binary=True)
    print(_summary(scenario.name, result))
    return 0 if result.reached else 1


def _summary(name: str, r: RunResult) -> str:
    traps = sum(e.kind == "trap_detected" for e in r.events)
    traffic = getattr(r, "traffic", None)
    among = ""
    if traffic is not None:
        near = traffic.closest()
        among = (f", {sum(e.kind == 'encounter' for e in r.events)} encounter records, "
                 f"{len(traffic.collisions())} vessel collisions, closest vessel "
                 f"{min(near.values()):.1f} m")
    return (
        f"{name}: {r.planner} {'reached' if r.reached else 'did NOT reach'} the goal in "
        f"{r.steps} steps, path {r.path_length:.1f} m, final error {r.final_error:.2f} m, "
        f"{r.collisions} collisions, {traps} traps, {r.escapes} escapes, heading change "
        f"sum {r.heading_change_sum_deg:.0f} deg / max {r.heading_change_max_deg:.1f} deg"
        f"{among}, {r.compute_s * 1e3:.0f} ms"
    )
