"""The guidance service: a connection to one autopilot and the flights flown on it.

``GuidanceService(config, planner_config, backend, mission=..., ...)`` is a long-lived
connection to one autopilot::

    async with GuidanceService(cfg, planner_cfg, backend) as svc:   # the loops start
        report = await svc.fly(mission, arm=False, set_guided=False)  # one mission
        async for ev in svc.events(): ...                             # typed records

``await svc.run()`` is what the commands run: connect, fly the given mission (or, with
``start_on_guided``, the autopilot's, each time the operator selects GUIDED), close; it
returns the :class:`RunReport` of the whole run.

This class is a thin front. The parts:

* :mod:`.connection`: the link's loops (receive, heartbeat, setpoint, speed, events) in one
  TaskGroup, the supervisor, the records and the report;
* :mod:`.flight`: :class:`~.flight.FlightContext`, what a flight is written against;
* the flights, peers on that interface: :mod:`.mission_flight` (a GUIDED mission: link-up,
  the mission moved into the autopilot's frame, the fence, GUIDED + armed, one planner step
  per ``step_m`` travelled) and :mod:`.assisting` (AUTO-assist); :mod:`.startup` holds the
  GUIDED and arming retries they share, :mod:`.deadline` the limits (``None``: no limit).

The safety rules (an operator's, not the planner's) are :mod:`.supervisor`'s, a pure state
machine the connection only feeds and obeys, and the only writer of a run's outcome;
setpoints are shaped by :mod:`.setpoint`. In short: setpoints go out only while the boat is
GUIDED and armed with fresh telemetry; a pilot's mode change stops the stream at once and is
never undone unless ``resume_on_guided``; stale telemetry stops it and commands HOLD; a reboot
or a disarm the service did not command ends the mission; :meth:`GuidanceService.request_stop`
(SIGINT/SIGTERM in the commands) stops streaming, applies ``exit_action`` if the boat was
being flown, flushes the logs.

Time: every rate and timeout uses the injected clock. With ``clock: autopilot`` it follows the
autopilot's ``time_boot_ms`` (:class:`~usv_guidance.guidance.vehicle.AutopilotClock`), so a
mock SITL running at ``--speedup 0`` gets setpoints at the configured rate in *its* time and
staleness is judged in its time, while a silent link still times out in wall time.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable, Sequence
from typing import Any

import numpy as np

from ..errors import UsvGuidanceError
from ..planner.interface import Planner, PlannerStep
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
from ..planner.traffic.colregs import ColregsConfig
from ..scenario.enc import DepthRules
from ..scenario.mission import Mission
from . import supervisor as sv
from .ais_avoidance import Traffic
from .assist import AssistRules
from .assisting import assist_mission
from .backends.base import VehicleBackend
from .connection import Connection
from .events import Event, EventLog
from .flight import Stopped
from .mission_flight import autopilot_mission, fly_mission
from .report import LoopTimings, RunReport
from .service_config import ServiceConfig
from .setpoint import safe_carrot
from .vehicle import Clock, RoverMode, VehicleState

__all__ = ["ServiceConfig", "GuidanceService", "RunReport", "LoopTimings", "Event", "safe_carrot"]


class GuidanceService:
    """See the module docstring."""

    def __init__(
        self,
        config: ServiceConfig,
        planner_config: PlannerConfig,
        backend: VehicleBackend,
        *,
        mission: Mission | None = None,
        planner_name: str | None = None,
        seed: int = 0,
        events: EventLog | None = None,
        one_shot: bool = True,
        set_guided: bool = False,
        arm: bool = False,
        on_record: Callable[[dict[str, Any]], None] | None = None,
        colregs: ColregsConfig | None = None,
        depth: DepthRules | None = None,
    ) -> None:
        self.connection = Connection(
            config, planner_config, backend, planner_name=planner_name or config.planner,
            seed=seed, events=events, on_record=on_record, colregs=colregs, depth=depth)
        self.mission = mission
        self.one_shot = one_shot
        self.set_guided = set_guided
        self.arm = arm

    # ------------------------------------------------------------------ the connection's
    @property
    def config(self) -> ServiceConfig:
        return self.connection.config

    @property
    def planner_config(self) -> PlannerConfig:
        return self.connection.planner_config

    @property
    def backend(self) -> VehicleBackend:
        return self.connection.backend

    @property
    def clock(self) -> Clock:
        return self.connection.clock

    @property
    def report(self) -> RunReport:
        return self.connection.report

    @property
    def timings(self) -> LoopTimings:
        return self.connection.timings

    @property
    def supervisor(self) -> sv.Supervisor:
        return self.connection.supervisor

    @property
    def traffic(self) -> Traffic:
        return self.connection.traffic

    @property
    def streaming(self) -> bool:
        """True while setpoints may be sent (every safety rule holds)."""
        return self.connection.streaming

    def request_stop(self, reason: str = "stop requested") -> None:
        """Finish gracefully: the mission being flown ends with the exit action, then the
        connection closes (safe from a signal handler)."""
        self.connection.request_stop(reason)

    def events(self) -> AsyncIterator[Event]:
        """Every record from now on as an :class:`~usv_guidance.guidance.events.Event`, until
        the connection closes (``async for ev in svc.events()``)."""
        return self.connection.events()

    async def plan_step(self, planner: Planner, s: VehicleState, goal: np.ndarray, leg: int,
                        pcfg: PlannerConfig) -> PlannerStep:
        """One planner tick (:meth:`.connection.Connection.plan_step`)."""
        return await self.connection.plan_step(planner, s, goal, leg, pcfg)

    # ------------------------------------------------------------------ lifetime
    async def __aenter__(self) -> GuidanceService:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def connect(self) -> None:
        """Start the receive, heartbeat, setpoint, speed and event loops (idempotent)."""
        await self.connection.connect()

    async def close(self) -> None:
        """Stop producing setpoints, apply the exit action, flush records, stop the loops."""
        await self.connection.close()

    # ------------------------------------------------------------------ flights
    async def fly(self, mission: Mission, *, arm: bool = False, set_guided: bool = False,
                  planner_config: PlannerConfig | None = None) -> RunReport:
        """Fly ``mission`` to its end; its :class:`RunReport` (outcome "reached", "aborted",
        "stopped" or "failed"). ``set_guided``/``arm``: select GUIDED / arm first (else wait,
        up to ``ready_timeout_s``, for the operator to). ``planner_config``: this mission's
        planner section (default: the service's), e.g. with the mission's own overrides."""
        if not self.connection.connected:
            raise RuntimeError("GuidanceService.fly: connect first (async with the service)")
        return await self.connection.fly(fly_mission(
            self.connection, mission, arm=arm, set_guided=set_guided,
            planner_config=self.connection.planner_config_or_own(planner_config)))

    async def assist(self, *, obstacles: Obstacles | Sequence[Mission] | None = None,
                     arm: bool = False, auto: bool = False,
                     planner_config: PlannerConfig | None = None) -> RunReport:
        """AUTO-assist the autopilot's current mission to its end (:mod:`.assisting`):
        ``obstacles`` beside the autopilot's fence (missions: theirs, moved into the EKF's
        frame); ``arm``/``auto``: arm / select AUTO first
        (else wait for the operator). Outcome "reached" at the mission's last item, "aborted"
        when a pilot changed the mode; the figures in ``report.assist``."""
        if not self.connection.connected:
            raise RuntimeError("GuidanceService.assist: connect first")
        return await self.connection.fly(assist_mission(
            self.connection, rules=AssistRules.from_config(self.config),
            obstacles=obstacles if obstacles is not None else Obstacles(), arm=arm, auto=auto,
            planner_config=self.connection.planner_config_or_own(planner_config)))

    async def run(self, *, assist: bool = False,
                  obstacles: Obstacles | Sequence[Mission] | None = None) -> RunReport:
        """Connect, fly (see the module docstring), close; the report of the whole run.
        ``assist``: AUTO-assist the autopilot's mission instead, each time the operator
        selects AUTO (once when ``one_shot``), with ``obstacles`` beside its fence."""
        async with self:
            try:
                await (self._assisted(obstacles) if assist else self._missions())
            except Stopped:
                pass
            except UsvGuidanceError as exc:
                self.connection.fail(str(exc))
        return self.report

    async def _missions(self) -> None:
        """What run() flies: the given mission, or the autopilot's on each GUIDED."""
        conn = self.connection
        while True:
            mission = self.mission
            if mission is None:
                mission = await autopilot_mission(conn)
            await self.fly(mission, arm=self.arm, set_guided=self.set_guided)
            if self.one_shot or not self.config.start_on_guided or conn.done:
                conn.finish()
                return
            # Long-running: the next mission comes from the autopilot, on the next GUIDED.
            await conn.wait_for(lambda s: not s.guided, None, "")
            self.mission = None

    async def _assisted(self, obstacles: Obstacles | Sequence[Mission] | None) -> None:
        """What run(assist=True) does: assist each mission the operator starts in AUTO."""
        conn = self.connection
        while True:
            await self.assist(obstacles=obstacles, arm=self.arm)
            if self.one_shot or conn.done:
                conn.finish()
                return
            await conn.wait_for(lambda s: s.mode != RoverMode.AUTO, None, "")
