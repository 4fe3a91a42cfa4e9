"""End to end: the service against the real mock SITL over UDP loopback, judged by the sim's
truth (true track, hull contacts), not by what the service believes."""

from __future__ import annotations

import re

import numpy as np
import pytest

from usv_guidance.guidance.events import read_events
from usv_guidance.mavlink.codec import MavlinkCodec
from usv_guidance.mavlink.tlog import read_tlog

from .conftest import fly, make_session

ESCAPE_FIELDS = {"kind", "step", "t", "position", "enclosure", "severe", "particles",
                 "iterations", "search_radius", "virtual_target", "score", "outcome",
                 "pso_time_s", "planner"}
LOG_FIELDS = {"wall_time", "time_boot_s", "lat", "lon", "position_ned", "leg"}


@pytest.mark.parametrize("name", ["u_trap", "collinear"])
def test_paper_cases_reach_the_goal_without_collision_and_log_escapes(tmp_path, paper_case,
                                                                     name):
    sc = paper_case(name)
    r = fly(make_session(tmp_path, sc), sc)
    assert r["collisions"] == 0, r["collision_events"]
    assert r["reached"] and r["final_error"] < 10.0
    assert r["traps"] >= 1
    escapes = [e for e in read_events(r["log"]["events"]) if e["type"] == "escape"]
    trap = next(e for e in escapes if e["kind"] == "trap_detected")
    fields = set(trap)
    assert fields >= (ESCAPE_FIELDS - {"t"}) | {"event_t"} | LOG_FIELDS
    assert trap["lat"] is not None and len(trap["position_ned"]) == 2
    assert trap["wall_time"] > 1.7e9 and trap["time_boot_s"] > 0
    # the same escape went to the GCS as STATUSTEXT, and its enclosure as NAMED_VALUE_FLOAT
    sent = _sent_messages(r["log"]["tlog"])
    texts = [m.text for m in sent if m.get_type() == "STATUSTEXT"]
    assert any(re.fullmatch(r"APF escape: virtual target \d+ m @ \d{3}", t) for t in texts)
    assert any(m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "ENCL" for m in sent)
    assert r["setpoints_sent"] > 100


def _sent_messages(tlog_path):
    """Every message the service sent (source 1/191), read back from the run's .tlog."""
    codec = MavlinkCodec(255, 190)
    out = []
    for _, pkt in read_tlog(tlog_path):
        out += [m for m in codec.receive_data(pkt) if m.get_srcComponent() == 191]
    return out


def test_multi_leg_mission_visits_every_goal_in_order(tmp_path, short_mission):
    r = fly(make_session(tmp_path, short_mission), short_mission)
    assert r["reached"] and r["legs_reached"] == 2 and r["collisions"] == 0
    path = np.array(r["path"])
    d0 = np.hypot(*(path - short_mission.goals[0]).T)
    d1 = np.hypot(*(path - short_mission.goals[1]).T)
    assert np.argmax(d0 < 6.0) < np.argmax(d1 < 6.0)
    records = read_events(r["log"]["events"])
    assert [e["leg"] for e in records if e["type"] == "leg_reached"] == [1, 2]
    assert records[-1]["type"] == "stop" and records[-1]["outcome"] == "reached"


# ---------------------------------------------------------------------- safety
def test_pilot_mode_change_stops_the_stream_at_once_and_is_never_undone(tmp_path,
                                                                        short_mission):
    arrivals: list[tuple[float, str]] = []  # (sim time, mock mode) of every setpoint received
    changed_at: list[float] = []
    sitls = []

    def hook(sitl, svc):
        sitls.append(sitl)
        ap = sitl.autopilot
        handle = ap.handle

        def spy(msg, link):
            if msg.get_type().startswith("SET_POSITION_TARGET"):
                arrivals.append((ap.t_us / 1e6, ap.mode_name))
            handle(msg, link)

        ap.handle = spy

        def pilot(ap):
            if not changed_at and ap.mode_name == "GUIDED" and ap.t_us > 25e6:
                changed_at.append(ap.t_us / 1e6)
                ap.set_mode(0)  # the pilot flips the mode switch to MANUAL

        ap.hooks.append(pilot)

    r = fly(make_session(tmp_path, short_mission), short_mission, sitl_hook=hook)
    assert changed_at and r["service_outcome"] == "aborted" and not r["reached"]
    t0 = changed_at[0]
    late = [t for t, _ in arrivals if t > t0 + 0.1]  # beyond what was already in flight
    assert arrivals and not late, f"setpoints after the mode change at {t0}: {late[:5]}"
    records = read_events(r["log"]["events"])
    change = next(e for e in records if e["type"] == "mode_change" and e.get("action"))
    assert change["to"] == "MANUAL" and change["by"] == "pilot"
    assert change["action"] == "stop streaming"
    # never switched back: no mode command from the service after the pilot's change
    assert not any(e["type"] == "mode_change" and e["by"] == "service" and e["t"] > change["t"]
                   for e in records)
    assert sitls[0].autopilot.mode_name == "MANUAL"


