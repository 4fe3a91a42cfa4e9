"""The service among the real ArduPilot SITL's own AIS traffic (``sim:AIS`` on SERIAL5).

The real SITL (``ais.parm``, here with its vessels drawn within 400 m of home and four of them)
sends AIS_VESSEL for vessels that report up to 10 m/s and never move. A probe
(on SERIAL0 before the service: SITL waits for a client there) finds them; the mission then
runs from home straight through the nearest one and 150 m beyond, so the service must avoid
it, reading only the autopilot's own AIS_VESSEL. Judged from the simulator's own state
(SIMSTATE) against the AIS positions the autopilot reported (the run's .tlog): each vessel's
smallest distance from its first report on, against ``colregs.min_cpa_m`` less what the boat's
tracking takes off.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from usv_guidance.api.ardupilot import DEFAULT_HOME
from usv_guidance.api.simstate import SimstateTruth, follow_simstate
from usv_guidance.config import load_config
from usv_guidance.geo import latlon_to_ned
from usv_guidance.guidance.events import read_events
from usv_guidance.mavlink.codec import MavlinkCodec, mavlink
from usv_guidance.mavlink.tlog import read_tlog
from usv_guidance.scenario import load_scenario

from .real_sitl_flights import fly_fresh

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(600)]

SPEEDUP = 20
NEAR = "SIM_AIS_RADIUS 400\nSIM_AIS_COUNT 4\n"  # after ais.parm: fewer, nearer vessels
BEYOND_M = 150.0  # the goal lies this far past the vessel
TRACKING_SHARE = 0.8  # of min_cpa_m: what the boat's tracking error (and AIS rounding) may take
# SIM_AIS replaces vessels mid-flight at random places, now and then within min_cpa_m of the
# goal: that leg cannot be finished clear of it, and must fail within this (autopilot time).
NO_PROGRESS = "service:\n  leg_no_progress_s: 300.0\n"


def _ned(lat_e7: int, lon_e7: int) -> tuple[float, float]:
    n, e = latlon_to_ned(lat_e7 / 1e7, lon_e7 / 1e7, DEFAULT_HOME[0], DEFAULT_HOME[1])
    return float(n), float(e)


def probe_vessels(url: str, wall_s: float = 6.0) -> dict[int, tuple[float, float]]:
    """AIS vessel positions, [n, e] m from home, as a client of ``url`` hears them."""
    link = mavutil.mavlink_connection(url, source_system=250)
    try:
        link.wait_heartbeat(timeout=30)
        link.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                   mavlink.MAVLINK_MSG_ID_AIS_VESSEL, 2e5, 0, 0, 0, 0, 0)
        seen: dict[int, tuple[float, float]] = {}
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            m = link.recv_match(type="AIS_VESSEL", blocking=True, timeout=1)
            if m is not None:
                seen[m.MMSI] = _ned(m.lat, m.lon)
        return seen
    finally:
        link.close()


def tlog_tracks(tlog: Path) -> tuple[np.ndarray, np.ndarray, dict[int, np.ndarray],
                                     dict[int, float]]:
    """The autopilot's own positions (N, 2) and their boot times (N,) s, each vessel's
    reported positions, all from home, and the boot time each vessel was first heard, s."""
    codec = MavlinkCodec(255, 190)
    own, times, ais, first = [], [], {}, {}
    t = 0.0
    for _, pkt in read_tlog(tlog):
        for m in codec.receive_data(pkt):
            if m.get_srcComponent() != 1:
                continue
            t = max(t, getattr(m, "time_boot_ms", 0) / 1e3)
            if m.get_type() == "GLOBAL_POSITION_INT" and (m.lat, m.lon) != (0, 0):
                own.append(_ned(m.lat, m.lon))
                times.append(m.time_boot_ms / 1e3)
            elif m.get_type() == "AIS_VESSEL":
                ais.setdefault(m.MMSI, []).append(_ned(m.lat, m.lon))
                first.setdefault(m.MMSI, t - m.tslc)
    return (np.array(own), np.array(times), {k: np.array(v) for k, v in ais.items()}, first)


def test_real_sitl_avoids_the_autopilots_own_ais_vessels(tmp_path: Path, sitl_dir: Path,
                                                          real_sitl) -> None:
    near = tmp_path / "near.parm"
    near.write_text(NEAR)
    sitl = real_sitl(speedup=SPEEDUP, params=[sitl_dir / "ais.parm", near],
                     extra_args=["--serial5=sim:AIS"])
    vessels = probe_vessels(sitl.url)  # SITL runs once SERIAL0 has a client
    assert vessels, "the real SITL sent no AIS_VESSEL"
    ranges = {k: math.hypot(*p) for k, p in vessels.items()}
    target = min((k for k in vessels if ranges[k] >= 80.0), key=ranges.get)
    unit = np.asarray(vessels[target]) / ranges[target]
    goal = unit * (ranges[target] + BEYOND_M)
    mission = tmp_path / "through.yaml"
    mission.write_text(
        f"name: through_ais\nstart: [0, 0]\ngoal: [{goal[0]:.1f}, {goal[1]:.1f}]\n"
        f"origin: {{lat: {DEFAULT_HOME[0]}, lon: {DEFAULT_HOME[1]}}}\n")
    # Truth is the simulator's own state (SIMSTATE on a link of our own), not the autopilot's
    # estimate; the vessels are where the autopilot's AIS_VESSEL said they were.
    truth = SimstateTruth(load_scenario(mission), load_config().sim.hull_radius_m)

    config = tmp_path / "no_progress.yaml"
    config.write_text(NO_PROGRESS)

    async def fly() -> Any:
        follow = asyncio.create_task(follow_simstate(sitl.serial_url(1), truth))
        try:
            return await asyncio.to_thread(fly_fresh, mission, sitl.url, tmp_path / "logs",
                                           "--config", str(config), timeout_s=540)
        finally:
            follow.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await follow

    flight = asyncio.run(fly())
    events = next((tmp_path / "logs").glob("*.events.jsonl"))
    logged = read_events(events)
    min_cpa = load_config().colregs.min_cpa_m
    ekf_goal = np.asarray(next(e for e in logged if e["type"] == "mission_start")["goals"][0])
    # SIM_AIS's vessels never move: a contact is where it was first reported. A goal nearer
    # than min_cpa_m to one cannot itself be reached clear of it (its tolerance circle only from
    # the vessel's far side, if at all), so only that leg may fail. One at min_cpa_m or more is
    # sailed to (mock, a vessel 50-70 m from the goal at 7 bearings: 170-190 s for a 170 s leg;
    # before own ship was predicted only as far as its goal, the boat ran round such a vessel,
    # and here found no progress for 300 s 13.8 m short of the goal with none within 50 m).
    on_goal = [e["vessel"] for e in logged if e["type"] == "contact"
               and np.hypot(*(np.asarray(e["vessel_position"]) - ekf_goal)) < min_cpa]
    if flight.returncode != 0:
        # only a vessel lying on the goal may stop the mission, and only by its no-progress rule
        assert on_goal and any(e["type"] == "no_progress" for e in logged), flight.output[-3000:]
    tlog = events.with_name(events.name.replace(".events.jsonl", ".tlog"))
    estimate, times, ais, first = tlog_tracks(tlog)
    own = np.array([[r.n_m, r.e_m] for r in truth.recorder.track]).reshape(-1, 2)
    own_t = np.array([r.t_s for r in truth.recorder.track])
    # seen to the end (the estimate's last fix may come later, the boat loitering after)
    assert len(own) > 100 and np.hypot(*(own[-1] - estimate[-1])) < 10.0
    assert on_goal or np.hypot(*(own[-1] - goal)) < 10.0  # it got there
    assert target in ais  # the service heard it (SIM_AIS also replaces vessels now and then)
    # Each vessel from its first report on (less a second: AP_AIS sends it within one): SIM_AIS
    # spawns vessels anywhere round the boat, now and then on water the boat had left (one
    # first heard 92 m off was 15.7 m from where the boat had been 40 s before).
    closest = {k: float(np.linalg.norm(own[seen, None, :] - track[None], axis=-1).min())
               for k, track in ais.items() if (seen := own_t >= first[k] - 1.0).any()}
    print("real SITL AIS flight:", {
        "vessels_m": {k: (round(p[0]), round(p[1])) for k, p in vessels.items()},
        "target": target, "range_m": round(ranges[target]),
        "encounters": [(e["type"], e["situation"], e["action"]) for e in logged
                       if e["type"] in ("encounter", "encounter_ended")],
        "closest_m": {k: round(d, 1) for k, d in closest.items()},
        "truth_vs_estimate_end_m": round(float(np.hypot(*(own[-1] - estimate[-1]))), 1),
        "flight_sim_s": round(times[-1] - times[0])})
    assert any(e["type"] == "encounter" and e["vessel"] == str(target) for e in logged)
    for k, d in closest.items():
        assert d >= TRACKING_SHARE * min_cpa, (k, d, closest)

