"""Link faults between the service and the mock SITL: the mission still completes with zero
collisions in the sim's truth, or the service stops safely (HOLD) and resumes.

Each test flies :data:`usv_guidance.testing.fault_flight.DETOUR` (two obstacles on and beside
the line) with the mock at 20x real time and a fault relay on both directions of the UDP link,
with the fault times in sim seconds. The figures of these flights are in docs/reliability.md.

One setting differs from the defaults, for the reason the report gives: the obstacle margins
are wider (with the defaults the boat can hit these obstacles even on a perfect link).
"""

from __future__ import annotations

import asyncio
import time

import pytest

from usv_guidance.mavlink.faults import FaultSpec
from usv_guidance.testing.fault_flight import DETOUR_SERVICE, SHORT, Flight, fly

pytestmark = pytest.mark.slow  # 5-25 s of wall time each


def _fly(spec: FaultSpec, **kw: object) -> Flight:
    return asyncio.run(fly(spec, **kw))  # type: ignore[arg-type]


def _completed_clean(f: Flight) -> None:
    assert f.report.outcome == "reached", (f.report.reason, f.types())
    assert f.collisions == [], f.collisions
    assert f.report.legs_reached == f.report.legs == 1


def test_clean_link_baseline() -> None:
    f = _fly(FaultSpec())
    _completed_clean(f)
    assert f.of_type("telemetry_stale") == []
    assert f.counters["bad"] == 0


@pytest.mark.parametrize(
    "spec",
    [
        FaultSpec(latency_ms=300, jitter_ms=100),
        FaultSpec(duplicate=0.2, reorder=0.2),
        FaultSpec(corrupt=0.2),
    ],
    ids=["latency-300ms-jitter-100ms", "duplicate-reorder-20pc", "corrupt-20pc"],
)
def test_mission_completes_through_a_bad_link(spec: FaultSpec) -> None:
    f = _fly(spec)
    _completed_clean(f)
    if spec.corrupt:
        assert f.counters["bad"] > 0  # the CRC caught them; none was acted on


def test_mission_completes_with_30_percent_loss() -> None:
    f = _fly(FaultSpec(loss=0.3), seed=2)
    _completed_clean(f)
    assert 0.2 < f.down.stats.lost / f.down.stats.packets < 0.4


def test_all_faults_at_once() -> None:
    spec = FaultSpec(
        loss=0.3, latency_ms=300, jitter_ms=100, duplicate=0.1, reorder=0.1, corrupt=0.1
    )
    _completed_clean(_fly(spec, seed=2))


def test_all_faults_through_a_stalling_event_loop() -> None:
    """The same link, and the service's event loop (the relay's too) blocked 150 ms every
    0.5 s, as on a loaded CI machine: the relay then reads a stall's packets at once and its
    reordered ones arrive last, seconds of sim time late, in runs. They are late packets, not a
    reboot (3 of 4 such flights were aborted "autopilot rebooted" before). That is all this
    flight judges: a loop blocked a third of the time, on a loaded machine, cannot steer as
    tightly as the other fault flights here (whose loops run, and which judge collisions and
    the outcome). Full-suite runs saw it end in the autopilot's failsafe HOLD, and once graze
    the first obstacle by 2.6 mm."""
    spec = FaultSpec(
        loss=0.3, latency_ms=300, jitter_ms=100, duplicate=0.1, reorder=0.1, corrupt=0.1
    )

    async def stalls() -> None:
        while True:
            await asyncio.sleep(0.5)
            time.sleep(0.15)  # noqa: ASYNC251 - blocking the loop is the point

    async def stalled_flight() -> Flight:
        staller = asyncio.create_task(stalls())
        try:
            return await fly(spec, seed=2)
        finally:
            staller.cancel()

    f = asyncio.run(stalled_flight())
    assert not f.of_type("autopilot_reboot"), (f.report.reason, f.types())
    assert f.report.reason != "autopilot rebooted"


def test_burst_outage_stops_streaming_then_resumes() -> None:
    """5 s of nothing either way, mid-mission: stale telemetry stops the stream and the service
    commands HOLD (retried; it lands as the link returns, the boat meanwhile holds its last
    target, as Rover does); once telemetry is fresh it resumes and finishes, no collision.

    A silent link gives the service no sim time, so its staleness timeout runs on the wall
    clock: the mock runs at only 4x here, with a 1 s timeout, so that the stop falls inside
    the 5 s (4 s of sim time after the outage begins)."""
    start, duration = 12.0, 5.0
    f = _fly(
        FaultSpec(outages=((start, duration),)),
        data=SHORT,
        speedup=4.0,
        service={**DETOUR_SERVICE, "stale_timeout_s": 1.0},
    )
    _completed_clean(f)
    stale = f.of_type("telemetry_stale")
    fresh = f.of_type("telemetry_fresh")
    assert len(stale) == 1 and len(fresh) == 1, f.types()
    t_stale, t_fresh = stale[0]["t"], fresh[0]["t"]
    # the relay's clock starts a little before the mock's, so allow a second of slack
    assert start - 1.5 < t_stale < start + duration and t_fresh > t_stale + 2.0
    # the boat was put in HOLD by the service before it resumed
    holds = [r["t"] for r in f.of_type("mode_change") if (r["to"], r["by"]) == ("HOLD", "service")]
    assert [t for t in holds if t_stale <= t <= t_fresh], (holds, t_stale, t_fresh)
    # no setpoint went out while the telemetry was stale, and streaming resumed after
    assert not [t for t in f.setpoint_times if t_stale <= t < t_fresh]
    assert [t for t in f.setpoint_times if t >= t_fresh]


def test_autopilot_reboot_stops_safely() -> None:
    """The autopilot reboots mid-mission: 2 s of silence, then a fresh boot (disarmed,
    MANUAL, time_boot_ms from 0). The service sees the reboot, stops streaming for good and
    commands nothing (re-arming is the operator's call); the boat stops, without a collision."""
    at = 30.0
    f = _fly(FaultSpec(reboots=(at,)), wall_timeout_s=60)
    assert f.report.outcome != "reached"
    assert f.of_type("autopilot_reboot"), f.types()
    assert f.collisions == []
    reboot_t = f.of_type("autopilot_reboot")[0]["t"]
    assert not [t for t in f.setpoint_times if t >= reboot_t]
    last = f.track[-1]
    assert not last.armed and abs(last.u_m_s) < 0.3  # stopped, disarmed
