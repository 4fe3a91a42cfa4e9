"""End to end with traffic: the service flies the packaged head-on and crossing scenario on the
mock SITL (``replay``), reading the vessels only from the mock's AIS_VESSEL, and is judged on
the mock's truth: no vessel collision, the smallest true distance to every vessel against
``colregs.min_cpa_m``, and each vessel passed on the side the rule requires.

Measured (speedup 0, packaged config): smallest distance 50.0 m to the ferry, 50.7 m to the
tanker, against min_cpa_m 50 m. The boat tracks its carrot within a few metres, so the bound
asserted is 0.9 x min_cpa_m.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from usv_guidance.guidance.events import read_events
from usv_guidance.mavlink.codec import MavlinkCodec
from usv_guidance.mavlink.tlog import read_tlog
from usv_guidance.planner.traffic.tracks import closest_approach_at
from usv_guidance.scenario import load_scenario
from usv_guidance.sim.ais import vessel_mmsi

from .conftest import SCENARIOS, fly, make_session

TRACKING_SHARE = 0.9  # of min_cpa_m: what the boat's tracking error may take off


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    sc = load_scenario(SCENARIOS / "head_on_and_crossing.yaml")
    log_dir = tmp_path_factory.mktemp("traffic")
    holder: dict[str, Any] = {}
    report = fly(make_session(log_dir, sc), sc,
                 sitl_hook=lambda sitl, svc: holder.update(sitl=sitl, service=svc))
    return {"report": report, "scenario": sc, **holder}


def test_no_vessel_hit_and_every_vessel_passed_at_the_passing_distance(flight) -> None:
    r, svc = flight["report"], flight["service"]
    assert r["reached"] and r["vessel_collisions"] == 0 and r["collisions"] == 0
    min_cpa = svc.traffic.config.min_cpa_m
    assert set(r["vessel_closest_m"]) == {"ferry", "tanker"}
    for name, d in r["vessel_closest_m"].items():
        assert d >= TRACKING_SHARE * min_cpa, (name, d)


def _at_closest(sitl: Any, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Own position, vessel i's position and own heading vector at their true closest
    approach."""
    rows = [row for row in sitl.truth.track if row.vessels]
    own = np.array([[row.n_m, row.e_m] for row in rows])
    them = np.array([row.vessels[i] for row in rows])
    _, k, _ = closest_approach_at(own, them)
    h = np.radians(rows[k].psi_deg)
    return own[k], them[k], np.array([np.cos(h), np.sin(h)])


def test_head_on_passed_port_to_port_and_the_crossing_vessel_astern(flight) -> None:
    sitl, sc = flight["sitl"], flight["scenario"]
    own, ferry, heading = _at_closest(sitl, 0)
    starboard = np.array([-heading[1], heading[0]])
    assert (ferry - own) @ starboard < 0.0  # rule 14: the ferry on own port side
    own, tanker, _ = _at_closest(sitl, 1)
    course = sc.vessels[1].state_at(0.0)[1]
    assert (own - tanker) @ course < 0.0  # rule 15: own ship astern of the tanker


def test_each_encounter_is_logged_and_announced(flight) -> None:
    r, sc = flight["report"], flight["scenario"]
    logged = read_events(r["log"]["events"])
    names = {str(vessel_mmsi(v)): v.name for v in sc.vessels}
    contacts = {names[e["vessel"]] for e in logged if e["type"] == "contact"}
    assert contacts == {"ferry", "tanker"}
    started = {(names[e["vessel"]], e["situation"], e["action"])
               for e in logged if e["type"] == "encounter"}
    assert started == {("ferry", "head_on", "alter_starboard"),
                       ("tanker", "crossing_give_way", "pass_astern")}
    assert {names[e["vessel"]] for e in logged if e["type"] == "encounter_ended"} == {
        "ferry", "tanker"}
    assert next(e for e in logged if e["type"] == "ais")["method"] == "interval"
    texts = _statustexts(Path(r["log"]["tlog"]))
    for mmsi, name in names.items():
        assert any(t.startswith(f"COLREG {mmsi}: ") for t in texts), (name, texts)


def _statustexts(tlog: Path) -> list[str]:
    """The STATUSTEXTs the service sent (its own packets in its .tlog)."""
    codec = MavlinkCodec(255, 190)
    out = []
    for _, pkt in read_tlog(tlog):
        for m in codec.receive_data(pkt):
            if m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 191:
                out.append(m.text)
    return out
