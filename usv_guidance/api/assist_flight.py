"""AUTO-assist flights, measured: an operator's mission uploaded to the mock or the real SITL,
flown in AUTO with the service assisting (armed and AUTO selected by it), judged on the
simulator's truth.

* :class:`AssistMission` is a mission of 3-8 waypoints after home (optionally a
  DO_CHANGE_SPEED after the first, an RTL at the end) whose legs cross obstacles (circles,
  polygons, a chart), in a scenario's frame; :data:`MISSIONS` are the bench's.
* :func:`fly_assist` uploads it by the mission protocol as a ground station would (to the mock's
  core before it runs; to the real SITL over SERIAL1, the truth link, once the service holds
  SERIAL0), runs :meth:`Companion.assist <usv_guidance.api.companion.Companion.assist>` with
  ``arm`` and ``auto`` to the mission's end and returns an :class:`AssistResult`: reached,
  hull contacts on the truth (the mock's own, SIMSTATE on the real SITL), time in GUIDED,
  take-overs, hand-backs, the distance flown while armed.
* ``with_obstacles=False`` is the baseline: the obstacles neither in the water nor given to
  the service, the mission flown in plain AUTO; the extra distance is against it.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..config import Config
from ..errors import CommandRejected
from ..geo import ned_to_latlon
from ..mavlink.codec import MavlinkCodec, mavlink
from ..mavlink.connection import Transport
from ..mavlink.endpoint import free_udp_port, parse_endpoint
from ..mavlink.missions import upload_items
from ..scenario import DEFAULT_ORIGIN, Scenario, parse_scenario
from ..sim.server import MockSitl
from ..sim.truth import TruthSample
from .ardupilot import ardupilot_sitl, free_instance, scenario_home
from .companion import Companion, session
from .offline import as_config
from .simstate import SimstateTruth, follow_simstate

__all__ = ["AssistMission", "AssistResult", "MISSIONS", "fly_assist", "mission_messages",
           "extra_distance", "upload_to_core"]

_GLOBAL_REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
_CHARTS = Path(__file__).resolve().parents[1] / "data" / "charts"
_GCS = (255, 190)
_UPLOAD_ATTEMPTS = 120  # 0.5 s wall apart: a minute for a booting Rover to take a mission


@dataclasses.dataclass(frozen=True)
class AssistMission:
    """Waypoints (n, e) in the scenario's frame after home (the start), obstacles as scenario
    entries; ``speed``: a DO_CHANGE_SPEED after the first waypoint; ``rtl``: an RTL at the
    end; ``scenario_extra``: further scenario keys (``origin``, ``charts``...)."""

    name: str
    waypoints: tuple[tuple[float, float], ...]
    obstacles: tuple[dict[str, Any], ...] = ()
    speed: float | None = None
    rtl: bool = False
    start: tuple[float, float] = (0.0, 0.0)
    scenario_extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    source: str = ""  # charts are relative to this file's folder

    def items(self) -> list[tuple[int, int, float, float, float, float]]:
        """(frame, command, p1, p2, n, e) per item, item 0 home (the start)."""
        out = [(mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0,
                *self.start)]
        for i, (n, e) in enumerate(self.waypoints):
            out.append((_GLOBAL_REL, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, n, e))
            if i == 0 and self.speed is not None:
                out.append((mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1.0,
                            self.speed, 0.0, 0.0))
        if self.rtl:
            out.append((mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0,
                        0.0, 0.0, 0.0))
        return out

    def scenario(self, with_obstacles: bool = True) -> Scenario:
        # An explicit origin: the service moves the obstacles from it into the EKF's frame
        # (a real Rover's EKF origin is where GPS first fixed, metres from home).
        o = DEFAULT_ORIGIN
        data: dict[str, Any] = {"name": self.name, "start": list(self.start),
                                "goals": [list(w) for w in self.waypoints],
                                "origin": {"lat": o.lat, "lon": o.lon}}
        if with_obstacles:
            data.update(self.scenario_extra)
            data["obstacles"] = list(self.obstacles)
        else:
            data.update({k: v for k, v in self.scenario_extra.items() if k == "origin"})
        return parse_scenario(data, source=self.source or f"<{self.name}>")

    @property
    def length_m(self) -> float:
        pts = [self.start, *self.waypoints] + ([self.start] if self.rtl else [])
        return sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))


MISSIONS = (
    AssistMission("three_circles", ((80, 0), (80, 80), (0, 80)),
                  ({"center": [40, 2], "radius": 8}, {"center": [82, 40], "radius": 6},
                   {"center": [40, 78], "radius": 7})),
    AssistMission("polygon_and_speed", ((70, 0), (70, 70), (140, 70), (140, 0)),
                  ({"polygon": [[30, -6], [42, -6], [42, 5], [30, 5]]},
                   {"center": [105, 71], "radius": 8}), speed=2.5),
    AssistMission("rtl_home", ((60, 0), (60, 60), (120, 60)),
                  ({"center": [60, 30], "radius": 7},), rtl=True),
    # Round an islet of the Turku archipelago chart (GSHHG coastline, usv_guidance/data/charts).
    AssistMission("chart_islet", ((-1100, 1190), (-1100, 1260), (-1320, 1225)),
                  start=(-1320, 1190),
                  scenario_extra={"origin": {"lat": 60.2, "lon": 21.5},
                                  "charts": ["turku_6km.geojson"], "chart_margin_m": 300},
                  source=str(_CHARTS / "chart_islet.yaml")),
)


@dataclasses.dataclass(frozen=True)
class AssistResult:
    """One assisted (or baseline) flight, on the simulator's truth."""

    mission: str
    autopilot: str
    obstacles: bool
    outcome: str
    reason: str
    reached: bool
    hull_contacts: int
    distance_m: float
    sim_s: float
    wall_s: float
    assist: dict[str, Any]
    records: tuple[dict[str, Any], ...]
    track: tuple[TruthSample, ...]

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [r for r in self.records if r["type"] == kind]

    @property
    def guided_share(self) -> float:
        return float(self.assist.get("guided_share", 0.0))

    @property
    def takeovers(self) -> int:
        return int(self.assist.get("takeovers", 0))

    @property
    def handbacks(self) -> int:
        return int(self.assist.get("handbacks", 0))


