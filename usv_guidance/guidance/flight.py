"""What a flight is written against: :class:`FlightContext`.

A flight is one coroutine that flies the boat to an end: a GUIDED mission
(:mod:`.mission_flight`), AUTO-assist (:mod:`.assisting`), and the next one (station keeping)
as a new module beside them. It runs on a :class:`~.connection.Connection`, which implements
this Protocol: the link and its loops, the supervisor (the only writer of the outcome), the
records and the report. A flight only reads the state, feeds the supervisor, commands modes,
waits, records and steers through the planner seam; it never touches the connection's loops.

A flight ends when it returns (the supervisor has ended the mission), raises a package error
(it failed), or is cancelled because the connection ends (a stop request, a failed loop).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any, Protocol

import numpy as np

from ..errors import CommandRejected
from ..planner.fence import Fence
from ..planner.interface import Planner, PlannerStep
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
from ..scenario.enc import DepthRules
from . import supervisor as sv
from .backends.base import Setpoint, VehicleBackend
from .report import RunReport
from .service_config import ServiceConfig
from .vehicle import Clock, VehicleState

__all__ = ["FlightContext", "OnChange", "Stopped"]

# Called by the receive loop with the names of what changed, before any further setpoint.
OnChange = Callable[[frozenset[str], VehicleState], None]


class Stopped(Exception):
    """A wait ended because the connection is ending (request_stop, a failed loop)."""


class FlightContext(Protocol):
    """The connection as a flight sees it (see the module docstring). Limits are seconds of
    :attr:`clock`, ``None`` for no limit (:mod:`.deadline`)."""

    config: ServiceConfig
    backend: VehicleBackend  # its commands (arm, download_mission, set_current, set_speed...)
    clock: Clock
    report: RunReport  # a flight sets legs, legs_reached, assist; never the outcome
    supervisor: sv.Supervisor  # read its phase; feed it with feed()
    planner_name: str  # the planner new_planner() makes
    depth: DepthRules | None  # the boat's draft against ENC charts (the config's boat section)

    @property
    def state(self) -> VehicleState: ...

    @property
    def streaming(self) -> bool:
        """Whether setpoints may go out now (every safety rule holds)."""
        ...

    @property
    def obstacles(self) -> Obstacles: ...

    @property
    def fence(self) -> Fence:
        """The geofence setpoints are kept inside (the autopilot's, and the config's)."""
        ...

    @property
    def speed_cmd(self) -> float:
        """The speed the autopilot was last told (cruise until a DO_CHANGE_SPEED is taken)."""
        ...

    # ------------------------------------------------------------------ records, the GCS
    def record(self, record_type: str, /, **fields: Any) -> None: ...

    def say(self, text: str, severity: int = ...) -> None:
        """A STATUSTEXT to the GCS (if ``statustext`` is on)."""
        ...

    def watch(self, on_change: OnChange) -> AbstractContextManager[None]:
        """``with ctx.watch(f):`` ``f`` hears every state change, after the supervisor."""
        ...

    # ------------------------------------------------------------------ the supervisor
    async def feed(self, inp: sv.Input) -> None:
        """Feed the supervisor and carry out its actions (mode commands included)."""
        ...

    async def command_mode(self, mode: int, why: sv.Why) -> CommandRejected | None:
        """Command ``mode`` (the supervisor knows it is ours); the refusal, or None."""
        ...

    def started(self) -> None:
        """The mission starts now (its duration counts from here)."""
        ...

    def elapsed(self) -> float:
        """Clock seconds since :meth:`started` (0 before)."""
        ...

    # ------------------------------------------------------------------ waiting
    async def wait_for(self, ready: Callable[[VehicleState], bool], timeout_s: float | None,
                       what: str) -> None:
        """Until ``ready(state)``; CommandRejected("wait", "TIMEOUT", what) after
        ``timeout_s``; :class:`Stopped` when the connection ends."""
        ...

    async def until(self, ready: Callable[[VehicleState], bool], timeout_s: float | None
                    ) -> bool:
        """:meth:`wait_for` that returns False at the timeout."""
        ...

    def skip_positions(self) -> None:
        """Forget positions not waited for yet: the next :meth:`next_position` waits."""
        ...

    async def next_position(self, timeout_s: float | None = None) -> None:
        """Until a position not waited for yet (at once if one came), the end of the
        mission or connection, or ``timeout_s``."""
        ...

    # ------------------------------------------------------------------ the autopilot
    async def link_up(self) -> None:
        """Once per connection: heartbeat, telemetry, a first position."""
        ...

    def boot_limit(self) -> float | None:
        """How long a just-booted autopilot may take to get ready."""
        ...

    async def origin(self) -> tuple[float, float]:
        """The autopilot's EKF origin, waited for (the frame of every local setpoint)."""
        ...

    async def download_fence(self) -> Fence: ...

    def set_map(self, obstacles: Obstacles, fence: Fence) -> None:
        """What the flight steers around: ``obstacles``, and setpoints kept inside ``fence``
        (with the config's own geofence)."""
        ...

    # ------------------------------------------------------------------ steering
    def new_planner(self, planner_config: PlannerConfig, goal: np.ndarray, *,
                    avoid_traffic: bool = False) -> Planner:
        """The service's planner on :attr:`obstacles` toward ``goal`` (ConfigError when the
        config cannot make one); ``avoid_traffic``: wrapped in the rules of the road."""
        ...

    async def plan_step(self, planner: Planner, s: VehicleState, goal: np.ndarray, leg: int,
                        planner_config: PlannerConfig) -> PlannerStep:
        """One planner step from ``s``: its events recorded, its setpoint streamed."""
        ...

    def set_target(self, sp: Setpoint | None) -> None: ...

    def forget_speed(self) -> None:
        """The autopilot forgot our speed (a new GUIDED starts at its default)."""
        ...

