"""The built-in mock SITL: a MAVLink boat that behaves like ArduPilot Rover (motorboat).

* :class:`~usv_guidance.sim.autopilot.Autopilot` — the sans-I/O emulated Rover + boat.
* :class:`~usv_guidance.sim.server.MockSitl` — the same over real sockets, in a thread.
* :class:`~usv_guidance.sim.config.SimConfig` — the ``sim:`` config section.

Nothing here shares state with the guidance service: the service only ever sees the mock
through MAVLink on a socket, exactly as it would see a real autopilot.

Names are imported on first use, so loading the config (``usv_guidance.sim.config``) does not
pull in pymavlink or asyncio.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["Autopilot", "MockSitl", "SimConfig", "build_autopilot", "DT_US", "MODE_NAMES",
           "MODE_NUMBERS", "TruthRecorder", "TruthSample", "Collision"]

_WHERE = {"Autopilot": "autopilot", "DT_US": "autopilot", "MODE_NAMES": "modes",
          "MODE_NUMBERS": "modes", "MockSitl": "server", "build_autopilot": "server",
          "SimConfig": "config", "TruthRecorder": "truth", "TruthSample": "truth",
          "Collision": "truth"}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{module}", __name__), name)


def __dir__() -> list[str]:
    return sorted(__all__)
