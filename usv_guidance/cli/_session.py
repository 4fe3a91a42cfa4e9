"""What ``run``, ``mission start`` and ``replay`` share: set up one guidance session and fly it.

Everything the user gave is validated first (config, mission, connection string, signing key,
planner); only then are the run's log files created, so bad input leaves nothing behind.
SIGINT/SIGTERM ask the service to stop gracefully (HOLD, flush, exit 0); a second signal
cancels it outright.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..api.companion import BACKENDS, Companion, Session, session
from ..guidance.events import RunPaths
from ..guidance.service import GuidanceService, RunReport
from ..planner.factory import PLANNERS
from ._flags import flags
from .console import describe

__all__ = ["add_common_arguments", "prepare", "fly", "print_record", "stop_on_signals"]


def add_common_arguments(p: argparse.ArgumentParser, *, connect: bool = True) -> None:
    p.add_argument("--config", type=Path, default=_env_path("USV_GUIDANCE_CONFIG"),
                   help="config file (default: $USV_GUIDANCE_CONFIG if set, else packaged)")
    if connect:
        p.add_argument("--connect", required=True, metavar="URL",
                       help="autopilot link: udpin:0.0.0.0:14551, tcp:127.0.0.1:5760, "
                       "/dev/ttyUSB0,57600 ...")
    p.add_argument("--backend", choices=BACKENDS, default="pymavlink",
                   help="MAVLink stack: pymavlink (default) = this package's own codec over "
                   "pymavlink's dialect and parser, with .tlog and signing; mavsdk = MAVSDK 4.x "
                   "(the mavsdk extra; no .tlog, no signing)")
    p.add_argument("--planner", choices=PLANNERS, default=None,
                   help="planner (default: the config's service.planner)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the planner (default 0)")
    p.add_argument("--log-dir", type=Path,
                   default=_env_path("USV_GUIDANCE_LOG_DIR") or Path("logs"), metavar="DIR",
                   help="where the per-run .tlog and .events.jsonl go (default "
                   "$USV_GUIDANCE_LOG_DIR if set, else ./logs)")


def _env_path(name: str) -> Path | None:
    """A default from the environment (the systemd unit of ``install-service`` sets these)."""
    value = os.environ.get(name, "").strip()
    return Path(value).expanduser() if value else None


def prepare(args: argparse.Namespace, *, mission_path: Path | None, name: str,
            connect: str | None) -> Session:
    """Validate every input; raises ConfigError (exit 2) before anything is written."""
    with flags(_FLAGS):
        return session(args.config, connect=connect, mission=mission_path,
                       planner=args.planner, backend=args.backend, seed=args.seed,
                       log_dir=args.log_dir, name=name)


# session()'s parameters -> the options of add_common_arguments
_FLAGS = {"connect": "--connect", "backend": "--backend", "planner": "--planner",
          "log_dir": "--log-dir"}


async def fly(
    sess: Session,
    *,
    one_shot: bool,
    set_guided: bool = False,
    arm: bool = False,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    assist: bool = False,
    assist_obstacles: list[Path] | None = None,
    auto: bool = False,
) -> tuple[RunReport, RunPaths | None]:
    """Fly the session as the ``run`` / ``mission start`` / ``mission assist`` commands do,
    signals handled. ``assist_obstacles`` (a list, maybe empty): one assisted mission."""
    async with Companion(sess, one_shot=one_shot, set_guided=set_guided, arm=arm,
                         on_record=on_record) as boat:
        assert boat.service is not None
        with stop_on_signals(boat.service):
            if assist_obstacles is not None:
                report = await boat.assist(assist_obstacles, arm=arm, auto=auto)
            else:
                report = await boat.run(assist=assist)
        return report, boat.paths


@contextlib.contextmanager
def stop_on_signals(svc: GuidanceService) -> Iterator[None]:
    """SIGINT/SIGTERM: first a graceful stop, then a hard cancel of the running task."""
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    seen: list[int] = []

    def handler(signum: int) -> None:
        seen.append(signum)
        if len(seen) == 1:
            svc.request_stop(signal.Signals(signum).name)
        elif task is not None:
            task.cancel()

    installed = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, handler, sig)
            installed.append(sig)
        except (NotImplementedError, RuntimeError, ValueError):  # not the main thread
            pass
    try:
        yield
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)


def print_record(rec: dict[str, Any]) -> None:
    """One readable line on stdout per event worth a person's eye (:mod:`.console`)."""
    line = describe(rec)
    if line is not None:
        print(line, flush=True)
