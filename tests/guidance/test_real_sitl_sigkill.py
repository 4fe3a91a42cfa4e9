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
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from usv_guidance.geo import latlon_to_ned
from usv_guidance.scenario import load_scenario

from .conftest import SCENARIOS
from .real_sitl_flights import HULL_RADIUS_M, SPEEDUP, scenario_home

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(600)]

GUIDED = 15
LOOKAHEAD_M = 8.0  # service.lookahead_m in the packaged config


class Recorder:
    """SIMSTATE (the simulator's truth) and the autopilot's mode, from SITL's SERIAL1."""

    def __init__(self, url: str, mavutil) -> None:
        self.c = mavutil.mavlink_connection(url, source_system=254, source_component=190)
        self.rows: list[tuple[float, float, float]] = []  # (sim s, lat, lon)
        self.modes: list[tuple[float, int, bool]] = []  # (sim s, custom_mode, armed)
        self.sim_s = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        asked = 0.0
        while not self._stop.is_set():
            if time.monotonic() - asked > 2.0:  # until SIMSTATE flows (SITL may still boot)
                self.c.mav.command_long_send(1, 1, 511, 0, 164, 1e5, 0, 0, 0, 0, 0)
                asked = time.monotonic() if not self.rows else math.inf
            m = self.c.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            if hasattr(m, "time_boot_ms"):
                self.sim_s = max(self.sim_s, m.time_boot_ms / 1000.0)
            kind = m.get_type()
            if kind == "SIMSTATE":
                self.rows.append((self.sim_s, m.lat / 1e7, m.lng / 1e7))
            elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.modes.append((self.sim_s, m.custom_mode, bool(m.base_mode & 0x80)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.c.close()


def test_a_service_killed_beside_an_obstacle_leaves_the_boat_stopped_clear_in_guided(
        tmp_path: Path, real_sitl, mavutil) -> None:
    path = SCENARIOS / "collinear.yaml"
    sc = load_scenario(path)
    sitl = real_sitl(speedup=SPEEDUP, home=scenario_home(sc))
    rec = Recorder(sitl.serial_url(1), mavutil)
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
        killed_at = rec.sim_s
        end = time.monotonic() + 60
        while rec.sim_s < killed_at + 60.0 and time.monotonic() < end:
            time.sleep(0.2)
        assert rec.sim_s >= killed_at + 60.0, "SITL's clock stopped"
    finally:
        if proc.poll() is None:
            proc.kill()
        rec.close()
    o = sc.origin
    a = np.asarray(rec.rows, float)
    n, e = latlon_to_ned(a[:, 1], a[:, 2], o.lat, o.lon)
    t, ne = a[:, 0], np.column_stack([n, e])
    after = t >= killed_at
    at_kill = ne[np.flatnonzero(after)[0]]
    # it stops within the carrot's reach (plus Rover's stopping distance at 2 m/s) ...
    travel = np.hypot(*(ne[after] - at_kill).T)
    assert travel.max() < LOOKAHEAD_M + 6.0, travel.max()
    last = (t >= killed_at + 50.0)
    drift = np.hypot(*(ne[last][-1] - ne[last][0]))
    assert drift < 1.5, f"still moving {drift:.1f} m in the last 10 s"
    # ... clear of every obstacle, and the autopilot keeps GUIDED, armed (nothing to undo)
    clearance = sc.obstacles.segment_clearance(ne[after][:-1], ne[after][1:])
    assert clearance.min() > HULL_RADIUS_M, clearance.min()
    modes = [(m, armed) for s, m, armed in rec.modes if s >= killed_at]
    assert modes and all(m == GUIDED and armed for m, armed in modes), set(modes)
    print(f"killed at {killed_at:.1f} s sim, {np.hypot(*(at_kill - trap['position'])):.1f} m "
          f"from the trap; travelled {travel.max():.1f} m, least clearance "
          f"{clearance.min():.1f} m, last 10 s drift {drift:.2f} m")
