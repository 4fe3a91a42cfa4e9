"""The service behind a router, as on a real boat: MAVProxy holds the autopilot's link and
forwards every message, COMMAND_ACKs included, to every client. A ground station on the same
router keeps sending its own commands (DO_SET_MODE to a mode Rover lacks: FAILED; ARM_DISARM
with an action that is neither arm nor disarm: UNSUPPORTED; REQUEST_MESSAGE; parameter reads)
while the service connects to a just-booted autopilot, sets GUIDED, arms and flies. Without
the ACK filter the service would take the ground station's FAILED mode change or UNSUPPORTED
arm as its own answers and give up.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from guidance.real_sitl_flights import fly_fresh, scenario_home

from usv_guidance.scenario import load_scenario
from usv_guidance.sim import SimConfig
from usv_guidance.sim.config import AutopilotConfig
from usv_guidance.sim.server import MockSitl

pytestmark = [pytest.mark.mavproxy, pytest.mark.timeout(300)]

# MAVProxy's hop costs tens to hundreds of ms of wall time on a loaded 2-core machine: at
# speed-up 25 the carrot arrives seconds of sim time late and the boat wanders; 10 holds.
SPEEDUP = 10
REAL_SPEEDUP = 5  # the real SITL's loop and MAVProxy's share the cores with the whole suite
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
GCS = (255, 190)  # MAVProxy itself is 255/230
# Likewise a command try of the packaged 1 s of sim time is 0.1 s of wall time here.
CONFIG = "service:\n  command_timeout_s: 3.0\n"
SCENARIO = ("name: behind_a_router\nstart: [0, 0]\ngoal: [80, 0]\n"
            "obstacles:\n  - {center: [40, 2], radius: 6}\n")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def mavproxy() -> Iterator[Callable[[str], tuple[str, str]]]:
    """``mavproxy(master_url)`` -> (service URL, ground station URL): MAVProxy between the
    autopilot and two UDP clients; stopped after the test."""
    if not MAVPROXY.exists() and shutil.which("mavproxy.py") is None:
        pytest.skip("MAVProxy NOT run: mavproxy.py is not installed (make install)")
    procs: list[subprocess.Popen[bytes]] = []

    def start(master: str) -> tuple[str, str]:
        ports = _free_udp_port(), _free_udp_port()
        exe = str(MAVPROXY) if MAVPROXY.exists() else "mavproxy.py"
        procs.append(subprocess.Popen(
            [sys.executable, exe, "--master", master,
             *(a for p in ports for a in ("--out", f"udp:127.0.0.1:{p}")),
             "--daemon", "--no-state", "--cmd", "set param_ftp false"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True))
        return f"udpin:127.0.0.1:{ports[0]}", f"udpin:127.0.0.1:{ports[1]}"

    yield start
    for p in procs:
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class GroundStation(threading.Thread):
    """A pymavlink client on the router sending its own commands every ``period_s`` of wall
    time; counts the COMMAND_ACKs addressed to it, by (command, result)."""

    def __init__(self, mavutil: Any, url: str, period_s: float = 0.1) -> None:
        super().__init__(daemon=True)
        self.c = mavutil.mavlink_connection(url, source_system=GCS[0], source_component=GCS[1])
        self.period_s = period_s
        self.acks: Counter[tuple[int, int]] = Counter()
        self.others = 0  # ACKs for somebody else (the service, MAVProxy)
        self.params = 0
        self.stop = threading.Event()

    def run(self) -> None:
        mav, n = self.c.mav, 0
        next_send = time.monotonic()
        while not self.stop.is_set():
            if time.monotonic() >= next_send and self.c.target_system:
                next_send += self.period_s
                n += 1
                mav.heartbeat_send(6, 8, 0, 0, 0)
                mav.command_long_send(1, 1, 176, 0, 1, 2, 0, 0, 0, 0, 0)  # no mode 2: FAILED
                mav.command_long_send(1, 1, 400, 0, 2, 0, 0, 0, 0, 0, 0)  # UNSUPPORTED
                if n % 5 == 0:
                    mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
                    mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
            m = self.c.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            if m.get_type() == "COMMAND_ACK":
                if (m.target_system, m.target_component) == GCS:
                    self.acks[(m.command, m.result)] += 1
                else:
                    self.others += 1
            elif m.get_type() == "PARAM_VALUE":
                self.params += 1

    def close(self) -> None:
        self.stop.set()
        self.join(5)
        self.c.close()


def _fly_behind_router(tmp_path: Path, master: str, mavproxy: Any,
                       mavutil: Any) -> tuple[Any, GroundStation]:
    service_url, gcs_url = mavproxy(master)
    gcs = GroundStation(mavutil, gcs_url)
    gcs.start()
    config = tmp_path / "config.yaml"
    config.write_text(CONFIG)
    try:
        flight = fly_fresh(tmp_path / "behind_a_router.yaml", service_url, tmp_path / "logs",
                           "--config", str(config), timeout_s=240)
    finally:
        gcs.close()
    return flight, gcs


def _assert_unconfused(flight: Any, gcs: GroundStation) -> None:
    assert flight.returncode == 0, flight.output[-3000:]
    assert flight.reached
    # The ground station was answered, all along, and those answers reached the service too.
    assert gcs.acks[(176, 4)] > 20 and gcs.acks[(400, 3)] > 20, gcs.acks
    assert gcs.params > 0 and gcs.others > 0
    stop = flight.records[-1]
    assert stop["type"] == "stop" and stop["counters"]["addressed_elsewhere"] > 40
    # Its own commands worked, and no answer of the ground station's was taken as its own.
    assert flight.first("telemetry")["method"] == "interval"
    assert flight.first("armed") is not None
    assert not [r for r in flight.records if r["type"] == "arm_refused"
                and r["result"] == "UNSUPPORTED"]
    assert not [r for r in flight.records if r["type"] == "mode_retry"
                and "rejected: FAILED" in r["reason"]]
    assert flight.clearance_m > 1.0


def test_the_service_behind_mavproxy_on_the_mock(tmp_path: Path, mavproxy: Any,
                                                 mavutil: Any) -> None:
    # A mock that, like a real boat, refuses to arm in GUIDED for a while after boot (its
    # clock runs from its start: long enough to outlast MAVProxy's and the service's start).
    cfg = SimConfig(autopilot=AutopilotConfig(position_ready_s=60.0))
    sitl = MockSitl(load_scenario_text(tmp_path), cfg, speedup=SPEEDUP,
                    endpoints=["tcpin:127.0.0.1:0"]).start()
    try:
        flight, gcs = _fly_behind_router(tmp_path, f"tcp:127.0.0.1:{sitl.addresses[0][1]}",
                                         mavproxy, mavutil)
    finally:
        sitl.stop()
    _assert_unconfused(flight, gcs)
    refused = [r for r in flight.records if r["type"] == "arm_refused"]
    assert refused and refused[0]["statustext"] == "Arm: Need Position Estimate"


@pytest.mark.sitl
def test_the_service_behind_mavproxy_on_the_real_sitl(tmp_path: Path, mavproxy: Any,
                                                      mavutil: Any, real_sitl: Any) -> None:
    sc = load_scenario_text(tmp_path)
    sitl = real_sitl(speedup=REAL_SPEEDUP, home=scenario_home(sc))
    flight, gcs = _fly_behind_router(tmp_path, sitl.url, mavproxy, mavutil)
    _assert_unconfused(flight, gcs)


def load_scenario_text(tmp_path: Path) -> Any:
    path = tmp_path / "behind_a_router.yaml"
    path.write_text(SCENARIO)
    return load_scenario(path)
