"""The service constructed directly, flying the mock autopilot over an in-memory link (no
sockets): the safety rules end to end, in sim time. The UDP tests in test_e2e.py stay as the
over-the-wire proof; these cover the same rules and the new ones, faster."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import pytest

from usv_guidance.config import load_config
from usv_guidance.guidance.events import Event
from usv_guidance.guidance.service import GuidanceService, RunReport
from usv_guidance.guidance.vehicle import RoverMode
from usv_guidance.mavlink.codec import MavlinkCodec
from usv_guidance.scenario import mission_from_scenario
from usv_guidance.scenario.mission import Mission
from usv_guidance.sim.server import build_autopilot
from usv_guidance.testing.inmemory import Flight, InMemoryLink, fly_in_memory

WALL_TIMEOUT_S = 60
SET_MODE, ARM_DISARM, SET_INTERVAL, REQUEST_MESSAGE = 176, 400, 511, 512
GLOBAL_POSITION_INT, LOCAL_POSITION_NED = 33, 32


@pytest.fixture
def scenario(short_mission):
    """Two legs around one obstacle: the e2e tests' short mission (conftest.py)."""
    return short_mission


def fly(scenario: Any, *, hooks: tuple[Callable[[InMemoryLink, GuidanceService], None], ...]
        = (), max_sim_s: float = 200.0, lose: Callable[[Any], bool] | None = None,
        **service: Any) -> Flight:
    """run() as the commands do (set GUIDED, arm, fly the given mission), over memory;
    ``lose``: which of the autopilot's messages the link loses."""

    def prepare(link: InMemoryLink) -> None:
        link.lose = lose

    return fly_in_memory(
        scenario, lambda svc: svc.run(), hooks=hooks, max_sim_s=max_sim_s, prepare=prepare,
        wall_timeout_s=WALL_TIMEOUT_S, service_kwargs={
            "mission": mission_from_scenario(scenario), "set_guided": True, "arm": True},
        **service)


def once(when: Callable[[InMemoryLink], bool], then: Callable[[InMemoryLink, Any], None],
         seen: list[float]) -> Callable[[InMemoryLink, GuidanceService], None]:
    """A hook that acts the first tick ``when(link)`` holds; ``seen`` gets the sim time."""
    def hook(link: InMemoryLink, svc: GuidanceService) -> None:
        if not seen and when(link):
            seen.append(link.t_s)
            then(link, svc)
    return hook


def guided_after(t: float) -> Callable[[InMemoryLink], bool]:
    return lambda lk: lk.autopilot.mode_name == "GUIDED" and lk.t_s > t


# ---------------------------------------------------------------------- the mission
def test_mission_complete_applies_the_end_action(scenario) -> None:
    f = fly(scenario, end_action="loiter")
    assert f.report.outcome == "reached" and f.report.legs_reached == 2
    assert f.report.setpoints_sent > 100
    changes = f.of_type("mode_change")
    assert changes[-1]["to"] == "LOITER" and changes[-1]["by"] == "service"
    assert f.link.autopilot.mode_name == "LOITER"
    kinds = [r["type"] for r in f.records]
    assert kinds.index("mission_complete") < kinds.index("stop") == len(kinds) - 1
    # nothing streamed once the last leg was reached
    done = f.of_type("mission_complete")[0]["time_boot_s"]
    assert not [t for t in f.setpoint_times() if t > done + 0.1]


def test_stop_is_the_last_record_when_a_heartbeat_lands_at_close(scenario) -> None:
    """A heartbeat showing another mode reaches the receive loop right as the service says
    goodbye (after the run's ``stop`` is written): it is not recorded after ``stop``."""
    autopilot = MavlinkCodec(1, 1)
    done = {"wrapped": False, "heard": False}

    def heartbeat_at_goodbye(lk: InMemoryLink, svc: GuidanceService) -> None:
        if done["wrapped"]:
            return
        send = lk.transport.send

        def send_then_hear(data: bytes) -> None:
            send(data)
            if b"usv-guidance: reached" in data and not done["heard"]:  # the closing text
                done["heard"] = True
                lk.transport.deliver(autopilot.encode(autopilot.mav.heartbeat_encode(
                    11, 3, 1, RoverMode.MANUAL, 4)))

        lk.transport.send = send_then_hear  # type: ignore[method-assign]
        done["wrapped"] = True

    f = fly(scenario, hooks=(heartbeat_at_goodbye,))
    assert f.report.outcome == "reached" and done["heard"]
    assert f.records[-1]["type"] == "stop", [r["type"] for r in f.records[-3:]]