def test_stale_telemetry_commands_hold_within_the_timeout_then_resumes(tmp_path,
                                                                       short_mission):
    from usv_guidance.mavlink.codec import MavlinkCodec

    gcs = MavlinkCodec(255, 190)
    events: dict[str, float] = {}
    timeout = 2.0

    def interval(ap, msg_id, us):
        msg = gcs.mav.command_long_encode(1, 1, 511, 0, msg_id, us, 0, 0, 0, 0, 0)
        msg.pack(gcs.mav)  # gives it a header (source 255/190) as if received
        ap.handle(msg, 0)

    def hook(sitl, svc):
        def outage(ap):
            t = ap.t_us / 1e6
            if "start" not in events and ap.mode_name == "GUIDED" and t > 20:
                events["start"] = t  # positions stop on the service's link; time still flows
                for msg_id in (32, 33):
                    interval(ap, msg_id, -1)
            elif "start" in events and "hold" not in events and ap.mode_name == "HOLD":
                events["hold"] = t
            elif "hold" in events and "end" not in events and t > events["hold"] + 5:
                events["end"] = t
                for msg_id in (32, 33):
                    interval(ap, msg_id, 100_000)

        sitl.autopilot.hooks.append(outage)

    r = fly(make_session(tmp_path, short_mission, stale_timeout_s=timeout), short_mission,
            sitl_hook=hook)
    assert "hold" in events, "the service never commanded HOLD"
    assert events["hold"] - events["start"] <= timeout + 0.5
    assert r["reached"] and r["collisions"] == 0  # resumed after the outage
    kinds = [e["type"] for e in read_events(r["log"]["events"])]
    assert kinds.index("telemetry_stale") < kinds.index("telemetry_fresh")


