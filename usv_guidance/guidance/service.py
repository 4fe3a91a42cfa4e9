"""The guidance service: the supervisor and the setpoint shaping wired to a vehicle backend.

``GuidanceService(config, planner_config, backend, mission=..., ...)`` is a long-lived
connection to one autopilot::

    async with GuidanceService(cfg, planner_cfg, backend) as svc:   # receive + heartbeat
        report = await svc.fly(mission, arm=False, set_guided=False)  # one mission
        async for ev in svc.events(): ...                             # typed records

``await svc.run()`` is what the commands run: connect, fly the given mission (or, with
``start_on_guided``, the autopilot's, each time the operator selects GUIDED), close; it
returns the :class:`RunReport` of the whole run.

The connection owns five named loops (asyncio tasks):

* ``usv-guidance.receive``: the backend's receive loop (telemetry into the vehicle tracker;
  every change is fed to the supervisor at once, before any further setpoint);
* ``usv-guidance.heartbeat``: HEARTBEAT at ``heartbeat_rate_hz`` as MAV_TYPE_ONBOARD_CONTROLLER;
* ``usv-guidance.setpoint``: at ``setpoint_rate_hz`` a supervisor tick (staleness), then the
  current setpoint while the rules allow;
* ``usv-guidance.speed``: sends the speed the planner wants (DO_CHANGE_SPEED), so a command
  waiting on a lossy link never holds up planning;
* ``usv-guidance.events``: writes records (escape events, mode changes, staleness, legs) to the
  JSON Lines log; escapes also go to the GCS as STATUSTEXT (+ NAMED_VALUE_FLOAT ``ENCL``).

:meth:`GuidanceService.fly` connects on first use (autopilot heartbeat, telemetry request,
first position), moves the mission into the autopilot's frame, downloads the fence, waits for
GUIDED + armed, then runs one planner step per new position with ``step_m`` = the travel
expected in one position interval and turns it into the current setpoint.

The safety rules (an operator's, not the planner's) are :mod:`.supervisor`'s, a pure state
machine this module only feeds and obeys; setpoints are shaped by :mod:`.setpoint`. In short:
setpoints go out only while the boat is GUIDED and armed with fresh telemetry; a pilot's mode
change stops the stream at once and is never undone unless ``resume_on_guided``; stale
telemetry stops it and commands HOLD; a reboot or a disarm the service did not command ends
the mission; :meth:`GuidanceService.request_stop` (SIGINT/SIGTERM in the commands) stops
streaming, applies ``exit_action`` if the boat was being flown, flushes the logs.

Time: every rate and timeout uses the injected clock. With ``clock: autopilot`` it follows the
autopilot's ``time_boot_ms`` (:class:`~usv_guidance.guidance.vehicle.AutopilotClock`), so a
mock SITL running at ``--speedup 0`` gets setpoints at the configured rate in *its* time and
staleness is judged in its time, while a silent link still times out in wall time.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..errors import CommandRejected, ConfigError, UsvGuidanceError
from ..mavlink.codec import mavlink
from ..planner.apf import PLANNERS, make_planner
from ..planner.fence import Fence
from ..planner.obstacles import Obstacles
from ..scenario.charts import chart_land
from ..scenario.enc import DepthRules
from ..scenario.mission import Mission, fence_from_items, goals_from_items
from ..schema import bounded as _f  # short names: ServiceConfig's fields are mostly these
from ..schema import bounded as _i
from . import supervisor as sv
from .assist import AssistRules
from .assisting import assist_mission
from .backends.base import Setpoint, VehicleBackend, bearing_deg
from .events import Event, EventLog, json_safe, obstacle_shapes
from .pacing import StepPacer
from .readiness import arm_backoff, readiness
from .setpoint import geofence, make_setpoint, pace, safe_carrot
from .traffic import Traffic, announce
from .vehicle import Clock, RoverMode, VehicleState

__all__ = ["ServiceConfig", "GuidanceService", "RunReport", "LoopTimings", "Event", "safe_carrot"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ServiceConfig:
    """The ``service:`` section of the config (comments on each key in configs/default.yaml)."""

    autopilot_sysid: int = _i(1, 1, 255, "the autopilot's MAV_SYSID")
    autopilot_compid: int = _i(1, 1, 255, "the autopilot's component (1 = AUTOPILOT1)")
    source_sysid: int = _i(1, 1, 255, "our system id (a companion shares the vehicle's)")
    source_compid: int = _i(191, 1, 255, "MAV_COMP_ID_ONBOARD_COMPUTER")
    planner: str = field(default="improved", metadata={"choices": PLANNERS})
    clock: Literal["autopilot", "wall"] = "autopilot"
    heartbeat_rate_hz: float = _f(1.0, 0.1, 10.0)
    telemetry_rate_hz: float = _f(10.0, 0.5, 50.0)
    setpoint_rate_hz: float = _f(5.0, 1.0, 50.0)
    setpoint_frame: Literal["local_ned", "global_int"] = "local_ned"
    setpoint_mode: Literal["position", "velocity"] = "position"
    lookahead_m: float = _f(8.0, 0.5, 500.0)
    cruise_speed_m_s: float = _f(2.0, 0.1, 20.0, exclusive=True)
    max_speed_m_s: float = _f(3.0, 0.1, 20.0, exclusive=True)
    obstacle_margin_m: float = _f(3.0, 0.0, 100.0)
    assist_margin_m: float = _f(5.0, 0.0, 100.0, help="AUTO-assist takes over below this")
    assist_lookahead_m: float = _f(15.0, 1.0, 5000.0)  # as AssistRules and default.yaml
    assist_lookahead_s: float = _f(7.0, 0.0, 3600.0)
    slow_zone_m: float = _f(15.0, 0.0, 1000.0, exclusive=True)
    min_speed_m_s: float = _f(0.75, 0.1, 20.0, exclusive=True)
    geofence_radius_m: float = _f(0.0, 0.0, 100000.0, help="0 = off; around the EKF origin")
    geofence_polygon_ned: tuple[tuple[float, float], ...] = ()
    use_autopilot_fence: bool = True
    charts: tuple[str, ...] = ()  # charts (GeoJSON/.shp/.gpkg/ENC), about the EKF origin
    chart_margin_m: float = _f(3000.0, 0.0, 100000.0, help="clip charts to boat+goals grown by")
    stale_timeout_s: float = _f(2.0, 0.1, 60.0, exclusive=True)
    connect_timeout_s: float = _f(30.0, 0.1, 3600.0, exclusive=True)
    command_timeout_s: float = _f(1.0, 0.05, 30.0, exclusive=True)
    command_retries: int = _i(5, 1, 20)
    ready_timeout_s: float = _f(0.0, 0.0, 86400.0, help="0 = wait for GUIDED+armed forever")
    readiness_timeout_s: float = _f(
        120.0, 0.0, 86400.0,
        help="how long a just-booted autopilot may take to set GUIDED and arm; 0 = forever")
    leg_no_progress_s: float = _f(
        1200.0, 0.0, 86400.0,
        help="a leg fails after this much autopilot time without a new closest approach to its "
             "goal; 0 = never")
    resume_on_guided: bool = False
    resume_after_stale_hold: bool = True
    start_on_guided: bool = True
    end_action: Literal["hold", "loiter"] = "hold"
    exit_action: Literal["hold", "none"] = "hold"
    shutdown_timeout_s: float = _f(5.0, 0.1, 120.0, exclusive=True)
    statustext: bool = True
    named_value_float: bool = True
    fsync_events: bool = False
    tlog: bool = True
    signing_key_file: str = ""
    signing_required: bool = False

    def __post_init__(self) -> None:
        poly = self.geofence_polygon_ned
        if poly and len(poly) < 3:
            raise ValueError(f"geofence_polygon_ned: expected at least 3 vertices, got {len(poly)}")
        if self.max_speed_m_s < self.cruise_speed_m_s:
            raise ValueError(
                f"cruise_speed_m_s {self.cruise_speed_m_s} exceeds max_speed_m_s "
                f"{self.max_speed_m_s}"
            )


@dataclass
class RunReport:
    """How a run ended. outcome: "reached" (every leg), "aborted" (a pilot took over, or a
    safety stop that did not clear), "stopped" (request_stop), "failed" (link or autopilot)."""

    outcome: str = "failed"
    reason: str = ""
    legs: int = 0
    legs_reached: int = 0
    setpoints_sent: int = 0
    traps: int = 0  # trap detections (each starts an escape)
    escapes: int = 0  # escapes ended, whatever their outcome (as ``plan`` counts them)
    events: list[dict[str, Any]] = field(default_factory=list)
    records: int = 0
    duration_s: float = 0.0
    last_setpoint_time: float | None = None
    counters: dict[str, int] = field(default_factory=dict)
    assist: dict[str, Any] = field(default_factory=dict)  # AUTO-assist's figures

    @property
    def reached(self) -> bool:
        return self.outcome == "reached"

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["reached"] = self.reached
        return json_safe(d)

    def since(self, mark: RunReport) -> RunReport:
        """This report's outcome with the counts gathered after ``mark`` (a :meth:`snapshot`):
        one mission's share of a connection's running totals."""
        return RunReport(
            outcome=self.outcome, reason=self.reason, legs=self.legs,
            legs_reached=self.legs_reached,
            setpoints_sent=self.setpoints_sent - mark.setpoints_sent,
            traps=self.traps - mark.traps, escapes=self.escapes - mark.escapes,
            events=self.events[len(mark.events):], records=self.records - mark.records,
            duration_s=self.duration_s, last_setpoint_time=self.last_setpoint_time,
            counters=dict(self.counters), assist=dict(self.assist))

    def snapshot(self) -> RunReport:
        return RunReport(setpoints_sent=self.setpoints_sent, traps=self.traps,
                         escapes=self.escapes, events=list(self.events), records=self.records)


# While the EKF origin is awaited, GPS_GLOBAL_ORIGIN is asked for again this often (s).
_ORIGIN_ASK_S = 2.5
_SUBSCRIBER_QUEUE = 10_000  # events kept for a slow events() consumer before the oldest go


class _Stopped(Exception):
    """Internal: request_stop ended a wait."""


@dataclass
class LoopTimings:
    """The service's own loop latency, in wall milliseconds (the closed-loop bench reads it).

    ``plan_ms``: from the position message that triggered a planner step to the setpoint built
    from it; ``send_ms``: from that setpoint built to its first send. Bounded, newest kept.
    """

    plan_ms: deque[float] = field(default_factory=lambda: deque(maxlen=_TIMINGS_KEPT))
    send_ms: deque[float] = field(default_factory=lambda: deque(maxlen=_TIMINGS_KEPT))
    _position_at: float = math.nan
    _built_at: float | None = None

    def position(self) -> None:
        self._position_at = time.perf_counter()

    def planned(self, sp: Setpoint | None) -> None:
        if sp is None or math.isnan(self._position_at):
            return
        self._built_at = time.perf_counter()
        self.plan_ms.append(1e3 * (self._built_at - self._position_at))

    def sent(self) -> None:
        if self._built_at is not None:
            self.send_ms.append(1e3 * (time.perf_counter() - self._built_at))
            self._built_at = None


_TIMINGS_KEPT = 100_000
# A commanded mode must show on a heartbeat within this (service clock: ~3 heartbeats at 1 Hz).
_MODE_CONFIRM_S = 3.0
# An arm counts once its heartbeats show it lasting this long (autopilot time): under load real
# Rover has answered "Throttle armed" and at once "Throttle disarmed", and the service waited for
# ever for an armed boat. It is armed again up to _ARM_TRIES times.
_ARM_HOLD_S = 1.5
_ARM_TRIES = 5
_REFUSAL_TEXT_S = 1.0  # the autopilot's reason follows its refusal within this
_FINAL = ("UNSUPPORTED", "DENIED")  # refusals that retrying does not change


def _remaining(deadline: float, now: float) -> float:
    """Seconds to ``deadline`` for :meth:`GuidanceService._wait_for` (0 = no deadline; a passed
    one leaves a moment, so a check still runs once)."""
    return 0.0 if deadline == math.inf else max(deadline - now, 1e-3)




@dataclass
class _LegProgress:
    """Whether a leg still makes progress: a new closest approach to its goal (by more than
    a metre) within ``limit_s`` of autopilot time. Escape detours may lead away for a while;
    the limit is long enough for them (1.2 km at cruise by default)."""

    limit_s: float
    best: float = math.inf
    since: float | None = None

    def stalled(self, distance: float, t: float | None) -> bool:
        if self.limit_s <= 0.0 or t is None:
            return False
        if self.since is None or distance < self.best - 1.0:
            self.best, self.since = distance, t
            return False
        return t - self.since > self.limit_s

class GuidanceService:
    """See the module docstring."""

    def __init__(
        self,
        config: ServiceConfig,
        planner_config: Any,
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
        colregs: Any = None,
        depth: DepthRules | None = None,
    ) -> None:
        self.config = config
        self.depth = depth  # the boat's draft against ENC charts' depths (None: the defaults)
        self.planner_config = planner_config
        self.backend = backend
        self.clock: Clock = backend.clock
        self.mission = mission
        self.planner_name = planner_name or config.planner
        self.seed = seed
        self.event_log = events
        self.one_shot = one_shot
        self.set_guided = set_guided
        self.arm = arm
        self.on_record = on_record
        self.report = RunReport()
        self.timings = LoopTimings()
        self.supervisor = sv.Supervisor(sv.Rules.from_config(config))
        self._queue: asyncio.Queue[dict[str, Any] | None] = asyncio.Queue(maxsize=10_000)
        self._subscribers: list[asyncio.Queue[Event | None]] = []
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self._closed = False
        self._done = asyncio.Event()  # request_stop, or a loop failed: the connection ends
        self._stop_reason: str | None = None
        self._linked = False  # heartbeat, telemetry and a first position seen
        self._position = asyncio.Event()
        self._state_changed = asyncio.Event()  # any state change: wakes _wait_for at once
        self._stream_on = False  # the supervisor's Stream action
        self._target: Setpoint | None = None
        self._obstacles = Obstacles()
        self._geofence = Fence()
        self._start_time = 0.0
        self._speed_sent: float | None = None  # the last DO_CHANGE_SPEED the autopilot took
        self._speed_want: float | None = None  # what pace() asks for
        self._speed_changed = asyncio.Event()
        self._speed_cmd = min(config.cruise_speed_m_s, config.max_speed_m_s)
        backend.on_change = self._on_change
        self.traffic = Traffic(colregs)  # AIS contacts, avoided by the rules of the road
        backend.on_message = lambda msg: self.traffic.hear(msg, backend.state)

    # ------------------------------------------------------------------ public
    def request_stop(self, reason: str = "stop requested") -> None:
        """Finish gracefully: the mission being flown ends with the exit action, then the
        connection closes (safe from a signal handler)."""
        if self._stop_reason is None:
            self._stop_reason = reason
        self._finish("stopped", reason)

    @property
    def streaming(self) -> bool:
        """True while setpoints may be sent (every safety rule holds)."""
        s = self.backend.state
        return (
            self._stream_on
            and not self._done.is_set()
            and s.guided
            and s.armed
            and s.age("position", self.clock.now()) <= self.config.stale_timeout_s
        )

    async def __aenter__(self) -> GuidanceService:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def connect(self) -> None:
        """Start the receive, heartbeat, setpoint, speed and event loops (idempotent)."""
        if self._closed:
            raise RuntimeError("GuidanceService: closed; make a new one to reconnect")
        if self._tasks:
            return
        loops: dict[str, Callable[[], Awaitable[None]]] = {
            "receive": self.backend.receive_loop,
            "heartbeat": self._heartbeat_loop,
            "events": self._event_loop,
            "setpoint": self._setpoint_loop,
            "speed": self._speed_loop,
        }
        for name, loop in loops.items():
            task = asyncio.create_task(self._guard(loop), name=f"usv-guidance.{name}")
            task.add_done_callback(self._loop_ended)
            self._tasks[name] = task

    async def fly(self, mission: Mission, *, arm: bool = False, set_guided: bool = False,
                  planner_config: Any = None) -> RunReport:
        """Fly ``mission`` to its end; its :class:`RunReport` (outcome "reached", "aborted",
        "stopped" or "failed"). ``set_guided``/``arm``: select GUIDED / arm first (else wait,
        up to ``ready_timeout_s``, for the operator to). ``planner_config``: this mission's
        planner section (default: the service's), e.g. with the mission's own overrides."""
        if not self._tasks:
            raise RuntimeError("GuidanceService.fly: connect first (async with the service)")
        return await self._flight(self._fly(mission, arm=arm, set_guided=set_guided,
                                            planner_config=planner_config))

    async def assist(self, *, obstacles: Obstacles | Sequence[Mission] | None = None,
                     arm: bool = False, auto: bool = False, planner_config: Any = None
                     ) -> RunReport:
        """AUTO-assist the autopilot's current mission to its end (:mod:`.assisting`):
        ``obstacles`` beside the autopilot's fence (missions: theirs, moved into the EKF's
        frame); ``arm``/``auto``: arm / select AUTO first
        (else wait for the operator). Outcome "reached" at the mission's last item, "aborted"
        when a pilot changed the mode; the figures in ``report.assist``."""
        if not self._tasks:
            raise RuntimeError("GuidanceService.assist: connect first")
        return await self._flight(assist_mission(
            self, rules=AssistRules.from_config(self.config),
            obstacles=obstacles if obstacles is not None else Obstacles(), arm=arm, auto=auto,
            planner_config=self.planner_config if planner_config is None else planner_config))

    async def _flight(self, coro: Any) -> RunReport:
        """Run one mission's coroutine until it ends or the connection does."""
        mark = self.report.snapshot()
        if self._done.is_set():  # stopping or failed: no new mission
            coro.close()
            return self.report.since(mark)
        self.report.legs, self.report.legs_reached, self.report.duration_s = 0, 0, 0.0
        self.report.outcome, self.report.reason = "failed", ""
        flight = asyncio.ensure_future(coro)
        stop = asyncio.ensure_future(self._done.wait())
        try:
            await asyncio.wait({flight, stop}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            stop.cancel()
            if not flight.done():
                flight.cancel()
                await asyncio.gather(flight, return_exceptions=True)
        exc = None if flight.cancelled() else flight.exception()
        if isinstance(exc, UsvGuidanceError):
            await self._fail_mission(str(exc))
        elif exc is not None and not isinstance(exc, _Stopped):
            raise exc
        await self._end_flying()
        self.report.counters = self.backend.counters()
        return self.report.since(mark)

    async def events(self) -> AsyncIterator[Event]:
        """Every record from now on as an :class:`~usv_guidance.guidance.events.Event`, until
        the connection closes (``async for ev in svc.events()``)."""
        q: asyncio.Queue[Event | None] = asyncio.Queue(maxsize=_SUBSCRIBER_QUEUE)
        self._subscribers.append(q)
        try:
            while (ev := await q.get()) is not None:
                yield ev
        finally:
            self._subscribers.remove(q)

    async def run(self, *, assist: bool = False,
                  obstacles: Obstacles | Sequence[Mission] | None = None) -> RunReport:
        """Connect, fly (see the module docstring), close; the report of the whole run.
        ``assist``: AUTO-assist the autopilot's mission instead, each time the operator
        selects AUTO (once when ``one_shot``), with ``obstacles`` beside its fence."""
        async with self:
            try:
                await (self._assisted(obstacles) if assist else self._missions())
            except _Stopped:
                pass
            except UsvGuidanceError as exc:
                self._finish("failed", str(exc))
        return self.report

    async def close(self) -> None:
        """Stop producing setpoints, apply the exit action, flush records, stop the loops."""
        if not self._tasks or self._closed:
            return
        self._closed = True
        tasks = self._tasks
        for name in ("setpoint", "speed"):
            tasks[name].cancel()
        await asyncio.gather(tasks["setpoint"], tasks["speed"], return_exceptions=True)
        try:
            async with asyncio.timeout(self.config.shutdown_timeout_s):
                await self._end_flying()
                # The receive loop runs on (the tracker, the counters) but records nothing more:
                # ``stop`` is the run's last record even when a heartbeat lands after it.
                self.backend.on_change = None
                self._record("stop", outcome=self.report.outcome, reason=self.report.reason,
                             setpoints_sent=self.report.setpoints_sent,
                             counters=self.backend.counters())
                self._say(f"usv-guidance: {self.report.outcome}")
                self._queue.put_nowait(None)
                await tasks["events"]
        except TimeoutError:
            log.warning("shutdown took longer than %s s", self.config.shutdown_timeout_s)
        finally:
            while not self._queue.empty():  # whatever the writer did not get to
                rec = self._queue.get_nowait()
                if rec is not None:
                    self._write(rec)
            for name in ("events", "heartbeat", "receive"):
                tasks[name].cancel()
            await asyncio.gather(*tasks.values(), return_exceptions=True)
            for q in self._subscribers:
                _offer(q, None)
        if not self.report.duration_s:
            self.report.duration_s = self.clock.now() - self._start_time if self._start_time else 0
        self.report.counters = self.backend.counters()

    # ------------------------------------------------------------------ loops
    async def _guard(self, loop: Callable[[], Awaitable[None]]) -> None:
        """Run one loop; a package error ends the connection as failed instead of raising."""
        try:
            await loop()
        except UsvGuidanceError as exc:
            self._feed_now(sv.Faulted(str(exc)))
            self._finish("failed", str(exc))

    def _loop_ended(self, task: asyncio.Task[None]) -> None:
        """A loop that dies of anything but a package error or cancellation is a bug: end the
        connection rather than fly on without it (the error is logged by asyncio)."""
        if not task.cancelled() and task.exception() is not None:
            log.error("%s ended: %r", task.get_name(), task.exception())
            self._finish("failed", f"{task.get_name()} ended: {task.exception()!r}")

    async def _heartbeat_loop(self) -> None:
        period = 1.0 / self.config.heartbeat_rate_hz
        while True:
            self.backend.send_heartbeat()
            await self.clock.sleep(period)

    async def _event_loop(self) -> None:
        while True:
            record = await self._queue.get()
            if record is None:
                return
            if self.event_log is not None and self.event_log.fsync:
                await asyncio.to_thread(self._write, record)  # a disk sync must not stall us
            else:
                self._write(record)

    def _write(self, record: dict[str, Any]) -> None:
        if self.event_log is not None:
            self.event_log.write(record)
        self.report.records += 1
        if self.on_record is not None:
            self.on_record(record)

    async def _setpoint_loop(self) -> None:
        period = 1.0 / self.config.setpoint_rate_hz
        while True:
            await self.clock.sleep(period)
            if self.supervisor.flying:
                s = self.backend.state
                await self._feed(sv.Tick(s.age("position", self.clock.now()), s.guided, s.mode))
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
            return
        if "mode" in changed and state.mode is not None:
            self._feed_now(sv.ModeSeen(state.mode, state.mode_name))
        # After the mode: a heartbeat showing a pilot's mode and a disarm at once (a reboot's
        # first sign) is the pilot's takeover, already ended above.
        if "armed" in changed:
            self._feed_now(sv.ArmedSeen(state.armed, state.statustext))

    def _feed_now(self, inp: sv.Input) -> None:
        """Feed an input whose actions need no await (never a command: the receive loop and
        signal handlers must not wait)."""
        for action in self.supervisor.feed(inp):
            assert not isinstance(action, sv.CommandMode), action
            self._act(action)

    async def _feed(self, inp: sv.Input) -> None:
        await self._carry_out(self.supervisor.feed(inp))

    async def _carry_out(self, actions: Iterable[sv.Action]) -> None:
        for action in actions:
            if isinstance(action, sv.CommandMode):
                await self._command_mode(action.mode, action.why)
            else:
                self._act(action)

    def _act(self, action: sv.Action) -> None:
        if isinstance(action, sv.Stream):
            self._stream_on = action.on
        elif isinstance(action, sv.Record):
            self._record(action.type, **action.fields)
        elif isinstance(action, sv.Say):
            self._say(action.text)
        elif isinstance(action, sv.EndMission):
            self._target = None
            self._position.set()  # wakes the plan loop, which ends the mission
            self.report.duration_s = self.clock.now() - self._start_time
            self.report.outcome, self.report.reason = action.outcome, action.reason

    async def _command_mode(self, mode: int, why: sv.Why) -> CommandRejected | None:
        """Command ``mode``; the supervisor learns it is expected first, then how it went."""
        self.supervisor.feed(sv.ModeRequested(mode))
        err: CommandRejected | None = None
        try:
            await self.backend.set_mode(mode)
        except CommandRejected as exc:
            err = exc
        result = "ACCEPTED" if err is None else err.result
        await self._feed(sv.ModeResult(mode, why, result, self.backend.state.mode,
                                       "" if err is None else str(err)))
        return err

    async def _end_flying(self) -> None:
        """A mission still being flown ends: stopped (with the exit action) after a stop
        request, else failed."""
        if not self.supervisor.flying:
            return
        if self._stop_reason is not None:
            try:
                async with asyncio.timeout(self.config.shutdown_timeout_s):
                    await self._feed(sv.StopRequested(self._stop_reason,
                                                      self.backend.state.guided))
            except TimeoutError:
                log.warning("the exit action took longer than %s s",
                            self.config.shutdown_timeout_s)
        else:
            await self._fail_mission("the service closed while flying")

    async def _fail_mission(self, reason: str) -> None:
        await self._feed(sv.Faulted(reason))
        self.report.outcome, self.report.reason = "failed", reason

    # ------------------------------------------------------------------ missions
    async def _missions(self) -> None:
        """What run() flies: the given mission, or the autopilot's on each GUIDED."""
        cfg = self.config
        while True:
            mission = self.mission
            if mission is None:
                mission = await self._next_mission()
            await self.fly(mission, arm=self.arm, set_guided=self.set_guided)
            if self.one_shot or not cfg.start_on_guided or self._done.is_set():
                self._finish(self.report.outcome, self.report.reason)
                return
            # Long-running: the next mission comes from the autopilot, on the next GUIDED.
            await self._wait_for(lambda s: not s.guided, 0.0, "")
            self.mission = None

    async def _assisted(self, obstacles: Obstacles | Sequence[Mission] | None) -> None:
        """What run(assist=True) does: assist each mission the operator starts in AUTO."""
        while True:
            await self.assist(obstacles=obstacles, arm=self.arm)
            if self.one_shot or self._done.is_set():
                self._finish(self.report.outcome, self.report.reason)
                return
            await self._wait_for(lambda s: s.mode != RoverMode.AUTO, 0.0, "")

    async def _next_mission(self) -> Mission:
        if not self.config.start_on_guided:
            raise ConfigError("<service>", "mission",
                              "no mission given and service.start_on_guided is false")
        await self._link_up()
        self._record("waiting", reason="select GUIDED with a mission loaded")
        await self._wait_for(lambda s: s.guided, 0.0, "")
        origin = await self._origin()
        items = await self.backend.download_mission()
        goals = goals_from_items(items, origin)
        if not len(goals):
            raise CommandRejected("mission download", "EMPTY", "the autopilot holds no waypoints")
        self._record("mission_downloaded", legs=len(goals), goals=goals)
        return Mission("autopilot", goals, source="autopilot")

    async def _link_up(self) -> None:
        """Once per connection: the autopilot's heartbeat, telemetry, a first position (a
        just-booted autopilot has none for ~10 s: bounded by the longer of the two timeouts)."""
        if self._linked:
            return
        cfg = self.config
        await self.backend.wait_autopilot(cfg.connect_timeout_s)
        self._record("connected", mode=self.backend.state.mode_name,
                     system_status=self.backend.state.system_status)
        how = await self.backend.request_telemetry(cfg.telemetry_rate_hz)
        self._record("telemetry", method=how, rate_hz=cfg.telemetry_rate_hz)
        if (ais := await self.traffic.request(self.backend, cfg.telemetry_rate_hz)) is not None:
            self._record("ais", **ais)
        await self._wait_for(lambda s: s.position_ned is not None, self._boot_timeout(),
                             "no position from the autopilot")
        self._linked = True

    def _boot_timeout(self) -> float:
        """How long the autopilot may take to get ready (0 = forever)."""
        cfg = self.config
        if cfg.readiness_timeout_s == 0:
            return 0.0
        return max(cfg.connect_timeout_s, cfg.readiness_timeout_s)

    async def _prepare(self, mission: Mission) -> Mission:
        """The mission in the autopilot's frame (its own EKF origin, waited for even when the
        mission is local: setpoints are relative to it); its obstacles and the fence."""
        cfg = self.config
        await self._origin()
        if mission.origin is not None:
            mission = mission.in_frame(await self._origin())
        obstacles = mission.obstacles
        fence = Fence(Obstacles())
        if cfg.use_autopilot_fence:
            fence = await self._download_fence()
            obstacles = obstacles.merged(fence.exclusions) if len(fence.exclusions) else obstacles
        if cfg.charts:  # read and cut off the loop: a large chart takes seconds
            boat = self.backend.state.position_ned
            around = mission.goals if boat is None else np.vstack([boat, mission.goals])
            land = await asyncio.to_thread(chart_land, cfg.charts, await self._origin(),
                                           around, cfg.chart_margin_m, self.depth)
            obstacles = obstacles.merged(Obstacles(polygons=tuple(land)))
        self._obstacles = obstacles
        self._geofence = geofence(fence, cfg)
        return mission

    async def _download_fence(self) -> Fence:
        try:
            origin = await self._origin()
            items = await self.backend.download_fence()
        except CommandRejected as exc:
            self._record("fence_unavailable", reason=str(exc))
            return Fence(Obstacles())
        fence = fence_from_items(items, origin)
        if items:
            self._record("fence_downloaded", exclusions=len(fence.exclusions),
                         inclusions=len(fence.inclusion_polygons) + len(fence.inclusion_circles))
        return fence

    async def _origin(self) -> tuple[float, float]:
        """The autopilot's own EKF origin (not a first fix taken for it): the frame of every
        local setpoint, so nothing is planned or sent before it exists."""
        if not readiness(self.backend.state).origin:
            self._record("waiting_origin", waiting_for=list(readiness(
                self.backend.state).waiting_for()))
        timeout = self._boot_timeout()
        deadline = self.clock.now() + timeout if timeout > 0 else math.inf
        # The one request of request_telemetry, or its answer, may be lost on a bad link: ask
        # again in the same task (no command of ours waits for an ACK beside it).
        while not readiness(self.backend.state).origin:
            left = deadline - self.clock.now()
            if left <= 0:
                raise CommandRejected("wait", "TIMEOUT", "the autopilot's EKF origin is unknown")
            if not await self._until(lambda s: readiness(s).origin, min(_ORIGIN_ASK_S, left)):
                await self.backend.request_origin()
        origin = self.backend.state.origin
        assert origin is not None
        return origin

    async def _fly(self, mission: Mission, *, arm: bool, set_guided: bool,
                   planner_config: Any = None) -> None:
        cfg = self.config
        pcfg = self.planner_config if planner_config is None else planner_config
        await self._link_up()
        mission = await self._prepare(mission)
        self.report.legs = len(mission.goals)
        deadline = self._deadline(self._boot_timeout())
        if set_guided and not self.backend.state.guided:
            await self._set_guided(deadline)
        if arm and not self.backend.state.armed:
            await self._arm(deadline)
        await self._wait_for(lambda s: sv.is_ready(s.guided, s.armed), cfg.ready_timeout_s,
                             "the boat was not GUIDED and armed in time")
        try:
            planner = make_planner(self.planner_name, pcfg, self._obstacles, mission.goals[0],
                                   seed=self.seed)
        except ValueError as exc:
            raise ConfigError("<service>", "planner", str(exc)) from None
        planner = self.traffic.wrap(planner, self._geofence, self._speed_cmd)
        self._start_time = self.clock.now()
        await self._feed(sv.MissionStarted())
        self._record("mission_start", mission=mission.name, legs=len(mission.goals),
                     planner=self.planner_name, goals=mission.goals,
                     obstacles=len(self._obstacles),
                     obstacle_shapes=obstacle_shapes(self._obstacles))
        self._say(f"usv-guidance: mission {mission.name}, {len(mission.goals)} leg(s)")
        await self._ticks(planner, mission, pcfg)

    async def _ticks(self, planner: Any, mission: Mission, pcfg: Any) -> None:
        """One planner step each time the boat has covered the planner's ``step_m``
        (:class:`StepPacer`), at once when it is within the goal tolerance."""
        tolerance = float(pcfg.goal_tolerance_m)
        pacer = StepPacer(float(pcfg.step_m))
        leg = 0
        # Plan first on a position received after the mission started: the one held over from
        # the start-up sequence (GUIDED, arming) is up to a telemetry interval old, and a tick
        # planned from it would send its setpoint that late after the fix it steers from.
        self._position.clear()
        last_seq = self.backend.state.position_seq
        progress = _LegProgress(float(self.config.leg_no_progress_s))
        while True:
            await self._position.wait()
            self._position.clear()
            if not self.supervisor.flying:
                return
            s = self.backend.state
            if s.position_seq == last_seq or s.position_ned is None or not self.streaming:
                continue
            last_seq = s.position_seq
            pos = s.position_ned
            distance = float(np.hypot(*(mission.goals[leg] - pos)))
            if progress.stalled(distance, s.time_boot_s):
                # A goal nobody can reach (a vessel moored on it, a closed bay) must not keep
                # the boat circling for ever: the leg fails and the boat holds.
                self._record("no_progress", leg=leg + 1, closest_m=round(progress.best, 1),
                             for_s=progress.limit_s)
                await self._feed(sv.Faulted(
                    f"no progress toward leg {leg + 1} for {progress.limit_s:.0f} s "
                    f"(closest {progress.best:.1f} m)"))
                return
            near_goal = distance <= tolerance
            if not pacer.due(pos, self.clock.now(), self._speed_cmd, near_goal):
                continue
            step = await self.plan_step(planner, s, mission.goals[leg], leg, pcfg)
            if step.reached:
                leg += 1
                self.report.legs_reached = leg
                self._record("leg_reached", leg=leg, of=len(mission.goals))
                if leg >= len(mission.goals):
                    await self._feed(sv.MissionCompleted(leg, self.clock.now() - self._start_time))
                    return
                planner.set_goal(mission.goals[leg])
                pacer.now()  # plan the next leg at once
                progress = _LegProgress(progress.limit_s)

    async def plan_step(self, planner: Any, s: VehicleState, goal: np.ndarray, leg: int,
                        pcfg: Any) -> Any:
        """One planner tick from the boat's state ``s`` toward ``goal``: the step (its escape
        events recorded against ``leg``) and, unless it reached the goal, its setpoint made the
        streamed target, with the pace near obstacles. The seam every steering loop uses (the
        missions here, AUTO-assist's take-overs)."""
        pos = s.position_ned
        kw = {"heading": s.heading_deg, "speed": s.speed_m_s, "t": s.time_boot_s,
              "step_m": float(pcfg.step_m)}
        # On a chart an escape search takes tens of ms: off the loop, so heartbeats and
        # setpoints keep their cadence. Small maps step inline (microseconds, and
        # deterministic under a simulated clock).
        step = (await asyncio.to_thread(planner.step, pos, **kw)
                if self._obstacles.indexed else planner.step(pos, **kw))
        for ev in step.events:
            self._escape_event(ev, s, leg)
        if step.reached:
            return step
        sp = self._make_setpoint(pos, step, goal, s.heading_deg, pcfg)
        self.timings.planned(sp)
        self._set_target(sp)
        if self._target is not None and self.streaming:
            self._pace(pos)
        return step

    def _make_setpoint(self, pos: np.ndarray, step: Any, goal: np.ndarray,
                       heading_deg: float | None = None, pcfg: Any = None) -> Setpoint | None:
        turn = (self.planner_config if pcfg is None else pcfg).max_turn_deg
        return make_setpoint(self.config, pos, step, goal, heading_deg,
                             obstacles=self._obstacles, fence=self._geofence,
                             max_turn_deg=float(turn))

    def _set_target(self, sp: Setpoint | None) -> None:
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

    def _deadline(self, timeout_s: float) -> float:
        return self.clock.now() + timeout_s if timeout_s > 0 else math.inf

    async def _set_guided(self, deadline: float) -> None:
        """GUIDED, confirmed by the heartbeat: a mode set while the autopilot is INITIALISING
        is acknowledged and then lost, so it is sent once setup has ended and re-sent if the
        heartbeats do not show it."""
        tries = 0
        while True:
            await self._wait_for(lambda s: readiness(s).can_command_mode,
                                 _remaining(deadline, self.clock.now()),
                                 "the autopilot did not finish initialising")
            tries += 1
            err = await self._command_mode(RoverMode.GUIDED, "set_guided")
            if err is None and await self._until(lambda s: s.guided, _MODE_CONFIRM_S):
                return
            if err is not None and (err.result in _FINAL or self.clock.now() >= deadline):
                raise err
            if self.clock.now() >= deadline:
                raise CommandRejected("GUIDED", "LOST",
                                      f"acknowledged {tries} times, never shown by a heartbeat")
            self._record("mode_retry", to="GUIDED", reason=str(err) if err else
                         f"acknowledged, but the heartbeat shows {self.backend.state.mode_name}")
            await self._until(lambda s: False, arm_backoff(tries))

    async def _arm(self, deadline: float) -> None:
        """Arm, retried with a back-off while the autopilot refuses (a just-booted one until
        EKF3 uses GPS), at once when its reports say it is ready, until ``deadline``. Each
        refusal is recorded as ``arm_refused`` with the autopilot's own text (ArduPilot sends
        it just after the ACK), and the last one is named when it gives up. An arm whose
        heartbeats do not show it lasting ``_ARM_HOLD_S`` is recorded as ``arm_lost`` and
        made again, up to ``_ARM_TRIES`` times."""
        refusals = lost = 0
        start = self.clock.now()
        while True:
            seq = self.backend.state.arm_text_seq
            try:
                await self.backend.arm()
            except CommandRejected as exc:
                refusals += 1
                text = await self._refusal_text(seq)
                ready = readiness(self.backend.state)
                self._record("arm_refused", result=exc.result, statustext=text, tries=refusals,
                             waiting_for=list(ready.waiting_for()))
                if exc.result in _FINAL or self.clock.now() >= deadline:
                    said = f"{text}; " if text else ""
                    raise CommandRejected(
                        "ARM", exc.result, f"{said}{refusals} refusal(s) in "
                        f"{self.clock.now() - start:.0f} s") from None
                # Wait the back-off, or less if the autopilot now says it is ready.
                wait = min(arm_backoff(refusals),
                           _remaining(deadline, self.clock.now()) or math.inf)
                await self._until(lambda s, was=ready.can_arm: readiness(s).can_arm and not was,
                                  wait)
                continue
            self._record("armed", tries=refusals + lost + 1, waited_s=self.clock.now() - start)
            if await self._arm_holds():
                return
            lost += 1
            said = self.backend.state.statustext
            self._record("arm_lost", statustext=said, tries=lost)
            if lost >= _ARM_TRIES or self.clock.now() >= deadline:
                raise CommandRejected("ARM", "LOST", f"the arm did not hold {lost} time(s); "
                                      f"last said: {said}")

    async def _arm_holds(self) -> bool:
        """Whether the heartbeats show the boat armed, and still armed ``_ARM_HOLD_S`` later."""
        if not await self._until(lambda s: s.armed, _MODE_CONFIRM_S):
            return False
        return not await self._until(lambda s: not s.armed, _ARM_HOLD_S)

    async def _refusal_text(self, seq: int) -> str | None:
        """The PreArm:/Arm: text sent since ``seq``, waiting a moment for it (ArduPilot sends
        the COMMAND_ACK first, the mock the text first)."""
        await self._until(lambda s: s.arm_text_seq > seq, _REFUSAL_TEXT_S)
        s = self.backend.state
        return s.arm_text if s.arm_text_seq > seq else None

    async def _until(self, ready: Callable[[VehicleState], bool], timeout_s: float) -> bool:
        """:meth:`_wait_for` that returns False at the timeout instead of raising."""
        try:
            await self._wait_for(ready, timeout_s, "")
        except CommandRejected:
            return False
        return True

    async def _wait_for(self, ready: Callable[[VehicleState], bool], timeout_s: float,
                        what: str) -> None:
        """Until ``ready(state)``; timeout_s 0 = forever; :class:`_Stopped` on request_stop.

        Checked at every state change (the receive loop wakes it, so the mission starts on the
        heartbeat that shows the boat armed, not up to a poll later) and at least every 0.1 s
        of the service clock for the deadline.
        """
        deadline = self.clock.now() + timeout_s if timeout_s > 0 else math.inf
        while not ready(self.backend.state):
            if self._done.is_set():
                raise _Stopped
            if self.clock.now() >= deadline:
                raise CommandRejected("wait", "TIMEOUT", what)
            self._state_changed.clear()
            waits = {asyncio.ensure_future(self._state_changed.wait()),
                     asyncio.ensure_future(
                         self.clock.sleep(min(0.1, max(deadline - self.clock.now(), 0.0))))}
            try:
                await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
            finally:
                for w in waits:
                    w.cancel()

    # ------------------------------------------------------------------ records
    def _record(self, record_type: str, /, **fields: Any) -> None:
        s = self.backend.state
        rec: dict[str, Any] = {
            "type": record_type,
            "wall_time": time.time(),
            "time_boot_s": s.time_boot_s,
            "t": self.clock.now(),
            "lat": s.lat,
            "lon": s.lon,
            "position_ned": s.position_ned,
            "mode": s.mode_name,
        }
        rec.update(fields)
        rec = json_safe(rec)
        if self._subscribers:
            ev = Event.from_record(rec)
            for q in self._subscribers:
                _offer(q, ev)
        try:
            self._queue.put_nowait(rec)
        except asyncio.QueueFull:  # never block the caller; write it here instead
            self._write(rec)

    def _escape_event(self, ev: Any, s: VehicleState, leg: int) -> None:
        d = ev.to_dict()
        said = announce(d)  # None: an escape's; else a traffic record and its STATUSTEXT
        self._record("escape" if said is None else d["kind"], leg=leg,
                     **{("event_" + k if k == "t" else k): v for k, v in d.items()})
        self.report.events.append(json_safe({"leg": leg, **d}))
        if said is not None:
            if said:
                self._say(said, mavlink.MAV_SEVERITY_NOTICE)
            return
        if d["kind"] == "trap_detected":
            self.report.traps += 1
        elif d["kind"] == "escape_ended":
            self.report.escapes += 1
        vt = d.get("virtual_target")
        if d["kind"] == "trap_detected" and vt is not None and s.position_ned is not None:
            rel = np.asarray(vt) - s.position_ned
            self._say(f"APF escape: virtual target {np.hypot(*rel):.0f} m @ "
                      f"{bearing_deg(rel):03.0f}", mavlink.MAV_SEVERITY_NOTICE)
            if self.config.named_value_float:
                self.backend.send_named_value_float("ENCL", float(d["enclosure"]))
        elif d["kind"] == "escape_ended":
            self._say(f"APF escape ended: {d.get('outcome')}")

    def _say(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        if self.config.statustext:
            self.backend.send_statustext(text, severity)

    # ------------------------------------------------------------------ end
    def _finish(self, outcome: str, reason: str) -> None:
        """End the connection (first caller wins): wakes every wait and the plan loop."""
        if self._done.is_set():
            return
        self.report.outcome = outcome
        self.report.reason = reason
        self._done.set()
        self._state_changed.set()
        self._position.set()


def _offer(q: asyncio.Queue[Event | None], item: Event | None) -> None:
    """Put without waiting; a full queue (a consumer that stopped reading) loses its oldest."""
    if q.full():
        q.get_nowait()
    q.put_nowait(item)
