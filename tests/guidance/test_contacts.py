"""The service's traffic: AIS_VESSEL into contacts, and the rules planner around the mission's.

Messages are made as the mock's AP_AIS makes them (``usv_guidance.sim.ais``) or field by field
where a flag the simulator never sets (COG, a name) is the point.
"""

from __future__ import annotations

import asyncio
import inspect
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from usv_guidance.errors import CommandRejected
from usv_guidance.geo import DEFAULT_ORIGIN, ned_to_latlon
from usv_guidance.guidance.ais_avoidance import Traffic, announce
from usv_guidance.guidance.backends.codec import CodecBackend
from usv_guidance.guidance.contacts import ContactTable, contact_from_ais
from usv_guidance.guidance.vehicle import WallClock
from usv_guidance.mavlink.codec import mavlink
from usv_guidance.mavlink.endpoint import parse_endpoint
from usv_guidance.planner.factory import make_planner
from usv_guidance.planner.fence import Fence
from usv_guidance.planner.interface import Planner
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.settings import PlannerConfig
from usv_guidance.planner.traffic.colregs import ColregsConfig
from usv_guidance.planner.traffic.tracks import Vessel
from usv_guidance.sim.ais import ais_vessel_message, take_report

ORIGIN = (DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon)
VALID_V = mavlink.AIS_FLAGS_VALID_VELOCITY


def ais(n: float, e: float, *, mmsi: int = 123456789, cog: float = 0.0, heading: float = 0.0,
        speed: float = 0.0, flags: int = VALID_V, tslc: int = 0, name: str = "",
        bow: int = 0, stern: int = 0) -> Any:
    lat, lon = ned_to_latlon(n, e, *ORIGIN)
    return mavlink.MAVLink_ais_vessel_message(
        MMSI=mmsi, lat=round(float(lat) * 1e7), lon=round(float(lon) * 1e7),
        COG=round(cog * 100), heading=round(heading * 100), velocity=round(speed * 100),
        turn_rate=0, navigational_status=0, type=0, dimension_bow=bow, dimension_stern=stern,
        dimension_port=0, dimension_starboard=0, callsign=b"", name=name.encode(), tslc=tslc,
        flags=flags)


# ---------------------------------------------------------------------- one message
def test_contact_from_the_mocks_ap_ais_message_is_the_vessel() -> None:
    v = Vessel("ferry", np.array([300.0, -40.0]), 135.0, 3.0, length_m=30.0)
    msg = ais_vessel_message(take_report(v, 10.0, DEFAULT_ORIGIN), 12.4)
    c = contact_from_ais(msg, 12.4, ORIGIN)
    pos, _ = v.state_at(10.0)
    assert np.hypot(*(c.position - pos)) < 0.5  # AIS's 1/10000 minute
    assert c.course_deg == pytest.approx(135.0)  # heading: the simulator gives no COG
    assert c.speed_m_s == pytest.approx(3.0, abs=0.06)  # through 0.1 knot
    assert c.t == pytest.approx(12.4 - 2)  # tslc: whole seconds since the report
    assert c.length_m == 30.0  # static data in: bow + stern
    assert c.name == str(msg.MMSI)


def test_cog_is_the_course_when_flagged_else_heading() -> None:
    flagged = ais(0, 0, cog=90.0, heading=10.0, speed=2.0,
                  flags=VALID_V | mavlink.AIS_FLAGS_VALID_COG)
    assert contact_from_ais(flagged, 0.0, ORIGIN).course_deg == pytest.approx(90.0)
    assert contact_from_ais(ais(0, 0, cog=90.0, heading=10.0, speed=2.0), 0.0,
                            ORIGIN).course_deg == pytest.approx(10.0)


def test_no_course_or_no_velocity_leaves_the_vessel_at_rest() -> None:
    assert contact_from_ais(ais(0, 0, heading=360.0, speed=4.0), 0, ORIGIN).speed_m_s == 0.0
    assert contact_from_ais(ais(0, 0, heading=90.0, speed=4.0, flags=0), 0,
                            ORIGIN).speed_m_s == 0.0


def test_name_and_length_only_when_flagged() -> None:
    named = ais(0, 0, name="BLUE STAR", bow=40, stern=20,
                flags=VALID_V | mavlink.AIS_FLAGS_VALID_NAME | mavlink.AIS_FLAGS_VALID_DIMENSIONS)
    c = contact_from_ais(named, 0.0, ORIGIN)
    assert (c.name, c.length_m) == ("BLUE STAR", 60.0)
    c = contact_from_ais(ais(0, 0, name="BLUE STAR", bow=40, stern=20), 0.0, ORIGIN)
    assert (c.name, c.length_m) == ("123456789", 20.0)