def extra_distance(flown: AssistResult, baseline: AssistResult) -> float:
    """The distance flown over the baseline's, as a fraction of the baseline's."""
    if baseline.distance_m <= 0:
        return math.nan
    return flown.distance_m / baseline.distance_m - 1.0


def mission_messages(mission: AssistMission, target: tuple[int, int], origin: Any
                     ) -> list[mavlink.MAVLink_message]:
    """The mission as MISSION_ITEM_INT messages to ``target``, positions from ``origin``."""
    mav = mavlink.MAVLink(None)
    out = []
    for seq, (frame, cmd, p1, p2, n, e) in enumerate(mission.items()):
        x = y = 0
        if frame != mavlink.MAV_FRAME_MISSION:
            lat, lon = ned_to_latlon(n, e, origin.lat, origin.lon)
            x, y = round(float(lat) * 1e7), round(float(lon) * 1e7)
        out.append(mav.mission_item_int_encode(*target, seq, frame, cmd, 0, 1, p1, p2, 0, 0,
                                               x, y, 0.0, mavlink.MAV_MISSION_TYPE_MISSION))
    return out


class _CoreExchange:
    """The mission protocol straight into the mock's sans-I/O core, on a link of its own."""

    def __init__(self, autopilot: Any, target: tuple[int, int]) -> None:
        self.ap, self.target = autopilot, target
        self.link = autopilot.add_link()
        self.codec = MavlinkCodec(*_GCS)

    def send(self, msg: mavlink.MAVLink_message) -> None:
        msg.pack(self.codec.mav)  # a header (source 255/190), as if received
        self.ap.handle(msg, self.link)

    async def expect(self, match: Callable[[Any], bool], timeout_s: float) -> Any:
        for _ in range(3):  # the core replies within a tick
            found = next((m for m in self.ap.outgoing(self.link) if match(m)), None)
            if found is not None:
                return found
            self.ap.step()
        return None

    def drain(self, _ap: Any) -> None:
        for _ in self.ap.outgoing(self.link):  # nobody reads this link after the upload
            pass


def upload_to_core(autopilot: Any, mission: AssistMission,
                   target: tuple[int, int] = (1, 1)) -> None:
    """``mission`` into the mock's core (:class:`~usv_guidance.sim.autopilot.Autopilot`) by
    the mission protocol, from a ground station's link of its own, before it runs."""
    gcs = _CoreExchange(autopilot, target)
    origin = mission.scenario().origin or DEFAULT_ORIGIN
    asyncio.run(upload_items(gcs, mission_messages(mission, target, origin)))
    autopilot.hooks.append(gcs.drain)


class _LinkExchange:
    """The mission protocol over an open transport (the real SITL's SERIAL1)."""

    def __init__(self, transport: Transport, codec: MavlinkCodec, target: tuple[int, int]
                 ) -> None:
        self.transport, self.codec, self.target = transport, codec, target
        self._pending: list[Any] = []

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.transport.send(self.codec.encode(msg))

    def forget(self) -> None:
        """Drop what was received and not yet matched (a transfer given up)."""
        self._pending.clear()

    async def expect(self, match: Callable[[Any], bool], timeout_s: float) -> Any:
        try:
            async with asyncio.timeout(timeout_s):
                while True:
                    while self._pending:
                        m = self._pending.pop(0)
                        if match(m):
                            return m
                    self._pending.extend(self.codec.receive_data(await self.transport.recv()))
        except TimeoutError:
            return None


