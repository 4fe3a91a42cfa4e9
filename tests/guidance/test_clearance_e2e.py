"""'Reached' never hides a contact (issue 19): a flight the water carries onto an obstacle ends
"failed" on the service's own telemetry, and says where, judged against the mock's truth."""

from __future__ import annotations

import dataclasses

from usv_guidance.guidance.events import read_events

from .conftest import SCENARIOS, fly, load_scenario, make_session


def test_a_tide_that_puts_the_boat_on_an_obstacle_fails_the_mission_at_its_goal(tmp_path):
    # u_trap in a 1.5 m/s tide from the east (0.75 of cruise): the escape along the inside of
    # the cup is set onto one of its circles (the planner does not yet allow for the tide:
    # issue 19 item 1). Before the watch the service reported "reached, every leg reached".
    sc = load_scenario(SCENARIOS / "u_trap.yaml")
    sess = make_session(tmp_path, sc)
    cfg = sess.config
    sess = dataclasses.replace(sess, config=dataclasses.replace(cfg, sim=dataclasses.replace(
        cfg.sim, tide_speed_m_s=1.5, tide_dir_deg=90.0)))
    r = fly(sess, sc, speedup=0.0)
    assert r["collisions"] > 0  # the truth: the hull touched
    assert r["legs_reached"] == r["legs"]  # ... and the boat still got to the goal
    assert r["service_outcome"] == "failed"
    assert r["reason"].startswith("every leg reached, but the hull touched an obstacle")
    events = read_events(next(tmp_path.glob("*.events.jsonl")))
    zones = [e["zone"] for e in events if e["type"] == "clearance"]
    assert "contact" in zones and zones[0] == "under_margin"  # the margin is crossed first
    truth_first = min(c["t_s"] for c in r["collision_events"])
    seen_first = min(e["time_boot_s"] for e in events
                     if e["type"] == "clearance" and e["zone"] == "contact")
    assert abs(seen_first - truth_first) < 5.0  # seen as it happened, not at the end