# ---------------------------------------------------------------------- the EKF origin
def test_the_ekf_origin_is_asked_for_again_when_its_answer_is_lost(scenario) -> None:
    """No GLOBAL_POSITION_INT (nothing to learn the origin from) and the first two
    GPS_GLOBAL_ORIGIN lost (the boot broadcast, the answer to the first request): the service
    asks again while it waits, and flies."""
    origins: list[float] = []

    def lose(msg: Any) -> bool:
        if msg.get_type() == "GPS_GLOBAL_ORIGIN":
            origins.append(msg.time_usec / 1e6)
            return len(origins) <= 2
        return msg.get_type() == "GLOBAL_POSITION_INT"

    f = fly(scenario, lose=lose)
    assert len(origins) >= 3, origins
    assert f.report.outcome == "reached", f.report.reason
    asked = f.commands_after(0.0, REQUEST_MESSAGE)
    assert len(asked) >= 2 and asked[1] - asked[0] >= 2.0, asked  # asked again, not hammered
    assert f.of_type("waiting_origin")


# ---------------------------------------------------------------------- pilot override
def test_a_pilots_mode_change_stops_the_stream_at_once_and_is_never_undone(scenario) -> None:
    seen: list[float] = []
    pilot = once(guided_after(20.0),
                 lambda lk, svc: lk.gcs_command(SET_MODE, 1, RoverMode.MANUAL), seen)
    f = fly(scenario, hooks=(pilot,))
    assert seen and f.report.outcome == "aborted"
    assert f.report.reason == "pilot switched to MANUAL"
    late = [t for t in f.setpoint_times() if t > seen[0] + 0.05]  # a tick: what was in flight
    assert not late, f"setpoints after the mode change at {seen[0]}: {late[:5]}"
    change = next(r for r in f.of_type("mode_change") if r.get("action"))
    assert (change["to"], change["by"], change["action"]) == ("MANUAL", "pilot",
                                                              "stop streaming")
    assert not f.commands_after(seen[0], SET_MODE)  # never switched back
    assert f.link.autopilot.mode_name == "MANUAL"


# ---------------------------------------------------------------------- stale telemetry
def test_stale_telemetry_holds_within_the_timeout_then_resumes(scenario) -> None:
    t: dict[str, float] = {}

    def positions(lk: InMemoryLink, interval_us: float) -> None:
        for msg_id in (LOCAL_POSITION_NED, GLOBAL_POSITION_INT):
            lk.gcs_command(SET_INTERVAL, msg_id, interval_us, on_service_link=True)

    def outage(lk: InMemoryLink, svc: GuidanceService) -> None:
        mode = lk.autopilot.mode_name
        if "start" not in t and mode == "GUIDED" and lk.t_s > 20:
            t["start"] = lk.t_s  # positions stop on the service's link; time still flows
            positions(lk, -1)
        elif "start" in t and "hold" not in t and mode == "HOLD":
            t["hold"] = lk.t_s
        elif "hold" in t and "end" not in t and lk.t_s > t["hold"] + 5:
            t["end"] = lk.t_s
            positions(lk, 100_000)

    f = fly(scenario, hooks=(outage,), stale_timeout_s=2.0)
    assert "hold" in t, "the service never commanded HOLD"
    assert t["hold"] - t["start"] <= 2.0 + 0.5
    assert not [x for x in f.setpoint_times() if t["start"] + 2.0 + 0.1 < x < t["end"]]
    assert f.report.outcome == "reached"  # resumed after the outage
    kinds = [r["type"] for r in f.records]
    assert kinds.index("telemetry_stale") < kinds.index("telemetry_fresh")
    assert f.of_type("telemetry_fresh")[0]["action"] == "GUIDED again, resume"


