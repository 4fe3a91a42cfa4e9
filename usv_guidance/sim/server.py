"""The mock SITL as a real MAVLink peer: the sans-I/O autopilot behind sockets.

:class:`MockSitl` is what ``usv-guidance sim`` runs and what a test or ``replay`` starts
in-process. It owns one MAVLink channel per connection string (its own codec, sequence
numbers and stream intervals, like an ArduPilot serial port), steps the autopilot in fixed
20 ms ticks and paces them against the wall clock by ``speedup``.

Loop, once per tick: read every socket that has data (the event loop polls them between
ticks, so a message sent by a client is applied at the next tick boundary), apply the messages
in arrival order, step, send what the autopilot queued, then sleep if ahead of the wall clock
(``speedup`` > 0) or just yield (``speedup`` 0: as fast as possible, still serving clients
every tick). Sim time, not wall time, is in every time_boot_ms / time_usec.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ..errors import ConfigError, LinkError
from ..mavlink.codec import MavlinkCodec
from ..mavlink.connection import Transport, open_transport
from ..mavlink.endpoint import Endpoint, parse_endpoint
from ..mavlink.faults import FaultSpec, FaultyLink, models_for
from ..planner.traffic.tracks import Vessel
from ..scenario import DEFAULT_ORIGIN, Scenario, load_scenario
from .autopilot import DT_US, Autopilot, Statustext
from .config import SimConfig
from .truth import TruthRecorder

__all__ = ["MockSitl", "build_autopilot", "default_endpoints", "DEFAULT_MASTER", "DEFAULT_OUT",
           "offset_port"]

log = logging.getLogger(__name__)

DEFAULT_MASTER = "tcpin:0.0.0.0:5760"  # SITL's SERIAL0
DEFAULT_OUT = "udpout:127.0.0.1:14550"  # what sim_vehicle.py's MAVProxy adds
_PORT_STEP = 10  # ArduPilot's -I N adds 10*N to every port


def default_endpoints(instance: int = 0) -> list[str]:
    """The default links of instance ``instance``: ports offset by 10 per instance."""
    return [offset_port(DEFAULT_MASTER, instance), offset_port(DEFAULT_OUT, instance)]


def offset_port(url: str, instance: int) -> str:
    """``url`` with its port raised by 10*instance (ArduPilot's -I)."""
    head, _, port = url.rpartition(":")
    return f"{head}:{int(port) + _PORT_STEP * instance}"


def build_autopilot(scenario: Scenario | None, config: SimConfig, *, seed: int = 0,
                    truth_path: str | Path | None = None,
                    vessels: Sequence[Vessel] | None = None) -> Autopilot:
    """The autopilot of a scenario: start -> boat position, origin -> home and EKF origin
    (DEFAULT_ORIGIN when the scenario has none), obstacles -> collision truth, vessels (the
    scenario's ``vessels``, unless given) -> AIS_VESSEL and their truth. The boat faces
    ``config.start_heading_deg`` or, when that is None, its first goal."""
    from ..planner.obstacles import Obstacles

    start = (0.0, 0.0)
    heading = 0.0
    obstacles = Obstacles()
    origin = DEFAULT_ORIGIN
    if scenario is not None:
        start = (float(scenario.start[0]), float(scenario.start[1]))
        d = scenario.goals[0] - scenario.start
        heading = math.atan2(float(d[1]), float(d[0])) if float(abs(d).sum()) > 0 else 0.0
        obstacles = scenario.obstacles
        origin = scenario.origin or DEFAULT_ORIGIN
    if vessels is None:
        vessels = getattr(scenario, "vessels", None) or ()
    if config.start_heading_deg is not None:
        heading = math.radians(config.start_heading_deg)
    every = max(round(1e6 / config.truth_rate_hz / DT_US), 1)
    truth = TruthRecorder(obstacles, config.hull_radius_m, every, truth_path, vessels=vessels)
    return Autopilot(config, origin=origin, start_ne=start, start_heading_rad=heading, seed=seed,
                     truth=truth, vessels=vessels)


class MockSitl:
    """A mock ArduPilot Rover (motorboat) SITL on real sockets, run in-process.

    Parameters
    ----------
    scenario : a :class:`~usv_guidance.scenario.Scenario`, a path to one, or None (boat at the
        origin, no obstacles). ``start`` places the boat; ``origin`` is home and the EKF origin
        (so LOCAL_POSITION_NED is the scenario frame); ``obstacles`` feed the collision truth;
        ``vessels`` (when the scenario has them) move in sim time and are sent as AIS_VESSEL.
    config : the ``sim:`` section (default ``SimConfig()``: preset calm, WP_SPEED 2 m/s,
        WP_RADIUS 2 m, FS_GCS_ENABLE 0 — set it to 1 by PARAM_SET or in the config to test the
        GCS failsafe).
    seed : seeds every noise source; same seed + same inbound message sequence at the same
        ticks = identical truth track.
    speedup : sim seconds per wall second; 0 = as fast as possible (clients are still served
        between every tick).
    endpoints : pymavlink connection strings, one MAVLink channel each (SRn_* and stream
        intervals are per channel, in this order). Default :func:`default_endpoints`
        (``tcpin:0.0.0.0:5760``, ``udpout:127.0.0.1:14550``, offset by ``instance``). Port 0 in
        a listening endpoint (``udpin:127.0.0.1:0``) picks a free port: read
        :attr:`addresses` after :meth:`start`.
    instance : like ArduPilot's ``-I``: adds 10*instance to the default ports and instance to
        ``config.sysid``. Explicit ``endpoints`` are used as given.
    truth_path : also write the truth track there as it goes (``.jsonl`` or ``.csv``).
    duration_s : stop after this much sim time (None = until :meth:`stop`).
    wait_for_peer : until the first packet arrives on any link, run at real time (at most
        speedup 1) so the clock does not race ahead of a client that is still starting; the
        boat streams telemetry meanwhile, so clients that wait for a heartbeat connect.
    signing_key : a stored MAVLink 2 signing key (32 bytes), as if SETUP_SIGNING had been
        received before boot. With a key, every outgoing packet is signed; the first endpoint
        (ArduPilot's channel 0, the "secure" one) still accepts unsigned packets, the others
        accept only correctly signed ones (and RADIO_STATUS). SETUP_SIGNING at run time
        re-keys every link (refused while armed); an all-zero key turns signing off.
    reboots_s : sim times at which the autopilot reboots (fault tests): 2 s of silence, then
        a fresh boot (time_boot_ms from 0, disarmed, MANUAL, default streams) with parameters,
        mission, fence and home kept. MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (p1=1, disarmed) does
        the same on request.
    faults : link faults (:class:`~usv_guidance.mavlink.faults.FaultSpec`: loss, latency, jitter,
        duplicates, reordering, corruption, outages) on every link, both ways, in sim time and
        seeded by ``seed``, so they are exact at any speed-up (``usv-guidance sim --loss ...``).
    vessels : other vessels (:class:`~usv_guidance.planner.traffic.tracks.Vessel`, scenario frame,
        sim time from the start) instead of the scenario's own. AIS_VESSEL for them goes out as
        ArduPilot's AP_AIS sends it (``usv_guidance.sim.ais``): in the ADSB stream group, off by
        default on every link; REQUEST_DATA_STREAM for MAV_DATA_STREAM_ALL or
        SET_MESSAGE_INTERVAL for message 301 turns it on; one vessel per stream tick, shared
        round robin over all links.

    Use
    ---
    In a thread (any caller, sync or async)::

        with MockSitl(scenario, speedup=0, endpoints=["udpin:127.0.0.1:0"]) as sitl:
            port = sitl.addresses[0][1]     # connect a client to udpout:127.0.0.1:<port>
            ...
        sitl.truth.track, sitl.truth.collisions

    ``start()`` returns once every socket is bound (raising :class:`LinkError` /
    :class:`ConfigError` if one cannot be) and ``stop()`` joins the thread and closes files.
    ``wait(timeout)`` blocks until ``duration_s`` has run out. Inside an existing event loop,
    ``await sitl.run()`` instead (as a task; cancel it or call ``stop()`` to end it).

    Results (readable while running; only the sim thread writes them)
    -------
    ``truth`` : the :class:`~usv_guidance.sim.truth.TruthRecorder`: ``truth.track`` (list of
        TruthSample: t_s, n_m, e_m, psi_deg, u_m_s, r_deg_s, mode, armed, collision,
        clearance_m) and ``truth.collisions`` (list of Collision: t_s, n_m, e_m, obstacle,
        depth_m). Every collision is also sent as STATUSTEXT "Collision: hull hit obstacle K".
        With vessels, ``truth.vessel_collisions`` (VesselCollision: t_s, n_m, e_m, vessel,
        distance_m; STATUSTEXT "Collision: hull hit vessel NAME") and, per sample,
        vessel_distance_m, vessel_collision and the vessels' true positions.
    ``statustexts`` : every STATUSTEXT sent (t_us, severity, text).
    ``t_s`` : sim time; ``wall_s`` : wall time spent since the first peer packet (so
        ``t_s / wall_s`` is the real-time factor). ``autopilot`` : the emulated Rover (live
        state: inspect, or add ``autopilot.hooks`` callables run at the end of every tick in
        the sim's thread). ``error`` : what ended the thread abnormally, else None;
        ``handle_errors`` : inbound messages whose handling raised (logged and skipped).

    Timing notes: the mission protocol's resend/cancel timers (1 s / 8 s of sim time in
    ArduPilot) are stretched by the speedup (1000x at speedup 0) so a client's wall-clock
    latency does not cancel its uploads; everything else (the 3 s GUIDED timeout, the GCS
    failsafe) counts plain sim time, as in a real SITL run at that speedup.
    """

    def __init__(self, scenario: Scenario | str | Path | None = None,
                 config: SimConfig | None = None, *, seed: int = 0, speedup: float = 1.0,
                 endpoints: Sequence[str] | None = None, instance: int = 0,
                 truth_path: str | Path | None = None, duration_s: float | None = None,
                 wait_for_peer: bool = True, signing_key: bytes | None = None,
                 reboots_s: Sequence[float] = (), faults: FaultSpec | None = None,
                 vessels: Sequence[Vessel] | None = None) -> None:
        if speedup < 0 or not math.isfinite(speedup):
            raise ConfigError("<sim>", "speedup", f"expected a number >= 0, got {speedup}")
        if instance < 0 or instance > 200:
            raise ConfigError("<sim>", "instance", f"expected 0..200, got {instance}")
        if isinstance(scenario, (str, Path)):
            scenario = load_scenario(scenario)
        config = config or SimConfig()
        if instance:
            sysid = config.sysid + instance
            if sysid > 254:
                raise ConfigError("<sim>", "instance", f"sysid {sysid} would exceed 254")
            config = replace(config, sysid=sysid)
        urls = list(endpoints) if endpoints is not None else default_endpoints(instance)
        if not urls:
            raise ConfigError("<sim>", "endpoints", "at least one endpoint is needed")
        self.endpoints: list[Endpoint] = [parse_endpoint(u, source="<sim>", key=f"endpoints[{i}]")
                                          for i, u in enumerate(urls)]
        for i, ep in enumerate(self.endpoints):
            if ep.kind == "tlog":
                raise ConfigError("<sim>", f"endpoints[{i}]",
                                  f"{ep.text!r}: a tlog cannot be a link")
        self.config = config
        self.speedup = float(speedup)
        self.duration_s = duration_s
        self.wait_for_peer = wait_for_peer
        link_faults = replace(faults, reboots=()) if faults is not None else None  # reboots_s
        self.faults = link_faults if link_faults is not None and link_faults.active else None
        self._fault_seed = seed
        self.autopilot = build_autopilot(scenario, config, seed=seed, truth_path=truth_path,
                                         vessels=vessels)
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ConfigError("<sim>", "signing_key",
                                  f"expected 32 bytes, got {len(signing_key)}")
            self.autopilot.signing_key = bytes(signing_key)
        for t in reboots_s:
            self.autopilot.schedule_reboot(t)
        # mission upload resend/cancel timers in wall terms (speedup 0 runs ~500x)
        self.autopilot.mission.time_scale = max(self.speedup, 1.0) if self.speedup else 1000.0
        self.addresses: list[tuple[str, int] | None] = []
        self.wall_s = 0.0  # wall time spent stepping (after the first peer packet)
        self.handle_errors = 0  # inbound messages whose handling raised (logged, skipped)
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    # ------------------------------------------------------------------ results
    @property
    def truth(self) -> TruthRecorder:
        assert self.autopilot.truth is not None
        return self.autopilot.truth

    @property
    def statustexts(self) -> list[Statustext]:
        return self.autopilot.statustexts

    @property
    def error(self) -> BaseException | None:
        """What ended the sim thread abnormally, if anything (None while fine)."""
        return self._error

    @property
    def t_s(self) -> float:
        return self.autopilot.t_us / 1e6

    @property
    def sysid(self) -> int:
        return self.autopilot.sysid

    # ------------------------------------------------------------------ thread API
    def start(self, timeout_s: float = 10.0) -> MockSitl:
        """Run in a daemon thread; return once every endpoint is open."""
        if self._thread is not None:
            raise RuntimeError("MockSitl already started")
        self._thread = threading.Thread(target=self._thread_main, name="usv-guidance.mock-sitl",
                                        daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            self.stop()
            raise LinkError(f"mock SITL did not open its endpoints within {timeout_s} s")
        if self._error is not None:
            self.stop()
            raise self._error
        return self

    def stop(self, timeout_s: float = 10.0) -> None:
        """Ask the loop to end, wait for it, close sockets and the truth file. Idempotent."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the run ends (``duration_s`` reached or stopped); True if it did."""
        return self._done.wait(timeout_s)

    def __enter__(self) -> MockSitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _thread_main(self) -> None:
        try:
            asyncio.run(self.run())
        except BaseException as exc:  # noqa: BLE001 - handed to the starting thread
            if self._ready.is_set():
                log.error("mock SITL thread ended: %r", exc)
            self._error = exc
            self._ready.set()

    # ------------------------------------------------------------------ the loop
    async def run(self) -> None:
        """The sim loop as a coroutine (what :meth:`start` runs in its thread)."""
        transports: list[Transport] = []
        readers: list[asyncio.Task] = []
        try:
            for ep in self.endpoints:
                transports.append(await open_transport(ep))
            self.addresses = [t.local_address for t in transports]
            if self.faults is not None:
                transports[:] = self._faulty(transports)
            self._ready.set()
            log.info("mock SITL sysid %d on %s", self.sysid,
                     ", ".join(str(ep) for ep in self.endpoints))
            await self._loop(transports, readers)
        finally:
            self._ready.set()
            for task in readers:
                task.cancel()
            for task in readers:
                with contextlib.suppress(asyncio.CancelledError, LinkError):
                    await task
            for t in transports:
                t.close()
            self.truth.close()
            self._done.set()

    async def _loop(self, transports: list[Transport], readers: list[asyncio.Task]) -> None:
        ap = self.autopilot
        inbound: list[tuple[int, list]] = []
        codecs = [(ap.add_link(), MavlinkCodec(ap.sysid, 1), t) for t in transports]
        keyed = self._apply_signing(codecs, None)
        for link, codec, t in codecs:
            readers.append(asyncio.create_task(self._reader(link, codec, t, inbound),
                                               name=f"usv-guidance.mock-sitl.rx{link}"))
        end_us = None if self.duration_s is None else round(self.duration_s * 1e6)
        peer_seen = not self.wait_for_peer
        wall0 = time.monotonic()
        sim0 = 0
        logged = len(ap.statustexts)
        while not self._stop.is_set() and (end_us is None or ap.t_us < end_us):
            if inbound:
                self._apply(inbound)
                keyed = self._apply_signing(codecs, keyed)
                if not peer_seen:
                    peer_seen = True
                    wall0, sim0 = time.monotonic(), ap.t_us
            ap.step()
            for link, codec, t in codecs:
                data = codec.encode_all(ap.outgoing(link)) + ap.forwarded(link)
                if data:
                    t.send(data)
            for st in ap.statustexts[logged:]:
                log.info("STATUSTEXT %d: %s", st.severity, st.text)
            logged = len(ap.statustexts)
            speed = self.speedup if peer_seen else (min(self.speedup, 1.0) or 1.0)
            ahead = (ap.t_us - sim0) / 1e6 / speed - (time.monotonic() - wall0) if speed else 0
            await asyncio.sleep(ahead if ahead > 0.001 else 0)  # always yield: serve sockets
            if peer_seen:
                self.wall_s = time.monotonic() - wall0

    def _faulty(self, transports: list[Transport]) -> list[Transport]:
        """Every link through the fault models, in sim time; delivered after every tick."""
        assert self.faults is not None
        ap = self.autopilot
        links = []
        for i, t in enumerate(transports):
            to_mock, from_mock = models_for(self.faults, 1000 * self._fault_seed + i)
            links.append(FaultyLink(t, from_mock, to_mock, lambda: ap.t_us / 1e6))
        ap.hooks.append(lambda _ap: [link.pump() for link in links])
        log.info("mock SITL: link faults %s", self.faults.describe())
        return links  # type: ignore[return-value]

    def _apply(self, inbound: list[tuple[int, list]]) -> None:
        """Hand every message received since the last tick to the autopilot, in order."""
        batch = inbound[:]
        inbound.clear()
        for link, msgs in batch:
            for msg in msgs:
                try:
                    self.autopilot.handle(msg, link)
                except Exception:  # noqa: BLE001 - a peer's odd message must not sink the boat
                    self.handle_errors += 1
                    log.exception("mock SITL: error handling %s from %d/%d", msg.get_type(),
                                  msg.get_srcSystem(), msg.get_srcComponent())

    def _apply_signing(self, codecs: list, current: bytes | None) -> bytes | None:
        """Re-key every link's codec when the autopilot's signing key changed."""
        key = self.autopilot.signing_key
        if key == current:
            return current
        for link, codec, _ in codecs:
            if key is None:
                codec.disable_signing()
            else:
                ts = self.autopilot.signing_timestamp or None
                codec.set_signing(key, accept_unsigned=link == 0, link_id=link,
                                  initial_timestamp=ts)
        log.info("mock SITL: MAVLink 2 signing %s", "on" if key else "off")
        return key

    @staticmethod
    async def _reader(link: int, codec: MavlinkCodec, t: Transport,
                      inbound: list[tuple[int, list]]) -> None:
        while True:
            try:
                data = await t.recv()
            except LinkError:
                return
            msgs = codec.receive_data(data)
            if msgs:
                inbound.append((link, msgs))
