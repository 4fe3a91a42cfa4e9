"""The closed-loop part's real-autopilot table: skipped with a note where the SITL is not found,
the mock's row beside each real one, a failed case shown as such; and one real flight."""

from __future__ import annotations

import numpy as np
import pytest

from usv_guidance.api.ardupilot import ENV_VAR
from usv_guidance.bench import closed_loop
from usv_guidance.bench.closed_loop import LoopResult
from usv_guidance.config import load_config
from usv_guidance.errors import LinkError
from usv_guidance.scenario import parse_scenario

SC = parse_scenario({"name": "short", "start": [0, 0], "goal": [60, 0], "obstacles": []})


def _mock_row(**kw: object) -> dict:
    return {"scenario": "short", "reached": True, "collisions": 0, "sim_s": 40.0,
            "path_length_m": 61.0, "final_error_m": 4.0, "min_clearance_m": 9.0, **kw}


def _section(real: dict) -> str:
    return "\n".join(closed_loop.real_section(real))


def test_no_sitl_is_a_note_not_a_failure(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    real = closed_loop._real_part([SC], load_config(), [_mock_row()], None, "improved", 0, None)
    assert real["cases"] == [] and ENV_VAR in real["missing"]
    assert "Not measured: the real ArduPilot SITL was not found" in _section(real)
    real = closed_loop._real_part([SC], load_config(), [], tmp_path, "improved", 0, None)
    assert str(tmp_path) in real["missing"]


def test_each_real_row_has_the_mock_beside_it_and_a_failure_is_shown(monkeypatch, tmp_path):
    launcher = tmp_path / "start-boat"
    launcher.write_text("#!/bin/sh\n")
    launcher.chmod(0o755)
    other = parse_scenario({"name": "other", "start": [0, 0], "goal": [0, 50],
                            "obstacles": []})
    flown = []

    def fake_fly(sc, config, start_boat, **kw):
        flown.append((sc.name, start_boat, config.service.connect_timeout_s))
        if sc.name == "other":
            raise LinkError("tcp:127.0.0.1:6760: closed")
        track = np.array([[0.0, 0.0], [30.0, 0.0], [57.0, 0.0]])
        return LoopResult("short", 20.0, "reached", True, track, 0, 52.0, 3.0, (), (), 10)

    monkeypatch.setattr(closed_loop, "fly_real", fake_fly)
    real = closed_loop._real_part([SC, other], load_config(), [_mock_row()], tmp_path,
                                  "improved", 0, None)
    assert [f[:2] for f in flown] == [("short", launcher), ("other", launcher)]
    ok, failed = real["cases"]
    assert ok["mock"]["sim_s"] == 40.0 and ok["sim_s"] == 52.0 and ok["reached"]
    assert failed["error"] == "tcp:127.0.0.1:6760: closed" and failed["mock"] is None
    assert real["connect_timeout_s"] >= 120.0  # the boot takes ~45 s of sim time
    text = _section(real)
    assert ("| `short` | yes / yes | 0 / 0 | 9.0 m / – | 40 s / 52 s | 61 m / 57 m | "
            "4.0 m / 3.0 m |  |") in text
    assert "| `other` | – / failed: tcp:127.0.0.1:6760: closed |" in text
    assert closed_loop.real_section(None) == []  # results saved before: no table


@pytest.mark.sitl
@pytest.mark.timeout(300)
def test_fly_real_flies_a_short_leg_on_the_real_autopilot(sitl_dir):
    res = closed_loop.fly_real(SC, load_config(), sitl_dir, speedup=25, timeout_s=240)
    assert res.outcome == "reached" and res.hull_contacts == 0
    assert np.hypot(*(res.track[0] - SC.start)) < 1.0
    # The service stops within goal_tolerance_m (5 m) of the goal in the EKF's frame, whose
    # origin lies where GPS first fixed: up to ~6 m from SIMSTATE's home after the boot's
    # drift (10.9 m off in one CI run), so the truth ends 5-11 m off and is not always
    # "reached" (tolerance + 1 m).
    closest = float(np.hypot(*(res.track - SC.goal).T).min())
    assert np.hypot(*(res.track[-1] - SC.goal)) < 12.0 and res.reached == (closest <= 6.0)
    assert res.sim_s > 40.0  # the boot is in it: Rover arms in GUIDED ~45 s in
    assert res.plan_ms and res.setpoints_sent > 0
