"""Missions as crews have them: QGroundControl .plan and Mission Planner .waypoints files read
into the mission the service flies (goals and exclusion zones), flown from the command line,
and bad ones refused in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from usv_guidance.cli import main
from usv_guidance.errors import ConfigError
from usv_guidance.geo import latlon_to_ned, ned_to_latlon
from usv_guidance.mavlink.endpoint import free_udp_port
from usv_guidance.scenario import DEFAULT_ORIGIN, Scenario, load_mission
from usv_guidance.sim.config import SimConfig
from usv_guidance.sim.server import MockSitl

LAT0, LON0 = DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon


def _ll(n: float, e: float) -> list[float]:
    lat, lon = ned_to_latlon(n, e, LAT0, LON0)
    return [round(float(lat), 7), round(float(lon), 7)]


def _wp(n: float, e: float, command: int = 16) -> dict:
    lat, lon = _ll(n, e)
    return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": 1,
            "frame": 3, "params": [0, 0, 0, None, lat, lon, 0], "AltitudeMode": 1}


def _plan(items: list[dict], fence: dict | None = None) -> dict:
    """A .plan as QGroundControl 4 writes it (the keys it reads)."""
    return {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
            "mission": {"version": 2, "firmwareType": 3, "vehicleType": 10,
                        "cruiseSpeed": 2, "hoverSpeed": 1,
                        "plannedHomePosition": [LAT0, LON0, 584.0], "items": items},
            "geoFence": fence or {"version": 2, "circles": [], "polygons": []},
            "rallyPoints": {"version": 2, "points": []}}


def _write(tmp_path: Path, name: str, doc: dict | str) -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc, indent=1))
    return p


def _exclusion_fence() -> dict:
    square = [_ll(n, e) for n, e in ((50, -5), (50, 5), (60, 5), (60, -5))]
    return {"version": 2,
            "polygons": [{"inclusion": False, "polygon": square, "version": 1}],
            "circles": [{"circle": {"center": _ll(30, 20), "radius": 6.0}, "inclusion": False,
                         "version": 1}]}


def test_a_plan_gives_its_waypoints_in_order_and_its_exclusion_zones(tmp_path: Path) -> None:
    speed = {"type": "SimpleItem", "autoContinue": True, "command": 178, "doJumpId": 2,
             "frame": 2, "params": [1, 1.5, -1, 0, 0, 0, 0]}
    survey = {"type": "ComplexItem", "complexItemType": "survey", "version": 5,
              "TransectStyleComplexItem": {"Items": [_wp(100, 0), _wp(100, 40)]}}
    m = load_mission(_write(tmp_path, "harbour.plan",
                            _plan([_wp(80, 0), speed, survey, _wp(0, 40)], _exclusion_fence())))
    assert m.name == "harbour" and m.origin is not None
    assert (m.origin.lat, m.origin.lon) == (LAT0, LON0)
    np.testing.assert_allclose(m.goals, [[80, 0], [100, 0], [100, 40], [0, 40]], atol=0.02)
    assert (m.obstacles.n_circles, m.obstacles.n_polygons) == (1, 1)
    np.testing.assert_allclose(m.obstacles.centers[0], [30, 20], atol=0.02)
    assert float(m.obstacles.radii[0]) == 6.0
    inside = m.obstacles.contains(np.array([[55.0, 0.0], [30.0, 20.0], [20.0, 0.0]]))
    assert inside.tolist() == [True, True, False]


def test_a_waypoints_file_skips_home_and_reads_fence_items(tmp_path: Path) -> None:
    rows = ["QGC WPL 110",
            f"0\t1\t0\t16\t0\t0\t0\t0\t{LAT0}\t{LON0}\t584.0\t1"]
    for i, (n, e) in enumerate(((60, 0), (60, 60)), start=1):
        lat, lon = _ll(n, e)
        rows.append(f"{i}\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t{lat:.8f}\t"
                    f"{lon:.8f}\t10.000000\t1")
    lat, lon = _ll(30, 30)
    rows.append(f"3\t0\t0\t5004\t8\t0\t0\t0\t{lat}\t{lon}\t0\t1")  # exclusion circle, r 8
    m = load_mission(_write(tmp_path, "survey.waypoints", "\r\n".join(rows) + "\r\n"))
    np.testing.assert_allclose(m.goals, [[60, 0], [60, 60]], atol=0.02)
    assert m.obstacles.n_circles == 1 and float(m.obstacles.radii[0]) == 8.0


def test_a_waypoints_home_of_zero_takes_the_first_position_as_origin(tmp_path: Path) -> None:
    lat, lon = _ll(60, 0)
    text = ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n"
            f"1\t0\t3\t16\t0\t0\t0\t0\t{lat}\t{lon}\t10\t1\n")
    m = load_mission(_write(tmp_path, "nohome.waypoints", text))
    assert m.origin is not None and (m.origin.lat, m.origin.lon) == (lat, lon)
    np.testing.assert_allclose(m.goals, [[0, 0]], atol=1e-6)


@pytest.mark.parametrize(("name", "doc", "says"), [
    ("bad.plan", "{not json", "not JSON"),
    ("bad.plan", {"fileType": "Mission"}, "not a QGroundControl plan"),
    ("bad.plan", _plan([]), "nothing to fly"),
    ("bad.plan", _plan([{"type": "ComplexItem", "complexItemType": "StructureScan"}]),
     "unsupported item 'StructureScan'"),
    ("bad.plan", _plan([_wp(10, 0)], {"polygons": [{"inclusion": True, "polygon": [
        _ll(0, 0), _ll(0, 100), _ll(100, 100)]}]}), "upload it to the autopilot"),
    ("bad.plan", _plan([{**_wp(10, 0), "params": [0, 0, 0, 0, 95.0, 10.0, 0]}]), "out of range"),
    ("bad.plan", _plan([{**_wp(10, 0), "frame": 1}]), "not a global"),
    ("bad.waypoints", "QGC WPL 120\n", "expected the header"),
    ("bad.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\n", "12 tab-separated columns"),
    ("bad.waypoints", f"QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t{LAT0}\t{LON0}\t0\t1\n"
                      f"1\t0\t0\t5003\t50\t0\t0\t0\t{LAT0}\t{LON0}\t0\t1\n",
     "upload it to the autopilot"),
])
def test_a_bad_file_is_one_config_error_naming_it(tmp_path: Path, name: str, doc, says: str
                                                  ) -> None:
    path = _write(tmp_path, name, doc)
    with pytest.raises(ConfigError, match=says) as err:
        load_mission(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_mission_start_takes_a_bad_plan_as_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    path = _write(tmp_path, "bad.plan", {"fileType": "Plan"})
    code = main(["mission", "start", str(path), "--connect", "udpin:127.0.0.1:0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "bad.plan" in err[0], err


def test_mission_start_flies_a_plan_round_its_exclusion_zone_on_the_mock(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The .plan's exclusion circle sits on the line to its waypoint: the boat reaches the
    waypoint without touching the circle, judged on the mock's truth."""
    fence = {"version": 2, "polygons": [],
             "circles": [{"circle": {"center": _ll(40, 0), "radius": 8.0}, "inclusion": False}]}
    path = _write(tmp_path, "channel.plan", _plan([_wp(80, 0)], fence))
    m = load_mission(path)
    world = Scenario(m.name, m.goals, m.obstacles, m.source, origin=m.origin,
                     start=np.zeros(2))  # the mock's water holds the same circle
    port = free_udp_port()
    with MockSitl(world, SimConfig(), speedup=20.0,
                  endpoints=[f"udpout:127.0.0.1:{port}"]) as sitl:
        code = main(["mission", "start", str(path), "--connect", f"udpin:127.0.0.1:{port}",
                     "--arm", "--set-guided", "--log-dir", str(tmp_path / "logs")])
        track = list(sitl.truth.track)
        contacts = len(sitl.truth.collisions)
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0, out
    assert contacts == 0 and min(s.clearance_m for s in track) > 0
    end = np.array([track[-1].n_m, track[-1].e_m])
    assert np.linalg.norm(end - np.array(latlon_to_ned(*_ll(80, 0), LAT0, LON0))) < 6.0
    # it went round the circle, not through it: some point beside it in east
    beside = [abs(s.e_m) for s in track if 32 <= s.n_m <= 48]
    assert beside and min(beside) > 8.0
