"""The built-in mock SITL: a MAVLink boat that behaves like ArduPilot Rover (motorboat).

* :class:`~usv_guidance.sim.autopilot.Autopilot` — the sans-I/O emulated Rover + boat.
* :class:`~usv_guidance.sim.server.MockSitl` — the same over real sockets, in a thread.
* :class:`~usv_guidance.sim.config.SimConfig` — the ``sim:`` config section.

Nothing here shares state with the guidance service: the service only ever sees the mock
through MAVLink on a socket, exactly as it would see a real autopilot.
"""

from .autopilot import DT_US, MODE_NAMES, MODE_NUMBERS, Autopilot
from .config import SimConfig
from .server import MockSitl, build_autopilot
from .truth import Collision, TruthRecorder, TruthSample

__all__ = ["Autopilot", "MockSitl", "SimConfig", "build_autopilot", "DT_US", "MODE_NAMES",
           "MODE_NUMBERS", "TruthRecorder", "TruthSample", "Collision"]
