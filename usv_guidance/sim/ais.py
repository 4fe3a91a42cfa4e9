"""AIS_VESSEL (MAVLink 301) from vessel states, as ArduPilot's ``AP_AIS`` sends them from SITL.

On the real SITL (``--serial5=sim:AIS``) the simulator's ``SIM_AIS`` plays AIS transponders that
write NMEA ``!AIVDM`` sentences to a serial port; ``AP_AIS`` decodes them into its vessel list
and sends one AIS_VESSEL per ADSB stream tick. What this module reproduces, step by step:

* **When a vessel reports** (``SIM_AIS::update_simulated_vessel``): a position report (AIVDM type
  1) when none was sent yet or the interval has passed, the interval chosen by speed. The
  simulator compares its cm/s speed against thresholds written in 0.1-knot units, so in effect a
  vessel faster than 1.18 m/s reports every 2 s, faster than 0.72 m/s every 6 s, any moving one
  every 10 s and one at rest every 180 s (:func:`report_interval_s`). A static and voyage report
  (type 5: dimensions, ship type) goes out with the first position report and every 6 min.
  (The real simulator's vessels do not move: it steps them every 1 ms and the step, a few mm,
  is lost to the degE7 rounding of each update; these vessels do move, as real ships do.)
* **What the autopilot holds** (``AP_AIS::decode_position_report`` and
  ``decode_static_and_voyage_data``): lat/lon in degE7 after the AIS 1/10000-minute resolution
  (truncated both ways); heading in cdeg, whole degrees only (the type-1 field is degrees);
  ``COG`` 0 without ``AIS_FLAGS_VALID_COG`` (the simulator sends COG "not available", 3600), so a
  reader must take the course from ``heading``; velocity in cm/s through the 0.1-knot field;
  turn rate 0 with ``AIS_FLAGS_VALID_TURN_RATE`` (the simulator's rate-of-turn encoding yields
  +-1, which decodes to 0 cdeg/s); ``AIS_FLAGS_VALID_VELOCITY`` (and ``HIGH_VELOCITY`` at the
  field's 102.2-knot cap); navigational status 0 (under way).
* **Static data comes late.** The static report sent at power-up is lost (the simulator writes
  it before the autopilot reads the port), so for the first 6 minutes every AIS_VESSEL has type
  0, no dimensions and flags VALID_VELOCITY | VALID_TURN_RATE only; from the next static report
  on (``static_after_s``, 360 s of sim time) it carries type 70 (cargo), the dimensions with
  ``AIS_FLAGS_VALID_DIMENSIONS`` and the call sign ``"D"`` with ``AIS_FLAGS_VALID_CALLSIGN``
  (what AP_AIS decodes from the simulator's "empty" call-sign field). This is what the real
  Rover SITL with ``sim:AIS`` was measured to send. The simulator sends empty names;
  ``names=True`` sends the vessel's name with ``AIS_FLAGS_VALID_NAME`` (with the static data)
  as a real transponder would.
* **What goes on the link** (``AP_AIS::send``): per call, the next vessel in list order after
  the last one sent whose report is newer than its last send, or whose last send is more than
  30 s old; at most one message per call, ``tslc`` = whole seconds since its last report.
  ``AP_AIS`` is called once per due ADSB stream message (``SRn_ADSB`` Hz, or the interval set
  for message 301), so the caller ticks :class:`AisSender` at that rate.

The dimensions come from ``length_m``: bow and stern half the length, port and starboard a
tenth of it (a beam of a fifth), each at least 1 m and within AIS's 511 / 63 m fields.
Pure: no sockets and no clock; the caller gives the sim time.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..geo import ned_to_latlon
from ..mavlink.codec import mavlink
from ..planner.geometry import bearing_deg
from ..planner.traffic.tracks import Vessel

__all__ = [
    "AIS_VESSEL_ID",
    "RESEND_S",
    "STATIC_INTERVAL_S",
    "AisReport",
    "AisSender",
    "report_interval_s",
    "vessel_mmsi",
    "take_report",
    "ais_vessel_message",
    "ais_messages",
]

AIS_VESSEL_ID = mavlink.MAVLINK_MSG_ID_AIS_VESSEL  # 301
RESEND_S = 30.0  # AP_AIS re-sends an unchanged vessel after this
STATIC_INTERVAL_S = 360.0  # SIM_AIS's static and voyage report interval
_SITL_CALLSIGN = "D"  # what AP_AIS decodes from SIM_AIS's call-sign field
_KNOTS_TO_M_S = 0.514444  # AP_Math KNOTS_TO_M_PER_SEC
_M_S_TO_KNOTS = 1.0 / _KNOTS_TO_M_S
_SOG_HIGH = 1022  # 102.2 knots or more
_AIS_TYPE_CARGO = 70
_UNDER_WAY = 0


def report_interval_s(speed_m_s: float) -> float:
    """Seconds between a simulated vessel's position reports, as SIM_AIS behaves."""
    cms = speed_m_s * 100.0
    if cms > 23.0 * 0.1 * _KNOTS_TO_M_S * 100.0:
        return 2.0
    if cms > 14.0 * 0.1 * _KNOTS_TO_M_S * 100.0:
        return 6.0
    if cms > 0.0:
        return 10.0
    return 180.0


