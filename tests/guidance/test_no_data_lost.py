"""No data lost: the event log and the tlog survive SIGKILL up to the last complete record.

A child process writes event lines and tlog packets as fast as it can and reports, on a pipe,
how many it has finished after each one; the test kills it with SIGKILL at some point and checks
that every record the child reported finished is in the files, complete and readable (by our
readers and by pymavlink's own .tlog reader), and that at most one torn record follows.
Then: log names are per run, never reused, and never overwrite an existing file.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from usv_guidance.guidance.events import EventLog, new_run_paths, read_events
from usv_guidance.mavlink.endpoint import free_udp_port
from usv_guidance.mavlink.tlog import TlogWriter, read_tlog

from .conftest import wait_for_record

_WRITER = textwrap.dedent(
    """
    import sys
    from usv_guidance.guidance.events import EventLog
    from usv_guidance.mavlink.codec import MavlinkCodec
    from usv_guidance.mavlink.tlog import TlogWriter

    events = EventLog.create(sys.argv[1])
    tlog = TlogWriter.create(sys.argv[2])
    codec = MavlinkCodec(1, 191)
    i = 0
    while True:
        # a variable-size record, so a kill can land anywhere in one
        events.write({"type": "tick", "i": i, "pad": "x" * (i % 97)})
        text = ("s%d" % i).encode()[:50]
        tlog.write(codec.encode(codec.mav.statustext_encode(6, text)))
        sys.stdout.write("%d\\n" % i)
        sys.stdout.flush()
        i += 1
    """
)


def _kill_after(tmp_path: Path, records: int) -> tuple[int, Path, Path]:
    """Run the writer until it reports ``records`` records, SIGKILL it; the last reported."""
    events, tlog = tmp_path / "run.events.jsonl", tmp_path / "run.tlog"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(events), str(tlog)],
        stdout=subprocess.PIPE,
        text=True,
        bufsize=1,
    )
    last = -1
    deadline = time.monotonic() + 60
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            last = int(line)
            if last >= records or time.monotonic() > deadline:
                break
        proc.send_signal(signal.SIGKILL)  # mid-write of record last+1, most likely
        proc.wait(timeout=10)
        # drain what it reported before dying: those records are finished too
        for line in proc.stdout:
            last = int(line)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    return last, events, tlog


@pytest.mark.parametrize("records", [0, 37, 2000])
def test_sigkill_keeps_every_complete_record(tmp_path: Path, records: int) -> None:
    last, events, tlog = _kill_after(tmp_path, records)
    assert last >= records
    lines = read_events(events)
    # every reported record is there, in order; at most the one being written beyond it
    assert [r["i"] for r in lines[: last + 1]] == list(range(last + 1))
    assert len(lines) in (last + 1, last + 2)
    raw = events.read_bytes()
    assert raw.count(b"\n") == len(lines)  # a torn tail, if any, is a prefix of a line
    packets = list(read_tlog(tlog))
    assert len(packets) in (last + 1, last + 2)
    assert all(p[0] > 0 for p in packets)
    # pymavlink's own reader (as MAVExplorer and mavlogdump use) agrees
    mlog = mavutil.mavlogfile(str(tlog))
    texts = []
    while (m := mlog.recv_match(type="STATUSTEXT")) is not None:
        texts.append(m.text)
    mlog.close()
    assert texts[: last + 1] == [f"s{i}" for i in range(last + 1)]


def test_logs_never_overwrite(tmp_path: Path) -> None:
    first = new_run_paths(tmp_path, "u_trap")
    EventLog.create(first.events).close()
    second = new_run_paths(tmp_path, "u_trap")
    assert second.events != first.events and second.tlog != first.tlog
    TlogWriter.create(second.tlog).close()
    third = new_run_paths(tmp_path, "u_trap")
    assert len({first.events, second.events, third.events}) == 3
    first.events.write_text('{"keep": true}\n')
    with pytest.raises(FileExistsError):
        EventLog.create(first.events)
    with pytest.raises(FileExistsError):
        TlogWriter.create(second.tlog)
    assert first.events.read_text() == '{"keep": true}\n'
    # a run's name cannot climb out of the log folder
    odd = new_run_paths(tmp_path, "../../etc/passwd")
    assert odd.events.parent == tmp_path and odd.tlog.parent == tmp_path
    assert os.sep not in odd.events.name


# ------------------------------------------------------------------------------ the commands
def _cli(*argv: str, **kw: object) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "usv_guidance.cli", *argv],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        **kw,  # type: ignore[arg-type]
    )


def _wait_for_files(log_dir: Path, n: int, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(list(log_dir.iterdir())) < n and time.monotonic() < deadline:
        time.sleep(0.1)


def _tlog_tail(path: Path) -> int:
    """Bytes after the last complete record (0: nothing torn)."""
    used = sum(8 + len(pkt) for _, pkt in read_tlog(path))
    return path.stat().st_size - used


def _mission_in_flight(tmp_path: Path, log_dir: Path) -> tuple[subprocess.Popen, subprocess.Popen]:
    from usv_guidance.testing.fault_flight import SHORT

    mission = tmp_path / "short.yaml"
    mission.write_text(json.dumps(SHORT))  # JSON is YAML
    port = free_udp_port()
    mock = _cli(
        "sim",
        str(mission),
        "--master",
        f"udpin:127.0.0.1:{port}",
        "--out",
        f"udpout:127.0.0.1:{free_udp_port()}",
        "--speedup",
        "5",
    )
    svc = _cli(
        "mission",
        "start",
        str(mission),
        "--connect",
        f"udpout:127.0.0.1:{port}",
        "--arm",
        "--set-guided",
        "--log-dir",
        str(log_dir),
    )
    return mock, svc


def _stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)
        if p.stderr is not None:
            p.stderr.close()


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_service_logs_survive_a_signal_mid_mission(tmp_path: Path, sig: signal.Signals) -> None:
    log_dir = tmp_path / "logs"
    mock, svc = _mission_in_flight(tmp_path, log_dir)
    try:
        events = wait_for_record(log_dir, "mission_start")
        assert events is not None, f"no mission_start in {list(log_dir.iterdir())}"
        time.sleep(1.0)  # a few seconds of sim time with setpoints and telemetry
        svc.send_signal(sig)
        code = svc.wait(timeout=20)
    finally:
        _stop(svc, mock)
    tlog = events.with_name(events.name.replace(".events.jsonl", ".tlog"))
    lines = read_events(events)
    raw = events.read_bytes()
    packets = list(read_tlog(tlog))
    assert len(packets) > 50
    if sig == signal.SIGTERM:  # a clean stop: the record is whole and says so
        assert code == 1  # `mission start` documents 1 for "stopped by a signal" (run: 0)
        assert raw.endswith(b"\n") and raw.count(b"\n") == len(lines)
        assert lines[-1]["type"] == "stop" and lines[-1]["outcome"] == "stopped"
        assert _tlog_tail(tlog) == 0
    else:  # every complete line and packet is there; at most one torn record at the end
        assert code == -signal.SIGKILL
        assert raw.count(b"\n") == len(lines) and lines[0]["type"] and len(lines) >= 3
        assert _tlog_tail(tlog) < 8 + 280
    mlog = mavutil.mavlogfile(str(tlog))
    n = 0
    while mlog.recv_msg() is not None:
        n += 1
    mlog.close()
    assert n >= len(packets) - 1


@pytest.mark.slow
def test_two_runs_in_one_log_dir_never_overwrite(tmp_path: Path) -> None:
    log_dir = tmp_path / "logs"
    first_files: dict[str, bytes] = {}
    for run in range(2):
        mock, svc = _mission_in_flight(tmp_path, log_dir)
        try:
            # each run flies until its own log has started (a loaded machine may take seconds)
            assert wait_for_record(log_dir, "mission_start") is not None
            if run == 1:
                _wait_for_files(log_dir, 4)
            svc.send_signal(signal.SIGTERM)
            svc.wait(timeout=20)
        finally:
            _stop(svc, mock)
        if run == 0:
            first_files = {p.name: p.read_bytes() for p in log_dir.iterdir()}
    names = sorted(p.name for p in log_dir.iterdir())
    assert len(names) == 4, names  # an events log and a tlog per run
    for name, data in first_files.items():
        assert (log_dir / name).read_bytes() == data  # the first run's files are untouched
