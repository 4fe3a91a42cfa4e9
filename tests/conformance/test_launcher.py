"""usv_guidance.api.ardupilot: finding start-boat, starting it, and killing it whole.

A stand-in launcher (a script that listens where SERIAL0 would and leaves a child process
behind) checks the process handling without ArduPilot; the last test starts the real one."""

from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path

import pytest

from usv_guidance.api import ardupilot as ap
from usv_guidance.api.ardupilot import ArduPilotSitlError, ardupilot_sitl, serial_port

FAKE = """#!{python}
# start-boat stand-in: -I N ... --workdir DIR; listens on SERIAL0, leaves a child behind
import socket, subprocess, sys, time
args = sys.argv[1:]
instance, workdir = int(args[args.index("-I") + 1]), args[args.index("--workdir") + 1]
print("fake start-boat", " ".join(args), flush=True)
if "--die" in args:
    sys.exit("fake start-boat: bad option")
child = subprocess.Popen(["sleep", "300"])
open(workdir + "/child.pid", "w").write(str(child.pid))
s = socket.socket()
s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind(("127.0.0.1", 5760 + 10 * instance))
s.listen()
time.sleep(300)
"""


@pytest.fixture
def fake_dir(tmp_path: Path) -> Path:
    d = tmp_path / "fake-sitl"
    d.mkdir()
    script = d / "start-boat"
    script.write_text(FAKE.format(python=sys.executable))
    script.chmod(0o755)
    return d


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by its parent) counts as gone
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"


def gone_soon(pid: int, timeout_s: float = 5.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if not alive(pid):
            return True
        time.sleep(0.05)
    return False


def test_find_start_boat_from_argument_env_or_folder(fake_dir, monkeypatch):
    monkeypatch.delenv(ap.ENV_VAR, raising=False)
    with pytest.raises(ArduPilotSitlError, match=ap.ENV_VAR):
        ap.find_start_boat()
    monkeypatch.setenv(ap.ENV_VAR, str(fake_dir))
    assert ap.find_start_boat() == fake_dir / "start-boat"
    assert ap.find_start_boat(fake_dir / "start-boat") == fake_dir / "start-boat"
    with pytest.raises(ArduPilotSitlError, match="no executable start-boat"):
        ap.find_start_boat(fake_dir.parent)


def test_ports_and_connection_strings_follow_the_instance():
    assert [serial_port(3, s) for s in (0, 1, 2)] == [5790, 5792, 5793]
    sitl = ap.RunningSitl(3, 20.0, ap.DEFAULT_HOME, Path("."), Path("log"), 1)
    assert sitl.url == "tcp:127.0.0.1:5790"
    assert sitl.urls == ("tcp:127.0.0.1:5790", "tcp:127.0.0.1:5792", "tcp:127.0.0.1:5793")


def test_started_with_instance_home_speedup_and_boat_parm(fake_dir, tmp_path, sitl_instance):
    instance = sitl_instance
    extra = tmp_path / "extra.parm"
    extra.write_text("WP_SPEED 3\n")
    with ardupilot_sitl(fake_dir, instance=instance, speedup=25, workdir=tmp_path / "wd",
                        home=(-35.1, 149.2, 10, 90), params=[extra],
                        extra_args=["--serial5=sim:AIS"]) as sitl:
        with socket.create_connection(("127.0.0.1", serial_port(instance)), 2):
            pass
        line = sitl.log_path.read_text().splitlines()[0]
    assert line == (f"fake start-boat -I {instance} -S 25 --home -35.10000000,149.20000000,10.00,"
                    f"90.0 --workdir {tmp_path / 'wd'} --param {ap.BOAT_PARM} --param {extra} "
                    "-- --serial5=sim:AIS")


def test_whole_process_group_killed_when_the_caller_fails(fake_dir, tmp_path, sitl_instance):
    with pytest.raises(RuntimeError, match="caller fails"), ardupilot_sitl(
            fake_dir, instance=sitl_instance, workdir=tmp_path) as sitl:
        pid = sitl.pid
        child = int((tmp_path / "child.pid").read_text())
        assert alive(pid) and alive(child)
        raise RuntimeError("caller fails")
    assert not alive(pid)  # reaped by the context manager
    assert gone_soon(child)  # the launcher's child went with its group
    assert ap.instance_is_free(sitl.instance)


def test_a_launcher_that_dies_is_reported_with_its_output(fake_dir, tmp_path, sitl_instance):
    with pytest.raises(ArduPilotSitlError, match="exited") as err, ardupilot_sitl(
            fake_dir, instance=sitl_instance, workdir=tmp_path, extra_args=["--die"]):
        pass
    assert "fake start-boat: bad option" in str(err.value)


def test_bad_arguments_and_taken_ports_are_refused_before_starting(fake_dir, tmp_path,
                                                                 sitl_instance):
    with pytest.raises(ArduPilotSitlError, match="home needs"):
        ardupilot_sitl(fake_dir, home=(1, 2)).__enter__()
    with pytest.raises(ArduPilotSitlError, match="speedup"):
        ardupilot_sitl(fake_dir, speedup=0).__enter__()
    with pytest.raises(ArduPilotSitlError, match="no such parameter file"):
        ardupilot_sitl(fake_dir, params=[tmp_path / "missing.parm"]).__enter__()
    instance = sitl_instance
    with socket.socket() as s:
        s.bind(("127.0.0.1", serial_port(instance, 1)))
        with pytest.raises(ArduPilotSitlError, match="already in use"):
            ardupilot_sitl(fake_dir, instance=instance).__enter__()
    assert not (tmp_path / "child.pid").exists()  # nothing was started


def first_heartbeat(port: int, timeout_s: float = 10.0):
    """Connect (retrying while the port is not up yet) and read until a HEARTBEAT."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    end = time.monotonic() + timeout_s
    parser = mav.MAVLink(None)
    parser.robust_parsing = True  # joined mid-stream: skip to the first frame
    while time.monotonic() < end:
        try:
            with socket.create_connection(("127.0.0.1", port), 1) as s:
                s.settimeout(0.5)
                while time.monotonic() < end:
                    for m in parser.parse_buffer(s.recv(4096)) or []:
                        if m.get_type() == "HEARTBEAT":
                            return m
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"no HEARTBEAT on port {port} within {timeout_s} s")


@pytest.mark.sitl
def test_real_sitl_answers_on_its_three_ports_and_is_gone_after(sitl_dir, tmp_path,
                                                               sitl_instance):
    with ardupilot_sitl(sitl_dir, instance=sitl_instance, speedup=20, workdir=tmp_path) as sitl:
        with socket.create_connection(("127.0.0.1", serial_port(sitl_instance)), 5):
            # SERIAL1 and SERIAL2 listen once SERIAL0 has its client (SITL waits for it)
            heartbeats = [first_heartbeat(serial_port(sitl_instance, s)) for s in (1, 2)]
        heartbeats.append(first_heartbeat(serial_port(sitl_instance, 0)))
        pid = sitl.pid
    assert [(h.type, h.autopilot, h.get_srcSystem()) for h in heartbeats] == [(11, 3, 1)] * 3
    assert not alive(pid)
    assert ap.instance_is_free(sitl_instance)
    assert "SERIAL2 on TCP port" in (tmp_path / "sitl.log").read_text()