# ---------------------------------------------------------------------- missions from a GCS
async def _gcs_upload(port: int, origin, waypoints, fence_polygon) -> None:
    """A GCS-like client (pymavlink's MAVLink class, sysid 255): upload a mission and a fence
    to the mock over its own UDP link, then select GUIDED."""
    import asyncio

    from usv_guidance.geo import ned_to_latlon
    from usv_guidance.mavlink.codec import MavlinkCodec, mavlink
    from usv_guidance.mavlink.connection import open_transport

    gcs = MavlinkCodec(255, 190)
    link = await open_transport(f"udpout:127.0.0.1:{port}")

    def item(seq, n, e, cmd, mtype, p1=0.0):
        lat, lon = ned_to_latlon(n, e, origin.lat, origin.lon)
        return gcs.mav.mission_item_int_encode(
            1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if mtype == 0
            else mavlink.MAV_FRAME_GLOBAL, cmd, 0, 1, p1, 0, 0, 0,
            int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), 0, mtype)

    async def until(kind):
        while True:
            for m in gcs.receive_data(await link.recv()):
                if m.get_type() in kind:
                    return m

    async def upload(items, mtype):
        link.send(gcs.encode(gcs.mav.mission_count_encode(1, 1, len(items), mtype)))
        while True:
            m = await until(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"))
            if m.get_type() == "MISSION_ACK":
                assert m.type == 0, f"upload of type {mtype} refused: {m.type}"
                return
            link.send(gcs.encode(items[m.seq]))

    try:
        async with asyncio.timeout(30):
            while True:  # the mock may not be listening yet: beat until it answers
                link.send(gcs.encode(gcs.mav.heartbeat_encode(6, 8, 0, 0, 4)))
                try:
                    async with asyncio.timeout(0.2):
                        await until(("HEARTBEAT",))
                    break
                except TimeoutError:
                    continue
            wps = [item(0, 0, 0, 16, 0)] + [item(i + 1, n, e, 16, 0)
                                            for i, (n, e) in enumerate(waypoints)]
            await upload(wps, 0)
            poly = [item(i, n, e, 5002, 1, p1=len(fence_polygon))
                    for i, (n, e) in enumerate(fence_polygon)]
            await upload(poly, 1)
            link.send(gcs.encode(gcs.mav.command_long_encode(1, 1, 176, 0, 1, 15, 0, 0, 0, 0, 0)))
            await until(("COMMAND_ACK",))
    finally:
        link.close()


def test_run_flies_the_autopilots_mission_on_guided_and_keeps_running(tmp_path):
    """``run`` without a mission file: the operator's GUIDED starts the uploaded mission; at
    its end the boat is held and the service waits for the next GUIDED until it is stopped."""
    import asyncio

    from usv_guidance.mavlink.endpoint import free_udp_port
    from usv_guidance.scenario import parse_scenario

    waypoints = [(40.0, 0.0), (40.0, 30.0)]
    sc = parse_scenario({"name": "run", "start": [0, 0], "goals": [list(w) for w in waypoints],
                         "origin": {"lat": -35.363262, "lon": 149.165237}}, source="<run>")
    port = free_udp_port()
    tasks, done_at = [], []

    def hook(sitl, svc):
        far = [(90.0, 90.0), (95.0, 90.0), (95.0, 95.0)]  # a fence far from the route
        tasks.append(asyncio.ensure_future(_gcs_upload(port, sc.origin, waypoints, far)))

        def stop_later(ap):
            if svc.report.legs_reached == 2 and not done_at:
                done_at.append(ap.t_us / 1e6)
            if done_at and ap.t_us / 1e6 > done_at[0] + 20:
                svc.request_stop("test over")

        sitl.autopilot.hooks.append(stop_later)

    session = make_session(tmp_path, sc, fly_given_mission=False)
    r = fly(session, sc, sitl_hook=hook, extra_endpoints=(f"udpin:127.0.0.1:{port}",),
            one_shot=False)
    kinds = [e["type"] for e in read_events(r["log"]["events"])]
    assert kinds.count("waiting") >= 2  # before the mission, and after it for the next one
    assert kinds.index("mission_complete") < len(kinds) - 1 - kinds[::-1].index("waiting")
    assert r["service_outcome"] == "stopped" and r["legs_reached"] == 2
    assert r["collisions"] == 0


def test_mission_and_fence_uploaded_by_a_gcs_are_flown_around_the_exclusion_zone(tmp_path):
    import asyncio

    from usv_guidance.mavlink.endpoint import free_udp_port
    from usv_guidance.planner.obstacles import Obstacles
    from usv_guidance.scenario import parse_scenario

    waypoints = [(90.0, 0.0), (90.0, 50.0)]
    square = [(35.0, -9.0), (35.0, 15.0), (55.0, 15.0), (55.0, -9.0)]  # across the first leg
    sc = parse_scenario({"name": "gcs", "start": [0, 0], "goals": [list(w) for w in waypoints],
                         "origin": {"lat": -35.363262, "lon": 149.165237}}, source="<gcs>")
    port = free_udp_port()
    tasks = []

    def hook(sitl, svc):
        tasks.append(asyncio.ensure_future(_gcs_upload(port, sc.origin, waypoints, square)))

    session = make_session(tmp_path, sc, fly_given_mission=False)
    r = fly(session, sc, sitl_hook=hook, extra_endpoints=(f"udpin:127.0.0.1:{port}",))
    assert tasks[0].done() and tasks[0].exception() is None, tasks[0].exception()
    records = read_events(r["log"]["events"])
    got = next(e for e in records if e["type"] == "mission_downloaded")
    assert np.allclose(got["goals"], waypoints, atol=0.05)
    assert next(e for e in records if e["type"] == "fence_downloaded")["exclusions"] == 1
    assert r["reached"] and r["legs_reached"] == 2
    zone = Obstacles(polygons=(np.array(square),))
    clearance = zone.clearance(np.array(r["path"]))
    assert clearance.min() > 0.5, f"the true track entered the fence zone ({clearance.min()})"


# ---------------------------------------------------------------------- setpoint variants
@pytest.mark.parametrize(("frame", "mode"), [("global_int", "position"),
                                             ("local_ned", "velocity")])
def test_global_frame_and_velocity_mode_also_fly_the_mission(tmp_path, short_mission, frame,
                                                             mode) -> None:
    seen: set[str] = set()

    def hook(sitl, svc):
        ap = sitl.autopilot
        handle = ap.handle

        def spy(msg, link):
            if msg.get_type().startswith("SET_POSITION_TARGET"):
                seen.add(f"{msg.get_type()}:{msg.type_mask:#06x}")
            handle(msg, link)

        ap.handle = spy

    session = make_session(tmp_path, short_mission, setpoint_frame=frame, setpoint_mode=mode)
    r = fly(session, short_mission, sitl_hook=hook)
    assert r["reached"] and r["collisions"] == 0
    name = "SET_POSITION_TARGET_GLOBAL_INT" if frame == "global_int" else \
        "SET_POSITION_TARGET_LOCAL_NED"
    mask = "0x0cd8" if mode == "position" else "0x0cc3"
    assert f"{name}:{mask}" in seen


def test_autopilot_reboot_mid_mission_stops_safely(tmp_path, short_mission) -> None:
    """A reboot comes back disarmed in the boot mode: the service must stop streaming (the
    boat is no longer GUIDED and armed) and never re-arm it by itself."""
    reboots = []

    def hook(sitl, svc):
        def reboot(ap):
            if not reboots and ap.mode_name == "GUIDED" and ap.t_us > 20e6:
                reboots.append(ap.t_us / 1e6)
                ap.reboot()

        sitl.autopilot.hooks.append(reboot)

    r = fly(make_session(tmp_path, short_mission), short_mission, sitl_hook=hook)
    assert reboots
    records = read_events(r["log"]["events"])
    reboot = next(e for e in records if e["type"] == "autopilot_reboot")
    # The reboot shows first as a heartbeat in the boot mode (MANUAL, disarmed) or as the boot
    # clock going back; either way the mission ends without a command from the service.
    assert r["service_outcome"] == "aborted"
    assert r["reason"] in ("autopilot rebooted", "pilot switched to MANUAL")
    assert not any(e["type"] == "mode_change" and e["by"] == "service" and e["t"] > reboot["t"]
                   for e in records)


def test_telemetry_falls_back_to_request_data_stream(tmp_path, short_mission) -> None:
    """An autopilot that ignores SET_MESSAGE_INTERVAL (no ACK): REQUEST_DATA_STREAM instead."""
    seen: list[str] = []

    def hook(sitl, svc):
        ap = sitl.autopilot
        handle = ap.handle

        def old_firmware(msg, link):
            if msg.get_type() == "COMMAND_LONG" and msg.command == 511:
                return  # never answered
            seen.append(msg.get_type())
            handle(msg, link)

        ap.handle = old_firmware

    r = fly(make_session(tmp_path, short_mission), short_mission, sitl_hook=hook)
    telemetry = next(e for e in read_events(r["log"]["events"]) if e["type"] == "telemetry")
    assert telemetry["method"] == "stream" and "REQUEST_DATA_STREAM" in seen
    assert r["reached"]


def test_end_action_loiter_keeps_station_at_the_last_goal(tmp_path, short_mission) -> None:
    r = fly(make_session(tmp_path, short_mission, end_action="loiter"), short_mission)
    assert r["reached"]
    changes = [e for e in read_events(r["log"]["events"]) if e["type"] == "mode_change"]
    assert changes[-1]["to"] == "LOITER" and changes[-1]["by"] == "service"


def _unseen_scenarios():
    """Fields nobody hand-tuned, from the benchmark suites: two dense seeded random fields (42
    circles; 41 circles and polygons), the deepest polygon cup, the narrowest offset gate, the
    longest offset wall and the most enclosing ring."""
    from usv_guidance.bench import suites

    random = suites.random_suite(count=4)
    traps = {sc.name: sc for sc in suites.trap_set()}
    names = ("cup_poly_d280", "gate_w30_o80", "wall_l700_o120", "ring_S0.75_gap69m")
    return [random[0], random[3]] + [traps[n] for n in names]


@pytest.mark.parametrize("sc", _unseen_scenarios(), ids=lambda sc: sc.name)
def test_unseen_fields_fly_to_the_goal_without_truth_collisions(tmp_path, sc) -> None:
    r = fly(make_session(tmp_path, sc), sc)
    assert r["collisions"] == 0, r["collision_events"]
    assert r["reached"], r.get("reason")
