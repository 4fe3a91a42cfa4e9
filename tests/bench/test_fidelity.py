"""The mock-against-real harness: its metrics, the calibrated mock's manoeuvres, and (marked
``sitl``) the calibrated agreement with ArduPilot's own Rover motorboat SITL."""

from __future__ import annotations

import numpy as np
import pytest

from usv_guidance.bench import fidelity as f
from usv_guidance.bench.fidelity_flights import _restamp
from usv_guidance.scenario import DEFAULT_ORIGIN


def line(speed: float, t_end: float, offset_e: float = 0.0) -> f.Track:
    t = np.arange(0.0, t_end, 0.1)
    return f.Track(t, np.column_stack([speed * t, np.full_like(t, offset_e)]))


def test_track_differences_by_time_and_by_arc():
    a, b = line(2.0, 30.0), line(2.0, 30.0, offset_e=1.5)
    assert f.by_time(a, b) == pytest.approx(1.5)
    assert f.by_arc(a, b) == pytest.approx(1.5)
    slow = line(1.8, 30.0)
    assert f.by_arc(a, slow) == pytest.approx(0.0, abs=1e-9)  # same path, other pace
    assert f.by_time(a, slow) > 2.0


def test_compare_judges_the_end_condition_on_each_track():
    fast, slow = line(2.0, 40.0), line(1.9, 40.0)
    row = f.compare("speed_step", fast, slow)  # north >= 40 m
    assert row["mock_s"] == pytest.approx(20.0, abs=0.11)
    assert row["real_s"] == pytest.approx(40.0 / 1.9, abs=0.11)
    assert row["diff_pct"] == pytest.approx(-5.0, abs=0.7)


def test_simstate_stamps_are_refitted_to_their_fixed_interval():
    stamps = np.array([0.0, 0.1, 0.1, 0.3, 0.4, 0.4, 0.6, 0.7])  # jittered, 0.1 s apart
    a = np.column_stack([stamps, np.zeros(8), np.zeros(8)])
    assert np.diff(_restamp(a)[:, 0]) == pytest.approx(np.full(7, 0.1), abs=0.01)


def test_calibrated_mock_overshoots_a_speed_step_and_takes_a_goto_at_real_pace():
    step = f.fly_mock(f.MANOEUVRES["speed_step"])
    _, v = step.speed()
    assert 2.1 < v.max() < 2.35  # real SITL: 2.2 m/s, 2.2 s after the step
    assert v[-5:] == pytest.approx(2.0, abs=0.03)
    goto = f.fly_mock(f.MANOEUVRES["goto_100"])
    assert f.end_time(goto, f.MANOEUVRES["goto_100"].done) == pytest.approx(51.0, rel=0.03)


@pytest.mark.sitl
@pytest.mark.timeout(300)
@pytest.mark.parametrize("name", ["speed_step", "astern", "goto_100_tide_1"])
def test_mock_agrees_with_real_sitl(name, real_sitl):
    """Loose bounds (5 %, 3 m) so a loaded machine does not flake; docs/fidelity.md has the
    figures (within 3 % and 2 m)."""
    m = f.MANOEUVRES[name]
    speedup = 25.0
    sitl = real_sitl(speedup=speedup, home=(DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon,
                                            DEFAULT_ORIGIN.alt, 0.0))
    real = f.fly_url(sitl.url, m, speedup)
    row = f.compare(name, f.fly_mock(m), real)
    assert row["real_s"] is not None and row["mock_s"] is not None
    assert abs(row["diff_pct"]) < 5.0
    assert row["rms_time_m"] < 3.0


def test_cli_fidelity_runs_alone_and_names_a_missing_sitl(tmp_path, capsys):
    from usv_guidance.cli import main

    assert main(["bench", "--suite", "fidelity", "quality"]) == 2
    assert "--suite" in capsys.readouterr().err
    assert main(["bench", "--suite", "fidelity", "--sitl", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "start-boat" in err[0]


def test_mock_flown_by_the_real_runs_setpoints_keeps_to_the_real_track():
    """The water's test of the whole mission, against the real run saved in docs/fidelity/
    (``u_trap_open``): a change to the mock's boat or GUIDED law shows here."""
    import json

    saved = json.loads((f._REPO / "docs" / "fidelity" / "results.json").read_text())
    mock = f.fly_mock_open(f.MISSION, saved["setpoints"][f.MISSION])
    row = f.compare(f.OPEN, mock, f.Track.from_json(saved["real"][f.MISSION]))
    assert row["judged_by"] == "time"
    assert abs(row["diff_pct"]) <= 3.0 and row["rms_time_m"] <= 2.0


@pytest.mark.parametrize("name", ["goto_100_tide", "goto_100_tide_1", "turn_90_tide"])
def test_mock_in_a_tide_keeps_to_the_real_track(name):
    """SIM_TIDE set over MAVLink on the mock, against the real SITL's track in the same tide
    saved in docs/fidelity/ (the mock whose speed loop ran through the water missed by
    9-113 %; a mock without SIM_TIDE refuses the parameter and the flight times out)."""
    import json

    saved = json.loads((f._REPO / "docs" / "fidelity" / "results.json").read_text())
    m = f.MANOEUVRES[name]
    row = f.compare(name, f.fly_mock(m), f.Track.from_json(saved["real"][name]))
    assert row["mock_s"] is not None
    assert abs(row["diff_pct"]) <= 3.0 and row["rms_time_m"] <= 2.5
