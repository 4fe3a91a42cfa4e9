"""``usv-guidance replay --autopilot real``: the scenario flown on ArduPilot's real Rover SITL,
judged on the simulator's own state (SIMSTATE), and its bad input.

The real flight (marked ``sitl``) runs the command as a user would, with the fixture's
``start-boat`` given by ``--sitl`` and no wait before the service starts; its config only gives
the service long enough to get through the boot (a just-booted Rover arms in GUIDED ~45 s of sim
time in).
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usv_guidance.api import replay
from usv_guidance.api.ardupilot import ENV_VAR
from usv_guidance.api.simstate import TRUTH_INTERVAL_US
from usv_guidance.errors import ConfigError
from usv_guidance.geo import latlon_to_ned
from usv_guidance.mavlink.codec import MavlinkCodec
from usv_guidance.mavlink.tlog import read_tlog
from usv_guidance.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
COLLINEAR = SCENARIOS / "collinear.yaml"
BOOT_CONFIG = "service:\n  connect_timeout_s: 120.0\n"


def _cli(*argv: str, cwd: Path, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != ENV_VAR}
    return subprocess.run([sys.executable, "-m", "usv_guidance.cli", *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _refused(proc: subprocess.CompletedProcess[str], key: str, cwd: Path) -> str:
    """Exit 2, one line on stderr naming ``key``, nothing on stdout, nothing written."""
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], proc.stderr
    assert proc.stdout == ""
    assert list(cwd.iterdir()) == []
    return lines[0]


@pytest.mark.parametrize(("argv", "key", "says"), [
    (["--autopilot", "real"], "--sitl", ENV_VAR),  # neither --sitl nor the variable
    (["--autopilot", "real", "--sitl", "/nonexistent/ardupilot"], "--sitl", "/nonexistent"),
    (["--sitl", "/nonexistent/ardupilot"], "--sitl", "only with --autopilot real"),
    (["--autopilot", "real", "--sitl", "/nonexistent", "--speedup", "0"], "--speedup", "(0, 1000]"),
    (["--autopilot", "real", "--sitl", "/nonexistent", "--speedup", "2000"], "--speedup", "2000"),
])
def test_replay_real_refuses_bad_input_before_starting_anything(tmp_path, argv, key, says):
    line = _refused(_cli("replay", str(COLLINEAR), *argv, cwd=tmp_path), key, tmp_path)
    assert says in line


def test_replay_autopilot_must_be_mock_or_real(tmp_path):
    proc = _cli("replay", str(COLLINEAR), "--autopilot", "px4", cwd=tmp_path)
    assert proc.returncode == 2 and "--autopilot" in proc.stderr and "'real'" in proc.stderr


def test_help_names_the_variable_not_a_folder(tmp_path):
    text = _cli("replay", "--help", cwd=tmp_path).stdout
    assert "--autopilot {mock,real}" in text and ENV_VAR in text
    assert "shared" not in text


def test_bench_refuses_a_sitl_path_without_start_boat(tmp_path):
    proc = _cli("bench", "--suite", "closed-loop", "--sitl", str(tmp_path / "nowhere"),
                "--out", str(tmp_path / "out" / "b.md"), cwd=tmp_path)
    _refused(proc, "--sitl", tmp_path)


def test_api_replay_checks_autopilot_and_sitl_before_flying():
    with pytest.raises(ConfigError) as err:
        asyncio.run(replay(COLLINEAR, autopilot="px4"))
    assert err.value.key == "autopilot"
    with pytest.raises(ConfigError) as err:
        asyncio.run(replay(COLLINEAR, sitl="/somewhere"))  # the mock needs no SITL
    assert err.value.key == "sitl"


def test_real_replay_says_a_scenarios_vessels_are_not_flown(tmp_path, caplog):
    """Real SITL cannot put a scenario's traffic on the water: said before it is started."""
    from usv_guidance.api.ardupilot import ArduPilotSitlError

    with caplog.at_level("WARNING", logger="usv_guidance.api.replay"), \
            pytest.raises(ArduPilotSitlError):
        asyncio.run(replay(SCENARIOS / "head_on_and_crossing.yaml", autopilot="real",
                           sitl=tmp_path / "none"))
    assert "2 vessels are not flown on the real SITL" in caplog.text
    caplog.clear()
    with pytest.raises(ArduPilotSitlError):
        asyncio.run(replay(COLLINEAR, autopilot="real", sitl=tmp_path / "none"))
    assert "vessels" not in caplog.text


