"""End to end on the mock: scripted vessels, a pymavlink client that asks for the ADSB stream and
decodes AIS_VESSEL, and the positions it reads judged against the truth record."""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict

import pytest
from pymavlink import mavutil

from usv_guidance.geo import latlon_to_ned
from usv_guidance.mavlink.codec import mavlink as mav
from usv_guidance.planner.traffic.tracks import Vessel
from usv_guidance.scenario import DEFAULT_ORIGIN
from usv_guidance.sim import MockSitl, SimConfig
from usv_guidance.sim.ais import vessel_mmsi

VESSELS = (
    Vessel("ferry", (300.0, -50.0), 200.0, 4.0, length_m=40.0, mmsi=503123456),
    Vessel("tug", (-60.0, 200.0), 0.0, 2.5, route=[[0.0, 200.0], [0.0, 400.0]]),
)
SIM_S = 40.0


def test_client_reads_ais_positions_that_match_the_truth(tmp_path) -> None:
    truth = tmp_path / "truth.jsonl"
    cfg = SimConfig(truth_rate_hz=50.0)  # a row every tick: a report lands on a row
    with MockSitl(None, cfg, speedup=20, endpoints=["tcpin:127.0.0.1:0"], vessels=VESSELS,
                  truth_path=truth) as sitl:
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{sitl.addresses[0][1]}",
                                          source_system=255, source_component=190)
        assert conn.wait_heartbeat(timeout=10)
        # What MAVProxy does: every stream group at one rate; the ADSB group comes with it.
        conn.mav.request_data_stream_send(sitl.sysid, 1, mav.MAV_DATA_STREAM_ALL, 10, 1)
        got: list[tuple[float, mav.MAVLink_ais_vessel_message]] = []
        t_boot = 0.0
        deadline = time.monotonic() + 60
        while t_boot < SIM_S and time.monotonic() < deadline:
            m = conn.recv_match(blocking=True, timeout=1)
            if m is None:
                continue
            if m.get_type() == "ATTITUDE":
                t_boot = m.time_boot_ms / 1000
            elif m.get_type() == "AIS_VESSEL":
                got.append((t_boot, m))
        conn.close()
    assert t_boot >= SIM_S
    rows = [json.loads(line) for line in truth.read_text().splitlines()]
    names = {vessel_mmsi(v): v.name for v in VESSELS}
    seen: dict[str, list] = defaultdict(list)
    for t, m in got:
        name = names[m.MMSI]
        seen[name].append(m)
        n, e = (float(x) for x in latlon_to_ned(m.lat * 1e-7, m.lon * 1e-7, DEFAULT_ORIGIN.lat,
                                                DEFAULT_ORIGIN.lon))
        # reported tslc whole seconds before the client's last clock reading (or just after it)
        window = [r for r in rows if t - m.tslc - 1.1 <= r["t_s"] <= t + 0.1]
        err = min(math.hypot(n - r["vessels"][name][0], e - r["vessels"][name][1])
                  for r in window)
        assert err < 0.4, (name, t, err)  # AIS's 1/10000 minute, truncated
    # 2 s reports for both (faster than 1.18 m/s), each sent once
    assert set(seen) == {"ferry", "tug"}
    assert all(abs(len(ms) - SIM_S / 2) <= 2 for ms in seen.values()), {
        k: len(v) for k, v in seen.items()}
    ferry, tug = seen["ferry"], seen["tug"]
    assert {m.heading for m in ferry} == {20000}
    assert [tug[0].heading, tug[-1].heading] == [0, 9000]  # its route turns east at 24 s
    assert len({(m.lat, m.lon) for m in ferry}) == len(ferry)  # they move, unlike SITL's
    assert all(m.velocity == pytest.approx(400, abs=6) for m in ferry)
