"""The emulated ArduPilot Rover (motorboat), sans-I/O: messages in, messages out, fixed ticks.

:class:`Autopilot` is a pure object. Drive it in memory::

    ap = Autopilot(SimConfig(), seed=1)
    link = ap.add_link()
    ap.handle(msg, link)        # a decoded pymavlink message from a peer on that link
    ap.step()                   # one 50 Hz tick: 20000 us of sim time
    for out in ap.outgoing(link):
        ...                     # pymavlink messages to pack and send, in order

``handle`` acts at once (between ticks, i.e. at a tick boundary) and queues its replies;
``step`` runs failsafes, the mode, the navigation law, the plant and the telemetry schedule.
Nothing here reads a clock, a socket or a file (the truth recorder, if given, may write one).

The class is a facade over ArduPilot's own seams, each a mixin module named after the
ArduPilot source it mirrors (as Rover's methods are spread over failsafe.cpp, mode*.cpp,
GCS_MAVLink_Rover.cpp): gcs.py (GCS_Common handlers), commands.py (COMMAND_LONG/INT),
guided.py (mode_guided.cpp), mode.py (mode changes, loiter, RTL), failsafe.py, arming.py,
fence.py (AC_Fence destination check). Around them: mode_numbers.py (mode numbers), nav.py (the
navigation controllers), auto.py (AUTO's mission runner), mission.py (mission/fence protocol),
streams.py (per-link intervals), routing.py (MAVLink_routing between links), telemetry.py
(message contents), params.py, dynamics.py (the boat), location.py, truth.py.

Behaviour follows ArduPilot Rover's MAVLink interface (its source files are named where each
rule lives) and the motorboat model of ``sim/dynamics.py``.
Where the mock simplifies, the docstring of the method
says so. Deliberate differences from a real SITL, all documented in the README:

* home and the EKF origin are the scenario origin (the real SITL uses its boot location), so
  LOCAL_POSITION_NED is the scenario frame;
* no RC receiver: MANUAL/ACRO/STEERING/SIMPLE drift with motors idle, FS_THR_ENABLE is 0;
* parameter names are Rover 4.6's (SYSID_THISMAV, SYSID_MYGCS, SRn_*); SET_MODE is acked
  with COMMAND_ACK(command=11) as 4.x does.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..planner.traffic.tracks import Vessel
from ..scenario import DEFAULT_ORIGIN, GeoOrigin
from . import telemetry
from .ais import AIS_VESSEL_ID, STATIC_INTERVAL_S, AisSender
from .arming import ArmingMixin
from .auto import AutoMode
from .commands import CommandsMixin
from .config import SimConfig
from .dynamics import (
    DT_US,
    BoatState,
    Disturbances,
    LagBuffer,
    Plant,
    drift_ground_speed,
    tide_velocity,
    wrap_2pi,
)
from .failsafe import GCS_CHECK_TICKS, FailsafeMixin
from .gcs import CRITICAL, INFO, GcsMixin
from .guided import GuidedMixin, GuidedState
from .location import latlon_e7_to_ne, ne_to_latlon
from .mission import MISSION, MissionItem, MissionStore
from .mode import ModeMixin
from .mode_numbers import MANUAL, MODE_NAMES, MODE_NUMBERS
from .nav import Estimate, Navigator, NavLimits
from .params import ParamTable
from .routing import Router
from .streams import LinkStreams
from .truth import TruthRecorder

__all__ = ["Autopilot", "MODE_NAMES", "MODE_NUMBERS", "DT_US", "Statustext"]

log = logging.getLogger(__name__)

_DT = DT_US / 1e6
_PARAMS_PER_TICK = 20


@dataclass(frozen=True)
class Statustext:
    """A STATUSTEXT the autopilot sent, kept for tests and the CLI log."""

    t_us: int
    severity: int
    text: str


_FORWARD_QUEUE = 256


@dataclass
class _Link:
    streams: LinkStreams
    out: deque = field(default_factory=deque)
    params_pending: deque = field(default_factory=deque)
    # other peers' packets routed here, as they came; bounded as a UART's tx space is (routing
    # skips a link without room), so a link nobody drains cannot grow without end
    forwarded: deque = field(default_factory=lambda: deque(maxlen=_FORWARD_QUEUE))


class Autopilot(GcsMixin, CommandsMixin, GuidedMixin, ModeMixin, FailsafeMixin, ArmingMixin):
    """ArduPilot Rover with FRAME_CLASS=2 and the boat it drives.

    Parameters
    ----------
    config : the ``sim:`` section.
    origin : geodetic origin of the local frame; home and EKF origin (default SITL's CMAC).
    start_ne : (n, e) start position in metres in that frame.
    start_heading_rad : initial heading (0 = north).
    seed : feeds every noise stream (numpy SeedSequence).
    truth : optional recorder of the true track and hull contacts.
    vessels : other vessels ([n, e] frame, sim time from the start); AP_AIS sends them as
        AIS_VESSEL on the links that stream it (one sender shared by every link, as AP_AIS's
        round robin and per-vessel last-send time are).
    """

    def __init__(self, config: SimConfig, *, origin: GeoOrigin = DEFAULT_ORIGIN,
                 start_ne: tuple[float, float] = (0.0, 0.0), start_heading_rad: float = 0.0,
                 seed: int = 0, truth: TruthRecorder | None = None,
                 vessels: Sequence[Vessel] = ()) -> None:
        self.config = config
        self.params = ParamTable(config)
        self.sysid = config.sysid
        self.origin = origin
        self.home = origin
        self.t_us = 0  # sim time since the simulation started (truth, physics)
        self.boot_us = 0  # sim time of the last boot: wire timestamps count from here
        self.boots = 1
        self._booting_until_us = 0  # silent while a reboot is in progress
        self._boot_pending = False  # the boot's channel reset has not run yet
        self._origin_announced = False  # GPS_GLOBAL_ORIGIN/HOME_POSITION sent at EKF origin
        self._reboots_at: list[int] = []
        self.tick = 0
        self.mode = MANUAL  # INITIAL_MODE 0
        self.armed = False
        self.plant = Plant(config.plant, BoatState(start_ne[0], start_ne[1],
                                                   wrap_2pi(start_heading_rad)), _DT)
        self.dist = Disturbances(config.disturbances(), seed, _DT)
        self._gps_lag = LagBuffer(5, start_ne[0], start_ne[1])  # 0.1 s GPS latency
        self.gps_pos = start_ne
        self.nav = Navigator(_DT)
        self.guided = GuidedState()
        self.truth = truth
        self.vessels = tuple(vessels)
        self.ais = self._ais_sender()
        self.statustexts: list[Statustext] = []
        self.mission = MissionStore(self._home_item)
        self._links: dict[int, _Link] = {}
        self.router = Router(self.sysid)
        self._speed_override: float | None = None
        self.loiter_point: tuple[float, float] | None = None
        self.auto = AutoMode(self.mission, self.nav, self)
        self._rtl_reached = False
        self._gcs_seen_us: int | None = None
        self._fs_bits = 0
        self._fs_triggered = 0
        self._fs_start_us = 0
        self._position_ready_us = int(config.autopilot.position_ready_s * 1e6)
        self.est = self._estimate()
        self.hooks: list[Callable[[Autopilot], None]] = []  # called at the end of every tick
        self._after_ack: list[mav.MAVLink_message] = []  # sent right after a COMMAND_ACK
        self._text_id = 0
        self._reboot_after_ack = False
        # MAVLink 2 signing key applied to every link (SETUP_SIGNING); the socket server reads
        # it after each message and re-keys its codecs, as GCS_Signing does for all channels.
        self.signing_key: bytes | None = None
        self.signing_timestamp = 0
        self._limits_key: tuple[int, float | None] | None = None
        self._limits_cache: NavLimits | None = None

    # ================================================================== public API
    def add_link(self) -> int:
        """Open a MAVLink channel; returns its id. Streams start at the SRn defaults."""
        link_id = len(self._links)
        self._links[link_id] = _Link(LinkStreams(self.params.stream_rates(link_id), self.t_us))
        return link_id

    @property
    def links(self) -> list[int]:
        return list(self._links)

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def state(self) -> BoatState:
        """The true state (n, e, psi, u, r)."""
        return self.plant.state

    @property
    def position_ready(self) -> bool:
        return self.t_us >= self._position_ready_us

    def outgoing(self, link_id: int) -> Iterator[mav.MAVLink_message]:
        """Yield and forget every message queued for ``link_id``."""
        q = self._links[link_id].out
        while q:
            yield q.popleft()

    def forwarded(self, link_id: int) -> bytes:
        """Take the packets routed to ``link_id`` from other links (sent as they came)."""
        q = self._links[link_id].forwarded
        data = b"".join(q)
        q.clear()
        return data

    def handle(self, msg: mav.MAVLink_message, link_id: int) -> None:
        """Apply one decoded message from a peer on ``link_id``; replies are queued, and the
        message is routed to the other links as GCS_MAVLINK::packetReceived() does."""
        kind = msg.get_type()
        if self.booting or not self._accept_packet(msg):
            return
        local, to = self.router.check_and_forward(link_id, msg, self.links)
        for other in to:
            self._links[other].forwarded.append(msg.get_msgbuf())
        if not local or not self._addressed_to_me(msg):
            return
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, msg, link_id)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` fixed ticks (lockstep: time moves only here)."""
        for _ in range(n):
            self._tick()

    def _tick(self) -> None:
        """One tick, in Rover's own order: failsafe, mode + navigation,
        disturbances, plant, sensors, truth, telemetry."""
        if self._reboots_at and self.t_us >= self._reboots_at[0]:
            self._reboots_at.pop(0)
            self.reboot()
        if self.tick % GCS_CHECK_TICKS == 0:
            self._gcs_failsafe_check()
        lim = self._limits()
        u_cmd, r_cmd = self._run_mode(lim)
        prev = (self.plant.state.n, self.plant.state.e)
        self.dist.step()
        tn, te = tide_velocity(self.params["SIM_TIDE_SPEED"], self.params["SIM_TIDE_DIR"],
                               self.armed)
        drift_n, drift_e = self.dist.cn + tn, self.dist.ce + te
        if self.nav.speed_control:
            u_cmd -= drift_ground_speed(drift_n, drift_e, self.plant.state.psi)
        self.plant.step(u_cmd, r_cmd, drift_n, drift_e)
        self.t_us += DT_US
        self.tick += 1
        s = self.plant.state
        self.gps_pos = self._gps_lag.push(s.n, s.e)
        self.est = self._estimate()
        if self.truth is not None:
            for hit in self.truth.observe(self.tick, self.t_us, prev, s.n, s.e, s.psi, s.u,
                                          s.r, self.mode_name, self.armed):
                self.send_text(CRITICAL, hit.text)
        if self.booting:
            for link in self._links.values():
                link.out.clear()  # a booting autopilot sends nothing
        else:
            if self._boot_pending:
                self._booted()
            if not self._origin_announced and self.position_ready:
                self._announce_origin()
            for link, reply in self.mission.update(self.t_us):
                self._links[link].out.append(reply)
            self._telemetry()
        for hook in self.hooks:
            hook(self)

    def send_text(self, severity: int, text: str) -> None:
        """STATUSTEXT on every link (GCS_SEND_TEXT); over 50 characters it is sent in
        chunks sharing a non-zero id, as MAVLink 2 allows."""
        self.statustexts.append(Statustext(self.t_us, severity, text))
        raw = text.encode()[:250]
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)] or [b""]
        text_id = 0
        if len(chunks) > 1:
            self._text_id = self._text_id % 65535 + 1
            text_id = self._text_id
        for link in self._links.values():
            for k, chunk in enumerate(chunks):
                link.out.append(mav.MAVLink_statustext_message(severity, chunk, text_id, k))

    # ================================================================== reboot
    @property
    def booting(self) -> bool:
        return self.t_us < self._booting_until_us

    def schedule_reboot(self, at_s: float) -> None:
        """Reboot when sim time reaches ``at_s`` (the fault schedule of a soak test)."""
        self._reboots_at = sorted([*self._reboots_at, int(at_s * 1e6)])

    def reboot(self, boot_s: float = 2.0) -> None:
        """Power-cycle the autopilot, not the boat: ``boot_s`` of silence (nothing sent,
        nothing heard), then a fresh boot: time_boot_ms from 0, disarmed, INITIAL_MODE,
        default stream rates, no GCS seen yet. Parameters, the mission, the fence, home and
        the signing key are stored, so they survive; the hull keeps drifting meanwhile."""
        self.armed = False
        self.mode = int(self.params["INITIAL_MODE"])
        self.nav.stop_wp()
        self.nav.idle()
        self.guided = GuidedState()
        self.auto.reset()
        self._speed_override = None
        self.loiter_point = None
        self._rtl_reached = False
        self._gcs_seen_us = None
        self._fs_bits = self._fs_triggered = 0
        self.ais = self._ais_sender()  # AP_AIS's vessel list is RAM
        self.router.reset()  # and so is the routing table
        self._booting_until_us = self.t_us + int(boot_s * 1e6)
        self._boot_pending = True
        self._origin_announced = False
        self.boot_us = self._booting_until_us
        self._position_ready_us = self.boot_us + int(
            self.config.autopilot.position_ready_s * 1e6)
        self.boots += 1
        log.info("autopilot reboot at %.2f s sim time (boot %d)", self.t_us / 1e6, self.boots)

    def _ais_sender(self) -> AisSender:
        """AP_AIS after a boot: an empty vessel list that hears the simulator's next static
        reports (every 6 min of sim time since the start) but not the ones already sent."""
        n = self.t_us // int(STATIC_INTERVAL_S * 1e6) + 1
        return AisSender(self.vessels, self.origin, static_after_s=n * STATIC_INTERVAL_S)

    def _announce_origin(self) -> None:
        """The EKF got its origin and home was set: AP_AHRS sends GPS_GLOBAL_ORIGIN and
        HOME_POSITION to every channel, and EKF3 says so."""
        self._origin_announced = True
        self.send_text(INFO, "EKF3 IMU0 origin set")
        self.send_text(INFO, "EKF3 IMU0 is using GPS")
        snap = self.snapshot()
        self.broadcast(telemetry.gps_global_origin(snap))
        self.broadcast(telemetry.home_position(snap))

    def _booted(self) -> None:
        """The first tick after a boot: fresh channels at their default stream rates."""
        self._boot_pending = False
        for link_id, link in self._links.items():
            link.out.clear()
            link.params_pending.clear()
            link.streams = LinkStreams(self.params.stream_rates(link_id), self.t_us)

    def _reply(self, link_id: int, msg: mav.MAVLink_message) -> None:
        self._links[link_id].out.append(msg)

    def broadcast(self, msg: mav.MAVLink_message) -> None:
        for link in self._links.values():
            link.out.append(msg)

    # ================================================================== telemetry
    def _telemetry(self) -> None:
        """The streams due this tick, all built from one snapshot (taken when first needed)."""
        snap: telemetry.Snapshot | None = None
        for link in self._links.values():
            for msg_id in link.streams.due(self.t_us):
                snap = snap or self.snapshot()
                out = self._make(msg_id, snap)
                if out is not None:
                    link.out.append(out)
            for _ in range(min(_PARAMS_PER_TICK, len(link.params_pending))):
                i = link.params_pending.popleft()
                name = self.params.name_at(i)
                if name is not None:
                    link.out.append(telemetry.param_value(self.params, name, i))

    def _make(self, msg_id: int, snap: telemetry.Snapshot) -> mav.MAVLink_message | None:
        if msg_id == AIS_VESSEL_ID:  # AP_AIS::send: the next vessel with news, if any
            return self.ais.tick(self.t_us / 1e6)
        maker = telemetry.MAKERS.get(msg_id)
        return maker(snap) if maker is not None else None

    def snapshot(self) -> telemetry.Snapshot:
        """The state telemetry reports, frozen now."""
        p, d, nav, plant = self.params, self.dist, self.nav, self.config.plant
        return telemetry.Snapshot(
            t_us=self.t_us, uptime_us=self.uptime_us, sysid=self.sysid, mode=self.mode,
            armed=self.armed, failsafe_active=self.failsafe_active,
            position_ready=self.position_ready, prearm_ok=not self.arming_problem(),
            stick_mixing=p["STICK_MIXING"] > 0, boat=int(p["FRAME_CLASS"]) == 2,
            fence_enabled=p["FENCE_ENABLE"] >= 1, est=self.est, yaw_rate=self.plant.state.r,
            gps_ne=(self.gps_pos[0] + d.gps_en + d.gps_wn, self.gps_pos[1] + d.gps_ee + d.gps_we),
            gps_vel=(self.plant.vn + d.vel_wn, self.plant.ve + d.vel_we),
            gps_sigma_m=d.cfg.gps_sigma_m if d.cfg is not None else 0.0,
            origin=self.origin, home=self.home, home_ne=self.home_ne(),
            desired_location=self.desired_location(), u_des=nav.u_des, r_des=nav.r_des,
            nav_bearing=nav.nav_bearing, wp_bearing=nav.wp_bearing, wp_dist=nav.wp_dist,
            xtrack=nav.xtrack, u_max=plant.u_max_m_s, r_max=math.radians(plant.r_max_deg_s),
            mission_count=self.mission.count(MISSION), mission_seq=self.auto.seq,
            mission_state=self.auto.mission_state())

    def _estimate(self) -> Estimate:
        """The EKF view: truth + correlated GPS error, compass error; velocity over ground."""
        s, d = self.plant.state, self.dist
        return Estimate(s.n + d.gps_en, s.e + d.gps_ee, self.plant.vn, self.plant.ve,
                        wrap_2pi(s.psi + d.heading_err))

    def _limits(self) -> NavLimits:
        key = (self.params.version, self._speed_override)
        if self._limits_key != key:
            self._limits_cache = NavLimits.from_params(self.params, self._speed_override)
            self._limits_key = key
        return self._limits_cache

    @property
    def uptime_us(self) -> int:
        """Time since the autopilot last booted (what time_boot_ms / time_usec carry)."""
        return self.t_us - self.boot_us

    def ne_latlon(self, n: float, e: float) -> tuple[float, float]:
        return ne_to_latlon(self.origin, n, e)

    def _latlon_ne(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        return latlon_e7_to_ne(self.origin, lat_e7, lon_e7)

    def home_ne(self) -> tuple[float, float]:
        return self._latlon_ne(round(self.home.lat * 1e7), round(self.home.lon * 1e7))

    def item_ne(self, it: MissionItem) -> tuple[float, float]:
        if it.x == 0 and it.y == 0:
            return (self.est.n, self.est.e)
        return self._latlon_ne(it.x, it.y)

    def _home_item(self) -> MissionItem:
        return MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0),
                           round(self.home.lat * 1e7), round(self.home.lon * 1e7),
                           self.home.alt, MISSION, current=0, autocontinue=1)


