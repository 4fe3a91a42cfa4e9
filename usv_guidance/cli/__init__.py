"""The ``usv-guidance`` command line: one sub-command per job.

Each sub-command lives in ``usv_guidance/cli/<name>.py`` and exposes
``register(subparsers) -> argparse.ArgumentParser`` whose parser sets ``func(args) -> int``.
This module owns logging and the error policy: a :class:`UsvGuidanceError` (bad input, a link
that cannot open, a refused command) becomes one line on stderr and exit status 2 (input) or 1,
never a traceback. The library names its own parameters in a ConfigError; a command rewords
those as its flags with :func:`usv_guidance.cli._flags.flags`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import ConfigError, UsvGuidanceError

__all__ = ["main", "build_parser"]

# Order is the order in --help.
_COMMANDS = ("plan", "sim", "replay", "run", "mission", "plot", "bench", "install-service")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="usv-guidance",
        description=(
            "Guidance for unmanned surface vessels: an improved artificial potential field "
            "with PSO virtual-target escape, flown over MAVLink beside ArduPilot Rover."
        ),
    )
    parser.add_argument("--version", action="version", version=f"usv-guidance {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _COMMANDS:
        importlib.import_module(f".{name.replace('-', '_')}", __package__).register(sub)
    return parser


def _verbosity(argv: Sequence[str]) -> tuple[list[str], int]:
    """``-v`` / ``-vv`` / ``--verbose`` anywhere on the command line (before a ``--``), taken
    out and counted, so ``usv-guidance run --connect X -v`` works as ``-v run ...`` does."""
    rest: list[str] = []
    count = 0
    tail = False
    for a in argv:
        if not tail and a == "--verbose":
            count += 1
        elif not tail and len(a) > 1 and a[0] == "-" and set(a[1:]) == {"v"}:
            count += len(a) - 1
        else:
            tail = tail or a == "--"
            rest.append(a)
    return rest, count


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    rest, verbose = _verbosity(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(rest)
    level = logging.WARNING - 10 * min(args.verbose + verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"usv-guidance {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except UsvGuidanceError as exc:
        print(f"usv-guidance {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130

