"""The guidance service on one autopilot link, assembled from a config: the one place that
wires backend, clock, logs and :class:`~usv_guidance.guidance.service.GuidanceService`.

>>> async with usv_guidance.connect("udpin:0.0.0.0:14551") as boat:     # doctest: +SKIP
...     report = await boat.fly("mission.yaml", arm=True, set_guided=True)

The commands (``run``, ``mission start``, ``replay``), the soak and the closed-loop bench all
go through :class:`Companion`, so they fly the service exactly as a user's script does.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import Config
from ..errors import ConfigError
from ..guidance.backends import BACKENDS as _BACKEND_MODULES
from ..guidance.backends import backend_class
from ..guidance.backends.base import LinkOptions
from ..guidance.backends.mavsdk import mavsdk_url
from ..guidance.events import Event, EventLog, RunPaths, new_run_paths
from ..guidance.service import GuidanceService, RunReport
from ..guidance.vehicle import AutopilotClock, Clock, WallClock
from ..mavlink.codec import load_signing_key
from ..mavlink.connection import Transport
from ..mavlink.endpoint import Endpoint, parse_endpoint
from ..mavlink.tlog import TlogWriter
from ..planner.factory import PLANNERS
from ..planner.settings import PlannerConfig
from ..scenario import Scenario, load_mission, mission_from_scenario
from ..scenario.enc import DepthRules
from ..scenario.mission import Mission
from ..schema import replace_nested
from .offline import as_config

__all__ = ["Session", "Companion", "connect", "as_mission", "session"]

BACKENDS = tuple(_BACKEND_MODULES)  # the names users pick: "pymavlink" (default), "mavsdk"


@dataclass
class Session:
    """Everything a flight needs, validated: config, link, mission and where logs go.

    ``log_dir`` None writes no log files (a script that only wants the report and events).
    """

    config: Config
    endpoint: Endpoint | None
    mission: Mission | None
    planner_config: PlannerConfig
    planner: str
    backend: str
    seed: int
    log_dir: Path | None
    name: str
    signing_key: bytes | None


def as_mission(mission: str | Path | Scenario | Mission, depth: DepthRules | None = None
               ) -> Mission:
    """A loaded mission: a :class:`Mission` as is, a :class:`Scenario` converted, else a file
    (its ENC charts' depths judged against ``depth``, the config's ``boat`` section)."""
    if isinstance(mission, Mission):
        return mission
    if isinstance(mission, Scenario):
        return mission_from_scenario(mission)
    return load_mission(mission, depth)


def session(
    config: str | Path | Config | None = None,
    *,
    connect: str | Endpoint | None = None,
    mission: str | Path | Scenario | Mission | None = None,
    planner: str | None = None,
    backend: str = "pymavlink",
    seed: int = 0,
    log_dir: str | Path | None = None,
    name: str = "api",
) -> Session:
    """Validate every input (raises ConfigError naming the file and key) before anything is
    opened or written: bad input must leave nothing behind."""
    cfg = as_config(config)
    endpoint = (parse_endpoint(connect, source="<api>", key="connect")
                if isinstance(connect, str) else connect)
    m = as_mission(mission, cfg.boat) if mission is not None else None
    planner_cfg = cfg.planner
    if m is not None and m.planner_overrides:
        planner_cfg = replace_nested(planner_cfg, m.planner_overrides, source=m.source,
                                     key="planner")
    name_ = planner or cfg.service.planner
    if name_ not in PLANNERS:
        raise ConfigError("<api>", "planner", f"unknown planner {name_!r} "
                          f"(known: {', '.join(PLANNERS)})")
    if backend not in BACKENDS:
        raise ConfigError("<api>", "backend", f"unknown backend {backend!r} "
                          f"(known: {', '.join(BACKENDS)})")
    key = None
    if cfg.service.signing_key_file:
        key = load_signing_key(cfg.service.signing_key_file)
    if backend == "mavsdk":
        if endpoint is not None:
            try:
                mavsdk_url(endpoint)
            except ValueError as exc:
                raise ConfigError("<api>", "connect", str(exc)) from None
        _check_mavsdk()
        if key is not None or cfg.service.signing_required:
            raise ConfigError(cfg.source, "service.signing_key_file",
                              "MAVLink 2 signing needs the pymavlink backend")
    logs = Path(log_dir) if log_dir is not None else None
    if logs is not None and logs.exists() and not logs.is_dir():
        raise ConfigError("<api>", "log_dir", f"{logs} is not a directory")
    return Session(cfg, endpoint, m, planner_cfg, name_, backend, seed, logs, name, key)


def _check_mavsdk() -> None:
    try:
        import mavsdk  # noqa: F401
    except ModuleNotFoundError:
        raise ConfigError("<api>", "backend",
                          "mavsdk is not installed (pip install 'usv-guidance[mavsdk]')") from None


class Companion:
    """The service connected to one autopilot; an async context manager.

    Entering opens the link first, then the run's log files (so a link that cannot open
    leaves no files), then starts the service's loops. :meth:`fly` flies one mission after
    another on the same connection; :meth:`events` yields every record as a typed
    :class:`~usv_guidance.guidance.events.Event`; :meth:`run` is what the ``run`` and
    ``mission start`` commands do (the session's mission, or the autopilot's on each GUIDED).
    """

    def __init__(self, sess: Session, *, one_shot: bool = True, set_guided: bool = False,
                 arm: bool = False, on_record: Callable[[dict[str, Any]], None] | None = None,
                 transport: Transport | None = None) -> None:
        if sess.endpoint is None and transport is None:
            raise ConfigError("<api>", "connect", "no connection string given")
        self.session = sess
        self._one_shot, self._set_guided, self._arm = one_shot, set_guided, arm
        self._on_record = on_record
        self._transport = transport
        self._stack = contextlib.AsyncExitStack()
        self.backend: Any = None
        self.service: GuidanceService | None = None
        self.paths: RunPaths | None = None

    async def __aenter__(self) -> Companion:
        try:
            await self._open()
        except BaseException:
            await self._stack.aclose()
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._stack.aclose()

    async def _open(self) -> None:
        s = self.session
        cfg = s.config.service
        clock: Clock = AutopilotClock() if cfg.clock == "autopilot" else WallClock()
        options: dict[str, Any] = {}
        if self._transport is not None:
            options["transport"] = self._transport
        self.backend = backend_class(s.backend)(
            s.endpoint if s.endpoint is not None else parse_endpoint("udpin:127.0.0.1:0"),
            clock=clock, options=LinkOptions.from_service(cfg, s.signing_key), **options)
        await self._stack.enter_async_context(self.backend)
        events = self._open_logs()
        self.service = GuidanceService(
            cfg, s.planner_config, self.backend, mission=s.mission, planner_name=s.planner,
            seed=s.seed, events=events, one_shot=self._one_shot, set_guided=self._set_guided,
            arm=self._arm, on_record=self._on_record, colregs=s.config.colregs,
            depth=s.config.boat)
        await self.service.connect()
        self._stack.push_async_callback(self.service.close)

    def _open_logs(self) -> EventLog | None:
        s = self.session
        if s.log_dir is None:
            return None
        cfg = s.config.service
        paths = new_run_paths(s.log_dir, s.name)
        try:
            events = EventLog.create(paths.events, fsync=cfg.fsync_events)
            self._stack.callback(events.close)
            if cfg.tlog and backend_class(s.backend).records_tlog:
                tlog = TlogWriter.create(paths.tlog)
                self._stack.callback(tlog.close)
                self.backend.tlog = tlog
        except OSError as exc:
            raise ConfigError(str(s.log_dir), "", f"cannot write logs: {exc.strerror}") from None
        self.paths = paths
        return events

    # ------------------------------------------------------------------ what users call
    async def fly(self, mission: str | Path | Scenario | Mission, *, arm: bool = False,
                  set_guided: bool = False) -> RunReport:
        """Fly one mission (a mission or scenario file, or a loaded one) to its end.

        The report has ``reached``, ``legs_reached``, ``escapes``, ``outcome``, ``reason``...;
        the mission's own ``planner:`` overrides apply to it alone.
        """
        m = as_mission(mission, self.session.config.boat)
        pcfg = self.session.config.planner
        if m.planner_overrides:
            pcfg = replace_nested(pcfg, m.planner_overrides, source=m.source, key="planner")
        return await self._service.fly(m, arm=arm, set_guided=set_guided, planner_config=pcfg)

    async def assist(self, obstacles: Sequence[str | Path | Scenario | Mission] = (), *,
                     arm: bool = False, auto: bool = False) -> RunReport:
        """AUTO-assist the autopilot's current mission to its last item: the boat stays in
        AUTO, the service steers only where the track ahead is blocked (the autopilot's fence
        exclusions and the obstacles of these scenario or mission files; their start and goals
        are ignored). ``arm`` / ``auto``: arm and select AUTO first. The figures are in the
        report's ``assist``."""
        # moved into the EKF's frame by the service, once it knows the origin
        extra = [as_mission(m, self.session.config.boat) for m in obstacles]
        return await self._service.assist(obstacles=extra, arm=arm, auto=auto)

    def events(self) -> AsyncIterator[Event]:
        """Every record from now on, typed (``async for ev in boat.events()``)."""
        return self._service.events()

    async def run(self, beside: Callable[[Any, GuidanceService], Awaitable[None]] | None = None,
                  *, assist: bool = False) -> RunReport:
        """Fly as the commands do, to the end of the run; ``beside(backend, service)`` runs as
        a sibling task for as long (``replay`` runs its mock SITL there). ``assist``: AUTO-assist
        each mission the operator starts in AUTO instead."""
        svc = self._service
        if beside is None:
            return await svc.run(assist=assist)
        side = asyncio.ensure_future(beside(self.backend, svc))
        try:
            return await svc.run(assist=assist)
        finally:
            side.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await side

    def request_stop(self, reason: str = "stop requested") -> None:
        """End gracefully: the exit action on the mission being flown, then close."""
        self._service.request_stop(reason)

    @property
    def report(self) -> RunReport:
        return self._service.report

    @property
    def _service(self) -> GuidanceService:
        if self.service is None:
            raise RuntimeError("Companion: not connected (use it as `async with`)")
        return self.service


def connect(url: str, config: str | Path | Config | None = None, *,
            planner: str | None = None, backend: str = "pymavlink", seed: int = 0,
            log_dir: str | Path | None = None, name: str = "api",
            on_record: Callable[[dict[str, Any]], None] | None = None) -> Companion:
    """The guidance service on the autopilot at ``url`` (a pymavlink connection string:
    ``udpin:0.0.0.0:14551``, ``tcp:127.0.0.1:5760``, ``/dev/ttyUSB0,57600``), to be used as
    ``async with``. ``log_dir``: write the run's ``.events.jsonl`` and ``.tlog`` there."""
    sess = session(config, connect=url, planner=planner, backend=backend, seed=seed,
                   log_dir=log_dir, name=name)
    return Companion(sess, on_record=on_record)
