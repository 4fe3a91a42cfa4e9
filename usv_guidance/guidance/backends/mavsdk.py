"""The MAVSDK backend (``--backend mavsdk``): the same vehicle interface over MAVSDK 4.x.

For users who standardise on MAVSDK. Needs the ``mavsdk`` extra (``pip install
'usv-guidance[mavsdk]'``, the native 4.x binding, not the old gRPC one); it is imported only when
this backend is opened. MAVSDK owns the link and the heartbeat (it is configured manually as
system/component ``source``, 1/191 by default, always sending heartbeats); the service reads the
autopilot's messages through the ``mavlink_direct`` plugin, so the vehicle tracker, clock and
safety rules are exactly those of the pymavlink backend. Setpoints go out as raw
SET_POSITION_TARGET_* messages (not MAVSDK's offboard plugin, which would stream on its own
and outlive a pilot's mode change); commands go through ``mavlink_direct.send_command``
(MAVSDK retries and waits for the final COMMAND_ACK); missions and fences are downloaded with
``mission_raw``.

Limits: MAVSDK gives no raw packets, so no .tlog is written (the event log is); MAVLink 2
signing is not available through MAVSDK's Python API, so a signing key is refused.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable
from typing import Any

from ...errors import CommandRejected, ConfigError, LinkError
from ...geo import ned_to_latlon
from ...mavlink.codec import mavlink
from ...mavlink.endpoint import Endpoint
from ...mavlink.missions import MissionItem
from ..vehicle import AutopilotClock, Clock, VehicleState, VehicleTracker
from .base import LinkOptions, Setpoint, VehicleBackend

__all__ = ["MavsdkBackend", "mavsdk_url"]

log = logging.getLogger(__name__)

_SCHEMES = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}


def mavsdk_url(ep: Endpoint) -> str:
    """The MAVSDK 4.x connection URL for a parsed pymavlink-style endpoint; ValueError for a
    kind MAVSDK cannot open (a .tlog)."""
    if ep.kind == "serial":
        return f"serial://{ep.device}:{ep.baud}"
    if ep.kind not in _SCHEMES:
        raise ValueError(f"{ep.text!r}: MAVSDK cannot open a {ep.kind}")
    return f"{_SCHEMES[ep.kind]}://{ep.host}:{ep.port}"


class _Direct:
    """A mavlink_direct message dressed like a pymavlink one for the vehicle tracker."""

    def __init__(self, raw: Any) -> None:
        self._type = raw.message_name
        self._src = (int(raw.system_id), int(raw.component_id))
        for k, v in json.loads(raw.fields_json or "{}").items():
            setattr(self, k, v)

    def get_type(self) -> str:
        return self._type

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
        return self._src[0]

    def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
        return self._src[1]


class MavsdkBackend(VehicleBackend):
    name = "mavsdk"
    records_tlog = False  # MAVSDK hands out no raw packets

    def __init__(self, endpoint: Endpoint, *, clock: Clock, options: LinkOptions | None = None,
                 tracker: VehicleTracker | None = None, tlog: Any = None) -> None:
        options = options or LinkOptions()
        super().__init__(clock, tracker or VehicleTracker(), options)
        if options.signing_key is not None or options.signing_required:
            raise ConfigError("<config>", "service.signing_key_file",
                              "MAVLink 2 signing needs the pymavlink backend")
        self.endpoint = endpoint
        self.url = mavsdk_url(endpoint)
        self._mavsdk: Any = None
        self._system: Any = None
        self._direct: Any = None  # async plugin (subscriptions, commands)
        self._sender: Any = None  # sync plugin: a send is one C call, no executor round trip
        self._mission: Any = None
        self._waiters: list[tuple[Callable[[Any], bool], asyncio.Future[Any]]] = []
        self.received = 0
        self.filtered = 0
        self._ready = asyncio.Event()
        self._plugins: tuple[Any, ...] = ()

    async def open(self) -> None:
        from mavsdk.asyncio import Configuration, Mavsdk
        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.plugins.mavlink_direct import MavlinkDirect

        cfg = Configuration.create_manual(self.source[0], self.source[1], True)
        self._mavsdk = Mavsdk(cfg)
        await self._mavsdk.__aenter__()
        try:
            await self._mavsdk.add_any_connection(self.url)
        except Exception as exc:  # MavsdkConnectionError and friends
            raise LinkError(f"{self.url}: cannot open: {exc}") from None
        self._plugins = (MavlinkDirectAsync, MavlinkDirect, MissionRawAsync)

    async def _discover(self) -> None:
        """Wait for MAVSDK to discover the autopilot, then make the plugins (receive task)."""
        direct_async, direct_sync, mission_raw = self._plugins
        system = None
        while system is None:  # first_autopilot blocks in a worker thread: poll in slices
            system = await self._mavsdk.first_autopilot(timeout_s=1.0)
        self._system = system
        self._direct = direct_async(system)
        self._sender = direct_sync(system._system)
        self._mission = mission_raw(system)
        self._ready.set()

    async def close(self) -> None:
        for plugin in (self._direct, self._sender, self._mission):
            if plugin is not None:
                plugin.destroy()
        self._direct = self._sender = self._mission = None
        if self._mavsdk is not None:
            await self._mavsdk.__aexit__(None, None, None)
            self._mavsdk = None

    # ------------------------------------------------------------------ receive
    async def receive_loop(self) -> None:
        await self._discover()
        async for raw in self._direct.subscribe_message(""):
            msg = _Direct(raw)
            if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
                self.filtered += 1
                continue
            self.received += 1
            changed = self.tracker.update(msg, self.clock.now())
            if "time" in changed and isinstance(self.clock, AutopilotClock):
                self.clock.advance(self.tracker.state.time_boot_s, rebooted="reboot" in changed)
            for match, fut in list(self._waiters):
                if not fut.done() and match(msg):
                    fut.set_result(msg)
            self._changed(changed)

    async def wait_autopilot(self, timeout_s: float) -> VehicleState:
        try:
            async with asyncio.timeout(timeout_s):
                await self._ready.wait()
        except TimeoutError:
            raise LinkError(f"{self.url}: no autopilot within {timeout_s:g} s") from None
        if "heartbeat" not in self.state.heard:
            fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
            entry = (lambda m: m.get_type() == "HEARTBEAT", fut)
            self._waiters.append(entry)
            try:
                async with asyncio.timeout(timeout_s):
                    await fut
            except TimeoutError:
                raise LinkError(f"{self.url}: no heartbeat within {timeout_s:g} s") from None
            finally:
                self._waiters.remove(entry)
        return self.state

    # ------------------------------------------------------------------ send
    def _send(self, name: str, fields: dict[str, Any]) -> None:
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        ts, tc = self.target
        self._sender.send_message(MavlinkMessage(name, self.source[0], self.source[1], ts, tc,
                                                 json.dumps(fields)))

    def send_heartbeat(self, system_status: int) -> None:
        pass  # MAVSDK sends ours (always_send_heartbeats), with its own fixed system_status

    def send_setpoint(self, sp: Setpoint) -> None:
        ts, tc = self.target
        (n, e), (vn, ve) = sp.position_ned, sp.velocity_ned
        common = {"time_boot_ms": int(self.state.time_boot_s * 1000), "target_system": ts,
                  "target_component": tc, "type_mask": sp.type_mask, "vx": float(vn),
                  "vy": float(ve), "vz": 0.0, "afx": 0.0, "afy": 0.0, "afz": 0.0, "yaw": 0.0,
                  "yaw_rate": 0.0}
        if sp.frame == "global_int":
            origin = self.state.origin
            if origin is None:
                raise LinkError("global setpoint needs the EKF origin, which is not known yet")
            lat, lon = ned_to_latlon(n, e, origin[0], origin[1])
            self._send("SET_POSITION_TARGET_GLOBAL_INT", {
                **common, "coordinate_frame": mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                "lat_int": int(round(float(lat) * 1e7)), "lon_int": int(round(float(lon) * 1e7)),
                "alt": 0.0})
        else:
            self._send("SET_POSITION_TARGET_LOCAL_NED", {
                **common, "coordinate_frame": mavlink.MAV_FRAME_LOCAL_NED, "x": float(n),
                "y": float(e), "z": 0.0})
        self.setpoints_sent += 1

    def send_statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self._send("STATUSTEXT", {"severity": severity, "text": text[:50], "id": 0,
                                  "chunk_seq": 0})

    def send_mission_set_current(self, seq: int) -> None:
        ts, tc = self.target
        self._send("MISSION_SET_CURRENT", {"target_system": ts, "target_component": tc,
                                           "seq": seq})

    def send_named_value_float(self, name: str, value: float) -> None:
        self._send("NAMED_VALUE_FLOAT", {"time_boot_ms": int(self.state.time_boot_s * 1000),
                                         "name": name[:10], "value": float(value)})

    # ------------------------------------------------------------------ commands
    async def command(self, command: int, *params: float, name: str) -> None:
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        p = (list(params) + [0.0] * 7)[:7]
        ts, tc = self.target
        fields = {"target_system": ts, "target_component": tc, "command": command,
                  "confirmation": 0, **{f"param{i + 1}": float(v) for i, v in enumerate(p)}}
        msg = MavlinkMessage("COMMAND_LONG", self.source[0], self.source[1], ts, tc,
                             json.dumps(fields))
        budget = self.command_timeout_s * self.command_retries + 1.0
        try:
            async with asyncio.timeout(budget):
                ack = await self._direct.send_command(msg)
        except TimeoutError:
            raise CommandRejected(name, "TIMEOUT", f"no COMMAND_ACK within {budget:g} s") from None
        except Exception as exc:  # MavlinkDirectError: no final ack
            raise CommandRejected(name, "TIMEOUT", str(exc)) from None
        result = json.loads(ack.fields_json or "{}").get("result")
        if result != mavlink.MAV_RESULT_ACCEPTED:
            entry = mavlink.enums["MAV_RESULT"].get(result)
            raise CommandRejected(name, entry.name.removeprefix("MAV_RESULT_") if entry
                                  else str(result))

    async def set_mode(self, mode: int) -> None:
        await self.command(mavlink.MAV_CMD_DO_SET_MODE,
                           mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode,
                           name=f"DO_SET_MODE({mode})")

    async def arm(self) -> None:
        await self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, name="ARM")

    async def set_speed(self, speed_m_s: float) -> None:
        await self.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, speed_m_s, -1,
                           name=f"DO_CHANGE_SPEED({speed_m_s:g})")

    async def request_telemetry(self, rate_hz: float) -> str:
        interval_us = 1e6 / rate_hz
        for msg_id in (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                       mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            try:
                await self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us,
                                   name=f"SET_MESSAGE_INTERVAL({msg_id})")
            except CommandRejected as exc:
                log.info("telemetry rate not set: %s", exc)
                return "default"
        await self.request_origin()  # best effort: asked again while waited for, or learned
        return "interval"

    async def _download(self, fetch: Any, mission_type: int, what: str) -> list[MissionItem]:
        try:
            async with asyncio.timeout(self.command_timeout_s * self.command_retries * 10):
                items = await fetch()
        except TimeoutError:
            raise CommandRejected(what, "TIMEOUT") from None
        except Exception as exc:  # MissionRawError
            raise CommandRejected(what, type(exc).__name__, str(exc)) from None
        return [MissionItem(int(it.seq), int(it.frame), int(it.command),
                            (float(it.param1), float(it.param2), float(it.param3),
                             float(it.param4)), int(it.x), int(it.y), float(it.z), mission_type)
                for it in items]

    async def download_mission(self) -> list[MissionItem]:
        return await self._download(self._mission.download_mission,
                                    mavlink.MAV_MISSION_TYPE_MISSION, "mission download")

    async def download_fence(self) -> list[MissionItem]:
        return await self._download(self._mission.download_geofence,
                                    mavlink.MAV_MISSION_TYPE_FENCE, "fence download")

    def counters(self) -> dict[str, int]:
        return {"received": self.received, "filtered": self.filtered,
                "setpoints_sent": self.setpoints_sent}
