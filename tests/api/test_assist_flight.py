"""Assist flights measured on the simulators' truth: the mission's items and their upload, one
flight on the mock over UDP (a chart), and the same measure on the real ArduPilot SITL."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from usv_guidance.api.assist_flight import (
    MISSIONS,
    AssistMission,
    _CoreExchange,
    extra_distance,
    fly_assist,
    mission_messages,
)
from usv_guidance.geo import latlon_to_ned
from usv_guidance.guidance.events import read_events
from usv_guidance.mavlink.codec import mavlink
from usv_guidance.mavlink.missions import upload_items
from usv_guidance.scenario import DEFAULT_ORIGIN
from usv_guidance.sim.config import SimConfig
from usv_guidance.sim.server import build_autopilot

BY_NAME = {m.name: m for m in MISSIONS}


def test_items_are_home_waypoints_speed_after_the_first_and_rtl() -> None:
    m = AssistMission("m", ((10, 0), (10, 10)), speed=2.5, rtl=True, start=(1, 2))
    cmds = [it[1] for it in m.items()]
    assert cmds == [mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_WAYPOINT,
                    mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_NAV_WAYPOINT,
                    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH]
    assert m.items()[0][4:] == (1, 2) and m.items()[2][3] == 2.5
    assert m.length_m == pytest.approx(math.dist((1, 2), (10, 0)) + 10 + math.dist((10, 10),
                                                                                     (1, 2)))


def test_messages_put_waypoints_where_the_mission_says() -> None:
    m = BY_NAME["polygon_and_speed"]
    msgs = mission_messages(m, (1, 1), DEFAULT_ORIGIN)
    wps = [(x.x / 1e7, x.y / 1e7) for x in msgs if x.frame != mavlink.MAV_FRAME_MISSION][1:]
    ne = [latlon_to_ned(lat, lon, DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon) for lat, lon in wps]
    np.testing.assert_allclose(ne, m.waypoints, atol=0.02)


def test_every_mission_crosses_its_obstacles_and_keeps_its_waypoints_clear() -> None:
    for m in MISSIONS:
        sc = m.scenario()
        pts = np.array([m.start, *m.waypoints])
        legs = np.vstack([a + f * (b - a) for a, b in zip(pts, pts[1:], strict=False)
                          for f in np.linspace(0, 1, 50)[:, None]])
        assert sc.obstacles.clearance(legs).min() < 0, m.name  # a leg crosses an obstacle
        assert sc.obstacles.clearance(pts).min() > 5, m.name
        assert 3 <= len(m.waypoints) <= 8


def test_upload_into_the_mock_core_is_accepted_and_held() -> None:
    m = BY_NAME["rtl_home"]
    sc = m.scenario()
    ap = build_autopilot(sc, SimConfig())
    asyncio.run(upload_items(_CoreExchange(ap, (1, 1)), mission_messages(m, (1, 1),
                                                                          DEFAULT_ORIGIN)))
    assert ap.mission.count(mavlink.MAV_MISSION_TYPE_MISSION) == len(m.items())


def test_the_chart_mission_on_the_mock_over_udp(tmp_path) -> None:
    m = BY_NAME["chart_islet"]
    f = asyncio.run(fly_assist(m, log_dir=tmp_path))
    assert f.reached and f.hull_contacts == 0
    assert f.takeovers >= 1 and f.handbacks == f.takeovers
    base = asyncio.run(fly_assist(m, with_obstacles=False))
    assert base.reached and base.takeovers == 0
    assert 0 < extra_distance(f, base) < 0.25
    logged = {r["type"] for r in read_events(next(tmp_path.glob("*.events.jsonl")))}
    assert {"assist_start", "assist_takeover", "assist_handback"} <= logged


@pytest.mark.sitl
def test_assist_on_the_real_sitl(sitl_dir, sitl_instances, tmp_path) -> None:
    """three_circles on ArduPilot's Rover SITL, assisted (armed and AUTO by the service), then
    plain AUTO with the obstacles removed; hull contacts judged on SIMSTATE."""
    m = BY_NAME["three_circles"]
    f = asyncio.run(fly_assist(m, autopilot="real", sitl=sitl_dir, speedup=30,
                               log_dir=tmp_path / "assisted", instance=sitl_instances()))
    base = asyncio.run(fly_assist(m, autopilot="real", sitl=sitl_dir, speedup=30,
                                  with_obstacles=False, instance=sitl_instances()))
    extra = extra_distance(f, base)
    print(f"\nreal SITL {m.name}: {f.outcome}, {f.hull_contacts} hull contacts, "
          f"{100 * f.guided_share:.1f} % in GUIDED, {f.takeovers} take-overs, "
          f"{f.handbacks} hand-backs, {f.distance_m:.0f} m vs {base.distance_m:.0f} m in plain "
          f"AUTO ({100 * extra:+.1f} %), least hull clearance "
          f"{min(s.clearance_m for s in f.track):.1f} m; wall {f.wall_s:.0f} + "
          f"{base.wall_s:.0f} s")
    assert f.reached, f.reason
    assert f.hull_contacts == 0
    assert f.takeovers >= 1 and f.handbacks >= 1
    assert base.reached and base.takeovers == 0, base.reason
    assert 0 < f.guided_share < 0.6 and 0 < extra < 0.25
    logged = [r for r in read_events(next((tmp_path / "assisted").glob("*.events.jsonl")))]
    kinds = [r["type"] for r in logged]
    assert kinds.count("assist_takeover") == f.takeovers
    assert kinds.count("assist_handback") == f.handbacks
    assert any(r["type"] == "mission_complete" for r in logged)
