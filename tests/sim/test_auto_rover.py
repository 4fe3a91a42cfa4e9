"""AUTO as Rover 4.7 runs it, for an AUTO-assist companion: MISSION_CURRENT, MISSION_ITEM_REACHED,
setting the current item in and out of AUTO, resuming after GUIDED, the mission's end, DO
commands, no avoidance of its own; and the same flight against the real SITL (marked ``sitl``).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.sim import Autopilot, SimConfig
from usv_guidance.sim.truth import TruthRecorder

from .auto_flight import MockLink, Record, SitlLink, fly, leg_times, mission_texts
from .helpers import Gcs, make
from .test_protocol import e7, upload

MANUAL, HOLD, AUTO, GUIDED = 0, 4, 10, 15
ACCEPTED, FAILED = 0, 4
NOT_STARTED, ACTIVE, COMPLETE, NO_MISSION = 2, 3, 5, 1
HOME_ITEM = (0, 16, 0, 0, 0, 0)
WP = 3, 16, 0, 0  # frame GLOBAL_RELATIVE_ALT, NAV_WAYPOINT, p1, p2
SPEED3 = (2, 178, 1, 3.0, 0, 0)  # DO_CHANGE_SPEED to 3 m/s
RTL_ITEM = (2, 20, 0, 0, 0, 0)


def wp(n: float, e: float) -> tuple:
    return (*WP, *e7(n, e))


def current(gcs: Gcs, seconds: float = 1.1) -> mav.MAVLink_message:
    """The last streamed MISSION_CURRENT after ``seconds``."""
    gcs.clear()
    got = [m for m in gcs.run(seconds) if m.get_type() == "MISSION_CURRENT"]
    assert got, "no MISSION_CURRENT streamed"
    return got[-1]


def fields(m: mav.MAVLink_message) -> tuple[int, int, int, int]:
    return (m.seq, m.total, m.mission_state, m.mission_mode)


def texts_of(got: list[mav.MAVLink_message]) -> list[str]:
    return [m.text for m in got if m.get_type() == "STATUSTEXT"]


def reached_of(got: list[mav.MAVLink_message]) -> list[int]:
    return [m.seq for m in got if m.get_type() == "MISSION_ITEM_REACHED"]


def until_text(text: str):
    return lambda m: m.get_type() == "STATUSTEXT" and m.text == text


def flying(items: list[tuple], **kw) -> tuple[Autopilot, Gcs]:
    """The mission uploaded, armed, in AUTO."""
    ap, gcs = make(**kw)
    assert upload(gcs, [HOME_ITEM, *items]) == ACCEPTED
    assert gcs.arm() == ACCEPTED
    assert gcs.mode(AUTO) == ACCEPTED
    return ap, gcs


def set_current_msg(gcs: Gcs, seq: int) -> list[mav.MAVLink_message]:
    gcs.clear()
    gcs.send(mav.MAVLink_mission_set_current_message(1, 1, seq))
    return list(gcs.inbox)


# ---------------------------------------------------------------------- MISSION_CURRENT
def test_mission_current_fields_as_ardupilot_fills_them():
    ap, gcs = make()
    assert fields(current(gcs)) == (0, 0, NO_MISSION, 0)
    assert upload(gcs, [HOME_ITEM, wp(30, 0), wp(30, 30)]) == ACCEPTED
    assert "Flight plan received" in gcs.texts()
    assert fields(current(gcs)) == (0, 2, NOT_STARTED, 0)  # no command loaded yet: seq 0
    assert gcs.arm() == ACCEPTED and gcs.mode(AUTO) == ACCEPTED
    assert fields(current(gcs)) == (1, 2, ACTIVE, 1)  # total excludes home
    assert gcs.mode(HOLD) == ACCEPTED  # leaving AUTO stops the mission; mission_mode 0, never 2
    assert fields(current(gcs)) == (1, 2, NOT_STARTED, 0)


def test_mission_current_streams_at_one_hertz_in_the_ext_stat_group():
    ap, gcs = make()
    times = []
    for _ in range(250):
        if any(m.get_type() == "MISSION_CURRENT" for m in gcs.run(0.02)):
            times.append(ap.t_us)
    steps = np.diff(times)[1:]  # the first one may come at once
    assert len(steps) >= 3 and set(steps.tolist()) == {1_000_000}  # SRn_EXT_STAT 1 Hz
    gcs.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_EXTENDED_STATUS,
                                                     4, 1))
    gcs.clear()
    assert len([m for m in gcs.run(2.0) if m.get_type() == "MISSION_CURRENT"]) in (8, 9)
    gcs.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_EXTENDED_STATUS,
                                                     0, 0))
    gcs.clear()
    assert not [m for m in gcs.run(2.0) if m.get_type() == "MISSION_CURRENT"]


# ---------------------------------------------------------------------- MISSION_ITEM_REACHED
def test_item_reached_one_slot_per_update_and_do_commands_report_their_own():
    ap, gcs = flying([wp(30, 0), SPEED3, wp(30, 30), wp(0, 30)])
    got = gcs.run(120, until=until_text("Mission Complete"))
    # WP1's report is overwritten by the DO command completing in the same update
    assert reached_of(got) == [2, 3, 4]
    assert [t for t in texts_of(got) if t.startswith(("Mission", "Reached", "speed"))] == [
        "Reached waypoint #1", "Mission: 2 ChangeSpeed", "speed: 3.0 m/s", "Mission: 3 WP",
        "Reached waypoint #3", "Mission: 4 WP", "Reached waypoint #4", "Mission Complete"]


def test_do_commands_in_a_row_run_one_per_update():
    ap, gcs = flying([wp(20, 0), SPEED3, (2, 178, 1, 2.5, 0, 0), wp(20, 20)])
    got = gcs.run(60, until=until_text("Mission Complete"))
    assert reached_of(got) == [2, 3, 4]
    assert "speed: 2.5 m/s" in texts_of(got)
    when = {st.text: st.t_us for st in ap.statustexts}
    assert when["Mission: 3 ChangeSpeed"] > when["Mission: 2 ChangeSpeed"]  # the next update


# ---------------------------------------------------------------------- setting the current item
def test_do_set_mission_current_in_auto_starts_the_item_at_once():
    ap, gcs = flying([wp(40, 0), wp(40, 40), wp(0, 40)])
    gcs.run(5)
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 3) == ACCEPTED
    kinds = [m.get_type() for m in gcs.inbox]
    assert kinds.index("COMMAND_ACK") < kinds.index("MISSION_CURRENT")  # follows the ACK
    cur = next(m for m in gcs.inbox if m.get_type() == "MISSION_CURRENT")
    assert fields(cur) == (3, 3, ACTIVE, 1)
    assert "Mission: 3 WP" in gcs.texts()
    target = ap.desired_location()
    assert target is not None and math.hypot(target[0], target[1] - 40) < 0.5


def test_set_current_in_guided_moves_the_item_and_auto_resumes_there():
    ap, gcs = flying([wp(40, 0), wp(40, 40), wp(0, 40)])
    gcs.run(5)
    assert gcs.mode(GUIDED) == ACCEPTED
    got = set_current_msg(gcs, 3)
    # no ack: the requested seq echoed on the asking link; the mission waits, stopped
    assert [fields(m) for m in got] == [(3, 3, NOT_STARTED, 0)]
    other = Gcs(ap, sysid=254)
    set_current_msg(gcs, 2)
    assert not [m for m in other.collect() if m.get_type() == "MISSION_CURRENT"]
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 3) == ACCEPTED
    assert not [t for t in gcs.texts() if t.startswith("Mission: ")]  # nothing started
    assert gcs.mode(AUTO) == ACCEPTED
    assert "Mission: 3 WP" in gcs.texts()
    assert fields(current(gcs)) == (3, 3, ACTIVE, 1)
    got = gcs.run(60, until=until_text("Mission Complete"))
    assert reached_of(got) == [3]
    assert math.hypot(ap.state.n, ap.state.e - 40) < 3


def test_set_current_on_a_do_item_runs_it_again_on_resume_without_its_speed():
    ap, gcs = flying([wp(30, 0), SPEED3, wp(30, 30)])
    gcs.run(60, until=until_text("Mission: 3 WP"))
    assert gcs.mode(GUIDED) == ACCEPTED
    assert gcs.mode(AUTO) == ACCEPTED  # a plain resume: Mode::enter dropped the mission speed
    assert ap._limits().wp_speed == pytest.approx(2.0)
    assert gcs.mode(GUIDED) == ACCEPTED
    assert [fields(m) for m in set_current_msg(gcs, 2)] == [(2, 3, NOT_STARTED, 0)]
    assert ap.auto.seq == 3  # the navigation command behind it
    gcs.clear()
    assert gcs.mode(AUTO) == ACCEPTED
    # run while AUTO's entry loiter holds the boat, the speed goes to the loiter, which
    # refuses it: no "speed:" text, the leg keeps WP_SPEED (as Rover 4.7's SITL does)
    assert [t for t in gcs.texts() if t.startswith(("Mission", "speed"))] == [
        "Mission: 2 ChangeSpeed", "Mission: 3 WP"]
    got = gcs.run(1.0)
    assert reached_of(got) == [2]
    assert ap._limits().wp_speed == pytest.approx(2.0)
    assert gcs.long(mav.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0) == ACCEPTED  # what restores it
    assert ap._limits().wp_speed == pytest.approx(3.0)


def test_set_current_refusals():
    ap, gcs = make()
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == FAILED  # no mission
    assert not set_current_msg(gcs, 1)
    assert upload(gcs, [HOME_ITEM, wp(30, 0), SPEED3]) == ACCEPTED
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 3) == FAILED  # past the end
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == FAILED  # no nav command after it
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, -1) == FAILED
    assert not [m for m in set_current_msg(gcs, 7) if m.get_type() == "MISSION_CURRENT"]
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 0) == ACCEPTED  # 0 means item 1
    assert ap.auto.seq == 1


# ---------------------------------------------------------------------- resuming and the end
def test_resume_after_guided_continues_the_current_item_from_where_the_boat_is():
    ap, gcs = flying([wp(40, 0), wp(40, 40)])
    gcs.run(60, until=lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == 2)
    assert gcs.mode(GUIDED) == ACCEPTED
    gcs.local(0x0DFC, x=55, y=20)
    gcs.run(30, until=lambda m: m.get_type() == "MISSION_ITEM_REACHED")
    assert math.hypot(ap.state.n - 55, ap.state.e - 20) < 3
    gcs.clear()
    assert gcs.mode(AUTO) == ACCEPTED
    assert "Mission: 2 WP" in gcs.texts()
    got = gcs.run(60, until=until_text("Mission Complete"))
    assert reached_of(got) == [2]
    assert math.hypot(ap.state.n - 40, ap.state.e - 40) < 3


def test_mis_restart_starts_over_on_every_entry():
    ap, gcs = flying([wp(40, 0), wp(40, 40)])
    gcs.send(mav.MAVLink_param_set_message(1, 1, b"MIS_RESTART", 1, mav.MAV_PARAM_TYPE_INT8))
    gcs.run(60, until=lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == 2)
    assert gcs.mode(GUIDED) == ACCEPTED and gcs.mode(AUTO) == ACCEPTED
    assert "Mission: 1 WP" in gcs.texts()


def test_rtl_at_the_end_stops_at_the_waypoint_before_it_then_comes_home_and_stays():
    ap, gcs = flying([wp(40, 0), wp(40, 40), RTL_ITEM])
    samples = []
    ap.hooks.append(lambda a: samples.append((a.state.n, a.state.e, a.state.u)))
    got = gcs.run(150, until=until_text("Mission Complete"))
    assert reached_of(got) == [1, 2, 3]
    assert [t for t in texts_of(got) if t.startswith("Mission: ")] == [
        "Mission: 2 WP", "Mission: 3 RTL"]
    # WP2 is followed by RTL, whose empty location makes it a stop, not a pass
    assert min(u for n, e, u in samples if math.hypot(n - 40, e - 40) < 2) < 0.8  # not 2 m/s
    assert math.hypot(ap.state.n, ap.state.e) < 3
    assert fields(current(gcs)) == (3, 3, COMPLETE, 1)  # the last navigation command
    # setting an item after the end only moves it: the boat stays, even in AUTO
    where = (ap.state.n, ap.state.e)
    assert gcs.long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == ACCEPTED
    assert fields(current(gcs, 8)) == (1, 3, NOT_STARTED, 1)
    assert math.hypot(ap.state.n - where[0], ap.state.e - where[1]) < 1.5
    assert gcs.mode(GUIDED) == ACCEPTED and gcs.mode(AUTO) == ACCEPTED  # re-entry resumes at 1
    assert "Mission: 1 WP" in gcs.texts()


def test_reentering_auto_after_the_end_starts_over():
    ap, gcs = flying([wp(20, 0)])
    gcs.run(60, until=until_text("Mission Complete"))
    assert gcs.mode(HOLD) == ACCEPTED
    assert fields(current(gcs)) == (1, 1, COMPLETE, 0)
    assert gcs.mode(AUTO) == ACCEPTED
    assert "Mission: 1 WP" in gcs.texts()
    assert fields(current(gcs)) == (1, 1, ACTIVE, 1)


# ---------------------------------------------------------------------- no avoidance of its own
def test_auto_drives_straight_through_an_obstacle_and_the_truth_records_the_contact():
    truth = TruthRecorder(Obstacles(np.array([[30.0, 0.0]]), np.array([4.0])), 1.0, 5)
    ap = Autopilot(SimConfig(), truth=truth)
    gcs = Gcs(ap)
    assert upload(gcs, [HOME_ITEM, wp(60, 0)]) == ACCEPTED
    assert gcs.arm() == ACCEPTED and gcs.mode(AUTO) == ACCEPTED
    got = gcs.run(60, until=until_text("Mission Complete"))
    assert reached_of(got) == [1]
    assert len(truth.collisions) == 1 and truth.collisions[0].obstacle == 0
    assert "Collision: hull hit obstacle 0" in texts_of(got)
    inside = [s for s in truth.track if math.hypot(s.n_m - 30, s.e_m) < 4]
    assert inside and all(s.collision and s.mode == "AUTO" for s in inside)
    assert max(abs(s.e_m) for s in truth.track) < 0.5  # straight on, no swerve


# ---------------------------------------------------------------------- the real SITL
# How far each stretch's time may differ from the real SITL's. AR_WPNav flies mission legs on
# jerk-limited S-curves that start from rest and whose clock waits for the boat; the mock flies
# them with GUIDED's input shaping and turns at speed, so it is quicker where a leg starts with
# a sharp turn, and stops sooner: measured -5 % from a standstill, -7 % for the RTL item,
# -6 % for the GUIDED detours, -17 % and -22 % for the legs resumed after a detour (a known
# difference, kept).
LEG_TOLERANCE = {"start->WP1": 0.07, "GUIDED->detour1": 0.12, "GUIDED->detour2": 0.12,
                 "resume->WP3": 0.25, "resume->WP5": 0.25, "WP5->home (RTL item)": 0.10}


@pytest.fixture
def auto_sitl(real_sitl) -> str:
    """The real Rover SITL (motorboat, sitl/boat.parm, booted at CMAC facing north) on a free
    instance of the shared fixture; its SERIAL0 URL."""
    return real_sitl(speedup=float(os.environ.get("SITL_SPEEDUP", "20"))).url


def _connect(url: str) -> SitlLink:
    deadline = time.monotonic() + 20
    while True:
        try:
            return SitlLink(url)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


@pytest.mark.sitl
def test_the_same_auto_assist_flight_on_mock_and_real_sitl(auto_sitl: str) -> None:
    mock = fly(MockLink(make()[1]), Record())
    link = _connect(auto_sitl)
    real = Record()
    try:
        fly(link, real, wall_timeout_s=400)
    finally:
        link.close()
    # what a client sees: the MISSION_CURRENT sequence with its fields, reports, texts, ACKs
    assert mock.settled_current() == real.settled_current()
    assert [c[1:] for c in mock.current] == mock.settled_current()  # the mock starts at once
    # WP1's and WP3's reports are overwritten by the DO commands behind them; item 4 reports
    # again when the hand-back runs it once more
    assert [s for _, s in mock.reached] == [s for _, s in real.reached] == [2, 4, 4, 5, 6]
    assert mission_texts(mock) == mission_texts(real)
    assert [(c, r) for _, c, r in mock.acks if c != 400] == [
        (c, r) for _, c, r in real.acks if c != 400 and not (c == 176 and r == FAILED)]
    for rec in (mock, real):
        assert rec.marks["set_current2_ack"] == rec.marks["restart_ack"] == ACCEPTED
        assert rec.marks["restart_moved_m"] < 1.5  # a completed mission does not restart
        # the RTL item brought the boat home (where it was armed)
        end = (rec.marks["end_pos_n"] - rec.marks["origin_n"],
               rec.marks["end_pos_e"] - rec.marks["origin_e"])
        assert math.hypot(*end) < 3
        assert np.diff(rec.current_times[5:20]).max() < 1.1  # streamed at 1 Hz
    times_mock, times_real = leg_times(mock), leg_times(real)
    for leg, tol in LEG_TOLERANCE.items():
        assert times_mock[leg] == pytest.approx(times_real[leg], rel=tol), (
            leg, times_mock, times_real)


def test_only_autos_one_update_wait_to_start_is_folded():
    rec = Record()
    rec.current = [(0.0, 0, 6, NOT_STARTED, 1), (0.4, 1, 6, ACTIVE, 1),  # a start
                   (3.0, 3, 6, NOT_STARTED, 0), (5.0, 3, 6, NOT_STARTED, 1),  # a resume
                   (5.6, 3, 6, ACTIVE, 1), (9.0, 4, 6, NOT_STARTED, 1), (9.5, 3, 6, ACTIVE, 1)]
    assert rec.settled_current() == [(1, 6, ACTIVE, 1), (3, 6, NOT_STARTED, 0),
                                     (3, 6, ACTIVE, 1), (4, 6, NOT_STARTED, 1), (3, 6, ACTIVE, 1)]
    rec.current[4] = (7.0, 3, 6, ACTIVE, 1)  # waiting two stream periods is not one update
    with pytest.raises(AssertionError, match="waited 2.0 s"):
        rec.settled_current()