# ---------------------------------------------------------------------- the table
def test_table_predicts_on_the_callers_time_base_and_drops_stale_contacts() -> None:
    table = ContactTable(max_age_s=30.0)
    assert table.update(ais(100, 0, heading=90.0, speed=2.0, tslc=1), 50.0, ORIGIN) is not None
    assert table.update(ais(100, 4, heading=90.0, speed=2.0), 51.0, ORIGIN) is None  # known
    (v,) = table.vessels()
    assert np.allclose(v.position_at(51.0), [100.0, 4.0], atol=0.5)
    assert np.allclose(v.position_at(61.0), [100.0, 24.0], atol=0.5)
    assert table.prune(80.0) == []
    assert [c.mmsi for c in table.prune(81.5)] == [123456789] and not len(table)


def test_a_vessel_that_does_not_move_as_it_reports_is_taken_at_rest() -> None:
    """ArduPilot's simulated vessels report 3-9 m/s and stay put."""
    table = ContactTable(max_age_s=60.0)
    for t in (0.0, 2.0, 4.0):
        table.update(ais(200, 0, heading=180.0, speed=6.0), t, ORIGIN)
    assert table.contacts[123456789].speed_m_s == 0.0
    moving = ContactTable(max_age_s=60.0)
    for t in (0.0, 2.0, 4.0):
        moving.update(ais(200 - 6.0 * t, 0, heading=180.0, speed=6.0), t, ORIGIN)
    assert moving.contacts[123456789].speed_m_s == pytest.approx(6.0)


def test_two_vessels_of_one_name_stay_apart() -> None:
    flags = VALID_V | mavlink.AIS_FLAGS_VALID_NAME
    table = ContactTable(max_age_s=60.0)
    table.update(ais(0, 0, mmsi=1, name="TUG", flags=flags), 0.0, ORIGIN)
    table.update(ais(50, 0, mmsi=2, name="TUG", flags=flags), 0.0, ORIGIN)
    assert sorted(v.name for v in table.vessels()) == ["TUG", "TUG/2"]


# ---------------------------------------------------------------------- the planner
def state(t: float = 0.0, origin: Any = ORIGIN) -> Any:
    return SimpleNamespace(time_boot_s=t, origin=origin)


def planner(traffic: Traffic, fence: Fence | None = None):
    base = make_planner("improved", PlannerConfig(), Obstacles(), np.array([600.0, 0.0]))
    return traffic.wrap(base, fence or Fence(), 2.0)


def test_without_contacts_the_mission_planner_steps_alone() -> None:
    cfg = PlannerConfig()
    alone = make_planner("improved", cfg, Obstacles(), np.array([600.0, 0.0]))
    wrapped = planner(Traffic())
    a = alone.step(np.zeros(2), heading=0.0, speed=2.0, t=0.0)
    b = wrapped.step(np.zeros(2), heading=0.0, speed=2.0, t=0.0)
    assert np.array_equal(a.direction, b.direction) and b.events == ()


def test_the_wrapped_planner_is_a_planner_with_the_one_step_signature() -> None:
    wrapped = planner(Traffic())
    assert isinstance(wrapped, Planner) and wrapped.name == "improved"
    assert inspect.signature(type(wrapped).step) == inspect.signature(Planner.step)


def test_a_head_on_contact_is_logged_announced_and_passed_to_starboard() -> None:
    traffic = Traffic(ColregsConfig())
    p = planner(traffic)
    traffic.hear(ais(400, 0, heading=180.0, speed=2.0), state(0.0))
    step = p.step(np.zeros(2), heading=0.0, speed=2.0, t=0.0)
    kinds = [e.kind for e in step.events]
    assert kinds == ["contact", "encounter"]
    enc = step.events[1].to_dict()
    assert (enc["situation"], enc["action"]) == ("head_on", "alter_starboard")
    assert step.direction[1] > 0.1  # east of north: a starboard alteration
    assert announce(enc).startswith("COLREG 123456789: head-on, alter starboard, CPA 0 m")
    assert announce(step.events[0].to_dict()) == ""  # logged, not announced
    assert announce({"kind": "trap_detected"}) is None  # not traffic


def test_no_message_before_the_origin_is_known_and_none_with_ais_off() -> None:
    traffic = Traffic()
    traffic.hear(ais(400, 0), state(origin=None))
    off = Traffic(ColregsConfig(ais_rate_hz=0.0))
    off.hear(ais(400, 0), state())
    assert not len(traffic.table) and not len(off.table)