def _autopilot_track(tlog: Path, origin) -> np.ndarray:
    """(t, n, e) of the autopilot's own estimate (GLOBAL_POSITION_INT) on the service's link."""
    codec, rows = MavlinkCodec(255, 190), []
    for _, pkt in read_tlog(tlog):
        for m in codec.receive_data(pkt):
            if m.get_type() == "GLOBAL_POSITION_INT" and (m.lat, m.lon) != (0, 0):
                n, e = latlon_to_ned(m.lat / 1e7, m.lon / 1e7, origin.lat, origin.lon)
                rows.append((m.time_boot_ms / 1e3, float(n), float(e)))
    return np.array(rows)


@pytest.mark.sitl
@pytest.mark.timeout(600)
def test_collinear_on_the_real_autopilot_judged_on_simstate(tmp_path, sitl_dir):
    sc = load_scenario(COLLINEAR)
    config = tmp_path / "boot.yaml"
    config.write_text(BOOT_CONFIG)
    out = tmp_path / "run.json"
    proc = subprocess.run(
        [sys.executable, "-m", "usv_guidance.cli", "replay", str(COLLINEAR), "--autopilot",
         "real", "--sitl", str(sitl_dir), "--speedup", "25", "--config", str(config),
         "--log-dir", str(tmp_path / "logs"), "--json", str(out)],
        capture_output=True, text=True, timeout=540)
    summary = proc.stdout.strip().splitlines()[-1]
    assert re.match(r"collinear: improved over MAVLink \(pymavlink\) (reached|did NOT reach) the "
                    r"goal \(1/1 legs, service: reached\), truth path \d+\.\d m, final error "
                    r"\d+\.\d\d m, 0 collisions, \d+ traps, \d+ escapes", summary), proc.stderr
    r = json.loads(out.read_text())
    assert proc.returncode == (0 if r["reached"] else 1)
    assert (r["autopilot"], r["speedup"], r["service_outcome"]) == ("real", 25.0, "reached")
    assert r["collisions"] == 0 and r["collision_events"] == []
    path = np.array(r["path"])
    # The truth is SIMSTATE at its requested 20 Hz of sim time (the service's link streams
    # positions at 10 Hz), from where SITL booted, the scenario's start, to the goal. A SITL
    # short of CPU sends fewer (85 % of them in a full run beside other work), never more.
    expected = r["sim_s"] * 1e6 / TRUTH_INTERVAL_US
    assert 0.7 * expected < len(path) < 1.15 * expected
    assert np.hypot(*(path[0] - sc.start)) < 1.0
    assert r["final_error"] == pytest.approx(float(np.hypot(*(path[-1] - sc.goal))))
    assert r["final_error"] < 10.0
    assert r["path_length"] > float(np.hypot(*(sc.goal - sc.start)))
    assert sc.obstacles.clearance(path).min() > 1.0  # the mock's hull radius
    # It is the simulator's state, not the autopilot's estimate, but the two agree closely:
    # every truth point is within 3 m of the estimate's track.
    est = _autopilot_track(Path(r["log"]["tlog"]), sc.origin)
    assert len(est) > 100
    gap = np.hypot(*(path[::50, None, :] - est[None, :, 1:]).transpose(2, 0, 1)).min(axis=1)
    assert gap.max() < 3.0
    assert r["legs_reached"] == 1 and r["escapes"] >= 1
    mock = asyncio.run(replay(COLLINEAR, config))  # the same report, key for key
    assert set(r) == set(mock) and mock["autopilot"] == "mock"
