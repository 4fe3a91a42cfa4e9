"""The open-loop replay of a recorded flight: the service's setpoints and speed commands read
back from its .tlog (frame and sim time), and the same mock flown open-loop by them retraces
its own closed-loop track."""

from __future__ import annotations

import asyncio
import dataclasses

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.api import replay_session, session
from usv_guidance.bench import fidelity as f
from usv_guidance.bench.open_loop import Setpoints, fly_open_loop, setpoints_from_tlog
from usv_guidance.geo import ned_to_latlon
from usv_guidance.mavlink.tlog import TlogWriter
from usv_guidance.scenario import DEFAULT_ORIGIN, GeoOrigin, load_scenario


def _pack(enc: mav.MAVLink, msg: mav.MAVLink_message) -> bytes:
    return msg.pack(enc)


def test_setpoints_are_read_in_the_scenario_frame_with_commands_on_sim_time(tmp_path):
    ekf = (DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon)
    frame_lat, frame_lon = ned_to_latlon(-30.0, 40.0, *ekf)  # the scenario origin, elsewhere
    frame = GeoOrigin(float(frame_lat), float(frame_lon), 0.0)
    ap, svc = mav.MAVLink(None, 1, 1), mav.MAVLink(None, 255, 190)
    clock = iter([100.0, 100.5, 101.0, 101.5, 102.0])
    path = tmp_path / "run.tlog"
    with TlogWriter.create(path, clock=lambda: next(clock)) as log:
        log.write(_pack(ap, mav.MAVLink_gps_global_origin_message(
            int(ekf[0] * 1e7), int(ekf[1] * 1e7), 0)))  # at 100.0 s wall
        log.write(_pack(ap, mav.MAVLink_local_position_ned_message(
            40_000, 0, 0, 0, 0, 0, 0)))  # 40 s sim at 100.5 s wall
        log.write(_pack(svc, mav.MAVLink_set_position_target_local_ned_message(
            40_100, 1, 1, 1, 0x0DFC, 10.0, 5.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)))
        log.write(_pack(svc, mav.MAVLink_command_long_message(
            1, 1, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 0.8, -1, 0, 0, 0, 0)))  # 101.5 s wall
        log.write(_pack(ap, mav.MAVLink_local_position_ned_message(
            42_000, 0, 0, 0, 0, 0, 0)))  # 42 s sim at 102.0 s wall
    t, mask, ne, _vne, cmds = setpoints_from_tlog(path, frame)
    assert t.tolist() == [40.1] and mask.tolist() == [0x0DFC]
    assert ne[0] == pytest.approx([40.0, -35.0], abs=0.01)  # 10 m N, 5 m E of the EKF origin
    assert cmds.shape == (1, 9) and cmds[0, 1:3].tolist() == [mav.MAV_CMD_DO_CHANGE_SPEED, 1]
    assert cmds[0, 3] == pytest.approx(0.8)
    # sent at 101.5 s wall, between 40 s of sim at 100.5 s and 42 s at 102.0 s
    assert cmds[0, 0] == pytest.approx(40.0 + 2.0 * 1.0 / 1.5)


def test_the_mock_flown_open_loop_by_its_own_setpoints_retraces_its_track(tmp_path):
    """A closed-loop mock flight, its setpoints replayed open-loop on the same mock: the same
    commands at the same ticks give the same water, so the tracks all but coincide (they
    would not with the frames, the clock or the speed commands wrong)."""
    sc = load_scenario(f.SCENARIO_DIR / "u_trap.yaml")
    holder = {}
    sess = session(None, mission=sc, name="openloop", log_dir=tmp_path)
    report = asyncio.run(replay_session(sess, sc,
                                        sitl_hook=lambda s, _svc: holder.setdefault("s", s)))
    assert report["reached"]
    rows = np.array([(r.t_s, r.n_m, r.e_m, r.psi_deg, r.u_m_s) for r in holder["s"].truth.track])
    t, mask, ne, vne, cmds = setpoints_from_tlog(next(tmp_path.glob("*.tlog")),
                                                  sc.origin or DEFAULT_ORIGIN)
    assert len(cmds) > 0  # the escape slows the boat down: DO_CHANGE_SPEED is in the log
    k = max(int(np.searchsorted(rows[:, 0], t[0])) - 1, 0)  # the last row before it
    start = (rows[k, 1], rows[k, 2], np.radians(rows[k, 3]), rows[k, 4])
    sp = Setpoints(t, mask, ne, vne, start, cmds)
    cfg = dataclasses.replace(holder["s"].autopilot.config)
    again = fly_open_loop(sp, sc.origin or DEFAULT_ORIGIN, cfg, lead_s=t[0] - rows[k, 0])
    a = f.Track(rows[:, 0], rows[:, 1:3])
    b = f.Track(again[:, 0], again[:, 1:3])
    span = np.arange(t[0], min(a.t[-1], b.t[-1]), 0.5)
    err = np.hypot(*(a.at(span) - b.at(span)).T)
    assert np.sqrt(np.mean(err ** 2)) < 0.5 and err.max() < 2.0
    dropped = dataclasses.replace(sp, commands=np.zeros((0, 9)))  # without the speed commands
    other = fly_open_loop(dropped, sc.origin or DEFAULT_ORIGIN, cfg, lead_s=t[0] - rows[k, 0])
    c = f.Track(other[:, 0], other[:, 1:3])
    assert np.hypot(*(a.at(span) - c.at(span)).T).max() > err.max()
