"""AUTO-assist's pure decisions, one rule per test: the track from the items, the stretch
ahead, blocked or not, the rejoin point, the hand-back item, skipped waypoints, the speed."""

from __future__ import annotations

import numpy as np
import pytest

from usv_guidance.geo import ned_to_latlon
from usv_guidance.guidance.assist import (
    AssistRules,
    assess,
    clear_ahead,
    detour,
    next_bend,
    stretch_ahead,
    track_from_items,
)
from usv_guidance.mavlink.codec import mavlink
from usv_guidance.mavlink.missions import MissionItem
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.visibility import VisibilityGraph

ORIGIN = (-35.363262, 149.165237)
WP, SPEED, RTL = (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_DO_CHANGE_SPEED,
                  mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
RULES = AssistRules(margin_m=5.0, lookahead_m=30.0, lookahead_s=0.0, clear_extra_m=1.0)


def item(seq: int, cmd: int, n: float = 0.0, e: float = 0.0, speed: float = 0.0) -> MissionItem:
    x = y = 0
    if cmd != SPEED and cmd != RTL:
        lat, lon = ned_to_latlon(n, e, *ORIGIN)
        x, y = round(float(lat) * 1e7), round(float(lon) * 1e7)
    return MissionItem(seq, 3, cmd, (1.0, speed, 0.0, 0.0), x, y, 0.0)


def mission(*rest: MissionItem) -> list[MissionItem]:
    home = item(0, WP, 0.0, 0.0)
    return [MissionItem(0, 0, WP, (0, 0, 0, 0), home.x or 1, home.y or 1, 0.0), *rest]


def circle(n: float, e: float, r: float) -> Obstacles:
    return Obstacles.from_shapes([((n, e), r)])


@pytest.fixture
def track():
    # 1: WP (100, 0); 2: speed 3; 3: WP (100, 100); 4: RTL (home)
    return track_from_items(mission(item(1, WP, 100, 0), item(2, SPEED, speed=3.0),
                                    item(3, WP, 100, 100), item(4, RTL)), ORIGIN)


def test_track_keeps_nav_items_with_positions_and_rtl_goes_home(track) -> None:
    assert track.seqs == (1, 3, 4)
    np.testing.assert_allclose(track.points[:2], [[100, 0], [100, 100]], atol=0.05)
    assert np.hypot(*track.points[2]) < 0.2  # RTL: home
    assert track.last_seq == 4


def test_a_do_item_current_means_the_next_waypoint(track) -> None:
    assert track.index_of(2) == 1  # DO_CHANGE_SPEED current: AUTO drives to item 3
    assert track.index_of(5) is None


def test_speed_to_restore_is_the_last_change_before_the_item(track) -> None:
    assert track.speed_for(1) is None  # none set yet: AUTO's default
    assert track.speed_for(3) == 3.0
    assert track.speed_for(4) is None  # an RTL item drives at RTL_SPEED


def test_stretch_starts_at_the_boat_and_stops_at_the_lookahead(track) -> None:
    pts = stretch_ahead(track, np.array([10.0, 5.0]), 1, 0.0, RULES)
    np.testing.assert_allclose(pts[0], [10, 5])
    along = np.sum(np.hypot(*np.diff(pts, axis=0).T))
    assert 29.0 <= along <= 30.0


def test_lookahead_time_wins_when_longer(track) -> None:
    rules = AssistRules(lookahead_m=10.0, lookahead_s=10.0)
    pts = stretch_ahead(track, np.array([0.0, 0.0]), 1, 3.0, rules)
    assert pts[-1][0] == pytest.approx(30.0, abs=1.0)


def test_clear_stretch_is_not_blocked(track) -> None:
    obs = circle(50, 20, 5)  # 15 m off the first leg
    assert assess(track, np.array([0.0, 0.0]), 1, 2.0, obs, RULES) is None


def test_obstacle_beyond_the_lookahead_is_not_yet_blocking(track) -> None:
    obs = circle(60, 0, 5)
    assert assess(track, np.array([0.0, 0.0]), 1, 2.0, obs, RULES) is None
    assert assess(track, np.array([30.0, 0.0]), 1, 2.0, obs, RULES) is not None


def test_blocked_names_waypoint_obstacle_distance_and_rejoin(track) -> None:
    obs = Obstacles.from_shapes([((0, 60), 3), ((40, 2), 6)])
    b = assess(track, np.array([20.0, 0.0]), 1, 2.0, obs, RULES)
    assert b is not None
    assert (b.waypoint, b.obstacle, b.handback) == (1, 1, 1)
    assert b.distance_m == pytest.approx(40 - 20 - np.sqrt(11**2 - 2**2), abs=1.0)
    # rejoin on the leg, beyond the obstacle, with the margin plus the extra clearance
    assert b.rejoin is not None and b.rejoin[0] > 40 and abs(b.rejoin[1]) < 0.5
    assert obs.clearance(b.rejoin) >= RULES.margin_m + RULES.clear_extra_m - 1e-6
    assert b.skipped == ()


def test_margin_not_contact_triggers(track) -> None:
    obs = circle(50, 8, 4)  # 4 m of clearance from the leg: within the 5 m margin
    assert assess(track, np.array([30.0, 0.0]), 1, 2.0, obs, RULES) is not None


def test_waypoint_inside_a_margin_is_skipped_and_handback_is_the_next(track) -> None:
    obs = circle(100, 3, 4)  # waypoint 1 at (100, 0) is inside the margin
    b = assess(track, np.array([90.0, 0.0]), 1, 2.0, obs, RULES)
    assert b is not None and b.skipped == (1,)
    assert b.handback == 3  # the next waypoint, never an earlier item
    assert b.rejoin is not None and b.rejoin[0] == pytest.approx(100, abs=0.5)


def test_rejoin_close_to_a_waypoint_is_the_waypoint(track) -> None:
    obs = circle(90, 0, 2)  # the clear point is ~2 m before waypoint 1
    b = assess(track, np.array([75.0, 0.0]), 1, 2.0, obs, RULES)
    assert b is not None
    np.testing.assert_allclose(b.rejoin, track.points[0], atol=1e-9)
    assert b.handback == 1


def test_nothing_clear_to_the_end_has_no_rejoin() -> None:
    t = track_from_items(mission(item(1, WP, 50, 0)), ORIGIN)
    b = assess(t, np.array([20.0, 0.0]), 1, 2.0, circle(50, 0, 10), RULES)
    assert b is not None and b.rejoin is None and b.handback is None


def test_fence_exclusion_polygon_blocks_like_an_obstacle(track) -> None:
    poly = Obstacles.from_shapes(polygons=[[[40, -5], [45, -5], [45, 5], [40, 5]]])
    b = assess(track, np.array([20.0, 0.0]), 1, 2.0, poly, RULES)
    assert b is not None and b.obstacle == 0


def test_handback_needs_the_extra_clearance(track) -> None:
    obs = circle(50, 10.2, 4)  # 6.2 m from the leg: clear by margin + 1, not margin + 1.5
    strict = AssistRules(5.0, 30.0, 0.0, clear_extra_m=1.5)
    pos = np.array([30.0, 0.0])
    assert assess(track, pos, 1, 2.0, obs, strict) is None
    assert not clear_ahead(track, pos, 1, 2.0, obs, strict)
    assert clear_ahead(track, pos, 1, 2.0, obs, AssistRules(5.0, 30.0, 0.0, clear_extra_m=1.0))


def test_past_the_last_item_nothing_is_assessed(track) -> None:
    assert assess(track, np.array([0.0, 0.0]), 9, 2.0, circle(1, 0, 5), RULES) is None


def test_rejoin_is_moved_on_past_the_first_clear_point(track) -> None:
    obs = circle(40, 2, 6)
    near = assess(track, np.array([20.0, 0.0]), 1, 2.0, obs,
                  AssistRules(5.0, 30.0, 0.0, clear_extra_m=1.0, rejoin_beyond_m=0.0))
    far = assess(track, np.array([20.0, 0.0]), 1, 2.0, obs, RULES)
    assert near is not None and far is not None
    assert far.rejoin[0] - near.rejoin[0] == pytest.approx(RULES.rejoin_beyond_m, abs=1.0)
    assert far.handback == near.handback == 1


def test_handback_waits_until_past_the_obstacle_it_was_for(track) -> None:
    # The look-ahead (10 m) is clear from beside the circle, but the straight line on to
    # waypoint 1 crosses it again: handing back there would be taken over again at once.
    short = AssistRules(5.0, 10.0, 0.0, clear_extra_m=1.0)
    obs = circle(50, 0, 6)
    beside = np.array([30.0, -14.0])
    assert clear_ahead(track, beside, 1, 2.0, obs, short)
    assert not clear_ahead(track, beside, 1, 2.0, obs, short, blocking=(0,))
    past = np.array([58.0, -14.0])
    assert clear_ahead(track, past, 1, 2.0, obs, short, blocking=(0,))


def test_detour_bends_round_the_obstacle_and_ends_at_the_rejoin_point() -> None:
    obs = circle(40, 0, 8)
    graph = VisibilityGraph(obs, 7.0, sides=16)
    rejoin = np.array([70.0, 0.0])
    bends = detour(graph, np.array([10.0, 0.0]), rejoin)
    assert len(bends) >= 2
    np.testing.assert_allclose(bends[-1], rejoin)
    assert (obs.clearance(bends[:-1]) >= 7.0 - 1e-6).all()
    assert (np.abs(bends[:-1, 1]) > 8.0).all()  # beside the circle, not through it


def test_detour_without_a_path_is_the_rejoin_point_alone() -> None:
    graph = VisibilityGraph(circle(40, 0, 8), 7.0, sides=16)
    bends = detour(graph, np.array([10.0, 0.0]), np.array([70.0, 0.0]), max_expansions=0)
    np.testing.assert_allclose(bends, [[70.0, 0.0]])


def test_next_bend_advances_when_near_or_when_the_next_is_in_sight() -> None:
    obs = circle(40, 0, 8)
    bends = np.array([[30.0, -15.0], [50.0, -15.0], [70.0, 0.0]])
    assert next_bend(bends, 0, np.array([10.0, 0.0]), obs, 6.0, 3.0) == 0
    assert next_bend(bends, 0, np.array([29.0, -14.0]), obs, 6.0, 3.0) == 1
    # far from bend 1, but the rejoin point is in sight with the clearance: cut the corner
    assert next_bend(bends, 1, np.array([45.0, -16.0]), obs, 6.0, 3.0) == 2
    assert next_bend(bends, 2, np.array([45.0, -16.0]), obs, 6.0, 3.0) == 2