def test_the_alteration_stays_inside_the_fence() -> None:
    """A fence that ends 8 m east of the track: the head-on alteration may not leave it."""
    fence = Fence(inclusion_polygons=(np.array([[-50.0, -200.0], [700.0, -200.0],
                                                [700.0, 8.0], [-50.0, 8.0]]),))
    traffic = Traffic()
    p = planner(traffic, fence=fence)
    traffic.hear(ais(300, 0, heading=180.0, speed=2.0), state(0.0))
    q = np.zeros(2)
    for k in range(60):
        step = p.step(q, heading=None, speed=2.0, t=2.5 * k)
        q = step.next_point
        assert fence.inside(q), (k, q)


def test_a_stale_contact_is_dropped_and_its_encounter_forgotten() -> None:
    traffic = Traffic(ColregsConfig(contact_timeout_s=10.0))
    p = planner(traffic)
    traffic.hear(ais(300, 0, heading=180.0, speed=2.0), state(0.0))
    p.step(np.zeros(2), heading=0.0, speed=2.0, t=0.0)
    assert p.rules.encounters
    step = p.step(np.array([5.0, 0.0]), heading=0.0, speed=2.0, t=11.0)
    assert [e.kind for e in step.events] == ["contact_lost"]
    assert not p.rules.encounters


# ---------------------------------------------------------------------- asking for AIS
class _Sent(CodecBackend):
    """The pymavlink backend with its sends kept and its commands answered by ``answer``."""

    def __init__(self, refuse: bool) -> None:
        super().__init__(parse_endpoint("udpin:127.0.0.1:0"), clock=WallClock())
        self.refuse = refuse
        self.sent: list[Any] = []
        self.commands: list[tuple[int, tuple[float, ...]]] = []

    def send(self, msg: Any) -> None:
        self.sent.append(msg)

    async def command(self, command: int, *params: float, name: str, confirm: Any = None
                      ) -> None:
        self.commands.append((command, params))
        if self.refuse:
            raise CommandRejected(name, "UNSUPPORTED")


@pytest.mark.parametrize("refuse", [False, True])
def test_ais_is_asked_by_message_interval_else_by_the_all_stream(refuse: bool) -> None:
    backend = _Sent(refuse)
    how = asyncio.run(Traffic(ColregsConfig(ais_rate_hz=4.0)).request(backend, 10.0))
    assert backend.commands == [(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (301, 250000.0))]
    if not refuse:
        assert how == {"method": "interval", "rate_hz": 4.0} and backend.sent == []
        return
    (msg,) = backend.sent
    assert how["method"] == "stream"
    # ALL sets every group: at the telemetry rate, which is the higher, not the AIS one
    assert (msg.get_type(), msg.req_stream_id, msg.req_message_rate, msg.start_stop) == (
        "REQUEST_DATA_STREAM", mavlink.MAV_DATA_STREAM_ALL, 10, 1)


def test_ais_off_asks_for_nothing() -> None:
    backend = _Sent(False)
    assert asyncio.run(Traffic(ColregsConfig(ais_rate_hz=0.0)).request(backend, 10.0)) is None
    assert backend.commands == [] and backend.sent == []


# ---------------------------------------------------------------------- unconfirmed motion
def test_a_contact_heard_once_is_kept_clear_of_as_reported_and_at_rest() -> None:
    table = ContactTable(max_age_s=60.0)
    table.update(ais(200, 0, heading=0.0, speed=6.0), 0.0, ORIGIN)
    table.update(ais(200, 0, heading=0.0, speed=6.0, tslc=1), 1.0, ORIGIN)  # the same report
    assert table.unconfirmed(123456789)
    moving, rest = table.vessels()
    assert (moving.name, moving.speed_m_s) == ("123456789", pytest.approx(6.0, abs=0.06))
    assert (rest.name, rest.speed_m_s, rest.mmsi) == ("123456789 (if at rest)", 0.0, 123456789)
    assert np.allclose(rest.position_at(30.0), [200.0, 0.0], atol=0.5)
    table.update(ais(200, 0, heading=0.0, speed=6.0), 10.0, ORIGIN)  # the next: it did not move
    assert not table.unconfirmed(123456789)
    assert [(v.name, v.speed_m_s) for v in table.vessels()] == [("123456789", 0.0)]
    table.update(ais(200, 0, heading=0.0, speed=6.0), 20.0, ORIGIN)
    assert len(table.vessels()) == 1  # checked once is enough
    at_rest = ContactTable(max_age_s=60.0)
    at_rest.update(ais(200, 0, heading=0.0, speed=0.0), 0.0, ORIGIN)
    assert not at_rest.unconfirmed(123456789) and len(at_rest.vessels()) == 1


