"""End to end: a goal near a vessel that, as ArduPilot's SIM_AIS plays every vessel, reports a
speed and never moves. The service flies to it on the mock SITL, reading the vessel only from
the mock's AIS_VESSEL, and is judged on the mock's truth.

Measured (speedup 0, packaged config, 300 m leg at 2 m/s): 170 s to the goal whatever the
vessel's bearing, 50-70 m from it; before own ship's prediction ended at its goal, 349-370 s
(the boat ran round the vessel at 50 m before it came in), and on the real SITL's slower
turning boat, a leg failed for no progress for 300 s, 13.8 m short.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from usv_guidance.config import load_config
from usv_guidance.guidance.events import read_events
from usv_guidance.planner.traffic.tracks import Vessel, course_vector
from usv_guidance.scenario import parse_scenario

from .conftest import fly, make_session

GOAL = (300.0, 0.0)
DIRECT_S = 170.0  # the leg with no vessel about, measured


@dataclasses.dataclass(frozen=True, eq=False)
class LyingStill(Vessel):
    """A vessel that reports ``speed_m_s`` along ``course_deg`` and stays at ``position``."""

    def state_at(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tt = np.asarray(t, dtype=float)
        told = self.speed_m_s * course_vector(self.course_deg)
        return (np.broadcast_to(self.position, tt.shape + (2,)).copy(),
                np.broadcast_to(told, tt.shape + (2,)).copy())


@pytest.mark.parametrize(("off", "bearing"), [(55.0, 0.0), (60.0, 45.0)])
def test_a_goal_near_a_vessel_lying_still_is_reached_clear_of_it(tmp_path: Path, off: float,
                                                                  bearing: float) -> None:
    b = math.radians(bearing)
    rock = np.asarray(GOAL) + off * np.array([math.cos(b), math.sin(b)])
    sc = parse_scenario({"name": "near_rock", "start": [0, 0], "goal": list(GOAL)},
                        source="<near_rock>")
    sc = dataclasses.replace(sc, vessels=(LyingStill("rock", rock, 0.0, 5.0),))
    r = fly(make_session(tmp_path, sc), sc)
    assert r["reached"] and r["vessel_collisions"] == 0
    assert r["vessel_closest_m"]["rock"] >= 0.9 * load_config().colregs.min_cpa_m
    logged = read_events(r["log"]["events"])
    start = next(e for e in logged if e["type"] == "mission_start")["time_boot_s"]
    leg = next(e for e in logged if e["type"] == "leg_reached")["time_boot_s"] - start
    assert leg <= 1.15 * DIRECT_S, leg
