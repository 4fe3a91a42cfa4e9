"""The same mission the mock flies, against the real ArduPilot Rover SITL (motorboat).

The ``real_sitl`` fixture (tests/conftest.py) boots SITL where the scenario starts, facing its
first goal, with ``sitl/boat.parm``; the service (``usv-guidance mission start --arm
--set-guided``) connects to its SERIAL0 and flies. Real SITL has no collision truth, so the
track is judged from the autopilot's own GLOBAL_POSITION_INT in the run's .tlog, converted to
the scenario frame through lat/lon (SITL's local frame is relative to where it booted).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usv_guidance.scenario import load_scenario

from .conftest import SCENARIOS
from .real_sitl_flights import SPEEDUP, fly_fresh, scenario_home

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(600)]


def mission_start(mission: Path, url: str, tmp_path: Path) -> Path:
    """``usv-guidance mission start --arm --set-guided`` on a just-booted SITL with the packaged
    config; the run's .events.jsonl (its .tlog lies beside it)."""
    flight = fly_fresh(mission, url, tmp_path / "logs", timeout_s=540)
    assert flight.returncode == 0, flight.output[-3000:]
    return next((tmp_path / "logs").glob("*.events.jsonl"))


def test_real_sitl_reaches_the_goal_clear_of_obstacles_and_logs_escapes(
    tmp_path: Path, real_sitl
) -> None:
    path = SCENARIOS / "collinear.yaml"
    sitl = real_sitl(speedup=SPEEDUP, home=scenario_home(load_scenario(path)))
    # Started at once on the just-booted SITL, with the packaged config: the service waits
    # for the autopilot's readiness (it arms in GUIDED only once EKF3 uses GPS, ~42 s).
    flight = fly_fresh(path, sitl.url, tmp_path / "logs", timeout_s=540)
    assert flight.returncode == 0, flight.output[-3000:]
    sc, records, track = flight.scenario, flight.records, flight.track
    assert any(e["type"] == "escape" and e["kind"] == "trap_detected" for e in records)
    # Refused while booting, each time with the autopilot's own reason, then armed.
    refused = [e for e in records if e["type"] == "arm_refused"]
    assert refused and all(e["result"] == "FAILED" for e in refused)
    assert any((e["statustext"] or "").startswith(("Arm:", "PreArm:")) for e in refused)
    armed = flight.first("armed")
    assert armed is not None and 30.0 < armed["time_boot_s"] < 90.0, armed
    # No setpoint before the autopilot's own origin; the mission started after arming.
    start = flight.first("mission_start")
    assert start is not None and start["time_boot_s"] >= armed["time_boot_s"]
    assert len(track) > 10
    # It booted where the scenario starts. SITL's first fixes, before EKF3 fuses GPS, lie up
    # to ~6 m off home (6.0 m in a full run under load): a misplaced home is hundreds.
    assert np.hypot(*(track[0] - sc.start)) < 10.0
    assert flight.final_error_m < 10.0
    assert flight.clearance_m > 1.0  # hull radius
