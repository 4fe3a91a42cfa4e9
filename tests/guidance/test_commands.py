"""The run / mission start / replay commands: bad input, signals, and the real CLI path."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from usv_guidance.cli import main
from usv_guidance.guidance.events import read_events
from usv_guidance.mavlink.endpoint import free_udp_port

from .conftest import SCENARIOS, wait_for_record

GOOD = str(SCENARIOS / "collinear.yaml")


@pytest.mark.parametrize("argv", [
    ["run", "--connect", "bogus:1.2.3.4:5"],
    ["run", "--connect", "udpin:0.0.0.0:99999"],
    ["run", "--connect", "udpin:127.0.0.1:14551", "--mission", "missing.yaml"],
    ["mission", "start", "missing.yaml", "--connect", "udpin:127.0.0.1:14551"],
    ["mission", "start", GOOD, "--connect", "tcp:127.0.0.1"],
    ["replay", "missing.yaml"],
    ["replay", GOOD, "--speedup", "-1"],
    ["replay", GOOD, "--config", "missing.yaml"],
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, argv) -> None:
    logs = tmp_path / "logs"
    assert main([*argv, "--log-dir", str(logs)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error:" in err and "Traceback" not in err
    assert not logs.exists()


def test_run_with_nothing_to_fly_is_bad_input(tmp_path, capsys) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("service:\n  start_on_guided: false\n")
    argv = ["run", "--config", str(cfg), "--connect", "udpin:127.0.0.1:14551", "--log-dir",
            str(tmp_path / "logs")]
    assert main(argv) == 2
    assert "service.start_on_guided" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


def test_bad_config_value_names_file_and_key(tmp_path, capsys) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("service:\n  setpoint_rate_hz: -3\n")
    assert main(["replay", GOOD, "--config", str(cfg), "--log-dir", str(tmp_path / "l")]) == 2
    err = capsys.readouterr().err
    assert "c.yaml" in err and "service.setpoint_rate_hz" in err


def test_replay_cli_writes_the_truth_report_and_exits_0(tmp_path, capsys) -> None:
    out, ev = tmp_path / "r.json", tmp_path / "e.jsonl"
    short = tmp_path / "short.yaml"
    short.write_text("name: short\nstart: [0, 0]\ngoal: [60, 10]\n"
                     "obstacles:\n  - {center: [30, 5], radius: 6}\n")
    rc = main(["replay", str(short), "--json", str(out), "--events", str(ev),
               "--log-dir", str(tmp_path / "logs")])
    printed = capsys.readouterr().out
    assert rc == 0 and "reached the goal" in printed
    r = json.loads(out.read_text())
    for key in ("reached", "collisions", "path", "path_length", "escapes", "events",
                "duration_s", "setpoints_sent"):
        assert key in r
    assert r["reached"] and r["collisions"] == 0 and r["path_length"] > 55
    assert [json.loads(line) for line in ev.read_text().splitlines()] == r["events"]
    assert len(list((tmp_path / "logs").glob("*.tlog"))) == 1


def _spawn(args: list[str], **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "usv_guidance.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_sigterm_stops_run_cleanly_with_hold_and_a_complete_log(tmp_path) -> None:
    """``run`` beside ``sim`` (two processes, UDP loopback): SIGTERM mid-mission -> HOLD,
    the log closed with a stop record, the tlog whole, exit 0."""
    port, gcs_port = free_udp_port(), free_udp_port()
    mission = tmp_path / "m.yaml"
    mission.write_text("name: far\nstart: [0, 0]\ngoal: [2000, 0]\n")
    logs = tmp_path / "logs"
    sim = _spawn(["sim", str(mission), "--master", f"udpout:127.0.0.1:{port}",
                  "--out", f"udpin:127.0.0.1:{gcs_port}", "--speedup", "5",
                  "--duration", "300"])
    run = None
    try:
        run = _spawn(["run", "--connect", f"udpin:127.0.0.1:{port}", "--mission", str(mission),
                      "--log-dir", str(logs)])
        _operator_arms_and_selects_guided(gcs_port)
        events = wait_for_record(logs, "mission_start", timeout_s=60)
        assert events is not None, "no mission_start within 60 s"
        wait_for_record(logs, "leg_reached", timeout_s=3)  # not expected: keep flying a bit
        run.send_signal(signal.SIGTERM)
        out, err = run.communicate(timeout=30)
        assert run.returncode == 0, err
        records = read_events(events)
        kinds = [e["type"] for e in records]
        assert "exit_action" in kinds and records[kinds.index("exit_action")]["action"] == "HOLD"
        assert records[-1]["type"] == "stop" and records[-1]["outcome"] == "stopped"
        assert records[-1]["reason"] == "SIGTERM"
        tlog = events.with_name(events.name.replace(".events.jsonl", ".tlog"))
        from usv_guidance.mavlink.tlog import read_tlog

        assert sum(8 + len(p) for _, p in read_tlog(tlog)) == tlog.stat().st_size
    finally:
        for p in (run, sim):
            if p is not None and p.poll() is None:
                p.kill()
            if p is not None:
                p.communicate(timeout=10)


def _operator_arms_and_selects_guided(port: int) -> None:
    """A GCS (sysid 255) on the sim's second link: force-arm, then GUIDED; bounded waits."""
    import socket

    from usv_guidance.mavlink.codec import MavlinkCodec

    gcs = MavlinkCodec(255, 190)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(0.2)
        deadline = time.monotonic() + 30
        commands = [(400, 1, 2989), (176, 1, 15)]  # ARM (forced), DO_SET_MODE GUIDED
        while commands and time.monotonic() < deadline:
            cmd, p1, p2 = commands[0]
            sock.sendto(gcs.encode(gcs.mav.heartbeat_encode(6, 8, 0, 0, 4)), ("127.0.0.1", port))
            sock.sendto(gcs.encode(gcs.mav.command_long_encode(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0,
                                                               0)), ("127.0.0.1", port))
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            acks = [m for m in gcs.receive_data(data) if m.get_type() == "COMMAND_ACK"]
            if any(m.command == cmd and m.result == 0 for m in acks):
                commands.pop(0)
        assert not commands, f"the mock did not accept {commands}"


def test_a_link_that_cannot_open_is_exit_1_and_leaves_no_logs(tmp_path, capsys) -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        rc = main(["run", "--connect", f"udpin:127.0.0.1:{port}", "--log-dir",
                   str(tmp_path / "logs")])
    assert rc == 1 and "cannot open" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()
