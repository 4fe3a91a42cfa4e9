"""The default backend (``--backend pymavlink``): this package's own sans-I/O codec
(:mod:`usv_guidance.mavlink.codec`, which uses pymavlink's generated ``ardupilotmega`` dialect
and parser, not pymavlink's ``mavutil`` connections) over an asyncio transport
(:mod:`usv_guidance.mavlink.connection`), with every packet in and out written to the run's
.tlog.

Only the configured autopilot (sysid/compid) is listened to; other sources are dropped and
counted by the codec's :class:`~usv_guidance.mavlink.codec.SourceFilter`. Commands go as
COMMAND_LONG and wait for the matching COMMAND_ACK (retried, each try under a deadline).
Behind a router every client gets every answer: only the autopilot's messages addressed to
this service (:func:`~usv_guidance.mavlink.codec.addressed_to`) can answer its commands and
mission requests; the others still update the tracker and are counted
(``addressed_elsewhere``).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from ...errors import CommandRejected, LinkError
from ...geo import ned_to_latlon
from ...mavlink.codec import MavlinkCodec, SourceFilter, addressed_to, mavlink
from ...mavlink.connection import Transport, open_transport
from ...mavlink.endpoint import Endpoint
from ...mavlink.missions import MissionItem, download_items
from ...mavlink.tlog import TlogWriter
from ..vehicle import AutopilotClock, Clock, VehicleState, VehicleTracker
from .base import LinkOptions, Setpoint, VehicleBackend

__all__ = ["CodecBackend"]

log = logging.getLogger(__name__)

# Messages the service asks for, at the telemetry rate (ids): positions, attitude, and
# SYSTEM_TIME so the boot clock keeps ticking even while positions are missing.
_TELEMETRY = (
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
)
_SLOW_TELEMETRY = (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,)
# REQUEST_DATA_STREAM fallback: POSITION, EXTRA1 (ATTITUDE) and EXTRA3 (SYSTEM_TIME) groups.
_STREAMS = (mavlink.MAV_DATA_STREAM_POSITION, mavlink.MAV_DATA_STREAM_EXTRA1,
            mavlink.MAV_DATA_STREAM_EXTRA3)


# The least wall time a command waits for its ACK, whatever the service clock says.
_MIN_WALL_WAIT_S = 0.02


def _result_name(code: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(code)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else str(code)


class CodecBackend(VehicleBackend):
    name = "pymavlink"  # the name users pick (--backend, backend=): kept as a user contract

    def __init__(self, endpoint: Endpoint, *, clock: Clock, options: LinkOptions | None = None,
                 tracker: VehicleTracker | None = None, tlog: TlogWriter | None = None,
                 transport: Transport | None = None) -> None:
        """``transport``: an already open link (an in-memory one in tests) instead of opening
        ``endpoint``, which then only names it in messages."""
        options = options or LinkOptions()
        super().__init__(clock, tracker or VehicleTracker(), options)
        self.endpoint = endpoint
        self.addressed_elsewhere = 0  # answers the autopilot sent to another client
        self.codec = MavlinkCodec(
            options.source[0],
            options.source[1],
            signing_key=options.signing_key,
            accept_unsigned=not options.signing_required,
            source_filter=SourceFilter(*options.autopilot),
        )
        self.tlog = tlog
        self.transport: Transport | None = transport
        self._waiters: list[tuple[Callable[[mavlink.MAVLink_message], bool],
                                  asyncio.Future[mavlink.MAVLink_message]]] = []

    # ------------------------------------------------------------------ lifecycle
    async def open(self) -> None:
        if self.transport is None:
            self.transport = await open_transport(self.endpoint,
                                                  connect_timeout_s=self.connect_timeout_s)

    async def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
        if self.tlog is not None:
            self.tlog.close()

    # ------------------------------------------------------------------ receive
    async def receive_loop(self) -> None:
        assert self.transport is not None, "open() first"
        while True:
            data = await self.transport.recv()
            for msg in self.codec.receive_data(data):
                self.dispatch(msg)

    def dispatch(self, msg: mavlink.MAVLink_message) -> None:
        """Handle one decoded message of the autopilot (public for in-process tests)."""
        if self.tlog is not None:
            self.tlog.write(bytes(msg.get_msgbuf()))
        changed = self.tracker.update(msg, self.clock.now())
        if "time" in changed and isinstance(self.clock, AutopilotClock):
            self.clock.advance(self.tracker.state.time_boot_s, rebooted="reboot" in changed)
        if self.on_message is not None:
            self.on_message(msg)
        if not addressed_to(msg, *self.source):
            self.addressed_elsewhere += 1
        elif self._waiters:
            for match, fut in list(self._waiters):
                if not fut.done() and match(msg):
                    fut.set_result(msg)
        self._changed(changed)

    async def expect(
        self, match: Callable[[mavlink.MAVLink_message], bool], timeout_s: float
    ) -> mavlink.MAVLink_message | None:
        """The next autopilot message for which ``match`` is true, or None after timeout_s.

        The deadline is on the service's clock: against a mock running faster than real time
        an unanswered command is retried after ``timeout_s`` of *its* time, not of ours.
        """
        fut: asyncio.Future[mavlink.MAVLink_message] = asyncio.get_running_loop().create_future()
        entry = (match, fut)
        self._waiters.append(entry)
        deadline = asyncio.ensure_future(self._deadline(timeout_s))
        try:
            done, _ = await asyncio.wait({fut, deadline}, return_when=asyncio.FIRST_COMPLETED)
            return fut.result() if fut in done else None
        finally:
            deadline.cancel()
            self._waiters.remove(entry)

    async def _deadline(self, timeout_s: float) -> None:
        """``timeout_s`` on the service clock, and never less than a round trip of wall time
        (a mock in another process at --speedup 0 covers a second of its time in ~2 ms)."""
        floor = asyncio.ensure_future(asyncio.sleep(min(timeout_s, _MIN_WALL_WAIT_S)))
        try:
            await self.clock.sleep(timeout_s)
            await floor
        finally:
            floor.cancel()

    async def wait_autopilot(self, timeout_s: float) -> VehicleState:
        if "heartbeat" not in self.state.heard:
            msg = await self.expect(lambda m: m.get_type() == "HEARTBEAT", timeout_s)
            if msg is None:
                raise LinkError(
                    f"{self.endpoint}: no heartbeat from autopilot {self.target[0]}/"
                    f"{self.target[1]} within {timeout_s:g} s"
                )
        return self.state

    # ------------------------------------------------------------------ send
    def send(self, msg: mavlink.MAVLink_message) -> None:
        assert self.transport is not None, "open() first"
        pkt = self.codec.encode(msg)
        self.transport.send(pkt)
        if self.tlog is not None:
            self.tlog.write(pkt)

    @property
    def _mav(self) -> mavlink.MAVLink:
        return self.codec.mav

    def _boot_ms(self) -> int:
        return int(self.state.time_boot_s * 1000) & 0xFFFFFFFF

    def send_heartbeat(self, system_status: int) -> None:
        self.send(self._mav.heartbeat_encode(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            system_status))

    def send_setpoint(self, sp: Setpoint) -> None:
        ts, tc = self.target
        (n, e), (vn, ve) = sp.position_ned, sp.velocity_ned
        if sp.frame == "global_int":
            origin = self.state.origin
            if origin is None:
                raise LinkError("global setpoint needs the EKF origin, which is not known yet")
            lat, lon = ned_to_latlon(n, e, origin[0], origin[1])
            msg = self._mav.set_position_target_global_int_encode(
                self._boot_ms(), ts, tc, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                sp.type_mask, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), 0.0,
                float(vn), float(ve), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            msg = self._mav.set_position_target_local_ned_encode(
                self._boot_ms(), ts, tc, mavlink.MAV_FRAME_LOCAL_NED, sp.type_mask,
                float(n), float(e), 0.0, float(vn), float(ve), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.send(msg)
        self.setpoints_sent += 1

    def send_statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self.send(self._mav.statustext_encode(severity, text.encode("utf-8")[:50]))

    def send_mission_set_current(self, seq: int) -> None:
        self.send(self._mav.mission_set_current_encode(*self.target, seq))

    def send_named_value_float(self, name: str, value: float) -> None:
        self.send(self._mav.named_value_float_encode(
            self._boot_ms(), name.encode("ascii")[:10], float(value)))

    # ------------------------------------------------------------------ commands
    async def command(self, command: int, *params: float, name: str,
                      confirm: Callable[[], bool] | None = None) -> None:
        """COMMAND_LONG, retried; returns on ACCEPTED, raises CommandRejected otherwise.

        ``confirm()`` tells whether the command has taken effect anyway (its ACK lost on a
        lossy link: the heartbeat already shows the new mode): checked after each silent try.
        """
        p = (list(params) + [0.0] * 7)[:7]
        ts, tc = self.target

        def is_ack(m: mavlink.MAVLink_message) -> bool:
            return m.get_type() == "COMMAND_ACK" and m.command == command

        for attempt in range(self.command_retries):
            self.send(self._mav.command_long_encode(ts, tc, command, attempt, *p))
            ack = await self.expect(is_ack, self.command_timeout_s)
            while ack is not None and ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                ack = await self.expect(is_ack, self.command_timeout_s)
            if ack is None:
                if confirm is not None and confirm():
                    return
                continue
            if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                return
            raise CommandRejected(name, _result_name(ack.result))
        if confirm is not None:  # every ACK lost? the next heartbeats may still show it done
            for _ in range(3):
                if confirm():
                    return
                await self.expect(lambda m: m.get_type() == "HEARTBEAT", self.command_timeout_s)
            if confirm():
                return
        raise CommandRejected(name, "TIMEOUT", f"no COMMAND_ACK after {self.command_retries} tries")

    async def set_mode(self, mode: int) -> None:
        await self.command(mavlink.MAV_CMD_DO_SET_MODE,
                           mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode,
                           name=f"DO_SET_MODE({mode})", confirm=lambda: self.state.mode == mode)

    async def arm(self) -> None:
        await self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, name="ARM",
                           confirm=lambda: self.state.armed)

    async def set_speed(self, speed_m_s: float) -> None:
        await self.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, speed_m_s, -1,
                           name=f"DO_CHANGE_SPEED({speed_m_s:g})")

    async def request_telemetry(self, rate_hz: float) -> str:
        interval_us = 1e6 / rate_hz
        try:
            for msg_id in _TELEMETRY:
                await self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us,
                                   name=f"SET_MESSAGE_INTERVAL({msg_id})")
            for msg_id in _SLOW_TELEMETRY:
                await self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id,
                                   max(interval_us, 2e5), name=f"SET_MESSAGE_INTERVAL({msg_id})")
            how = "interval"
        except CommandRejected as exc:
            log.info("SET_MESSAGE_INTERVAL refused (%s); falling back to REQUEST_DATA_STREAM", exc)
            ts, tc = self.target
            for stream in _STREAMS:
                self.send(self._mav.request_data_stream_encode(
                    ts, tc, stream, max(1, round(rate_hz)), 1))
            how = "stream"
        await self.request_origin()  # best effort: asked again while waited for, or learned
        return how

    async def request_ais(self, rate_hz: float, telemetry_rate_hz: float) -> str:
        """AIS_VESSEL is in ArduPilot's ADSB stream group, off by default: SET_MESSAGE_INTERVAL
        for it, else REQUEST_DATA_STREAM ALL (the group has no stream id of its own), at the
        higher of the two rates since ALL sets every group."""
        try:
            await self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                               mavlink.MAVLINK_MSG_ID_AIS_VESSEL, 1e6 / rate_hz,
                               name=f"SET_MESSAGE_INTERVAL({mavlink.MAVLINK_MSG_ID_AIS_VESSEL})")
            return "interval"
        except CommandRejected as exc:
            log.info("SET_MESSAGE_INTERVAL(301) refused (%s); REQUEST_DATA_STREAM ALL", exc)
        ts, tc = self.target
        self.send(self._mav.request_data_stream_encode(
            ts, tc, mavlink.MAV_DATA_STREAM_ALL, max(1, round(max(rate_hz, telemetry_rate_hz))),
            1))
        return "stream"

    async def download_mission(self) -> list[MissionItem]:
        return await download_items(self, mavlink.MAV_MISSION_TYPE_MISSION,
                                    timeout_s=self.command_timeout_s,
                                    retries=self.command_retries)

    async def download_fence(self) -> list[MissionItem]:
        return await download_items(self, mavlink.MAV_MISSION_TYPE_FENCE,
                                    timeout_s=self.command_timeout_s,
                                    retries=self.command_retries)

    def counters(self) -> dict[str, int]:
        out = dict(self.codec.counters.to_dict())
        out["setpoints_sent"] = self.setpoints_sent
        out["addressed_elsewhere"] = self.addressed_elsewhere
        if self.transport is not None:
            out["dropped_sends"] = self.transport.dropped_sends
        return out
