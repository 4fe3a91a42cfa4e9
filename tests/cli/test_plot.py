"""``usv-guidance plot LOG``: a flown run read back from its event log and tlog, and drawn."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from usv_guidance.cli import main
from usv_guidance.cli.figures import split_by_mode, time_in_modes
from usv_guidance.cli.plot import load_flight, modes_along, track_from_events
from usv_guidance.geo import ned_to_latlon
from usv_guidance.guidance.events import EventLog
from usv_guidance.mavlink.codec import MavlinkCodec
from usv_guidance.mavlink.tlog import TlogWriter

DATA = Path(__file__).parents[2] / "usv_guidance/data/scenarios"
LAT0, LON0 = -35.363262, 149.165237
TRACK = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [20.0, 20.0]])


def _records(shapes: list | None = None) -> list[dict]:
    base = {"lat": LAT0, "lon": LON0, "mode": "GUIDED"}
    return [
        {"type": "connected", "time_boot_s": 0.0, "position_ned": [0.0, 0.0], **base},
        {"type": "mission_start", "time_boot_s": 1.0, "position_ned": [0.0, 0.0], **base,
         "mission": "demo", "goals": [[30.0, 30.0]], "obstacles": 1,
         **({} if shapes is None else {"obstacle_shapes": shapes})},
        {"type": "escape", "time_boot_s": 2.0, "position_ned": [0.0, 10.0], **base,
         "kind": "trap_detected", "position": [0.0, 10.0], "virtual_target": [5.0, 15.0],
         "cause": "limit_cycle"},
        {"type": "escape", "time_boot_s": 3.0, "position_ned": [10.0, 10.0], **base,
         "kind": "escape_ended", "position": [10.0, 10.0], "virtual_target": [5.0, 15.0]},
        {"type": "stop", "time_boot_s": 4.0, "position_ned": [20.0, 20.0], **base,
         "outcome": "reached"},
    ]


def _write_run(d: Path, *, local: bool = True, shapes: list | None = None) -> Path:
    """A run's two files: events, and a tlog of LOCAL_POSITION_NED or GLOBAL_POSITION_INT."""
    with EventLog.create(d / "run.events.jsonl") as log:
        for r in _records(shapes):
            log.write(r)
    codec = MavlinkCodec(1, 1)
    with TlogWriter.create(d / "run.tlog") as tlog:
        for k, (n, e) in enumerate(TRACK):
            if local:
                msg = codec.mav.local_position_ned_encode(1000 * k, n, e, 0, 0, 0, 0)
            else:
                lat, lon = ned_to_latlon(n, e, LAT0, LON0)
                msg = codec.mav.global_position_int_encode(
                    1000 * k, round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0, 9000 + k)
            tlog.write(codec.encode(msg))
            # Our own outgoing setpoint is in the tlog too: it must not become a track point.
            tlog.write(codec.encode(codec.mav.set_position_target_local_ned_encode(
                0, 1, 1, 1, 0, 99.0, 99.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)))
    return d / "run.events.jsonl"


def test_track_comes_from_the_tlog_beside_the_events(tmp_path: Path) -> None:
    ev = _write_run(tmp_path)
    f = load_flight(ev, tmp_path / "run.tlog")
    assert f.track_source == "tlog"
    np.testing.assert_allclose(f.track, TRACK, atol=1e-4)
    np.testing.assert_allclose(f.t, [0.0, 1.0, 2.0, 3.0])
    assert f.name == "demo" and f.outcome == "reached"
    np.testing.assert_allclose(f.goals, [[30.0, 30.0]])
    np.testing.assert_allclose(f.traps, [[0.0, 10.0]])
    np.testing.assert_allclose(f.virtual_targets, [[5.0, 15.0]])
    assert f.causes == ("limit_cycle",)


def test_global_positions_are_placed_in_the_local_frame(tmp_path: Path) -> None:
    ev = _write_run(tmp_path, local=False)
    f = load_flight(ev, tmp_path / "run.tlog")
    np.testing.assert_allclose(f.track, TRACK, atol=0.05)  # 1e-7 deg ~ 1 cm
    np.testing.assert_allclose(f.heading_deg, [90.0, 90.01, 90.02, 90.03])


def test_without_a_tlog_the_track_is_the_event_positions(tmp_path: Path) -> None:
    ev = _write_run(tmp_path)
    f = load_flight(ev, None)
    assert f.track_source == "events"
    np.testing.assert_allclose(f.track, TRACK)  # the repeated start is dropped
    track, t = track_from_events(_records())
    np.testing.assert_allclose(t, [0.0, 2.0, 3.0, 4.0])


def test_obstacles_come_from_the_mission_start_record(tmp_path: Path) -> None:
    shapes = [{"center": [5.0, 5.0], "radius": 2.0},
              {"polygon": [[12.0, 0.0], [14.0, 0.0], [14.0, 3.0]]}]
    f = load_flight(_write_run(tmp_path, shapes=shapes), None)
    assert f.obstacles.n_circles == 1 and f.obstacles.n_polygons == 1
    assert len(load_flight(_write_run(tmp_path / "b"), None).obstacles) == 0


