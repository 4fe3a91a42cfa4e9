"""Vessel tracks, CPA / TCPA, and the planners that share the water with them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from usv_guidance.planner.factory import make_planner
from usv_guidance.planner.geometry import bearing_deg
from usv_guidance.planner.metrics import collisions
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.settings import PlannerConfig
from usv_guidance.planner.traffic.avoidance import ColregsPlanner
from usv_guidance.planner.traffic.colregs import ColregsConfig
from usv_guidance.planner.traffic.run import run_with_traffic
from usv_guidance.planner.traffic.tracks import (
    Vessel,
    closest_approach,
    cpa_tcpa,
    positions_at,
    predict,
)

from .purity import loaded_with

CFG = PlannerConfig()
START, GOAL = (0.0, 0.0), (600.0, 0.0)


# ---------------------------------------------------------------------- the track model
def test_constant_velocity_prediction() -> None:
    v = Vessel("a", (100.0, 0.0), 90.0, 3.0)
    pos, vel = v.state_at(np.array([0.0, 10.0]))
    assert pos == pytest.approx(np.array([[100.0, 0.0], [100.0, 30.0]]))
    assert vel == pytest.approx(np.array([[0.0, 3.0], [0.0, 3.0]]), abs=1e-12)


def test_route_is_followed_at_speed_then_continued() -> None:
    v = Vessel("r", (0.0, 0.0), 123.0, 2.0, route=[(100.0, 0.0), (100.0, 100.0)])
    assert v.course_deg == pytest.approx(0.0)  # the first leg's, not the given one
    assert v.position_at(25.0) == pytest.approx([50.0, 0.0])
    assert v.position_at(75.0) == pytest.approx([100.0, 50.0])  # round the corner
    pos, vel = v.state_at(150.0)  # 300 m run: 100 m past the last waypoint, same course
    assert pos == pytest.approx([100.0, 200.0])
    assert float(bearing_deg(vel)) == pytest.approx(90.0)


def test_predict_is_vectorised_over_times_and_vessels() -> None:
    vs = [Vessel("a", (0.0, 0.0), 0.0, 1.0), Vessel("b", (0.0, 0.0), 90.0, 2.0)]
    pos, vel = predict(vs, np.array([0.0, 1.0, 2.0]))
    assert pos.shape == vel.shape == (3, 2, 2)
    assert pos[2] == pytest.approx(np.array([[2.0, 0.0], [0.0, 4.0]]), abs=1e-12)
    assert positions_at([], 1.0).shape == (0, 2)


def test_bad_vessels_are_refused() -> None:
    with pytest.raises(ValueError, match="speed"):
        Vessel("x", (0.0, 0.0), 0.0, -1.0)
    with pytest.raises(ValueError, match="length"):
        Vessel("x", (0.0, 0.0), 0.0, 1.0, length_m=0.0)


def test_cpa_tcpa() -> None:
    pos = np.array([[500.0, 0.0], [500.0, 30.0], [-100.0, 0.0], [0.0, 40.0]])
    vel = np.array([[-3.0, 0.0], [-3.0, 0.0], [-1.0, 0.0], [2.0, 0.0]])
    cpa, tcpa = cpa_tcpa((0.0, 0.0), (2.0, 0.0), pos, vel)
    assert tcpa[0] == pytest.approx(100.0) and cpa[0] == pytest.approx(0.0)
    assert tcpa[1] == pytest.approx(100.0) and cpa[1] == pytest.approx(30.0)
    assert tcpa[2] < 0.0 and cpa[2] == pytest.approx(100.0)  # astern and opening
    assert tcpa[3] == 0.0 and cpa[3] == pytest.approx(40.0)  # same velocity: range holds


def test_cpa_tcpa_within_the_time_to_the_goal() -> None:
    pos = np.array([[355.0, 0.0], [100.0, 30.0], [-50.0, 0.0], [-100.0, 0.0]])
    vel = np.array([[0.0, 0.0], [0.0, -2.0], [3.0, 0.0], [-1.0, 0.0]])
    own = ((0.0, 0.0), (2.0, 0.0))
    ever = cpa_tcpa(*own, pos, vel)
    assert np.allclose(cpa_tcpa(*own, pos, vel, within_s=np.inf), ever)
    cpa, tcpa = cpa_tcpa(*own, pos, vel, within_s=150.0)  # at its goal (300, 0) after 150 s
    assert cpa[0] == pytest.approx(55.0) and tcpa[0] == pytest.approx(150.0)  # lying beyond it
    assert (cpa[1], tcpa[1]) == (pytest.approx(ever[0][1]), pytest.approx(ever[1][1]))  # before
    assert (cpa[2], tcpa[2]) == (pytest.approx(0.0), pytest.approx(50.0))
    assert (cpa[3], tcpa[3]) == (pytest.approx(100.0), pytest.approx(ever[1][3]))  # opening
    cpa, tcpa = cpa_tcpa(*own, pos, vel, within_s=10.0)  # at the goal (20, 0) before it catches up
    assert cpa[2] == pytest.approx(40.0) and tcpa[2] == pytest.approx(10.0)
    # Sampled: no time within comes nearer than the CPA, and the TCPA's distance is the CPA.
    t = np.linspace(0.0, 10.0, 10001)
    dist = np.linalg.norm(pos[None] + t[:, None, None] * (vel[None] - np.array([2.0, 0.0])),
                          axis=-1)
    assert np.allclose(dist.min(axis=0), cpa, atol=1e-3)


def test_closest_approach_is_exact_between_samples() -> None:
    # Crossing tracks sampled so coarsely that no sample is near the meeting point.
    t = np.array([0.0, 100.0])
    own = np.stack([2.0 * t, 0.0 * t], axis=1)
    other = np.stack([100.0 + 0.0 * t, 100.0 - 2.0 * t], axis=1)
    d, k = closest_approach(own, other)
    assert d == pytest.approx(0.0, abs=1e-9) and k == 0


# ---------------------------------------------------------------------- the planners
def _run(vessels, avoidance="colregs", obstacles=None, colregs=None):
    return run_with_traffic("improved", CFG, obstacles or Obstacles(), START, [GOAL], vessels,
                            avoidance=avoidance, colregs=colregs)


def test_run_has_times_and_tracks_for_every_point() -> None:
    run = _run([Vessel("ferry", (900.0, 0.0), 180.0, 3.0)])
    n = len(run.result.path)
    dt = CFG.step_m / CFG.run.nominal_speed_mps
    assert run.t == pytest.approx(dt * np.arange(n))
    assert run.tracks.shape == (1, n, 2)
    assert run.tracks[0, -1] == pytest.approx([900.0 - 3.0 * run.t[-1], 0.0])
    doc = json.loads(json.dumps(run.to_dict()))
    assert len(doc["t"]) == n and len(doc["vessel_tracks"]["ferry"]) == n
    enc = [e for e in doc["events"] if e["kind"] == "encounter"]
    assert enc and enc[0]["situation"] == "head_on" and enc[0]["action"] == "alter_starboard"
    assert {"vessel", "role", "cpa_m", "tcpa_s"} <= set(enc[0])


def test_head_on_passes_port_to_port_and_wide() -> None:
    run = _run([Vessel("a", (750.0, 0.0), 180.0, 3.0)])
    assert run.result.reached
    d, k = closest_approach(run.result.path, run.tracks[0])
    assert d >= 0.95 * ColregsConfig().min_cpa_m
    rel = run.tracks[0, k] - run.result.path[k]
    assert rel[1] < 0.0  # the other vessel passes on own port side (west, heading north)
    # The alteration is to starboard: own ship never goes west of its track.
    assert run.result.path[:, 1].min() > -1.0
    assert run.result.path[:, 1].max() > 20.0


def test_crossing_give_way_passes_astern() -> None:
    other = Vessel("b", (300.0, 450.0), 270.0, 3.0)  # from starboard, meeting at (300, 0)
    run = _run([other])
    d, k = closest_approach(run.result.path, run.tracks[0])
    assert d >= 0.95 * ColregsConfig().min_cpa_m
    # Own ship crosses the other's track (n = 300) only after the other has passed (e < e_own).
    cross = int(np.argmax(run.result.path[:, 0] >= 300.0))
    assert run.tracks[0, cross, 1] < run.result.path[cross, 1]
    plain = _run([other], avoidance="points")
    assert plain.closest()["b"] < d


def test_stand_on_holds_then_acts_to_starboard() -> None:
    other = Vessel("c", (300.0 - 450.0 / 2 ** 0.5, -450.0 / 2 ** 0.5), 45.0, 3.0)  # from port
    run = _run([other])
    enc = [e for e in run.encounters if e.kind == "encounter"]
    assert [e.action for e in enc[:2]] == ["hold", "alter_starboard"]
    assert enc[1].tcpa_s <= ColregsConfig().stand_on_act_tcpa_s
    path = run.result.path
    held = path[(run.t >= enc[0].t) & (run.t <= enc[1].t)]
    assert np.ptp(held[:, 1]) < 1e-6  # course held: straight north
    after = path[run.t >= enc[1].t]
    assert after[: len(after) // 2, 1].min() >= -1e-6  # 17(c): no port turn
    assert run.closest()["c"] >= 0.95 * ColregsConfig().min_cpa_m


def test_overtaking_keeps_clear() -> None:
    run = _run([Vessel("d", (150.0, 0.0), 0.0, 1.0)])
    enc = [e for e in run.encounters if e.kind == "encounter"]
    assert enc[0].situation == "overtaking" and enc[0].action == "keep_clear"
    assert run.closest()["d"] >= 0.95 * ColregsConfig().min_cpa_m
    assert run.result.reached


def test_never_into_a_static_obstacle() -> None:
    # An island just to starboard of the head-on alteration: the planner must not touch it.
    island = Obstacles.from_shapes([((250.0, 45.0), 25.0)])
    run = _run([Vessel("a", (750.0, 0.0), 180.0, 3.0)], obstacles=island)
    assert collisions(run.result.path, island) == 0
    assert float(island.clearance(run.result.path).min()) > 0.0


def test_min_cpa_is_a_parameter() -> None:
    wide = ColregsConfig(min_cpa_m=90.0)
    run = _run([Vessel("a", (750.0, 0.0), 180.0, 3.0)], colregs=wide)
    assert run.closest()["a"] >= 0.95 * 90.0


def test_no_vessels_is_the_base_planner() -> None:
    base = make_planner("improved", CFG, Obstacles(), GOAL)
    wrapped = ColregsPlanner(make_planner("improved", CFG, Obstacles(), GOAL), [])
    a = base.step(np.array(START), t=0.0)
    b = wrapped.step(np.array(START), t=0.0)
    assert b.direction == pytest.approx(a.direction) and b.mode == a.mode
    assert wrapped.name == "improved+colregs"


@pytest.mark.parametrize("bearing", [0.0, 30.0, 60.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0])
@pytest.mark.parametrize("off", [50.0, 55.0, 70.0])
def test_a_goal_short_of_a_vessel_at_rest_is_sailed_to_not_round_it(off: float, bearing: float
                                                                     ) -> None:
    """A vessel lying ``off`` m from the goal: the goal is reached clear of it with no detour
    round it. (Own ship predicted sailing on past its goal, every course to a goal short of a
    vessel was a collision course: the boat circled the vessel, a 600 m path for 300 m.)"""
    goal = np.array([300.0, 0.0])
    rock = goal + off * np.array([np.cos(np.radians(bearing)), np.sin(np.radians(bearing))])
    run = run_with_traffic("improved", CFG, Obstacles(), START, [goal],
                           [Vessel("rock", rock, 0.0, 0.0)])
    assert run.result.reached
    assert run.closest()["rock"] >= ColregsConfig().min_cpa_m - 0.5
    assert run.result.path_length < 1.15 * 300.0


def test_traffic_core_imports_no_io() -> None:
    core = [f"usv_guidance.planner.{m}" for m in (
        "traffic.tracks", "traffic.colregs", "traffic.avoidance", "traffic.run")]
    assert loaded_with(core, ("asyncio", "socket", "pymavlink", "yaml", "matplotlib",
                              "usv_guidance.bench", "usv_guidance.sim")) == []


@pytest.mark.parametrize(("at", "speed", "course"), [
    ((25.0, 8.0), 0.0, 0.0),     # at rest, just to starboard of the bow
    ((20.0, -20.0), 2.0, 90.0),  # crossing from port: own ship the stand-on vessel
    ((30.0, 30.0), 2.0, 270.0),  # crossing from starboard: own ship gives way
    ((30.0, 20.0), 1.5, 180.0),  # meeting, fine on the starboard bow
])
def test_a_vessel_already_inside_min_cpa_is_moved_away_from(at, speed, course) -> None:
    """Found nearer than min_cpa_m, every candidate falls short of it alike; the range must
    open until it is past (without the rule: the last two close from 42 m to 32 m and from
    36 m to 18 m)."""
    vessel = Vessel("near", np.array(at), course, speed)
    p = ColregsPlanner(make_planner("improved", CFG, Obstacles(), GOAL), [vessel])
    q, heading, dt = np.zeros(2), 0.0, 0.5
    rng0 = float(np.hypot(*(np.array(at) - q)))
    closest = rng0
    for k in range(60):
        t = k * dt
        step = p.step(q, heading=heading, speed=2.0, t=t)
        q = q + 2.0 * dt * step.direction
        heading = float(np.degrees(np.arctan2(step.direction[1], step.direction[0])) % 360.0)
        closest = min(closest, float(np.hypot(*(q - vessel.position_at(t + dt)))))
    assert closest >= rng0 - 1.5
