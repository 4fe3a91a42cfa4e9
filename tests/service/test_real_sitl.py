"""Opt-in: the same mission against a real ArduPilot Rover SITL (motorboat).

Start one first, placed where the scenario starts, e.g.::

    ARDUPILOT_HOME=~/ardupilot sitl/start.sh real configs/scenarios/collinear.yaml -S 10

then ``ARDUPILOT_SITL=udpin:0.0.0.0:14551 pytest -m sitl tests/service/test_real_sitl.py``.
``ARDUPILOT_SITL`` is the service's connection string (14551 is the UDP output start.sh adds
for it; ``tcp:127.0.0.1:5762`` is SERIAL1 without MAVProxy); ``ARDUPILOT_SITL_SCENARIO``
picks the scenario (default collinear). Real SITL has no collision truth, so the track is
judged from the autopilot's own positions in the run's .tlog, converted through lat/lon.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from usv_guidance.events import read_events
from usv_guidance.geo import latlon_to_ned
from usv_guidance.link import MavlinkCodec
from usv_guidance.scenario import DEFAULT_ORIGIN, load_scenario
from usv_guidance.tlog import read_tlog

from .conftest import SCENARIOS

URL = os.environ.get("ARDUPILOT_SITL")
pytestmark = [
    pytest.mark.sitl,
    pytest.mark.skipif(not URL, reason="ARDUPILOT_SITL not set: real-SITL test NOT run"),
]


def test_real_sitl_reaches_the_goal_clear_of_obstacles_and_logs_escapes(tmp_path) -> None:
    name = os.environ.get("ARDUPILOT_SITL_SCENARIO", "collinear")
    path = SCENARIOS / f"{name}.yaml"
    sc = load_scenario(path)
    logs = tmp_path / "logs"
    proc = subprocess.run(
        [sys.executable, "-m", "usv_guidance.cli", "mission", "start", str(path),
         "--connect", URL, "--arm", "--set-guided", "--log-dir", str(logs)],
        capture_output=True, text=True, timeout=3600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    events = next(logs.glob("*.events.jsonl"))
    records = read_events(events)
    assert any(e["type"] == "escape" and e["kind"] == "trap_detected" for e in records)
    origin = sc.origin or DEFAULT_ORIGIN
    codec = MavlinkCodec(255, 190)
    track = []
    for _, pkt in read_tlog(events.with_name(events.name.replace(".events.jsonl", ".tlog"))):
        for m in codec.receive_data(pkt):
            if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcComponent() == 1:
                n, e = latlon_to_ned(m.lat / 1e7, m.lon / 1e7, origin.lat, origin.lon)
                track.append((float(n), float(e)))
    track = np.array(track)
    assert len(track) > 10
    assert np.hypot(*(track[-1] - sc.goal)) < 10.0
    if len(sc.obstacles):
        assert sc.obstacles.clearance(track).min() > 1.0  # hull radius