# ---------------------------------------------------------------------- reboot
def test_an_autopilot_reboot_ends_the_mission_without_a_command(scenario) -> None:
    seen: list[float] = []
    reboot = once(guided_after(20.0), lambda lk, svc: lk.autopilot.schedule_reboot(lk.t_s),
                  seen)
    f = fly(scenario, hooks=(reboot,))
    assert seen and f.report.outcome == "aborted"
    # the first sign is the boot mode on a heartbeat, or the boot clock going back
    assert f.report.reason in ("autopilot rebooted", "pilot switched to MANUAL")
    assert f.of_type("autopilot_reboot")
    assert not f.commands_after(seen[0], SET_MODE) and not f.commands_after(seen[0],
                                                                            ARM_DISARM)
    assert not f.link.autopilot.armed  # back disarmed, and nobody re-armed it


# ---------------------------------------------------------------------- self-disarm
def test_an_autopilot_that_disarms_itself_fails_the_mission_and_is_not_rearmed(scenario):
    seen: list[float] = []
    disarm = once(guided_after(20.0), lambda lk, svc: lk.gcs_command(ARM_DISARM, 0), seen)
    f = fly(scenario, hooks=(disarm,))
    assert seen and f.report.outcome == "failed"
    assert f.report.reason == "autopilot disarmed while flying: Throttle disarmed"
    rec = f.of_type("autopilot_disarmed")
    assert len(rec) == 1 and rec[0]["statustext"] == "Throttle disarmed"
    assert not f.commands_after(seen[0], ARM_DISARM)  # re-arming is the operator's call
    # silent no more from the heartbeat that shows it (1 Hz: up to a second after the disarm)
    told = rec[0]["time_boot_s"]
    assert told - seen[0] <= 1.1
    assert not [t for t in f.setpoint_times() if t > told + 0.05]
    assert not f.link.autopilot.armed
    assert f.records[-1]["type"] == "stop" and f.records[-1]["outcome"] == "failed"


def test_a_leg_that_makes_no_progress_fails_and_holds(scenario) -> None:
    """A boat that cannot get any closer (held where it is, as by a goal nobody can reach)
    does not circle for ever: after ``leg_no_progress_s`` of autopilot time the leg fails."""
    seen: list[float] = []

    def held(link: InMemoryLink, svc: GuidanceService) -> None:
        if link.autopilot.mode_name == "GUIDED" and link.t_s > 10.0:
            seen[:] = seen or [link.t_s]
            link.autopilot.plant.state.u = 0.0  # the boat goes nowhere

    f = fly(scenario, hooks=(held,), leg_no_progress_s=15.0)
    assert seen and f.report.outcome == "failed"
    assert f.report.reason.startswith("no progress toward leg 1 for 15 s"), f.report.reason
    stalled = f.of_type("no_progress")
    assert len(stalled) == 1 and stalled[0]["leg"] == 1
    assert 15.0 < stalled[0]["time_boot_s"] - seen[0] < 15.0 + 10.0
    assert not [t for t in f.setpoint_times() if t > stalled[0]["time_boot_s"] + 0.05]
    assert f.records[-1]["type"] == "stop" and f.records[-1]["outcome"] == "failed"


# ---------------------------------------------------------------------- stop request
def test_a_stop_request_while_flying_holds_and_closes_the_log(scenario) -> None:
    seen: list[float] = []
    stop = once(guided_after(20.0), lambda lk, svc: svc.request_stop("SIGTERM"), seen)
    f = fly(scenario, hooks=(stop,))
    assert seen and f.report.outcome == "stopped" and f.report.reason == "SIGTERM"
    assert [r["action"] for r in f.of_type("exit_action")] == ["HOLD"]
    assert f.link.autopilot.mode_name == "HOLD"
    assert f.records[-1]["type"] == "stop" and f.records[-1]["outcome"] == "stopped"
    assert not [t for t in f.setpoint_times() if t > seen[0] + 0.05]


