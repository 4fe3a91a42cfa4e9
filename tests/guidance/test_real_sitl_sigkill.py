"""A dead service leaves a safe boat (issue 20 item 3), on ArduPilot's own Rover SITL.

What the autopilot does when the companion dies: the service streams position targets, a
carrot ``lookahead_m`` (8 m) ahead that ``safe_carrot`` keeps ``obstacle_margin_m`` clear of
every obstacle. Rover in GUIDED drives to its last position target and, a boat, loiters there
(mode_guided.cpp: a reached destination holds position; no target timeout applies to position
targets, GUID_TIMEOUT only to velocity and heading ones). So when the setpoints stop the boat
stops within the carrot's reach, at a point already checked clear, and stays in GUIDED: safe by
the shape of the setpoint, with nothing to arm. The test kills ``mission start`` with SIGKILL
beside an obstacle mid-escape and judges the next 60 sim seconds on SIMSTATE.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from usv_guidance.api.simstate import SimstateTruth
from usv_guidance.scenario import load_scenario

from .conftest import SCENARIOS
from .real_sitl_flights import HULL_RADIUS_M, SPEEDUP, scenario_home

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(600)]

LOOKAHEAD_M = 8.0  # service.lookahead_m in the packaged config


class Recorder:
    """SITL's SERIAL1 read in a thread into the replay's own :class:`SimstateTruth` (SIMSTATE
    in the scenario frame, the autopilot's mode and arming, the swept-hull contact check)."""

    def __init__(self, url: str, mavutil, truth: SimstateTruth) -> None:
        self.c = mavutil.mavlink_connection(url, source_system=254, source_component=190)
        self.truth = truth
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        asked = 0.0
        while not self._stop.is_set():
            if not self.truth.track and time.monotonic() - asked > 2.0:  # SITL may still boot
                self.c.mav.command_long_send(1, 1, 511, 0, 164, 1e5, 0, 0, 0, 0, 0)
                asked = time.monotonic()
            m = self.c.recv_match(blocking=True, timeout=0.2)
            if m is not None:
                self.truth.feed(m)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.c.close()


def test_a_service_killed_beside_an_obstacle_leaves_the_boat_stopped_clear_in_guided(
        tmp_path: Path, real_sitl, mavutil) -> None:
    path = SCENARIOS / "collinear.yaml"
    sc = load_scenario(path)
    sitl = real_sitl(speedup=SPEEDUP, home=scenario_home(sc))
    truth = SimstateTruth(sc, HULL_RADIUS_M)
    rec = Recorder(sitl.serial_url(1), mavutil, truth)
    logs = tmp_path / "logs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "usv_guidance.cli", "mission", "start", str(path),
         "--connect", sitl.url, "--arm", "--set-guided", "--log-dir", str(logs)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # Kill when the planner reports its trap at the obstacle on the line: the boat is at
        # speed beside it, the worst moment for the setpoints to stop.
        deadline = time.monotonic() + 400
        trap = None
        while trap is None and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            for f in logs.glob("*.events.jsonl"):
                for line in f.read_text().splitlines():
                    if '"trap_detected"' in line:
                        trap = json.loads(line)
        assert trap is not None, "the mission never reached its trap"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        killed_at = truth.t_s
        end = time.monotonic() + 60
        while truth.t_s < killed_at + 60.0 and time.monotonic() < end:
            time.sleep(0.2)
        assert truth.t_s >= killed_at + 60.0, "SITL's clock stopped"
    finally:
        if proc.poll() is None:
            proc.kill()
        rec.close()
    after = [r for r in truth.track if r.t_s >= killed_at]
    ne = np.array([[r.n_m, r.e_m] for r in after])
    t = np.array([r.t_s for r in after])
    at_kill = ne[0]
    # it stops within the carrot's reach (plus Rover's stopping distance at 2 m/s) ...
    travel = np.hypot(*(ne - at_kill).T)
    assert travel.max() < LOOKAHEAD_M + 6.0, travel.max()
    last = ne[t >= killed_at + 50.0]
    drift = np.hypot(*(last[-1] - last[0]))
    assert drift < 1.5, f"still moving {drift:.1f} m in the last 10 s"
    # ... clear of every obstacle, and the autopilot keeps GUIDED, armed (nothing to undo)
    clearance = min(r.clearance_m for r in after)
    assert not truth.collisions and clearance > 0.0, clearance
    assert {(r.mode, r.armed) for r in after} == {("GUIDED", True)}
    print(f"killed at {killed_at:.1f} s sim, {np.hypot(*(at_kill - trap['position'])):.1f} m "
          f"from the trap; travelled {travel.max():.1f} m, least clearance "
          f"{clearance:.1f} m, last 10 s drift {drift:.2f} m")
