"""Station keeping at the end of a mission, in a tide: ``end_action`` loiter keeps the boat
within about LOIT_RADIUS of where the mission ended, hold (a boat's motor stops) lets it drift
with the current. Judged on the truth (the mock's own, SIMSTATE on the real SITL), flown on for
60 s of sim time after the service's run ends (``linger_s``)."""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from usv_guidance.api import replay_real_session
from usv_guidance.guidance.events import read_events

from .conftest import fly, make_session

TIDE_M_S = 0.5
TIDE_FROM_DEG = 0.0  # from the north: across the last leg (it heads east)
LINGER_S = 60.0
LOIT_RADIUS_M = 2.0  # the mock's default (sim.loit_radius_m) and Rover's own


def tide_session(tmp_path: Path, scenario: Any, **service: Any) -> Any:
    sess = make_session(tmp_path, scenario, **service)
    sim = dataclasses.replace(sess.config.sim, tide_speed_m_s=TIDE_M_S,
                              tide_dir_deg=TIDE_FROM_DEG)
    return dataclasses.replace(sess, config=dataclasses.replace(sess.config, sim=sim))


def drift_after_the_end(r: dict[str, Any]) -> tuple[float, float]:
    """(the farthest the truth went from where the service's run ended, its distance at the
    end of the linger), m."""
    path, t = np.asarray(r["path"]), np.asarray(r["path_t_s"])
    end = r["service_end_sim_s"]
    after = (t >= end) & (t <= end + LINGER_S)
    assert t[-1] >= end + LINGER_S - 1.0, "the truth stopped before the linger was out"
    here = path[np.searchsorted(t, end)]
    gone = np.hypot(*(path[after] - here).T)
    return float(gone.max()), float(gone[-1])


def end_mode(r: dict[str, Any]) -> str:
    changes = [e for e in read_events(r["log"]["events"]) if e["type"] == "mode_change"]
    return changes[-1]["to"]


def test_the_default_loiter_keeps_station_in_a_tide_where_hold_drifts(
        tmp_path, short_mission) -> None:
    kept = fly(tide_session(tmp_path / "default", short_mission), short_mission,
               linger_s=LINGER_S)
    held = fly(tide_session(tmp_path / "hold", short_mission, end_action="hold"), short_mission,
               linger_s=LINGER_S)
    assert kept["reached"] and held["reached"]
    assert (end_mode(kept), end_mode(held)) == ("LOITER", "HOLD")
    kept_max, kept_last = drift_after_the_end(kept)
    held_max, held_last = drift_after_the_end(held)
    print(f"mock loiter: farthest {kept_max:.1f} m, at {LINGER_S:.0f} s {kept_last:.1f} m; "
          f"hold: farthest {held_max:.1f} m, at {LINGER_S:.0f} s {held_last:.1f} m")
    assert kept_max < LOIT_RADIUS_M + 5.0, kept_max
    assert 0.7 * TIDE_M_S * LINGER_S < held_last < 1.3 * TIDE_M_S * LINGER_S, held_last


@pytest.mark.sitl
@pytest.mark.timeout(900)
@pytest.mark.parametrize("end_action", ["loiter", "hold"])
def test_real_sitl_loiter_keeps_station_in_a_tide_where_hold_drifts(
        tmp_path, short_mission, sitl_dir, end_action) -> None:
    """SIM_TIDE_SPEED 0.5 on ArduPilot's own motorboat: LOITER drives back inside LOIT_RADIUS,
    HOLD stops the motor and the boat goes with the water."""
    tide = tmp_path / "tide.parm"
    tide.write_text(f"SIM_TIDE_SPEED {TIDE_M_S}\nSIM_TIDE_DIR {TIDE_FROM_DEG}\n")
    sess = make_session(tmp_path, short_mission, end_action=end_action)

    async def go() -> dict[str, Any]:
        async with asyncio.timeout(800):
            return await replay_real_session(sess, short_mission, sitl=sitl_dir, speedup=25,
                                             params=[tide], linger_s=LINGER_S)

    r = asyncio.run(go())
    assert r["service_outcome"] == "reached", r["reason"]
    assert end_mode(r) == end_action.upper()
    farthest, last = drift_after_the_end(r)
    print(f"real SITL {end_action}: farthest {farthest:.1f} m, at {LINGER_S:.0f} s {last:.1f} m")
    if end_action == "loiter":
        assert farthest < LOIT_RADIUS_M + 5.0, farthest
    else:
        assert 0.7 * TIDE_M_S * LINGER_S < last < 1.3 * TIDE_M_S * LINGER_S, last
