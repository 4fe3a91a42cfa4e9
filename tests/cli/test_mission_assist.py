"""``usv-guidance mission assist``: the autopilot's own mission (uploaded by a ground station)
assisted to its end from the command line, with the obstacles of a file; bad input exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from usv_guidance.api.assist_flight import MISSIONS, upload_to_core
from usv_guidance.cli import main
from usv_guidance.guidance.events import read_events
from usv_guidance.mavlink.endpoint import free_udp_port
from usv_guidance.sim.config import SimConfig
from usv_guidance.sim.server import MockSitl


def test_mission_assist_flies_the_autopilots_mission_round_a_files_obstacles(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = MISSIONS[2]  # rtl_home: one circle met twice, an RTL at the end
    obstacles = tmp_path / "rock.yaml"
    obstacles.write_text(json.dumps({  # YAML is a superset of JSON
        "name": "rock", "origin": {"lat": -35.363262, "lon": 149.165237}, "start": [0, 0],
        "goal": [1, 1], "obstacles": list(m.obstacles)}))
    port = free_udp_port()
    mock = MockSitl(m.scenario(), SimConfig(), speedup=20.0,
                    endpoints=[f"udpout:127.0.0.1:{port}"])
    upload_to_core(mock.autopilot, m)  # before its thread steps it
    with mock:
        code = main(["mission", "assist", "--connect", f"udpin:127.0.0.1:{port}",
                     "--obstacles", str(obstacles), "--arm", "--auto",
                     "--log-dir", str(tmp_path / "logs")])
        contacts = len(mock.truth.collisions)
    out = capsys.readouterr().out.strip().splitlines()[-1]
    assert code == 0, out
    assert contacts == 0
    assert out.startswith("mission assist: reached") and "s in AUTO" in out, out
    records = read_events(next((tmp_path / "logs").glob("*.events.jsonl")))
    kinds = [r["type"] for r in records]
    assert kinds.count("assist_takeover") >= 1
    assert kinds.count("assist_handback") == kinds.count("assist_takeover")


def test_a_missing_obstacles_file_is_one_line_and_exit_2(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    code = main(["mission", "assist", "--connect", "udpin:127.0.0.1:0",
                 "--obstacles", str(tmp_path / "nope.yaml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "nope.yaml" in err[0]
