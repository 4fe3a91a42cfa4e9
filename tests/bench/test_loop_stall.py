"""The link gaps of a run's .tlog: the service's heartbeats and setpoints, not the autopilot's."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.bench.loop_stall import link_gaps
from usv_guidance.mavlink.tlog import TlogWriter


def test_gaps_of_the_service_alone(tmp_path: Path) -> None:
    now = [1000.0]
    ours, autopilot = mav.MAVLink(None, 1, 191), mav.MAVLink(None, 1, 1)
    with TlogWriter.create(tmp_path / "run.tlog", clock=lambda: now[0]) as log:
        for k in range(50):  # 10 s at 5 Hz; our heartbeat skips t = 4 s (a 2 s gap)
            now[0] = 1000.0 + 0.2 * k + (0.15 if k == 30 else 0.0)  # one setpoint 0.15 s late
            log.write(ours.set_position_target_local_ned_encode(
                0, 1, 1, 1, 0x0DFC, 1.0, 2.0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(ours))
            if k % 5 == 0:
                log.write(autopilot.heartbeat_encode(11, 3, 0, 15, 4).pack(autopilot))
                if k != 20:
                    log.write(ours.heartbeat_encode(18, 8, 0, 0, 4).pack(ours))
    got = link_gaps(tmp_path / "run.tlog")
    assert got["heartbeat"]["count"] == 9
    assert got["heartbeat"]["max_s"] == pytest.approx(2.0)
    assert got["heartbeat"]["median_s"] == pytest.approx(1.0)
    assert got["setpoint"]["count"] == 50
    assert got["setpoint"]["max_s"] == pytest.approx(0.35)
    assert got["setpoint"]["median_s"] == pytest.approx(0.2)
