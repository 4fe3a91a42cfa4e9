"""The service's pure parts: vehicle tracker, clocks, logs, mission conversions (setpoint
shaping: test_setpoint.py; the safety rules: test_supervisor.py)."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from usv_guidance.errors import ConfigError, VehicleProtocolError
from usv_guidance.geo import ned_to_latlon
from usv_guidance.guidance.backends.base import TYPE_MASK_POSITION, TYPE_MASK_VELOCITY
from usv_guidance.guidance.events import EventLog, new_run_paths, read_events
from usv_guidance.guidance.service import ServiceConfig
from usv_guidance.guidance.vehicle import AutopilotClock, RoverMode, VehicleTracker
from usv_guidance.mavlink.codec import MavlinkCodec, mavlink
from usv_guidance.mavlink.missions import MissionItem
from usv_guidance.mavlink.tlog import TlogWriter, read_tlog
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.scenario.mission import fence_from_items, goals_from_items
from usv_guidance.schema import from_mapping

AP = MavlinkCodec(1, 1)
LAT0, LON0 = -35.363262, 149.165237


def hb(mode: int, armed: bool = False):
    return AP.mav.heartbeat_encode(11, 3, 1 | (128 if armed else 0), mode, 4)


def local(t_ms: int, n: float, e: float, vn: float = 0.0, ve: float = 0.0):
    return AP.mav.local_position_ned_encode(t_ms, n, e, 0, vn, ve, 0)


def glob(t_ms: int, n: float, e: float):
    lat, lon = ned_to_latlon(n, e, LAT0, LON0)
    return AP.mav.global_position_int_encode(t_ms, int(lat * 1e7), int(lon * 1e7), 0, 0, 0, 0,
                                             0, 9000)


# ---------------------------------------------------------------------- vehicle tracker
def test_tracker_reports_mode_and_arming_changes_and_positions() -> None:
    tr = VehicleTracker()
    assert tr.update(hb(RoverMode.MANUAL), 0.0) >= {"heartbeat", "mode"}
    assert tr.update(hb(RoverMode.MANUAL), 1.0) == {"heartbeat"}
    changed = tr.update(hb(RoverMode.GUIDED, armed=True), 2.0)
    assert {"mode", "armed"} <= changed and tr.state.guided and tr.state.armed
    assert tr.update(local(1000, 3.0, 4.0, 1.0, 0.0), 2.5) >= {"position"}
    s = tr.state
    assert np.allclose(s.position_ned, [3, 4]) and s.speed_m_s == pytest.approx(1.0)
    assert s.age("position", 3.0) == pytest.approx(0.5) and s.age("never", 3.0) == math.inf


def test_tracker_keeps_the_autopilots_last_statustext() -> None:
    tr = VehicleTracker()
    assert tr.state.statustext is None
    assert tr.update(AP.mav.statustext_encode(2, b"Crash: Disarming"), 0.0) == {"statustext"}
    tr.update(hb(RoverMode.GUIDED), 0.5)
    assert tr.state.statustext == "Crash: Disarming"


@pytest.mark.parametrize("pair", [
    (glob(1000, 10.0, -20.0), local(1000, 10.0, -20.0)),
    # The mock sends a tick's messages by id (LOCAL_POSITION_NED 32 before GLOBAL 33), and two
    # streams set at different times keep different phases: the pair comes in either order.
    (local(1000, 10.0, -20.0), glob(1040, 10.0, -20.0)),
], ids=["same-instant", "local-first"])
def test_tracker_learns_the_ekf_origin_from_a_local_and_global_pair(pair) -> None:
    tr = VehicleTracker()
    tr.update(pair[0], 0.0)
    changed = tr.update(pair[1], 0.0)
    assert "origin" in changed
    assert tr.state.origin == pytest.approx((LAT0, LON0), abs=1e-6)
    assert tr.state.position_ned == pytest.approx([10.0, -20.0])  # the local one


def test_tracker_learns_no_origin_from_positions_of_different_instants() -> None:
    tr = VehicleTracker()
    tr.update(local(1000, 10.0, -20.0), 0.0)
    tr.update(glob(1100, 10.0, -20.0), 0.0)
    assert tr.state.origin is None


def test_tracker_derives_local_positions_when_only_global_ones_arrive() -> None:
    tr = VehicleTracker()
    tr.update(AP.mav.gps_global_origin_encode(int(LAT0 * 1e7), int(LON0 * 1e7), 0, 0), 0.0)
    assert "position" in tr.update(glob(500, 100.0, 50.0), 0.0)
    assert tr.state.position_ned == pytest.approx([100.0, 50.0], abs=0.05)
    assert tr.state.heading_deg == pytest.approx(90.0)


def test_tracker_sees_a_reboot_when_the_boot_clock_goes_back() -> None:
    tr = VehicleTracker()
    tr.update(hb(RoverMode.GUIDED, armed=True), 0.0)
    tr.update(local(600_000, 1.0, 1.0), 0.0)
    assert tr.update(local(1_000, 0.0, 0.0), 1.0) == set()  # one late packet: dropped
    tr.update(local(1_100, 0.0, 0.0), 1.1)
    changed = tr.update(local(1_200, 0.0, 0.0), 1.2)
    assert "reboot" in changed and tr.state.mode is None and not tr.state.armed


@pytest.mark.parametrize("late_ms", [[16_900] * 3, [16_740, 17_200, 17_440, 17_500]],
                         ids=["one-late-datagram", "late-burst"])
def test_a_late_burst_after_a_stalled_link_is_not_a_reboot(late_ms: list[int]) -> None:
    """A link that stalls, then delivers its reordered packets last: seconds behind, in a run,
    even ticking forwards (seen in a fault flight under CI load), but not a clock restarted."""
    tr = VehicleTracker()
    tr.update(hb(RoverMode.GUIDED, armed=True), 0.0)
    tr.update(local(19_700, 5.0, 5.0), 0.0)
    for i, ms in enumerate(late_ms):
        assert tr.update(local(ms, 4.0, 4.0), 0.1 + 0.01 * i) == set()
    assert tr.state.armed and tr.state.position_ned == pytest.approx([5.0, 5.0])
    assert "position" in tr.update(local(19_720, 5.1, 5.0), 0.2)


def test_tracker_drops_packets_that_arrive_out_of_order() -> None:
    tr = VehicleTracker()
    tr.update(local(10_000, 5.0, 5.0), 0.0)
    assert tr.update(local(9_900, 4.0, 4.0), 0.1) == set()
    assert tr.state.position_ned == pytest.approx([5.0, 5.0])
    assert tr.update(local(10_000, 5.5, 5.0), 0.2) >= {"position", "time"}  # same tick: fine


# ---------------------------------------------------------------------- clocks
class FakeMonotonic:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_autopilot_clock_follows_boot_time_and_never_lags_the_wall() -> None:
    wall = FakeMonotonic()
    clock = AutopilotClock(wall)
    wall.t += 2.0
    start = clock.now()  # wall time so far
    clock.advance(50.0)  # autopilot already up for 50 s: no jump (pending waits stay pending)
    assert clock.now() == pytest.approx(start)
    clock.advance(150.0)  # 100 s of sim time in no wall time (speedup 0)
    assert clock.now() == pytest.approx(start + 100.0)
    wall.t += 3.0  # a silent link: the clock still moves at wall speed
    assert clock.now() == pytest.approx(start + 103.0)
    clock.advance(151.0)  # older than now: ignored, monotonic
    assert clock.now() == pytest.approx(start + 103.0)
    clock.advance(0.5, rebooted=True)  # continues from where it was
    clock.advance(2.5)
    assert clock.now() == pytest.approx(start + 105.0)


def test_autopilot_clock_sleep_wakes_on_boot_time_not_wall_time() -> None:
    async def go() -> float:
        clock = AutopilotClock()
        clock.advance(10.0)
        sleeper = asyncio.ensure_future(clock.sleep(30.0))
        await asyncio.sleep(0)
        for t in range(11, 45):
            clock.advance(float(t))
            await asyncio.sleep(0)
            if sleeper.done():
                return float(t)
        return math.inf

    assert asyncio.run(asyncio.wait_for(go(), 5)) == pytest.approx(40.0, abs=1.0)


# ---------------------------------------------------------------------- logs
def test_event_log_is_never_overwritten_and_survives_a_torn_line(tmp_path) -> None:
    paths = new_run_paths(tmp_path, "x")
    with EventLog.create(paths.events) as log:
        log.write({"type": "a", "v": np.float64(1.5), "p": np.array([1.0, np.nan])})
        log.write({"type": "b"})
    with pytest.raises(FileExistsError):
        EventLog.create(paths.events)
    with open(paths.events, "ab") as f:
        f.write(b'{"type": "torn"')  # what a SIGKILL mid-write leaves
    assert read_events(paths.events) == [{"type": "a", "v": 1.5, "p": [1.0, None]},
                                         {"type": "b"}]
    second = new_run_paths(tmp_path, "x")
    assert second.events != paths.events


def test_tlog_is_pymavlinks_format(tmp_path) -> None:
    from pymavlink import mavutil

    path = tmp_path / "run.tlog"
    with TlogWriter.create(path, clock=lambda: 1_700_000_000.25) as t:
        for mode in (4, 15):
            t.write(AP.encode(hb(mode)))
    assert [p[0] for p in read_tlog(path)] == [1_700_000_000_250_000] * 2
    mlog = mavutil.mavlink_connection(str(path))
    try:
        modes = []
        while (m := mlog.recv_match(type="HEARTBEAT")) is not None:
            modes.append(m.custom_mode)
        stamp = float(mlog.timestamp)
    finally:
        mlog.close()
    assert modes == [4, 15]
    assert abs(stamp - 1_700_000_000.25) < 1e-3


# ---------------------------------------------------------------------- missions
def _item(seq, n, e, cmd, p1=0.0, mtype=0):
    lat, lon = ned_to_latlon(n, e, LAT0, LON0)
    return MissionItem(seq, 6, cmd, (p1, 0, 0, 0), int(round(float(lat) * 1e7)),
                       int(round(float(lon) * 1e7)), 0.0, mtype)


def test_goals_from_a_downloaded_mission_skip_home_and_non_nav_items() -> None:
    items = [_item(0, 0, 0, 16), _item(1, 100, 0, 16), _item(2, 0, 0, 178),
             _item(3, 100, 100, 17)]
    goals = goals_from_items(items, (LAT0, LON0))
    assert goals == pytest.approx(np.array([[100, 0], [100, 100]]), abs=0.05)


def test_fence_exclusions_become_obstacles_and_inclusions_a_geofence() -> None:
    sq = [(0, 0), (0, 10), (10, 10), (10, 0)]
    items = [_item(i, n, e, 5002, 4, 1) for i, (n, e) in enumerate(sq)]
    items += [_item(4, 50, 50, 5004, 5.0, 1), _item(5, 0, 0, 5003, 500.0, 1)]
    fence = fence_from_items(items, (LAT0, LON0))
    assert fence.exclusions.n_polygons == 1 and fence.exclusions.n_circles == 1
    assert bool(fence.exclusions.contains(np.array([5.0, 5.0])))
    assert bool(fence.exclusions.contains(np.array([50.0, 52.0])))
    assert len(fence.inclusion_circles) == 1 and fence.inclusion_circles[0][1] == 500.0
    with pytest.raises(VehicleProtocolError):
        fence_from_items(items[:2], (LAT0, LON0))  # a 4-vertex polygon cut short


def test_type_masks_set_only_the_bits_rover_reads() -> None:
    # position: ignore VX,VY | AX,AY | YAW | YAW_RATE; velocity: ignore X,Y | AX,AY | YAW | RATE
    assert TYPE_MASK_POSITION == 0x0CD8 and TYPE_MASK_VELOCITY == 0x0CC3
    assert not TYPE_MASK_POSITION & (mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
                                     | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)


@pytest.mark.parametrize(("data", "key"), [
    ({"setpoint_rate_hz": 0}, "service.setpoint_rate_hz"),
    ({"planner": "magic"}, "service.planner"),
    ({"setpoint_frame": "body"}, "service.setpoint_frame"),
    ({"geofence_polygon_ned": [[0, 0], [1, 1]]}, "service"),
    ({"cruise_speed_m_s": 5.0, "max_speed_m_s": 3.0}, "service"),
    ({"stale_timeout_s": float("nan")}, "service.stale_timeout_s"),
])
def test_service_config_rejects_bad_values_naming_the_key(data, key) -> None:
    with pytest.raises(ConfigError) as info:
        from_mapping(ServiceConfig, data, source="c.yaml", key="service")
    assert info.value.key == key and "\n" not in str(info.value)


def test_a_mission_file_is_moved_into_the_autopilots_frame() -> None:
    from usv_guidance.scenario.mission import Mission

    m = Mission("m", np.array([[100.0, 0.0]]), Obstacles.from_shapes([((50.0, 0.0), 5.0)]),
                origin=(LAT0, LON0))
    ekf = ned_to_latlon(10.0, -20.0, LAT0, LON0)  # the boat booted 10 m N, 20 m W of it
    moved = m.in_frame((float(ekf[0]), float(ekf[1])))
    assert moved.goals == pytest.approx(np.array([[90.0, 20.0]]), abs=0.01)
    assert moved.obstacles.centers == pytest.approx(np.array([[40.0, 20.0]]), abs=0.01)
    assert Mission("n", m.goals).in_frame((0.0, 0.0)).goals is m.goals  # no origin: as is


def test_backend_states_is_an_async_generator_of_the_latest_state() -> None:
    from usv_guidance.guidance.backends.codec import CodecBackend
    from usv_guidance.guidance.vehicle import WallClock
    from usv_guidance.mavlink.endpoint import parse_endpoint

    async def go() -> list:
        be = CodecBackend(parse_endpoint("udpin:127.0.0.1:0"), clock=WallClock())
        seen = []

        async def consume() -> None:
            async for state in be.states():
                seen.append(state.mode)
                if len(seen) == 2:
                    return

        task = asyncio.ensure_future(consume())
        await asyncio.sleep(0)
        be.dispatch(hb(RoverMode.MANUAL))
        await asyncio.sleep(0)
        be.dispatch(hb(RoverMode.GUIDED))
        await asyncio.wait_for(task, 2)
        assert be._subscribers == []  # released in the generator's finally
        return seen

    assert asyncio.run(go()) == [RoverMode.MANUAL, RoverMode.GUIDED]
