"""Setpoint shaping: carrot, turn limit, speed schedule, geofence, the setpoint itself."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from usv_guidance.guidance.backends.codec import CodecBackend
from usv_guidance.guidance.service import GuidanceService, ServiceConfig
from usv_guidance.guidance.setpoint import (
    geofence,
    limit_turn,
    make_setpoint,
    pace,
    safe_carrot,
)
from usv_guidance.guidance.vehicle import WallClock
from usv_guidance.mavlink.endpoint import parse_endpoint
from usv_guidance.planner.fence import Fence
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.settings import PlannerConfig

OBS = Obstacles.from_shapes([((20.0, 0.0), 5.0)])
CFG = ServiceConfig()


def _bearing(d: np.ndarray) -> float:
    return math.degrees(math.atan2(d[1], d[0])) % 360.0


def _step(bearing_deg: float, mode: str = "apf", next_point=None) -> SimpleNamespace:
    b = math.radians(bearing_deg)
    return SimpleNamespace(direction=np.array([math.cos(b), math.sin(b)]), mode=mode,
                           next_point=next_point)


# ---------------------------------------------------------------------- carrot
def test_safe_carrot_pulls_back_short_of_an_obstacle() -> None:
    c = safe_carrot(np.zeros(2), np.array([30.0, 0.0]), OBS, 2.0, Fence())
    assert c is not None and 0 < c[0] < 13.0 and c[1] == 0
    seg = OBS.segment_clearance(np.zeros(2), c)
    assert seg > 2.0


def test_safe_carrot_respects_the_geofence_and_gives_up_rather_than_enter() -> None:
    fence = Fence(inclusion_circles=((np.zeros(2), 10.0),))
    c = safe_carrot(np.zeros(2), np.array([0.0, 30.0]), Obstacles(), 0.0, fence)
    assert c is not None and np.hypot(*c) <= 10.0
    inside = np.array([16.0, 0.0])  # already within the margin, fallback unsafe too
    assert safe_carrot(inside, np.array([30.0, 0.0]), OBS, 2.0, Fence(),
                       fallback=np.array([17.0, 0.0])) is None


# ---------------------------------------------------------------------- turn limit
@pytest.mark.parametrize(("heading", "want", "expect"), [
    (0.0, 45.0, 45.0),       # within the limit: unchanged
    (0.0, 120.0, 60.0),      # turned at most 60 deg, toward the wanted side
    (0.0, -120.0, -60.0),
    (0.0, 180.0, 60.0),      # dead astern: to starboard
    (350.0, 170.0, 50.0),
])
def test_carrot_turn_is_limited_off_the_heading(heading, want, expect) -> None:
    w = math.radians(want)
    d = limit_turn(np.array([math.cos(w), math.sin(w)]), heading, 60.0)
    assert _bearing(d) == pytest.approx(expect % 360.0, abs=1e-6)


def test_no_heading_or_no_direction_is_left_alone() -> None:
    d = np.array([0.0, -1.0])
    assert limit_turn(d, None, 10.0) is d
    assert not np.any(limit_turn(np.zeros(2), 0.0, 10.0))


@pytest.mark.parametrize(("max_turn", "expect"), [(60.0, 60.0), (20.0, 20.0), (180.0, 135.0)])
def test_the_service_turns_by_the_planners_own_max_turn_deg(max_turn, expect) -> None:
    """The limit the service applies is ``planner.max_turn_deg``: change it and the setpoint
    the service commands changes with it."""
    backend = CodecBackend(parse_endpoint("udpin:127.0.0.1:0"), clock=WallClock())
    planner_cfg = dataclasses.replace(PlannerConfig(), max_turn_deg=max_turn)
    svc = GuidanceService(CFG, planner_cfg, backend)
    sp = svc.connection.make_setpoint(np.zeros(2), _step(135.0), np.array([-100.0, 100.0]), 0.0)
    assert sp is not None
    assert _bearing(sp.position_ned) == pytest.approx(expect, abs=1e-6)
    assert np.hypot(*sp.position_ned) == pytest.approx(CFG.lookahead_m)


# ---------------------------------------------------------------------- the setpoint
def test_setpoint_is_the_lookahead_carrot_in_the_configured_frame_and_mode() -> None:
    cfg = dataclasses.replace(CFG, setpoint_mode="velocity", setpoint_frame="global_int")
    sp = make_setpoint(cfg, np.zeros(2), _step(90.0), np.array([0.0, 500.0]), 90.0,
                       obstacles=Obstacles(), fence=Fence(), max_turn_deg=60.0)
    assert sp is not None and sp.kind == "velocity" and sp.frame == "global_int"
    assert sp.position_ned == pytest.approx([0.0, cfg.lookahead_m])
    assert sp.velocity_ned == pytest.approx([0.0, cfg.cruise_speed_m_s])


def test_setpoint_stops_at_the_goal_and_slows_in_proportion_to_a_short_carrot() -> None:
    cfg = dataclasses.replace(CFG, setpoint_mode="velocity")
    goal = np.array([2.0, 0.0])  # nearer than the lookahead
    sp = make_setpoint(cfg, np.zeros(2), _step(0.0, mode="goal"), goal, 0.0,
                       obstacles=Obstacles(), fence=Fence(), max_turn_deg=60.0)
    assert sp is not None and sp.position_ned == pytest.approx(goal)
    assert sp.velocity_ned[0] == pytest.approx(cfg.cruise_speed_m_s * 2.0 / cfg.lookahead_m)


def test_no_direction_holds_position_and_no_safe_carrot_sends_nothing() -> None:
    cfg = dataclasses.replace(CFG, setpoint_mode="velocity")
    here = np.array([3.0, 4.0])
    sp = make_setpoint(cfg, here, SimpleNamespace(direction=np.zeros(2), mode="apf",
                                                  next_point=None), here, 0.0,
                       obstacles=Obstacles(), fence=Fence(), max_turn_deg=60.0)
    assert sp is not None and sp.kind == "position" and sp.position_ned == pytest.approx(here)
    boxed = np.array([16.0, 0.0])  # within the obstacle's margin: no segment is clear
    assert make_setpoint(cfg, boxed, _step(0.0), np.array([50.0, 0.0]), 0.0, obstacles=OBS,
                         fence=Fence(), max_turn_deg=60.0) is None


# ---------------------------------------------------------------------- speed schedule
def test_pace_is_cruise_far_out_min_at_the_margin_and_in_quarter_steps() -> None:
    cfg = dataclasses.replace(CFG, cruise_speed_m_s=2.0, min_speed_m_s=0.75,
                              obstacle_margin_m=3.0, slow_zone_m=15.0)
    far, at_margin, between = np.array([-100.0, 0.0]), np.array([12.0, 0.0]), \
        np.array([2.0, 0.0])  # clearances 115 m, 3 m and 13 m from the 5 m circle at 20 m
    assert pace(cfg, far, OBS) == 2.0 and pace(cfg, far, Obstacles()) == 2.0
    assert pace(cfg, at_margin, OBS) == 0.75
    got = pace(cfg, between, OBS)  # 0.75 + 10/15 * 1.25 = 1.58 -> 1.5
    assert got == 1.5 and got * 4 == int(got * 4)


def test_pace_never_exceeds_the_cap() -> None:
    cfg = dataclasses.replace(CFG, cruise_speed_m_s=3.0, max_speed_m_s=3.0)
    assert pace(cfg, np.array([-100.0, 0.0]), OBS) == 3.0


# ---------------------------------------------------------------------- geofence
def test_geofence_joins_the_autopilots_inclusions_and_the_configured_zones() -> None:
    square = ((0.0, 0.0), (0.0, 50.0), (50.0, 50.0), (50.0, 0.0))
    cfg = dataclasses.replace(CFG, geofence_radius_m=40.0, geofence_polygon_ned=square)
    autopilot = Fence(Obstacles(), inclusion_circles=((np.array([10.0, 10.0]), 30.0),))
    gf = geofence(autopilot, cfg)
    assert len(gf.inclusion_polygons) == 1 and len(gf.inclusion_circles) == 2
    pts = np.array([[10.0, 10.0], [45.0, 45.0], [-5.0, 5.0], [25.0, 20.0]])
    # inside all three / outside the radius 40 / outside the square / inside all
    assert gf.inside(pts).tolist() == [True, False, False, True]
    assert not geofence(Fence(Obstacles()), CFG)  # nothing configured: anywhere
