"""Starting like a real boat: the autopilot's readiness reports decoded by the tracker, read by
:mod:`usv_guidance.guidance.readiness`, and obeyed by the service (wait for the EKF origin,
GUIDED confirmed, arming retried with a back-off, each refusal's own text logged and named)."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import Any

import pytest

from usv_guidance.guidance.events import read_events
from usv_guidance.guidance.readiness import arm_backoff, readiness
from usv_guidance.guidance.vehicle import RoverMode, VehicleTracker
from usv_guidance.mavlink.codec import addressed_to, mavlink
from usv_guidance.scenario import parse_scenario

from .conftest import fly, make_session

mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


def _heartbeat(mode: int, status: int = mavlink.MAV_STATE_ACTIVE) -> Any:
    return mav.heartbeat_encode(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, status)


def _sys_status(health: int) -> Any:
    return mav.sys_status_encode(0x1331DC0F | PREARM, 0x1331DC0F | PREARM, health,
                                 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)


def _feed(tracker: VehicleTracker, *msgs: Any) -> frozenset[str]:
    changed: set[str] = set()
    for m in msgs:
        changed |= tracker.update(m, 0.0)
    return frozenset(changed)


def test_a_just_booted_rover_becomes_ready_step_by_step_as_its_reports_say() -> None:
    """The real Rover SITL's boot (sitl/README.md), message by message."""
    t = VehicleTracker()
    _feed(t, _heartbeat(RoverMode.INITIALISING, mavlink.MAV_STATE_CALIBRATING))
    r = readiness(t.state)
    assert not r.can_command_mode and r.waiting_for()[0] == "end of autopilot initialisation"
    _feed(t, _heartbeat(RoverMode.MANUAL), _sys_status(0x0311810F),
          mav.ekf_status_report_encode(0xA7, 0, 0, 0, 0, 0))  # constant position mode
    # A fix and a local position: the tracker learns an origin, but the EKF has none yet.
    _feed(t, mav.global_position_int_encode(11000, -353632620, 1491652370, 584000, 0, 0, 0, 0,
                                            0),
          mav.local_position_ned_encode(11000, 0.5, 0.2, 0, 0, 0, 0))
    r = readiness(t.state)
    assert t.state.origin is not None and not t.state.origin_reported
    assert r.can_command_mode and not r.origin and not r.can_guide
    assert r.waiting_for() == ("EKF origin", "EKF absolute position", "pre-arm checks")
    assert "origin" in _feed(t, mav.gps_global_origin_encode(-353632620, 1491652370, 584000, 0))
    r = readiness(t.state)
    assert r.can_guide and not r.can_arm  # "origin set" 19 s before "is using GPS"
    changed = _feed(t, mav.statustext_encode(mavlink.MAV_SEVERITY_CRITICAL,
                                             b"Arm: AHRS: not using configured AHRS type"))
    assert "statustext" in changed and t.state.arm_text_seq == 1
    _feed(t, mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, b"EKF3 IMU0 is using GPS"))
    assert t.state.arm_text == "Arm: AHRS: not using configured AHRS type"  # not any text
    assert "health" in _feed(t, mav.ekf_status_report_encode(0x33F, 0, 0, 0, 0, 0))
    assert not readiness(t.state).can_arm and readiness(t.state).waiting_for() == (
        "pre-arm checks",)
    assert "health" in _feed(t, _sys_status(0x0311810F | PREARM))
    assert readiness(t.state).can_arm and readiness(t.state).waiting_for() == ()


def test_home_position_is_recorded_but_never_the_frame() -> None:
    t = VehicleTracker()
    nan = float("nan")
    _feed(t, mav.home_position_encode(0, 0, 0, nan, nan, nan, [1, 0, 0, 0], 0, 0, 0))
    assert t.state.home is None  # before the fix: zeros
    _feed(t, mav.home_position_encode(-353632620, 1491652370, 584000, 0, 0, 0, [1, 0, 0, 0],
                                      0, 0, 0))
    assert t.state.home == pytest.approx((-35.363262, 149.165237))
    assert t.state.origin is None


def test_an_autopilot_that_reports_nothing_is_judged_by_its_arming_answer() -> None:
    t = VehicleTracker()
    _feed(t, _heartbeat(RoverMode.MANUAL, mavlink.MAV_STATE_STANDBY),
          mav.global_position_int_encode(1000, -353632620, 1491652370, 0, 0, 0, 0, 0, 0))
    assert readiness(t.state).can_arm


def test_arm_backoff_doubles_to_a_cap() -> None:
    assert [arm_backoff(n) for n in range(1, 7)] == [1, 2, 4, 8, 8, 8]
    # A fresh real boat (armable ~42 s after boot) is asked 7 times before, not 40.
    assert sum(t <= 42 for t in itertools.accumulate(arm_backoff(n) for n in range(1, 20))) == 7


@pytest.mark.parametrize(("target", "ours"), [
    ((1, 191), True), ((0, 0), True), ((1, 0), True), ((255, 190), False), ((1, 190), False),
    ((2, 191), False),
])
def test_only_answers_addressed_to_us_are_ours(target: tuple[int, int], ours: bool) -> None:
    ack = mav.command_ack_encode(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, *target)
    assert addressed_to(ack, 1, 191) is ours
    assert addressed_to(mav.heartbeat_encode(6, 8, 0, 0, 0), 1, 191)  # no target fields