def vessel_mmsi(vessel: Vessel) -> int:
    """The vessel's MMSI, or a stable 30-bit one from its name (SIM_AIS draws 30 random bits)."""
    if vessel.mmsi is not None:
        return int(vessel.mmsi)
    return zlib.crc32(vessel.name.encode()) & 0x3FFFFFFF


@dataclass(frozen=True)
class AisReport:
    """One vessel's entry in AP_AIS's list after a position report: the AIS_VESSEL fields."""

    mmsi: int
    t: float  # sim time of the report, s
    lat: int  # degE7
    lon: int  # degE7
    heading: int  # cdeg
    velocity: int  # cm/s
    flags: int
    dims: tuple[int, int, int, int]  # bow, stern, port, starboard, m; 0 without static data
    name: str
    ship_type: int = 0  # 0 until the static report is in
    callsign: str = ""


def _trunc(x: float) -> int:
    return int(math.trunc(x))


def take_report(vessel: Vessel, t: float, origin: Any, *, names: bool = False,
                static: bool = True) -> AisReport:
    """What AP_AIS holds after ``vessel`` reported at time ``t``.

    ``origin`` (with ``lat`` and ``lon``) anchors the [n, e] frame. ``static``: its static
    report (type, dimensions, call sign, name) is in too.
    """
    pos, vel = vessel.state_at(t)
    lat, lon = ned_to_latlon(float(pos[0]), float(pos[1]), origin.lat, origin.lon)
    lat_e7, lon_e7 = round(float(lat) * 1e7), round(float(lon) * 1e7)
    speed = math.hypot(float(vel[0]), float(vel[1]))
    course = float(bearing_deg(vel)) if speed > 0.0 else vessel.course_deg % 360.0
    cms = min(round(speed * 100.0), 0xFFFF)  # SIM_AIS keeps cm/s in a uint16
    # The NMEA round trip: 1/10000 minute positions, whole-degree heading, 0.1-knot speed.
    lat_out = _trunc(_trunc(lat_e7 * 0.06) * (1e7 / 600000.0))
    lon_out = _trunc(_trunc(lon_e7 * 0.06) * (1e7 / 600000.0))
    heading_cd = _trunc(round(course * 100.0) % 36000 * 0.01) * 100
    sog = min(_trunc(cms * 0.01 * _M_S_TO_KNOTS * 10.0), _SOG_HIGH)
    flags = mavlink.AIS_FLAGS_VALID_VELOCITY | mavlink.AIS_FLAGS_VALID_TURN_RATE
    if sog == _SOG_HIGH:
        flags |= mavlink.AIS_FLAGS_HIGH_VELOCITY
    velocity = _trunc(sog * 0.1 * _KNOTS_TO_M_S * 100.0)
    mmsi = vessel_mmsi(vessel)
    if not static:
        return AisReport(mmsi, float(t), lat_out, lon_out, heading_cd, velocity, flags,
                         (0, 0, 0, 0), "")
    half = max(1, min(511, round(vessel.length_m / 2.0)))
    side = max(1, min(63, round(vessel.length_m / 10.0)))
    flags |= mavlink.AIS_FLAGS_VALID_DIMENSIONS | mavlink.AIS_FLAGS_VALID_CALLSIGN
    if half == 511:
        flags |= mavlink.AIS_FLAGS_LARGE_BOW_DIMENSION | mavlink.AIS_FLAGS_LARGE_STERN_DIMENSION
    if side == 63:
        flags |= (mavlink.AIS_FLAGS_LARGE_PORT_DIMENSION
                  | mavlink.AIS_FLAGS_LARGE_STARBOARD_DIMENSION)
    name = _ais_text(vessel.name, 20) if names else ""
    if name:
        flags |= mavlink.AIS_FLAGS_VALID_NAME
    return AisReport(mmsi, float(t), lat_out, lon_out, heading_cd, velocity, flags,
                     (half, half, side, side), name, _AIS_TYPE_CARGO, _SITL_CALLSIGN)