async def fly_assist(mission: AssistMission, config: str | Path | Config | None = None, *,
                     autopilot: str = "mock", with_obstacles: bool = True,
                     sitl: str | os.PathLike[str] | None = None, speedup: float = 30.0,
                     max_sim_s: float | None = None, log_dir: str | Path | None = None,
                     on_record: Callable[[dict[str, Any]], None] | None = None,
                     instance: int | None = None) -> AssistResult:
    """Upload ``mission`` and fly it assisted to its end (see the module docstring);
    ``autopilot`` "mock" (speedup 0) or "real" (ArduPilot's SITL at ``sitl``, at
    ``speedup``). ``max_sim_s``: the sim-time budget (default 4x the mission at cruise + 120 s).
    """
    cfg = as_config(config)
    sc = mission.scenario(with_obstacles)
    records: list[dict[str, Any]] = []

    def record(r: dict[str, Any]) -> None:
        records.append(r)
        if on_record is not None:
            on_record(r)

    sess = session(cfg, log_dir=log_dir, name=f"assist-{mission.name}")
    budget = max_sim_s if max_sim_s is not None else (
        4.0 * mission.length_m / cfg.service.cruise_speed_m_s + 120.0)
    target = (cfg.service.autopilot_sysid, cfg.service.autopilot_compid)
    origin = sc.origin or DEFAULT_ORIGIN
    wall0 = time.perf_counter()
    obstacles = [sc] if with_obstacles else []
    if autopilot == "real":
        truth = SimstateTruth(sc, cfg.sim.hull_radius_m, target)
        uploaded = asyncio.Event()

        async def upload(transport: Transport, codec: MavlinkCodec) -> None:
            # Rover answers MAV_MISSION_NO_SPACE until its mission storage is up, a few
            # seconds of sim time after boot (once, UNSUPPORTED, from a transfer cut short by
            # that): start the upload again, afresh, until it takes the mission.
            link = _LinkExchange(transport, codec, target)
            for attempt in range(_UPLOAD_ATTEMPTS):
                try:
                    await upload_items(link, mission_messages(mission, target, origin),
                                       timeout_s=3.0)
                    break
                except CommandRejected:
                    if attempt == _UPLOAD_ATTEMPTS - 1:
                        raise
                    await asyncio.sleep(0.5)
                    link.forget()
            uploaded.set()

        with ardupilot_sitl(sitl, instance=instance if instance is not None else
                            free_instance(), speedup=speedup, home=scenario_home(sc)) as running:
            sess = dataclasses.replace(sess, endpoint=parse_endpoint(running.url))
            async with Companion(sess, one_shot=True, on_record=record) as boat:

                def over_budget(t: SimstateTruth) -> None:
                    # from the first truth, not the boot: Rover takes ~90 s of sim time to
                    # get its GPS and EKF up
                    if t.track and t.t_s - t.track[0].t_s > budget:
                        boat.request_stop(f"sim time budget of {budget:.0f} s used up")

                side = asyncio.ensure_future(follow_simstate(
                    running.serial_url(1), truth, autopilot=target, on_message=over_budget,
                    before=upload))
                try:
                    await _first(uploaded.wait(), side)
                    report = await boat.assist(obstacles, arm=True, auto=True)
                finally:
                    side.cancel()
                    with contextlib.suppress(asyncio.CancelledError):
                        await side
        track, contacts, sim_s = truth.track, len(truth.collisions), truth.t_s
    else:
        port = free_udp_port()
        mock = MockSitl(sc, cfg.sim, speedup=0.0, endpoints=[f"udpout:127.0.0.1:{port}"])
        gcs = _CoreExchange(mock.autopilot, target)
        await upload_items(gcs, mission_messages(mission, target, origin))
        mock.autopilot.hooks.append(gcs.drain)
        sess = dataclasses.replace(sess, endpoint=parse_endpoint(f"udpin:127.0.0.1:{port}"))
        async with Companion(sess, one_shot=True, on_record=record) as boat:
            mock.autopilot.hooks.append(
                lambda ap: ap.t_us / 1e6 > budget and boat.request_stop(
                    f"sim time budget of {budget:.0f} s used up"))
            side = asyncio.ensure_future(mock.run())
            try:
                report = await boat.assist(obstacles, arm=True, auto=True)
            finally:
                side.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await side
        track, contacts, sim_s = mock.truth.track, len(mock.truth.collisions), mock.t_s
    armed = [s for s in track if s.armed]
    distance = sum(math.hypot(b.n_m - a.n_m, b.e_m - a.e_m)
                   for a, b in zip(armed, armed[1:], strict=False))
    return AssistResult(mission.name, autopilot, with_obstacles, report.outcome, report.reason,
                        report.reached, contacts, distance, sim_s, time.perf_counter() - wall0,
                        dict(report.assist), tuple(records), tuple(track))


async def _first(wait: Any, side: asyncio.Future[Any]) -> None:
    """Until ``wait`` is done; the side task's error if it ends first."""
    waiter = asyncio.ensure_future(wait)
    try:
        await asyncio.wait({waiter, side}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        waiter.cancel()
    if not waiter.done() or waiter.cancelled():
        side.result()  # raises the side task's error
        raise RuntimeError("the truth link ended before the mission was uploaded")
