"""The truth record with vessels: their true positions with the boat's, and a hull within a
vessel's length as a collision (recorded, flagged in the track, announced by STATUSTEXT)."""

from __future__ import annotations

import csv
import json
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.planner.traffic.tracks import Vessel
from usv_guidance.scenario import parse_scenario
from usv_guidance.sim import SimConfig
from usv_guidance.sim.server import build_autopilot

from .helpers import Gcs

# The boat sits disarmed at the origin; the ferry comes straight at it from 60 m north at
# 3 m/s; the tug passes 15 m abeam (beyond its 10 m length plus the 1 m hull).
FERRY = Vessel("ferry", (60.0, 0.0), 180.0, 3.0, length_m=10.0)
TUG = Vessel("tug", (-40.0, 15.0), 0.0, 4.0, length_m=10.0)


def _boat(tmp_path, suffix, vessels=(FERRY, TUG), **cfg):
    sc = parse_scenario({"name": "t", "start": [0, 0], "goal": [100, 0], "obstacles": []})
    out = tmp_path / f"truth{suffix}"
    ap = build_autopilot(sc, SimConfig(preset="calm", **cfg), seed=1, truth_path=out,
                         vessels=vessels)
    return ap, Gcs(ap), out


def test_vessel_hit_recorded_announced_and_in_the_track(tmp_path) -> None:
    ap, gcs, out = _boat(tmp_path, ".jsonl")
    got = gcs.run(30.0)
    ap.truth.close()
    texts = [m.text for m in got if m.get_type() == "STATUSTEXT"]
    assert texts.count("Collision: hull hit vessel ferry") == 1  # one episode, passing through
    assert not any("tug" in t for t in texts)
    (hit,) = ap.truth.vessel_collisions
    assert hit.vessel == "ferry" and ap.truth.collisions == []  # no obstacle hit
    # onset when the ferry is its length plus the hull radius away: (60 - 11) / 3 s
    assert hit.t_s == pytest.approx(49 / 3, abs=0.03)
    assert hit.distance_m == pytest.approx(11, abs=0.1)
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert set(rows[0]) >= {"t_s", "n_m", "collision", "clearance_m", "vessel_distance_m",
                            "vessel_collision", "vessels"}
    for r in rows[::25]:  # the vessels' true positions at the row's time
        for v in (FERRY, TUG):
            n, e = v.position_at(r["t_s"])
            assert r["vessels"][v.name] == pytest.approx([n, e], abs=1e-6)
    inside = [r for r in rows if 49 / 3 + 0.2 < r["t_s"] < 71 / 3 - 0.2]  # ferry within 11 m
    assert inside and all(r["collision"] and r["vessel_collision"] for r in inside)
    assert not any(r["collision"] for r in rows if r["t_s"] < 49 / 3 - 0.2 or r["t_s"] > 24)
    nearest = min(r["vessel_distance_m"] for r in rows)
    assert nearest == pytest.approx(0.0, abs=0.5)  # the ferry runs over the boat's position
    assert min(math.hypot(*[a - b for a, b in zip(r["vessels"]["tug"], (r["n_m"], r["e_m"]),
                                                  strict=True)])
               for r in rows) == pytest.approx(15.0, abs=0.1)


def test_csv_has_a_column_pair_per_vessel(tmp_path) -> None:
    ap, gcs, out = _boat(tmp_path, ".csv", vessels=(TUG,))
    gcs.run(5.0)
    ap.truth.close()
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert rows and list(rows[0])[-4:] == ["vessel_distance_m", "vessel_collision",
                                           "vessel_tug_n_m", "vessel_tug_e_m"]
    last = rows[-1]
    assert float(last["vessel_tug_n_m"]) == pytest.approx(-40 + 4 * float(last["t_s"]), abs=1e-6)
    assert float(last["vessel_distance_m"]) == pytest.approx(
        math.hypot(float(last["vessel_tug_n_m"]) - float(last["n_m"]),
                   float(last["vessel_tug_e_m"]) - float(last["e_m"])), abs=1e-6)


def test_a_graze_between_ticks_is_caught(tmp_path) -> None:
    # 50 m/s across the boat's bow, 10.99 m off: within 11 m for 0.94 m of its track (19 ms),
    # and at every tick (1 m apart, at half metres) outside it; samples are 2 s apart.
    fast = Vessel("launch", (10.99, -100.5), 90.0, 50.0, length_m=10.0)
    ap, gcs, _ = _boat(tmp_path, ".jsonl", vessels=(fast,), truth_rate_hz=0.5)
    gcs.run(6.0)
    ap.truth.close()
    assert [h.vessel for h in ap.truth.vessel_collisions] == ["launch"]
    assert any(r.vessel_collision for r in ap.truth.track)


def test_no_vessels_leaves_the_track_as_before(tmp_path) -> None:
    ap, gcs, out = _boat(tmp_path, ".jsonl", vessels=())
    gcs.run(2.0)
    ap.truth.close()
    row = json.loads(out.read_text().splitlines()[0])
    assert set(row) == {"t_s", "n_m", "e_m", "psi_deg", "u_m_s", "r_deg_s", "mode", "armed",
                        "collision", "clearance_m"}


def test_ais_links_share_one_sender_as_ap_ais() -> None:
    # AP_AIS keeps one round-robin index and one last-send time per vessel for all links: two
    # links streaming AIS split the vessels' reports between them instead of both getting all.
    sc = parse_scenario({"name": "t", "start": [0, 0], "goal": [100, 0], "obstacles": []})
    ap = build_autopilot(sc, SimConfig(), vessels=(FERRY, TUG))
    a, b = Gcs(ap), Gcs(ap, sysid=254)
    for g in (a, b):
        g.send(mav.MAVLink_command_long_message(ap.sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                0, 301, 100_000, 0, 0, 0, 0, 0))
    a.clear()
    b.clear()
    for _ in range(500):  # 10 s: the reports at 0, 2, ..., 10 s of each vessel
        ap.step()
        a.collect()
        b.collect()
    got_a, got_b = a.take("AIS_VESSEL"), b.take("AIS_VESSEL")
    assert len(got_a) + len(got_b) == 2 * 6  # not 2 * 6 on each link
    assert got_a and got_b
