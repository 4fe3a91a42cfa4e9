"""The connection to one autopilot: the link's loops, the supervisor, the records, the report.

:class:`Connection` implements :class:`~.flight.FlightContext`, what every flight is written
against, and runs one flight at a time (:meth:`Connection.fly`). Its loops run in one
:class:`asyncio.TaskGroup` from :meth:`~Connection.connect` to :meth:`~Connection.close`:

* ``usv-guidance.receive``: the backend's receive loop (telemetry into the vehicle tracker;
  every change is fed to the supervisor at once, before any further setpoint);
* ``usv-guidance.heartbeat``: HEARTBEAT at ``heartbeat_rate_hz`` as MAV_TYPE_ONBOARD_CONTROLLER;
* ``usv-guidance.setpoint``: at ``setpoint_rate_hz`` a supervisor tick (staleness), then the
  current setpoint while the rules allow;
* ``usv-guidance.speed``: sends the speed the planner wants (DO_CHANGE_SPEED), so a command
  waiting on a lossy link never holds up planning;
* ``usv-guidance.events``: writes records (escape events, mode changes, staleness, legs) to the
  JSON Lines log; escapes also go to the GCS as STATUSTEXT (+ NAMED_VALUE_FLOAT ``ENCL``).

A loop that fails ends the connection as failed (a package error is the link's or the
autopilot's; anything else is a bug, logged). The outcome is the supervisor's alone: this
module carries out its :class:`~.supervisor.EndMission` and :class:`~.supervisor.Outcome`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator, Awaitable, Callable, Coroutine, Iterable, Iterator
from typing import Any, Literal

import numpy as np

from ..errors import CommandRejected, ConfigError, UsvGuidanceError
from ..planner.factory import make_planner
from ..planner.fence import Fence
from ..planner.interface import Planner, PlannerStep
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
from ..planner.traffic.colregs import ColregsConfig
from ..scenario.enc import DepthRules
from ..scenario.mission import fence_from_items
from . import supervisor as sv
from .ais_avoidance import Traffic
from .backends.base import Setpoint, VehicleBackend
from .deadline import Deadline, limit, within
from .events import Event, EventLog
from .flight import OnChange, Stopped
from .notices import Notices
from .readiness import readiness
from .records import Recorder
from .report import LoopTimings, RunReport
from .service_config import ServiceConfig
from .setpoint import geofence, make_setpoint, pace
from .vehicle import Clock, VehicleState

__all__ = ["Connection"]

log = logging.getLogger(__name__)

# While the EKF origin is awaited, GPS_GLOBAL_ORIGIN is asked for again this often (s).
_ORIGIN_ASK_S = 2.5
_POLL_S = 0.1  # a wait re-checks its condition at least this often (service clock)


class Connection:
    """See the module docstring; built by :class:`~.service.GuidanceService`."""

    def __init__(self, config: ServiceConfig, planner_config: PlannerConfig,
                 backend: VehicleBackend, *,
                 planner_name: str, seed: int = 0, events: EventLog | None = None,
                 on_record: Callable[[dict[str, Any]], None] | None = None,
                 colregs: ColregsConfig | None = None,
                 depth: DepthRules | None = None) -> None:
        self.config = config
        self.depth = depth  # the boat's draft against ENC charts' depths (None: the defaults)
        self.planner_config = planner_config
        self.backend = backend
        self.clock: Clock = backend.clock
        self.planner_name = planner_name
        self.seed = seed
        self.report = RunReport()
        self.records = Recorder(lambda: backend.state, self.clock, self.report, events, on_record)
        self.record = self.records.record
        self.notices = Notices(config, backend, self.records, self.report)
        self.say = self.notices.say
        self.timings = LoopTimings()
        self.supervisor = sv.Supervisor(sv.Rules.from_config(config))
        self.traffic = Traffic(colregs)  # AIS contacts, avoided by the rules of the road
        self._watchers: list[OnChange] = []
        self._runner: asyncio.Task[None] | None = None  # the TaskGroup of the loops
        self._loops: dict[str, asyncio.Task[None]] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._flight_scope: asyncio.Timeout | None = None  # expired when the connection ends
        self._closed = False
        self._done = asyncio.Event()  # request_stop, or a loop failed: the connection ends
        self._stop_reason: str | None = None
        self._linked = False  # heartbeat, telemetry and a first position seen
        self._position = asyncio.Event()
        self._state_changed = asyncio.Event()  # any state change: wakes wait_for at once
        self._stream_on = False  # the supervisor's Stream action
        self._target: Setpoint | None = None
        self._obstacles = Obstacles()
        self._geofence = Fence()
        self._start_time: float | None = None  # the flight's start (started())
        self._speed_sent: float | None = None  # the last DO_CHANGE_SPEED the autopilot took
        self._speed_want: float | None = None  # what pace() asks for
        self._speed_changed = asyncio.Event()
        self._speed_cmd = min(config.cruise_speed_m_s, config.max_speed_m_s)
        backend.on_change = self._on_change
        backend.on_message = lambda msg: self.traffic.hear(msg, backend.state)

    # ------------------------------------------------------------------ what flights read
    @property
    def state(self) -> VehicleState:
        return self.backend.state

    @property
    def done(self) -> bool:
        """The connection is ending: no new flight starts."""
        return self._done.is_set()

    @property
    def connected(self) -> bool:
        return self._runner is not None

    @property
    def streaming(self) -> bool:
        s = self.backend.state
        return (
            self._stream_on
            and not self._done.is_set()
            and s.guided
            and s.armed
            and s.age("position", self.clock.now()) <= self.config.stale_timeout_s
        )

    @property
    def obstacles(self) -> Obstacles:
        return self._obstacles

    @property
    def fence(self) -> Fence:
        return self._geofence

    @property
    def speed_cmd(self) -> float:
        return self._speed_cmd

    def started(self) -> None:
        self._start_time = self.clock.now()

    def elapsed(self) -> float:
        return 0.0 if self._start_time is None else self.clock.now() - self._start_time

    def watch(self, on_change: OnChange) -> contextlib.AbstractContextManager[None]:
        return _listening(self._watchers, on_change)

    # ------------------------------------------------------------------ lifetime
    async def connect(self) -> None:
        """Start the loops (idempotent)."""
        if self._closed:
            raise RuntimeError("GuidanceService: closed; make a new one to reconnect")
        if self._runner is not None:
            return
        self._loop = asyncio.get_running_loop()
        ready = asyncio.Event()
        self._runner = asyncio.create_task(self._serve(ready), name="usv-guidance")
        await ready.wait()

    async def _serve(self, ready: asyncio.Event) -> None:
        loops: dict[str, Callable[[], Awaitable[None]]] = {
            "receive": self.backend.receive_loop,
            "heartbeat": self._heartbeat_loop,
            "events": self.records.writer_loop,
            "setpoint": self._setpoint_loop,
            "speed": self._speed_loop,
        }
        async with asyncio.TaskGroup() as tg:
            for name, loop in loops.items():
                self._loops[name] = tg.create_task(self._guard(name, loop),
                                                   name=f"usv-guidance.{name}")
            ready.set()

    async def close(self) -> None:
        """Stop producing setpoints, apply the exit action, flush records, stop the loops."""
        if self._runner is None or self._closed:
            return
        self._closed = True
        loops = self._loops
        producers = (loops["setpoint"], loops["speed"])
        for task in producers:
            task.cancel()
        await asyncio.gather(*producers, return_exceptions=True)
        try:
            async with asyncio.timeout(self.config.shutdown_timeout_s):
                await self.end_flying()
                # The receive loop runs on (the tracker, the counters) but records nothing more:
                # ``stop`` is the run's last record even when a heartbeat lands after it.
                self.backend.on_change = None
                self.record("stop", outcome=self.report.outcome, reason=self.report.reason,
                            setpoints_sent=self.report.setpoints_sent,
                            counters=self.backend.counters())
                self.say(f"usv-guidance: {self.report.outcome}")
                self.records.end()
                await loops["events"]
        except TimeoutError:
            log.warning("shutdown took longer than %s s", self.config.shutdown_timeout_s)
        finally:
            self._runner.cancel()  # the TaskGroup cancels the loops left and waits for them
            await asyncio.gather(self._runner, return_exceptions=True)
            self.records.flush()
        if not self.report.duration_s:
            self.report.duration_s = self.elapsed()
        self.report.counters = self.backend.counters()

    def request_stop(self, reason: str = "stop requested") -> None:
        """Finish gracefully: the mission being flown ends with the exit action, then the
        connection closes (safe from a signal handler)."""
        if self._stop_reason is None:
            self._stop_reason = reason
        self._finish("stopped", reason)

    def finish(self) -> None:
        """End the connection with the outcome as it stands (the run flew what it had to)."""
        if not self._done.is_set():
            self._end()

    def fail(self, reason: str) -> None:
        """End the connection as failed (first caller wins)."""
        self._finish("failed", reason)

    def _finish(self, outcome: Literal["stopped", "failed"], reason: str) -> None:
        """End the connection (first caller wins) with this outcome, through the supervisor."""
        if self._done.is_set():
            return
        self._feed_now(sv.ConnectionEnded(outcome, reason))
        self._end()

    def _end(self) -> None:
        """Wake every wait and the plan loop; the flight being flown is cancelled."""
        self._done.set()
        self._state_changed.set()
        self._position.set()
        if self._flight_scope is not None and self._loop is not None:
            self._loop.call_soon_threadsafe(self._cancel_flight)

    def _cancel_flight(self) -> None:
        scope = self._flight_scope
        if scope is not None and not scope.expired():
            scope.reschedule(asyncio.get_running_loop().time())

    async def fly(self, flight: Coroutine[Any, Any, None]) -> RunReport:
        """Run one flight until it ends or the connection does; this flight's report."""
        mark = self.report.snapshot()
        if self._done.is_set():  # stopping or failed: no new mission
            flight.close()
            return self.report.since(mark)
        self.report.legs, self.report.legs_reached, self.report.duration_s = 0, 0, 0.0
        self._feed_now(sv.FlightBegun())
        try:
            async with asyncio.timeout(None) as scope:
                self._flight_scope = scope
                try:
                    await flight
                finally:  # before any await below: an ended scope cannot be rescheduled
                    self._flight_scope = None
        except TimeoutError:
            if not scope.expired():  # the flight's own, not the connection ending
                raise
        except Stopped:
            pass
        except UsvGuidanceError as exc:
            await self.feed(sv.FlightFailed(str(exc)))
        await self.end_flying()
        self.report.counters = self.backend.counters()
        return self.report.since(mark)

    async def end_flying(self) -> None:
        """A mission still being flown ends: stopped (with the exit action) after a stop
        request, else failed."""
        if not self.supervisor.flying:
            return
        if self._stop_reason is not None:
            try:
                async with asyncio.timeout(self.config.shutdown_timeout_s):
                    await self.feed(sv.StopRequested(self._stop_reason, self.backend.state.guided))
            except TimeoutError:
                log.warning("the exit action took longer than %s s",
                            self.config.shutdown_timeout_s)
        else:
            await self.feed(sv.FlightFailed("the service closed while flying"))

    def events(self) -> AsyncIterator[Event]:
        """Every record from now on as an :class:`~.events.Event`, until the connection
        closes."""
        return self.records.events()

    # ------------------------------------------------------------------ loops
    async def _guard(self, name: str, loop: Callable[[], Awaitable[None]]) -> None:
        """Run one loop; when it fails the connection ends as failed (the other loops run on
        until close: the exit action needs them)."""
        try:
            await loop()
        except UsvGuidanceError as exc:
            self._feed_now(sv.Faulted(str(exc)))
            self._finish("failed", str(exc))
        except Exception as exc:  # a bug: end the connection rather than fly on without it
            log.error("usv-guidance.%s ended: %r", name, exc, exc_info=exc)
            self._finish("failed", f"usv-guidance.{name} ended: {exc!r}")

    async def _heartbeat_loop(self) -> None:
        period = 1.0 / self.config.heartbeat_rate_hz
        while True:
            self.backend.send_heartbeat(sv.heartbeat_state(self.supervisor.phase))
            await self.clock.sleep(period)

    async def _setpoint_loop(self) -> None:
        period = 1.0 / self.config.setpoint_rate_hz
        while True:
            await self.clock.sleep(period)
            if self.supervisor.flying:
                s = self.backend.state
                await self.feed(sv.Tick(s.age("position", self.clock.now()), s.guided, s.mode))
            if self.streaming and self._target is not None:
                self._send_setpoint(self._target)

    def _send_setpoint(self, sp: Setpoint) -> None:
        self.backend.send_setpoint(sp)
        self.timings.sent()
        self.report.setpoints_sent += 1
        self.report.last_setpoint_time = self.clock.now()

    async def _speed_loop(self) -> None:
        """Send the latest wanted speed (DO_CHANGE_SPEED); a newer wish replaces a pending one."""
        while True:
            await self._speed_changed.wait()
            self._speed_changed.clear()
            want = self._speed_want
            if want is None or want == self._speed_sent or not self.streaming:
                continue
            try:
                await self.backend.set_speed(want)
            except CommandRejected as exc:
                log.debug("speed %s refused: %s", want, exc)
                continue
            self._speed_sent = self._speed_cmd = want

    # ------------------------------------------------------------------ the supervisor
    def _on_change(self, changed: frozenset[str], state: VehicleState) -> None:
        """Called by the receive loop for every state change, before any further send."""
        self._state_changed.set()
        if "position" in changed:
            self.timings.position()
            self._position.set()
        if "reboot" in changed:
            self._feed_now(sv.Rebooted())
        else:
            if "mode" in changed and state.mode is not None:
                self._feed_now(sv.ModeSeen(state.mode, state.mode_name))
            # After the mode: a heartbeat showing a pilot's mode and a disarm at once (a
            # reboot's first sign) is the pilot's takeover, already ended above.
            if "armed" in changed:
                self._feed_now(sv.ArmedSeen(state.armed, state.statustext))
        for watcher in tuple(self._watchers):
            watcher(changed, state)

    def _feed_now(self, inp: sv.Input) -> None:
        """Feed an input whose actions need no await (never a command: the receive loop and
        signal handlers must not wait)."""
        for action in self.supervisor.feed(inp):
            assert not isinstance(action, sv.CommandMode), action
            self._act(action)

    async def feed(self, inp: sv.Input) -> None:
        await self._carry_out(self.supervisor.feed(inp))

    async def _carry_out(self, actions: Iterable[sv.Action]) -> None:
        for action in actions:
            if isinstance(action, sv.CommandMode):
                await self.command_mode(action.mode, action.why)
            else:
                self._act(action)

    def _act(self, action: sv.Action) -> None:
        if isinstance(action, sv.Stream):
            self._stream_on = action.on
        elif isinstance(action, sv.Record):
            self.record(action.type, **action.fields)
        elif isinstance(action, sv.Say):
            self.say(action.text, action.severity)
        elif isinstance(action, sv.EndMission):
            self._target = None
            self._position.set()  # wakes the plan loop, which ends the mission
            self.report.duration_s = self.elapsed()
            self.report.outcome, self.report.reason = action.outcome, action.reason
        elif isinstance(action, sv.Outcome):
            self.report.outcome, self.report.reason = action.outcome, action.reason

    async def command_mode(self, mode: int, why: sv.Why) -> CommandRejected | None:
        """Command ``mode``; the supervisor learns it is expected first, then how it went."""
        self.supervisor.feed(sv.ModeRequested(mode))
        err: CommandRejected | None = None
        try:
            await self.backend.set_mode(mode)
        except CommandRejected as exc:
            err = exc
        result = "ACCEPTED" if err is None else err.result
        await self.feed(sv.ModeResult(mode, why, result, self.backend.state.mode,
                                      "" if err is None else str(err)))
        return err

    # ------------------------------------------------------------------ waiting
    async def wait_for(self, ready: Callable[[VehicleState], bool], timeout_s: float | None,
                       what: str) -> None:
        """Until ``ready(state)``, checked at every state change (the receive loop wakes it,
        so a mission starts on the heartbeat that shows the boat armed, not a poll later) and
        every ``_POLL_S``; see :class:`~.flight.FlightContext`."""
        try:
            async with within(self.clock, timeout_s):
                while not ready(self.backend.state):
                    if self._done.is_set():
                        raise Stopped
                    self._state_changed.clear()
                    with contextlib.suppress(TimeoutError):
                        async with within(self.clock, _POLL_S):
                            await self._state_changed.wait()
        except TimeoutError:
            raise CommandRejected("wait", "TIMEOUT", what) from None

    async def until(self, ready: Callable[[VehicleState], bool], timeout_s: float | None
                    ) -> bool:
        try:
            await self.wait_for(ready, timeout_s, "")
        except CommandRejected:
            return False
        return True

    def skip_positions(self) -> None:
        self._position.clear()

    async def next_position(self, timeout_s: float | None = None) -> None:
        with contextlib.suppress(TimeoutError):
            async with within(self.clock, timeout_s):
                await self._position.wait()
        self._position.clear()

    # ------------------------------------------------------------------ the autopilot
    async def link_up(self) -> None:
        """Once per connection: the autopilot's heartbeat, telemetry, a first position (a
        just-booted autopilot has none for ~10 s: bounded by :meth:`boot_limit`)."""
        if self._linked:
            return
        cfg = self.config
        await self.backend.wait_autopilot(cfg.connect_timeout_s)
        self.record("connected", mode=self.backend.state.mode_name,
                    system_status=self.backend.state.system_status)
        how = await self.backend.request_telemetry(cfg.telemetry_rate_hz)
        self.record("telemetry", method=how, rate_hz=cfg.telemetry_rate_hz)
        if (ais := await self.traffic.request(self.backend, cfg.telemetry_rate_hz)) is not None:
            self.record("ais", **ais)
        await self.wait_for(lambda s: s.position_ned is not None, self.boot_limit(),
                            "no position from the autopilot")
        self._linked = True

    def boot_limit(self) -> float | None:
        """How long the autopilot may take to get ready: the longer of the connect and
        readiness timeouts (None when ``readiness_timeout_s`` is 0, forever)."""
        cfg = self.config
        ready = limit(cfg.readiness_timeout_s)
        return None if ready is None else max(cfg.connect_timeout_s, ready)

    async def origin(self) -> tuple[float, float]:
        """The autopilot's own EKF origin (not a first fix taken for it): the frame of every
        local setpoint, so nothing is planned or sent before it exists."""
        if not readiness(self.backend.state).origin:
            self.record("waiting_origin", waiting_for=list(readiness(
                self.backend.state).waiting_for()))
        deadline = Deadline.after(self.clock, self.boot_limit())
        # The one request of request_telemetry, or its answer, may be lost on a bad link: ask
        # again in the same task (no command of ours waits for an ACK beside it).
        while not readiness(self.backend.state).origin:
            left = deadline.left()
            if left is not None and left <= 0:
                raise CommandRejected("wait", "TIMEOUT", "the autopilot's EKF origin is unknown")
            ask = _ORIGIN_ASK_S if left is None else min(_ORIGIN_ASK_S, left)
            if not await self.until(lambda s: readiness(s).origin, ask):
                await self.backend.request_origin()
        origin = self.backend.state.origin
        assert origin is not None
        return origin

    async def download_fence(self) -> Fence:
        try:
            origin = await self.origin()
            items = await self.backend.download_fence()
        except CommandRejected as exc:
            self.record("fence_unavailable", reason=str(exc))
            return Fence(Obstacles())
        fence = fence_from_items(items, origin)
        if items:
            self.record("fence_downloaded", exclusions=len(fence.exclusions),
                        inclusions=len(fence.inclusion_polygons) + len(fence.inclusion_circles))
        return fence

    def set_map(self, obstacles: Obstacles, fence: Fence) -> None:
        self._obstacles = obstacles
        self._geofence = geofence(fence, self.config)

    # ------------------------------------------------------------------ steering
    def new_planner(self, planner_config: PlannerConfig, goal: np.ndarray, *,
                    avoid_traffic: bool = False) -> Planner:
        try:
            planner = make_planner(self.planner_name, planner_config, self._obstacles, goal,
                                   seed=self.seed)
        except ValueError as exc:
            raise ConfigError("<service>", "planner", str(exc)) from None
        if avoid_traffic:
            planner = self.traffic.wrap(planner, self._geofence, self._speed_cmd)
        return planner

    async def plan_step(self, planner: Planner, s: VehicleState, goal: np.ndarray, leg: int,
                        planner_config: PlannerConfig) -> PlannerStep:
        """One planner tick from the boat's state ``s`` toward ``goal``: the step (its escape
        events recorded against ``leg``) and, unless it reached the goal, its setpoint made the
        streamed target, with the pace near obstacles. The seam every steering loop uses (the
        missions, AUTO-assist's take-overs)."""
        pos = s.position_ned
        kw = {"heading": s.heading_deg, "speed": s.speed_m_s, "t": s.time_boot_s,
              "step_m": float(planner_config.step_m)}
        # On a chart an escape search takes tens of ms: off the loop, so heartbeats and
        # setpoints keep their cadence. Small maps step inline (microseconds, and
        # deterministic under a simulated clock).
        step = (await asyncio.to_thread(planner.step, pos, **kw)
                if self._obstacles.indexed else planner.step(pos, **kw))
        for ev in step.events:
            self.notices.step_event(ev, s, leg)
        if step.reached:
            return step
        sp = self.make_setpoint(pos, step, goal, s.heading_deg, planner_config)
        self.timings.planned(sp)
        self.set_target(sp)
        if self._target is not None and self.streaming:
            self._pace(pos)
        return step

    def make_setpoint(self, pos: np.ndarray, step: PlannerStep, goal: np.ndarray,
                      heading_deg: float | None = None, planner_config: PlannerConfig | None = None
                      ) -> Setpoint | None:
        """The setpoint for a planner step, turned at most by the planner's ``max_turn_deg``
        (``planner_config`` default: the service's)."""
        pcfg = self.planner_config_or_own(planner_config)
        return make_setpoint(self.config, pos, step, goal, heading_deg,
                             obstacles=self._obstacles, fence=self._geofence,
                             max_turn_deg=float(pcfg.max_turn_deg))

    def planner_config_or_own(self, planner_config: PlannerConfig | None) -> PlannerConfig:
        """A flight's planner config, else the connection's own: resolved here only."""
        return self.planner_config if planner_config is None else planner_config

    def set_target(self, sp: Setpoint | None) -> None:
        """Make ``sp`` the streamed setpoint and send it at once (None keeps the old one)."""
        if sp is None:
            return
        self._target = sp
        if self.streaming:
            self._send_setpoint(sp)

    def _pace(self, pos: np.ndarray) -> None:
        """Ask the speed loop for :func:`~.setpoint.pace`'s speed (never the plan loop, which
        must not wait on a lossy link). The first one follows the first position target: Rover
        refuses DO_CHANGE_SPEED in its GUIDED loiter sub-mode."""
        want = pace(self.config, pos, self._obstacles)
        if want != self._speed_want:
            self._speed_want = want
            self._speed_changed.set()

    def forget_speed(self) -> None:
        self._speed_sent = self._speed_want = None


@contextlib.contextmanager
def _listening(listeners: list[OnChange], f: OnChange) -> Iterator[None]:
    listeners.append(f)
    try:
        yield
    finally:
        listeners.remove(f)