def _fly_past_a_vessel_at_rest(at: tuple[float, float], speed: float) -> float:
    """Own ship at 2 m/s from [0, 0] toward [600, 0] while a vessel lying at ``at`` reports
    ``speed`` m/s northward, a new position report every 10 s (ArduPilot's SIM_AIS: every
    vessel it simulates stays put); the closest own ship comes to it, m."""
    traffic = Traffic(ColregsConfig())
    p = planner(traffic)
    rock = np.asarray(at, dtype=float)
    q, heading, closest, dt = np.zeros(2), 0.0, math.inf, 0.5
    for k in range(240):
        t = k * dt
        traffic.hear(ais(*rock, heading=0.0, speed=speed, tslc=int(t % 10.0)), state(t))
        step = p.step(q, heading=heading, speed=2.0, t=t)
        q = q + 2.0 * dt * step.direction
        heading = float(np.degrees(np.arctan2(step.direction[1], step.direction[0])) % 360.0)
        closest = min(closest, float(np.hypot(*(q - rock))))
    return closest


@pytest.mark.parametrize("speed", [3.0, 9.0])
def test_a_vessel_first_heard_ahead_running_away_is_not_steered_at_until_it_is_found_at_rest(
        speed: float) -> None:
    """It says it runs ahead faster than we go; until its next report shows it lying still it
    is also kept clear of as at rest (without that, 10 s of 2 m/s straight at it: 39 m)."""
    assert _fly_past_a_vessel_at_rest((60.0, 0.0), speed) >= 0.95 * ColregsConfig().min_cpa_m


@pytest.mark.parametrize("at", [(30.0, 0.0), (30.0, 10.0), (25.0, -15.0)])
def test_a_vessel_first_heard_inside_min_cpa_is_moved_away_from(at: tuple[float, float]
                                                                ) -> None:
    """SIM_AIS spawns vessels anywhere around the boat, some nearer than min_cpa_m: the range
    to one must not close (without the rule: 8 m from one heard 30 m dead ahead)."""
    assert _fly_past_a_vessel_at_rest(at, 6.0) >= math.hypot(*at) - 1.5


def _fly_to_a_goal_near_a_vessel_at_rest(off: float, bearing: float) -> tuple[float, float]:
    """Own ship at 2 m/s from [0, 0] to a goal at [300, 0] while a vessel lying ``off`` m from
    the goal (``bearing`` from it) reports 5 m/s on heading 0, a new position report every 2 s
    (SIM_AIS's vessels report a speed and stay put); (the time to the goal, or inf, and the
    closest own ship came to the vessel)."""
    goal = np.array([300.0, 0.0])
    rock = goal + off * np.array([math.cos(math.radians(bearing)), math.sin(math.radians(bearing))])
    traffic = Traffic(ColregsConfig())
    base = make_planner("improved", PlannerConfig(), Obstacles(), goal)
    p = traffic.wrap(base, Fence(), 2.0)
    q, heading, closest, dt = np.zeros(2), 0.0, math.inf, 2.5
    for k in range(240):
        t = k * dt
        traffic.hear(ais(*rock, heading=0.0, speed=5.0, tslc=int(t % 2.0)), state(t))
        step = p.step(q, heading=heading, speed=2.0, t=t, step_m=2.0 * dt)
        if step.reached:
            return t, closest
        q = q + 2.0 * dt * step.direction
        heading = float(np.degrees(np.arctan2(step.direction[1], step.direction[0])) % 360.0)
        closest = min(closest, float(np.hypot(*(q - rock))))
    return math.inf, closest


@pytest.mark.parametrize("bearing", [0.0, 45.0, 90.0, 180.0, 315.0])
@pytest.mark.parametrize("off", [50.0, 55.0, 65.0])
def test_a_goal_short_of_a_vessel_that_reports_a_speed_but_lies_still_is_reached(
        off: float, bearing: float) -> None:
    """Found at rest, the vessel is kept min_cpa_m clear of on the way in, and the goal reached
    with no detour round it (predicted sailing on past the goal, the boat ran round the vessel:
    up to 320 s for a 150 s leg)."""
    t, closest = _fly_to_a_goal_near_a_vessel_at_rest(off, bearing)
    assert t <= 1.15 * 300.0 / 2.0
    assert closest >= ColregsConfig().min_cpa_m - 0.5
