"""No data lost: the event log and the tlog survive SIGKILL up to the last complete record.

A child process writes event lines and tlog packets as fast as it can and reports, on a pipe,
how many it has finished after each one; the test kills it with SIGKILL at some point and checks
that every record the child reported finished is in the files, complete and readable (by our
readers and by pymavlink's own .tlog reader), and that at most one torn record follows.
Then: log names are per run, never reused, and never overwrite an existing file.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from usv_guidance.events import EventLog, new_run_paths, read_events
from usv_guidance.tlog import TlogWriter, read_tlog

_WRITER = textwrap.dedent(
    """
    import sys
    from usv_guidance.events import EventLog
    from usv_guidance.link import MavlinkCodec
    from usv_guidance.tlog import TlogWriter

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