# Inbound message type -> handler (the mixins' methods, called with the Autopilot)
_HANDLERS: dict[str, Callable[[Autopilot, mav.MAVLink_message, int], None]] = {
    "HEARTBEAT": Autopilot._on_heartbeat,
    "MANUAL_CONTROL": Autopilot._on_manual_control,
    "RC_CHANNELS_OVERRIDE": Autopilot._on_manual_control,
    "COMMAND_LONG": Autopilot._on_command,
    "COMMAND_INT": Autopilot._on_command,
    "SET_MODE": Autopilot._on_set_mode,
    "REQUEST_DATA_STREAM": Autopilot._on_request_data_stream,
    "SET_POSITION_TARGET_LOCAL_NED": Autopilot._on_position_target,
    "SET_POSITION_TARGET_GLOBAL_INT": Autopilot._on_position_target,
    "SET_ATTITUDE_TARGET": Autopilot._on_attitude_target,
    "MISSION_ITEM_INT": Autopilot._on_mission_item,
    "MISSION_ITEM": Autopilot._on_mission_item,
    "MISSION_COUNT": Autopilot._on_mission_protocol,
    "MISSION_REQUEST_LIST": Autopilot._on_mission_protocol,
    "MISSION_REQUEST_INT": Autopilot._on_mission_protocol,
    "MISSION_REQUEST": Autopilot._on_mission_protocol,
    "MISSION_CLEAR_ALL": Autopilot._on_mission_protocol,
    "MISSION_ACK": Autopilot._on_mission_protocol,
    "MISSION_SET_CURRENT": Autopilot._on_mission_protocol,
    "PARAM_REQUEST_LIST": Autopilot._on_param_request_list,
    "PARAM_REQUEST_READ": Autopilot._on_param_request_read,
    "PARAM_SET": Autopilot._on_param_set,
    "TIMESYNC": Autopilot._on_timesync,
    "FILE_TRANSFER_PROTOCOL": Autopilot._on_ftp,
    "SETUP_SIGNING": Autopilot._on_setup_signing,
}

