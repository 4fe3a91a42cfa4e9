"""AUTO-assist end to end on the mock over memory: the operator's mission flown in AUTO, the
service steering only around what blocks it, handing back, never touching the hull; and a
pilot's mode change ending the assist."""

from __future__ import annotations

import pytest

from usv_guidance.guidance.vehicle import RoverMode

from .assist_flight import MISSIONS, fly_assist

SET_MODE = 176


@pytest.mark.parametrize("mission", MISSIONS, ids=lambda m: m.name)
def test_assisted_mission_reaches_its_end_without_contact(mission) -> None:
    f = fly_assist(mission)
    assert f.report.outcome == "reached", f.report.reason
    assert f.contacts == 0
    a = f.report.assist
    assert a["takeovers"] >= 1 and a["handbacks"] == a["takeovers"]
    assert 0 < a["guided_share"] < 1
    # setpoints only while the autopilot was GUIDED (never in AUTO)
    truth = f.link.autopilot.truth.track
    for t, m in f.link.received:
        if m.get_type().startswith("SET_POSITION_TARGET"):
            row = min(truth, key=lambda r: abs(r.t_s - t))
            assert row.mode != "AUTO" or abs(row.t_s - t) > 0.2, t
    # every hand-back sets a navigation item at or after the take-over's waypoint
    for take, back in zip(f.of_type("assist_takeover"), f.of_type("assist_handback"), strict=True):
        assert back["item"] >= take["waypoint"]
    # no ping-pong: a hand-back is never followed by a take-over for the same obstacle on the
    # same leg (rtl_home's RTL leg meets its obstacle again, legitimately)
    takes = [(t["obstacle"], t["waypoint"]) for t in f.of_type("assist_takeover")]
    assert len(set(takes)) == len(takes), takes
    # only around obstacles: most of the time in AUTO
    assert a["guided_share"] < 0.5


def test_the_missions_speed_is_restored_after_a_handback() -> None:
    f = fly_assist(MISSIONS[1])  # DO_CHANGE_SPEED 2.5 after WP1, a blocked leg after it
    backs = [r for r in f.of_type("assist_handback") if r["item"] > 2]
    assert backs and all(r["speed_m_s"] == 2.5 for r in backs)
    speeds = [m.param2 for t, m in f.link.received
              if m.get_type() == "COMMAND_LONG" and m.command == 178 and t >= backs[0]["t"] - 1]
    assert 2.5 in speeds


def test_a_pilot_mode_change_while_steering_ends_the_assist() -> None:
    state: dict[str, float] = {}

    def pilot(link, svc) -> None:
        if "t" not in state and svc.supervisor.phase.value == "flying" and \
                link.autopilot.mode == RoverMode.GUIDED:
            state["t"] = link.t_s
        if "t" in state and "sent" not in state and link.t_s > state["t"] + 3:
            link.gcs_command(SET_MODE, 1, RoverMode.MANUAL)
            state["sent"] = link.t_s

    f = fly_assist(MISSIONS[0], hooks=(pilot,), max_sim_s=120)
    assert f.report.outcome == "aborted" and "MANUAL" in f.report.reason
    assert f.of_type("assist_ended")
    after = [m for t, m in f.link.received if t > state["sent"] + 0.5
             and (m.get_type().startswith("SET_POSITION_TARGET")
                  or (m.get_type() == "COMMAND_LONG" and m.command == SET_MODE))]
    assert after == []
    assert f.link.autopilot.mode == RoverMode.MANUAL