# ---------------------------------------------------------------------- the service on the mock
SHORT = {"name": "short", "start": [0, 0], "goal": [40, 0], "obstacles": []}


def _session(tmp_path: Path, position_ready_s: float, **service: Any) -> Any:
    s = make_session(tmp_path / "logs", parse_scenario(SHORT, source="<short>"), **service)
    sim = s.config.sim
    sim = dataclasses.replace(sim, autopilot=dataclasses.replace(
        sim.autopilot, position_ready_s=position_ready_s))
    return dataclasses.replace(s, config=dataclasses.replace(s.config, sim=sim))


def _records(result: dict[str, Any]) -> list[dict[str, Any]]:
    return list(read_events(Path(result["log"]["events"])))


def test_a_boat_that_needs_time_is_asked_again_at_once_when_it_reports_ready(
        tmp_path: Path) -> None:
    result = fly(_session(tmp_path, 30.0), parse_scenario(SHORT, source="<short>"))
    assert result["reached"], result["reason"]
    records = _records(result)
    refused = [r for r in records if r["type"] == "arm_refused"]
    assert refused and {r["statustext"] for r in refused} == {"Arm: Need Position Estimate"}
    assert "EKF absolute position" in refused[0]["waiting_for"]
    armed = next(r for r in records if r["type"] == "armed")
    start = next(r for r in records if r["type"] == "mission_start")
    # The back-off would next ask at ~33 s; the EKF report at 30 s triggers the try instead.
    assert 30.0 <= armed["time_boot_s"] < 31.5 and armed["time_boot_s"] <= start["time_boot_s"]
    assert armed["tries"] == len(refused) + 1


def test_refusals_are_logged_with_their_text_backed_off_and_named_when_it_gives_up(
        tmp_path: Path) -> None:
    def refuse(sitl: Any, svc: Any) -> None:
        sitl.autopilot.arming_problem = lambda: "Battery 1 below minimum"

    result = fly(_session(tmp_path, 0.0, readiness_timeout_s=20.0),
                 parse_scenario(SHORT, source="<short>"), sitl_hook=refuse)
    assert result["service_outcome"] == "failed"
    assert "ARM rejected: FAILED" in result["reason"]
    assert "Arm: Battery 1 below minimum" in result["reason"]
    refused = [r for r in _records(result) if r["type"] == "arm_refused"]
    assert {r["statustext"] for r in refused} == {"Arm: Battery 1 below minimum"}
    # Backed off (1, 2, 4, 8, 8... s), not hammered: 20 s of sim time hold a handful of tries.
    assert 4 <= len(refused) <= 7
    gaps = [round(b["time_boot_s"] - a["time_boot_s"], 1) for a, b in itertools.pairwise(refused)]
    # backed off: no gap shorter than the one before (a tick's jitter aside) until the cap;
    # the last one is cut by the deadline
    assert all(b >= a - 0.3 for a, b in itertools.pairwise(gaps[:-1])), gaps
    assert max(gaps) >= 4.0 and gaps[0] < gaps[2], gaps


def test_an_arm_that_does_not_hold_is_made_again(tmp_path: Path) -> None:
    """Under load real Rover has answered "Throttle armed" and at once "Throttle disarmed";
    the service then waited for ever for an armed boat (a real-SITL test hung)."""
    def drop_the_first_arm(sitl: Any, svc: Any) -> None:
        dropped: list[bool] = []

        def hook(ap: Any) -> None:
            if ap.armed and not dropped:
                dropped.append(ap.disarm())

        sitl.autopilot.hooks.append(hook)

    result = fly(_session(tmp_path, 0.0), parse_scenario(SHORT, source="<short>"),
                 sitl_hook=drop_the_first_arm)
    assert result["reached"], result["reason"]
    records = _records(result)
    lost = [r for r in records if r["type"] == "arm_lost"]
    assert [(r["statustext"], r["tries"]) for r in lost] == [("Throttle disarmed", 1)]
    assert [r["tries"] for r in records if r["type"] == "armed"] == [1, 2]


def test_a_mode_change_acknowledged_and_lost_is_sent_again(tmp_path: Path) -> None:
    """As a real Rover does with a mode set while INITIALISING: ACCEPTED, then not kept."""
    asked: list[int] = []

    def swallow_first(sitl: Any, svc: Any) -> None:
        keep = sitl.autopilot.set_mode

        def set_mode(mode: int) -> bool:
            asked.append(mode)
            return True if len(asked) == 1 else keep(mode)

        sitl.autopilot.set_mode = set_mode

    result = fly(_session(tmp_path, 0.0), parse_scenario(SHORT, source="<short>"),
                 sitl_hook=swallow_first)
    assert result["reached"], result["reason"]
    assert asked[:2] == [RoverMode.GUIDED, RoverMode.GUIDED]
    retry = next(r for r in _records(result) if r["type"] == "mode_retry")
    assert retry["to"] == "GUIDED" and "heartbeat shows MANUAL" in retry["reason"]