# ---------------------------------------------------------------------- the connection API
def test_one_connection_flies_missions_one_after_another_with_typed_events(scenario) -> None:
    cfg = load_config()
    link = InMemoryLink(build_autopilot(scenario, cfg.sim), max_sim_s=400.0)
    first = mission_from_scenario(scenario)
    back = Mission("back", first.goals[::-1][1:].copy(), first.obstacles)  # to the first goal

    async def go() -> tuple[list[RunReport], list[Event]]:
        backend = link.backend(cfg.service)
        async with backend:
            sim = asyncio.create_task(link.run())
            seen: list[Event] = []
            try:
                async with asyncio.timeout(WALL_TIMEOUT_S), \
                        GuidanceService(cfg.service, cfg.planner, backend) as svc:
                    async def listen() -> None:
                        async for ev in svc.events():
                            seen.append(ev)

                    listener = asyncio.create_task(listen())
                    await asyncio.sleep(0)
                    reports = [await svc.fly(first, arm=True, set_guided=True),
                               await svc.fly(back, set_guided=True)]
            finally:
                link.stop()
                await sim
            await asyncio.wait_for(listener, 5)  # the stream ends when the connection closes
            return reports, seen

    reports, events = asyncio.run(go())
    assert [r.outcome for r in reports] == ["reached", "reached"]
    assert [r.legs_reached for r in reports] == [2, 1]
    assert all(r.setpoints_sent > 20 for r in reports)
    assert all(isinstance(ev, Event) for ev in events)
    starts = [ev for ev in events if ev.type == "mission_start"]
    assert [ev.fields["mission"] for ev in starts] == ["two_legs", "back"]
    assert events[-1].type == "stop" and events[0].t <= events[-1].t
    with pytest.raises(TypeError):
        events[0].fields["type"] = "x"  # read-only


# ---------------------------------------------------------------------- heartbeat state
def test_the_companion_heartbeat_says_standby_active_or_critical(scenario) -> None:
    """A ground station sees from the companion's HEARTBEAT whether it steers: STANDBY
    before and after the mission, ACTIVE while it flies, CRITICAL while telemetry is stale."""
    t: dict[str, float] = {}

    def outage(lk: InMemoryLink, svc: GuidanceService) -> None:
        if "start" not in t and lk.autopilot.mode_name == "GUIDED" and lk.t_s > 20:
            t["start"] = lk.t_s
            for msg_id in (LOCAL_POSITION_NED, GLOBAL_POSITION_INT):
                lk.gcs_command(SET_INTERVAL, msg_id, -1, on_service_link=True)
        elif "start" in t and "end" not in t and lk.t_s > t["start"] + 6:
            t["end"] = lk.t_s
            for msg_id in (LOCAL_POSITION_NED, GLOBAL_POSITION_INT):
                lk.gcs_command(SET_INTERVAL, msg_id, 100_000, on_service_link=True)

    f = fly(scenario, hooks=(outage,), stale_timeout_s=2.0)
    beats = [(at, m.system_status) for at, m in f.link.received if m.get_type() == "HEARTBEAT"]
    start = f.of_type("mission_start")[0]["time_boot_s"]
    done = f.of_type("mission_complete")[0]["time_boot_s"]
    stale = f.of_type("telemetry_stale")[0]["time_boot_s"]
    fresh = f.of_type("telemetry_fresh")[0]["time_boot_s"]
    assert {s for at, s in beats if at < start - 1.0} == {3}  # MAV_STATE_STANDBY
    assert {s for at, s in beats if stale + 1.0 < at < fresh - 1.0} == {5}  # CRITICAL
    assert {s for at, s in beats if fresh + 1.0 < at < done - 1.0} == {4}  # ACTIVE
    assert {s for at, s in beats if at > done + 0.5} <= {3}  # none ACTIVE once it is done
