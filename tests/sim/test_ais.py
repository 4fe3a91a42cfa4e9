"""AIS_VESSEL as AP_AIS sends it from SITL's simulated vessels: fields, units, flags, rate."""

from __future__ import annotations

import pytest

from usv_guidance.geo import latlon_to_ned
from usv_guidance.mavlink.codec import mavlink
from usv_guidance.planner.traffic.tracks import Vessel
from usv_guidance.scenario import DEFAULT_ORIGIN
from usv_guidance.sim.ais import (
    AIS_VESSEL_ID,
    STATIC_INTERVAL_S,
    AisSender,
    ais_messages,
    report_interval_s,
    take_report,
    vessel_mmsi,
)

O = DEFAULT_ORIGIN


def test_message_fields_units_and_flags() -> None:
    v = Vessel("Ferry-1", (100.0, -40.0), 90.4, 3.0, length_m=30.0, mmsi=503123456)
    ((t, msg),) = ais_messages([v], O, 0.0, static_after_s=0.0)  # static report already in
    assert t == 0.0 and msg.get_msgId() == AIS_VESSEL_ID == 301
    assert msg.MMSI == 503123456
    n, e = latlon_to_ned(msg.lat * 1e-7, msg.lon * 1e-7, O.lat, O.lon)
    assert (float(n), float(e)) == pytest.approx((100.0, -40.0), abs=0.5)  # 1/10000 minute
    assert msg.heading == 9000  # whole degrees, in cdeg
    assert msg.COG == 0 and not msg.flags & mavlink.AIS_FLAGS_VALID_COG  # COG 0, heading set
    assert 290 <= msg.velocity <= 300  # cm/s through the 0.1-knot field
    assert msg.flags & mavlink.AIS_FLAGS_VALID_VELOCITY
    assert msg.flags & mavlink.AIS_FLAGS_VALID_TURN_RATE and msg.turn_rate == 0
    assert msg.flags & mavlink.AIS_FLAGS_VALID_DIMENSIONS
    assert (msg.dimension_bow, msg.dimension_stern) == (15, 15)
    assert (msg.dimension_port, msg.dimension_starboard) == (3, 3)
    assert msg.type == 70 and msg.navigational_status == 0
    assert msg.callsign == "D" and msg.flags & mavlink.AIS_FLAGS_VALID_CALLSIGN  # as SITL
    assert msg.name == "" and not msg.flags & mavlink.AIS_FLAGS_VALID_NAME  # as SITL
    named = ais_messages([v], O, 0.0, names=True, static_after_s=0.0)[0][1]
    assert named.name == "FERRY-1" and named.flags & mavlink.AIS_FLAGS_VALID_NAME
    # It goes over the wire: pack and parse back.
    mav = mavlink.MAVLink(None)
    back = mavlink.MAVLink(None).parse_char(msg.pack(mav))
    assert back.MMSI == msg.MMSI and back.lat == msg.lat and back.heading == msg.heading


def test_report_interval_as_sitl_behaves() -> None:
    assert report_interval_s(3.0) == 2.0
    assert report_interval_s(1.0) == 6.0
    assert report_interval_s(0.5) == 10.0
    assert report_interval_s(0.0) == 180.0


def test_one_message_per_tick_round_robin_and_only_on_news() -> None:
    vs = [Vessel("a", (0.0, 0.0), 0.0, 3.0), Vessel("b", (50.0, 0.0), 0.0, 3.0),
          Vessel("c", (90.0, 0.0), 0.0, 3.0)]
    sender = AisSender(vs, O)
    first = [sender.tick(k * 0.2) for k in range(5)]
    ids = [m.MMSI if m else None for m in first]
    assert ids[:3] == [vessel_mmsi(v) for v in vs] and ids[3:] == [None, None]
    # Each vessel reports every 2 s at 3 m/s; the three reports of one instant go out on three
    # consecutive ticks: 3 x 6 messages by 10.4 s, of which the last two after 10 s.
    msgs = ais_messages(vs, O, 10.4, stream_hz=5.0)
    assert len(msgs) == 3 * 6
    assert len(ais_messages(vs, O, 10.0, stream_hz=5.0)) == 3 * 6 - 2
    ticks = [t for t, _ in msgs]
    assert len(set(ticks)) == len(ticks)  # never two on one tick


def test_resend_after_30_s_and_tslc() -> None:
    anchored = Vessel("a", (0.0, 0.0), 0.0, 0.0)  # reports every 180 s
    msgs = ais_messages([anchored], O, 65.0, stream_hz=1.0)
    assert [t for t, _ in msgs] == [0.0, 31.0, 62.0]
    assert [m.tslc for _, m in msgs] == [0, 31, 62]


def test_stable_mmsi_without_one() -> None:
    v = Vessel("nameless", (0.0, 0.0), 0.0, 1.0)
    assert vessel_mmsi(v) == vessel_mmsi(Vessel("nameless", (5.0, 5.0), 9.0, 2.0))
    assert 0 < vessel_mmsi(v) < 2 ** 30


def test_high_velocity_flag_at_the_field_cap() -> None:
    rep = take_report(Vessel("fast", (0.0, 0.0), 0.0, 60.0), 0.0, O)
    assert rep.flags & mavlink.AIS_FLAGS_HIGH_VELOCITY


def test_static_data_only_from_the_second_static_report() -> None:
    # The static report of power-up is lost: type, dimensions and call sign come at 6 min.
    v = Vessel("ferry", (0.0, 0.0), 45.0, 3.0, length_m=30.0)
    msgs = ais_messages([v], O, 400.0, stream_hz=5.0, names=True)
    early = [m for t, m in msgs if t < STATIC_INTERVAL_S]
    late = [m for t, m in msgs if t >= STATIC_INTERVAL_S]
    assert early and late
    bare = mavlink.AIS_FLAGS_VALID_VELOCITY | mavlink.AIS_FLAGS_VALID_TURN_RATE
    assert all(m.flags == bare and m.type == 0 and m.callsign == "" and m.name == "" for m in early)
    assert all((m.dimension_bow, m.dimension_port) == (0, 0) for m in early)
    assert all(m.type == 70 and m.flags & mavlink.AIS_FLAGS_VALID_DIMENSIONS
               and m.name == "FERRY" and m.dimension_bow == 15 for m in late)
