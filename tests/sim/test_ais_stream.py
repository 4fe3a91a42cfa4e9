"""AIS_VESSEL as a client gets it: the mock against the real ArduPilot Rover SITL.

One probe, two autopilots. The probe asks for streams the way a client would and records what
comes back: AIS_VESSEL is off by default, stays off for REQUEST_DATA_STREAM of another group,
comes on for MAV_DATA_STREAM_ALL and for SET_MESSAGE_INTERVAL 301, goes off again, and each
vessel arrives once per report interval with AP_AIS's fields, units and flags. The mock must
give what the real SITL (``start-boat --param ais.parm -- --serial5=sim:AIS``) gives.

Known differences, not probed: the real simulator's vessels stand still (SIM_AIS's 1 ms steps are
lost to degE7 rounding), the mock's move; the real ones are random (MMSI, dimensions, speed), the
mock's are the scenario's.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink import mavutil

from usv_guidance.mavlink.codec import mavlink as mav
from usv_guidance.planner.traffic.tracks import Vessel
from usv_guidance.sim import MockSitl
from usv_guidance.sim.ais import STATIC_INTERVAL_S, report_interval_s, vessel_mmsi

SPEEDUP = 20
_ATTITUDE = mav.MAVLINK_MSG_ID_ATTITUDE
_BARE_FLAGS = mav.AIS_FLAGS_VALID_VELOCITY | mav.AIS_FLAGS_VALID_TURN_RATE
_TENTH_KNOT_CM_S = 0.1 * 0.514444 * 100.0


@dataclass
class Probe:
    """What one client saw."""

    counts: dict[str, int] = field(default_factory=dict)  # AIS_VESSEL per phase
    interval_ack: int | None = None
    streamed: list[tuple[float, mav.MAVLink_ais_vessel_message]] = field(default_factory=list)


class _Client:
    def __init__(self, url: str) -> None:
        for attempt in range(3):
            self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190,
                                                   dialect="ardupilotmega")
            try:
                if self.conn.wait_heartbeat(timeout=30) is None:
                    raise AssertionError(f"no heartbeat on {url}")
                break
            except ConnectionResetError:
                # SITL's SERIAL0, just probed by the launcher's readiness check, can reset
                # the next client while it re-listens (seen under load): connect again
                self.conn.close()
                if attempt == 2:
                    raise
                time.sleep(1.0)
        self.target = self.conn.target_system
        self.t_s = 0.0  # the autopilot's time_boot_ms, as last seen
        self.acks: list = []

    def interval(self, msg_id: int, interval_us: int) -> None:
        self.conn.mav.command_long_send(self.target, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                        msg_id, interval_us, 0, 0, 0, 0, 0)

    def stream(self, stream_id: int, rate_hz: int, on: bool = True) -> None:
        self.conn.mav.request_data_stream_send(self.target, 1, stream_id, rate_hz, int(on))
        self.interval(_ATTITUDE, 100_000)  # our clock: a group request resets its rate

    def collect(self, sim_s: float) -> list[tuple[float, mav.MAVLink_ais_vessel_message]]:
        """AIS_VESSEL (with the autopilot's time) for ``sim_s`` of its time."""
        got: list[tuple[float, mav.MAVLink_ais_vessel_message]] = []
        start = None
        deadline = time.monotonic() + 30 + 3 * sim_s
        while time.monotonic() < deadline:
            m = self.conn.recv_match(blocking=True, timeout=1)
            if m is None:
                continue
            kind = m.get_type()
            if kind == "ATTITUDE":
                self.t_s = m.time_boot_ms / 1000
                start = self.t_s if start is None else start
                if self.t_s - start >= sim_s:
                    return got
            elif kind == "AIS_VESSEL" and start is not None:
                got.append((self.t_s, m))
            elif kind == "COMMAND_ACK":
                self.acks.append(m)
        raise AssertionError(f"the autopilot's clock did not run {sim_s} s")


def probe(url: str) -> Probe:
    """Ask for AIS the ways a client can and record what came."""
    c = _Client(url)
    out = Probe()
    try:
        c.interval(_ATTITUDE, 100_000)
        out.counts["default"] = len(c.collect(6))
        c.stream(mav.MAV_DATA_STREAM_EXTRA3, 5)
        out.counts["extra3"] = len(c.collect(6))
        c.stream(mav.MAV_DATA_STREAM_ALL, 5)
        out.counts["all"] = len(c.collect(8))
        c.stream(mav.MAV_DATA_STREAM_ALL, 0, on=False)
        c.collect(0.5)  # what was under way
        out.counts["all_off"] = len(c.collect(6))
        c.acks.clear()
        c.interval(mav.MAVLINK_MSG_ID_AIS_VESSEL, 100_000)  # 10 Hz
        out.streamed = c.collect(24)
        acks = [a.result for a in c.acks if a.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL]
        out.interval_ack = acks[0] if acks else None
    finally:
        c.conn.close()
    return out


def check(p: Probe) -> None:
    """The behaviour both autopilots must show."""
    assert p.counts["default"] == 0 and p.counts["extra3"] == 0, p.counts  # off by default
    assert p.counts["all"] > 0 and p.counts["all_off"] == 0, p.counts
    assert p.interval_ack == mav.MAV_RESULT_ACCEPTED
    by_vessel: dict[int, list[tuple[float, mav.MAVLink_ais_vessel_message]]] = defaultdict(list)
    for t, m in p.streamed:
        by_vessel[m.MMSI].append((t, m))
        assert t < STATIC_INTERVAL_S  # all before the first static report is heard
        assert m.flags & ~mav.AIS_FLAGS_HIGH_VELOCITY == _BARE_FLAGS, m
        assert m.COG == 0 and m.heading % 100 == 0 and 0 <= m.heading < 36000, m
        assert m.turn_rate == 0 and m.navigational_status == 0 and m.type == 0, m
        assert (m.dimension_bow, m.dimension_stern, m.dimension_port,
                m.dimension_starboard) == (0, 0, 0, 0), m
        assert m.callsign == "" and m.name == "", m
        k = round(m.velocity / _TENTH_KNOT_CM_S)  # a whole number of 0.1 knots, truncated
        assert m.velocity in {math.trunc(j * _TENTH_KNOT_CM_S) for j in (k - 1, k, k + 1)}, m
    assert len(by_vessel) >= 2
    checked = 0
    for msgs in by_vessel.values():
        v = msgs[0][1].velocity / 100
        expected = {report_interval_s(v), report_interval_s(v + 0.06)}  # speed truncation
        # The first one may be an older report not sent yet; then one per report, at once.
        gaps = [b - a for (a, _), (b, _) in zip(msgs[1:], msgs[2:], strict=False)]
        for gap in gaps:
            assert any(abs(gap - e) <= 0.35 for e in expected), (v, gaps)
        assert all(m.tslc <= 1 for _, m in msgs[1:]), [m.tslc for _, m in msgs]
        checked += bool(gaps)
    assert checked >= 2


# ---------------------------------------------------------------------- the mock
MOCK_VESSELS = (
    Vessel("ferry", (400.0, 0.0), 200.0, 3.0, length_m=30.0),  # every 2 s
    Vessel("tug", (-300.0, 250.0), 45.0, 1.0),  # every 6 s
    Vessel("barge", (0.0, -500.0), 90.0, 0.5),  # every 10 s
)


def test_mock_ais_stream_as_the_real_autopilot() -> None:
    with MockSitl(None, speedup=SPEEDUP, endpoints=["tcpin:127.0.0.1:0"],
                  vessels=MOCK_VESSELS) as sitl:
        port = sitl.addresses[0][1]
        p = probe(f"tcp:127.0.0.1:{port}")
    check(p)
    per_vessel = defaultdict(int)
    for _, m in p.streamed:
        per_vessel[m.MMSI] += 1
    assert set(per_vessel) == {vessel_mmsi(v) for v in MOCK_VESSELS}
    for v in MOCK_VESSELS:  # 24 s of stream: one message per report of each vessel
        assert abs(per_vessel[vessel_mmsi(v)] - 24 / report_interval_s(v.speed_m_s)) <= 1.5


# ---------------------------------------------------------------------- the real SITL
@pytest.fixture
def real_ais_sitl(real_sitl, sitl_dir: Path) -> str:
    """The real Rover SITL with simulated AIS traffic, on an instance of its own (the shared
    fixture's: a free one, never another test's)."""
    return real_sitl(speedup=SPEEDUP, params=[sitl_dir / "ais.parm"],
                     extra_args=["--serial5=sim:AIS"]).url


@pytest.mark.sitl
def test_real_sitl_ais_stream_is_what_the_mock_gives(real_ais_sitl: str) -> None:
    check(probe(real_ais_sitl))