@pytest.mark.parametrize("log_name", ["run.events.jsonl", "run.tlog"])
def test_plot_command_writes_a_png_from_either_file(tmp_path: Path, log_name: str,
                                                    capsys) -> None:
    _write_run(tmp_path)
    out = tmp_path / "out.png"
    assert main(["plot", str(tmp_path / log_name), "--scenario", str(DATA / "u_trap.yaml"),
                 "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "4 track points (tlog), 1 traps" in capsys.readouterr().out


def test_plot_default_output_is_beside_the_log(tmp_path: Path) -> None:
    ev = _write_run(tmp_path)
    (tmp_path / "run.tlog").unlink()
    assert main(["plot", str(ev)]) == 0
    assert (tmp_path / "run.png").read_bytes()[:4] == b"\x89PNG"


def test_bad_logs_are_one_line_exit_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "x.events.jsonl"
    bad.write_text("not json\n")
    notlog = tmp_path / "y.events.jsonl"
    notlog.write_text(json.dumps({"hello": 1}) + "\n")
    nopos = tmp_path / "n.events.jsonl"
    nopos.write_text(json.dumps({"type": "connected", "position_ned": None}) + "\n")
    empty_tlog = tmp_path / "z.tlog"
    empty_tlog.write_bytes(b"\0" * 40)
    for argv, where in (([str(tmp_path / "missing.jsonl")], "missing.jsonl: no such file"),
                        ([str(bad)], "x.events.jsonl: not an event log"),
                        ([str(notlog)], "y.events.jsonl: type: not an event log"),
                        ([str(nopos)], "n.events.jsonl: position_ned: no positions"),
                        ([str(empty_tlog)], "z.tlog: not a tlog with positions")):
        assert main(["plot", *argv, "-o", str(tmp_path / "o.png")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and where in err, err
    assert not (tmp_path / "o.png").exists()


@pytest.mark.slow
def test_plot_of_a_real_replay(tmp_path: Path, capsys) -> None:
    assert main(["replay", str(DATA / "goal_beside_obstacle.yaml"), "--log-dir",
                 str(tmp_path)]) == 0
    (ev,) = tmp_path.glob("*.events.jsonl")
    f = load_flight(ev, ev.with_name(ev.name.replace(".events.jsonl", ".tlog")))
    assert f.track_source == "tlog" and len(f.track) > 100 and len(f.obstacles) > 0
    assert np.hypot(*(f.track[-1] - f.goals[-1])) < 10.0
    assert main(["plot", str(ev), "-o", str(tmp_path / "p.png")]) == 0


# ---------------------------------------------------------------------- AUTO and GUIDED apart
def test_track_splits_where_the_mode_class_changes() -> None:
    track = np.arange(12, dtype=float).reshape(6, 2)
    modes = ["AUTO", "AUTO", "GUIDED", "GUIDED", "HOLD", "AUTO"]
    parts = split_by_mode(track, modes)
    assert [c for c, _ in parts] == ["AUTO", "GUIDED", "other", "AUTO"]
    # each stretch ends on the next one's first point: the line is unbroken
    np.testing.assert_array_equal(parts[0][1], track[0:3])
    np.testing.assert_array_equal(parts[1][1], track[2:5])
    np.testing.assert_array_equal(parts[2][1], track[4:6])
    np.testing.assert_array_equal(parts[3][1], track[5:6])
    assert sum(len(p) for _, p in parts) == len(track) + len(parts) - 1


def test_a_track_without_modes_is_one_stretch_and_a_mismatch_is_refused() -> None:
    assert [c for c, _ in split_by_mode(TRACK, [])] == ["other"]
    with pytest.raises(ValueError):
        split_by_mode(TRACK, ["AUTO"])


def test_time_in_modes_counts_each_interval_for_the_mode_at_its_start() -> None:
    t = np.array([0.0, 1.0, 3.0, 6.0, 10.0])
    got = time_in_modes(t, ["AUTO", "GUIDED", "GUIDED", "MANUAL", "AUTO"])
    assert got == {"AUTO": 1.0, "GUIDED": 5.0, "other": 4.0}


def test_modes_along_follow_the_mode_change_records() -> None:
    records = [{"type": "mode_change", "time_boot_s": 2.0, "to": "AUTO"},
               {"type": "mode_change", "time_boot_s": 5.0, "to": "GUIDED"},
               {"type": "stop", "time_boot_s": 9.0}]
    assert modes_along(np.array([0.0, 2.0, 4.9, 5.0, 8.0]), records) == [
        "AUTO", "AUTO", "AUTO", "GUIDED", "GUIDED"]
    assert modes_along(np.array([1.0]), records[2:]) == []


def test_an_assist_flights_plot_states_its_time_in_auto_and_guided(tmp_path: Path,
                                                                    capsys) -> None:
    import asyncio

    from usv_guidance.api.assist_flight import MISSIONS, fly_assist

    f = asyncio.run(fly_assist(MISSIONS[2], log_dir=tmp_path))
    log = next(tmp_path.glob("*.events.jsonl"))
    flight = load_flight(log, log.with_name(log.name.replace(".events.jsonl", ".tlog")))
    assert set(flight.modes) >= {"AUTO", "GUIDED"}
    assert len(flight.takeovers) == f.takeovers and len(flight.handbacks) == f.handbacks
    times = flight.mode_times()
    guided_share = times["GUIDED"] / (times["AUTO"] + times["GUIDED"])
    assert guided_share == pytest.approx(f.guided_share, abs=0.05)
    assert main(["plot", str(log), "-o", str(tmp_path / "a.png")]) == 0
    out = capsys.readouterr().out.strip().splitlines()[-1]
    assert f"AUTO {times['AUTO']:.0f} s, GUIDED {times['GUIDED']:.0f} s" in out
    assert (tmp_path / "a.png").stat().st_size > 10_000