def _ais_text(text: str, size: int) -> str:
    """Text in AIS's 6-bit character set (upper case; anything else becomes a space)."""
    ok = set("@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_ !\"#$%&'()*+,-./0123456789:;<=>?")
    return "".join(c if c in ok else " " for c in text.upper())[:size].rstrip()


def ais_vessel_message(report: AisReport, now: float) -> mavlink.MAVLink_ais_vessel_message:
    """The AIS_VESSEL message AP_AIS sends at sim time ``now`` for ``report``."""
    bow, stern, port, starboard = report.dims
    return mavlink.MAVLink_ais_vessel_message(
        MMSI=report.mmsi, lat=report.lat, lon=report.lon, COG=0, heading=report.heading,
        velocity=report.velocity, turn_rate=0, navigational_status=_UNDER_WAY,
        type=report.ship_type, dimension_bow=bow, dimension_stern=stern, dimension_port=port,
        dimension_starboard=starboard, callsign=report.callsign.encode(),
        name=report.name.encode(), tslc=min(_trunc(max(now - report.t, 0.0)), 0xFFFF),
        flags=report.flags,
    )


class AisSender:
    """The vessels' reports and AP_AIS's send loop; call :meth:`tick` once per ADSB tick.

    Deterministic state only (no clock): the report times, the last send per vessel and the
    round-robin index, as in ``AP_AIS::send``.
    """

    def __init__(self, vessels: Sequence[Vessel], origin: Any, *, names: bool = False,
                 static_after_s: float = STATIC_INTERVAL_S) -> None:
        self.vessels = tuple(vessels)
        self.origin = origin
        self.names = names
        self.static_after_s = static_after_s
        self._reports: list[AisReport | None] = [None] * len(self.vessels)
        self._last_send: list[float | None] = [None] * len(self.vessels)
        self._index = len(self.vessels) - 1  # so the first search starts at vessel 0

    def _update_reports(self, now: float) -> None:
        """The latest report of each vessel. The simulator reports on its own schedule (every
        interval from sim time 0), whether or not anyone streams AIS, so a report is taken at
        its scheduled time, not at the tick that asks."""
        for i, v in enumerate(self.vessels):
            rep = self._reports[i]
            interval = report_interval_s(self.vessels[i].speed_m_s)
            due = math.floor(now / interval + 1e-9) * interval
            if rep is None or due > rep.t + 1e-9:
                self._reports[i] = take_report(v, due, self.origin, names=self.names,
                                               static=due >= self.static_after_s)

    def tick(self, now: float) -> mavlink.MAVLink_ais_vessel_message | None:
        """The AIS_VESSEL due at sim time ``now`` (s), or None when nothing changed."""
        self._update_reports(now)
        n = len(self.vessels)
        for _ in range(n):
            self._index = (self._index + 1) % n
            rep, last = self._reports[self._index], self._last_send[self._index]
            if rep is None:
                continue
            if last is None or last < rep.t or now - last > RESEND_S:
                self._last_send[self._index] = now
                return ais_vessel_message(rep, now)
        return None


def ais_messages(vessels: Sequence[Vessel], origin: Any, t_end: float, *,
                 stream_hz: float = 5.0, t_start: float = 0.0,
                 names: bool = False, static_after_s: float = STATIC_INTERVAL_S,
                 ) -> list[tuple[float, mavlink.MAVLink_ais_vessel_message]]:
    """Every AIS_VESSEL sent from ``t_start`` to ``t_end`` (s) at ``stream_hz`` ticks."""
    if stream_hz <= 0.0:
        raise ValueError(f"stream_hz must be > 0, got {stream_hz}")
    sender = AisSender(vessels, origin, names=names, static_after_s=static_after_s)
    out = []
    k = 0
    while (now := t_start + k / stream_hz) <= t_end + 1e-9:
        msg = sender.tick(now)
        if msg is not None:
            out.append((now, msg))
        k += 1
    return out
