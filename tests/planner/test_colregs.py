"""COLREGs rules 13-17: classification by bearing and aspect, roles, actions, rule 17."""

from __future__ import annotations

import pytest

from usv_guidance.planner.traffic.colregs import (
    ColregsConfig,
    classify,
    relative_bearing,
    required_action,
    role_of,
    situation,
    stand_on_must_act,
)
from usv_guidance.planner.traffic.tracks import course_vector

CFG = ColregsConfig()
OWN = (0.0, 0.0)


def test_defaults() -> None:
    assert CFG.min_cpa_m == 50.0
    with pytest.raises(AttributeError):
        CFG.min_cpa_m = 10.0  # type: ignore[misc]


def test_relative_bearing_sides() -> None:
    assert relative_bearing(OWN, 0.0, (100.0, 100.0)) == pytest.approx(45.0)
    assert relative_bearing(OWN, 0.0, (100.0, -100.0)) == pytest.approx(-45.0)
    assert relative_bearing(OWN, 90.0, (0.0, -100.0)) == pytest.approx(180.0)


@pytest.mark.parametrize(("other", "course", "expected"), [
    ((400.0, 0.0), 180.0, "head_on"),             # rule 14: reciprocal, dead ahead
    ((400.0, 20.0), 183.0, "head_on"),            # nearly reciprocal, nearly ahead
    ((400.0, 0.0), 160.0, "crossing_stand_on"),   # 20 deg off reciprocal: not head-on
    ((0.0, 400.0), 270.0, "crossing_give_way"),   # rule 15: the other on our starboard
    ((0.0, -400.0), 90.0, "crossing_stand_on"),   # ... on our port side
    ((200.0, 0.0), 0.0, "overtaking"),            # rule 13: we come up from her stern
    ((-200.0, 0.0), 0.0, "overtaken"),            # she comes up from our stern
    ((-100.0, 100.0), 315.0, "overtaken"),        # from our starboard quarter, 135 deg
])
def test_situation(other: tuple[float, float], course: float, expected: str) -> None:
    assert situation(OWN, 0.0, other, course) == expected


def test_overtaking_sector_is_22_5_abaft_the_beam() -> None:
    # Both heading north; own ship seen from the other's bow at 110 deg (still crossing: the
    # other is on our port bow) or at 115 deg (abaft the 112.5 deg line: we are overtaking).
    for bearing, expected in ((110.0, "crossing_stand_on"), (115.0, "overtaking")):
        other = -300.0 * course_vector(bearing)  # the other relative to own ship
        assert situation(OWN, 0.0, other, 0.0) == expected


def test_head_on_angle_is_configurable() -> None:
    assert situation(OWN, 0.0, (400.0, 0.0), 172.0, head_on_deg=6.0) != "head_on"
    assert situation(OWN, 0.0, (400.0, 0.0), 172.0, head_on_deg=10.0) == "head_on"


def test_roles_and_actions() -> None:
    assert [role_of(s) for s in ("head_on", "crossing_give_way", "overtaking")] == [
        "give_way"] * 3
    assert role_of("crossing_stand_on") == role_of("overtaken") == "stand_on"
    assert required_action("head_on") == "alter_starboard"
    assert required_action("crossing_give_way") == "pass_astern"
    assert required_action("overtaking") == "keep_clear"
    assert required_action("crossing_stand_on") == "hold"
    # Rule 17(c): acting for a vessel on the port side is never a port turn.
    assert required_action("crossing_stand_on", must_act=True) == "alter_starboard"
    assert required_action("overtaken", must_act=True, other_on_starboard=False) == (
        "alter_starboard")
    assert required_action("overtaken", must_act=True, other_on_starboard=True) == "alter_port"


def test_rule_17_when_to_act() -> None:
    assert not stand_on_must_act(10.0, 100.0, False, CFG)  # too early: hold
    assert stand_on_must_act(10.0, 40.0, False, CFG)       # (a)(ii): the other has not acted
    assert not stand_on_must_act(10.0, 40.0, True, CFG)    # she has altered: keep holding
    assert stand_on_must_act(10.0, 15.0, True, CFG)        # (b): last moment, whatever she did
    assert not stand_on_must_act(80.0, 15.0, False, CFG)   # passing wide: no risk
    assert not stand_on_must_act(10.0, -5.0, False, CFG)   # already opening


def test_classify_risk_and_none() -> None:
    own_v = (2.0, 0.0)
    head = classify("a", OWN, own_v, (500.0, 0.0), (-3.0, 0.0), CFG)
    assert (head.situation, head.role, head.action) == ("head_on", "give_way", "alter_starboard")
    assert head.cpa_m == pytest.approx(0.0) and head.tcpa_s == pytest.approx(100.0)
    wide = classify("b", OWN, own_v, (500.0, 200.0), (-3.0, 0.0), CFG)
    assert (wide.role, wide.action) == ("none", "none")
    far = classify("c", OWN, own_v, (1000.0, 0.0), (-3.0, 0.0), CFG)  # TCPA 200 s > horizon
    assert far.role == "none"
    stand = classify("d", OWN, own_v, (0.0, -60.0), (0.0, 3.0), CFG)  # close, TCPA 20 s
    assert (stand.situation, stand.action) == ("crossing_stand_on", "alter_starboard")
    assert stand.to_dict()["vessel"] == "d"


def test_a_vessel_at_rest_ahead_is_kept_clear_of_not_stood_on_for() -> None:
    """No velocity, no course: not north (the bearing of a zero vector), which heading east
    made it a crossing vessel on the port bow to hold course and speed for."""
    for course in (0.0, 90.0, 200.0):
        ahead = 80.0 * course_vector(course)
        enc = classify("rock", OWN, 2.0 * course_vector(course), ahead, (0.0, 0.0), CFG,
                       own_course_deg=course)
        assert (enc.situation, enc.role, enc.action) == ("overtaking", "give_way", "keep_clear")
