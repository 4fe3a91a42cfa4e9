"""MAVLink routing between the mock's links, as ArduPilot's MAVLink_routing.cpp does it: a
ground station on one link sees the companion on another, and commands meant for the companion
reach it, not the autopilot."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.sim import SimConfig
from usv_guidance.sim.routing import Router
from usv_guidance.sim.server import MockSitl

pytestmark = pytest.mark.timeout(60)

GCS, COMPANION = (255, 190), (1, 191)


def _msg(src: tuple[int, int], build):
    """A message as the parser gives it: packed by ``src`` and decoded again."""
    sender = mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    buf = build(sender).pack(sender)
    return mav.MAVLink(None).parse_char(buf)


def _heartbeat(src, kind=mav.MAV_TYPE_ONBOARD_CONTROLLER):
    return _msg(src, lambda m: m.heartbeat_encode(kind, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4))


def _command(src, target):
    return _msg(src, lambda m: m.command_long_encode(*target, mav.MAV_CMD_DO_PAUSE_CONTINUE,
                                                     0, 0, 0, 0, 0, 0, 0, 0))


def test_heartbeats_go_to_every_other_link_but_where_their_sender_is_heard() -> None:
    r = Router(1)
    links = [0, 1, 2]
    assert r.check_and_forward(1, _heartbeat(COMPANION), links) == (True, [0, 2])
    assert r.check_and_forward(0, _heartbeat(GCS, mav.MAV_TYPE_GCS), links) == (True, [1, 2])
    # the companion is heard on link 1 only: never sent back there
    assert r.check_and_forward(1, _heartbeat(COMPANION), links) == (True, [0, 2])


def test_broadcasts_go_to_links_with_a_route_and_are_processed_here_too() -> None:
    r = Router(1)
    r.check_and_forward(0, _heartbeat(GCS, mav.MAV_TYPE_GCS), [0, 1, 2])
    text = _msg(COMPANION, lambda m: m.statustext_encode(mav.MAV_SEVERITY_INFO, b"escape"))
    assert r.check_and_forward(1, text, [0, 1, 2]) == (True, [0])  # link 2 heard nobody


def test_a_command_for_the_companion_goes_to_it_and_not_to_the_autopilot() -> None:
    r = Router(1)
    r.check_and_forward(1, _heartbeat(COMPANION), [0, 1])
    r.check_and_forward(0, _heartbeat(GCS, mav.MAV_TYPE_GCS), [0, 1])
    assert r.check_and_forward(0, _command(GCS, COMPANION), [0, 1]) == (False, [1])
    # for the autopilot itself: processed here, forwarded nowhere
    assert r.check_and_forward(0, _command(GCS, (1, 1)), [0, 1]) == (True, [])
    # for a component of ours nobody has heard: processed here (rule 1e)
    assert r.check_and_forward(0, _command(GCS, (1, 154)), [0, 1]) == (True, [])
    # for another system heard on link 0: forwarded there, not processed
    assert r.check_and_forward(1, _command(COMPANION, GCS), [0, 1]) == (False, [0])


def test_radio_status_and_own_loopback_are_never_forwarded_and_reset_forgets() -> None:
    r = Router(1)
    r.check_and_forward(0, _heartbeat(GCS, mav.MAV_TYPE_GCS), [0, 1])
    radio = _msg((51, 68), lambda m: m.radio_status_encode(0, 0, 0, 0, 0, 0, 0))
    assert r.check_and_forward(1, radio, [0, 1]) == (True, [])
    assert r.check_and_forward(1, _heartbeat((1, 1)), [0, 1]) == (True, [])
    r.reset()
    assert r.routes == []


def test_a_gcs_on_the_mock_sees_the_companion_and_reaches_it() -> None:
    """Over real sockets: the companion on one link, a ground station on another."""
    from pymavlink import mavutil

    with MockSitl(None, SimConfig(), speedup=5.0,
                  endpoints=["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"]) as sitl:
        (_, p_companion), (_, p_gcs) = sitl.addresses[0], sitl.addresses[1]
        comp = mavutil.mavlink_connection(f"udpout:127.0.0.1:{p_companion}",
                                          source_system=1, source_component=191)
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{p_gcs}", source_system=255,
                                         source_component=190)

        def wait(conn, pred, timeout=10.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                m = conn.recv_match(blocking=True, timeout=0.2)
                if m is not None and pred(m):
                    return m
            raise AssertionError("not received")

        end = time.monotonic() + 10
        seen = None
        while seen is None and time.monotonic() < end:
            gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            comp.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                                    0, 0, mav.MAV_STATE_ACTIVE)
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
            if m is not None and m.get_srcComponent() == 191:
                seen = m
        assert seen is not None and seen.type == mav.MAV_TYPE_ONBOARD_CONTROLLER
        comp.mav.statustext_send(mav.MAV_SEVERITY_WARNING, b"usv-guidance: escape")
        text = wait(gcs, lambda m: m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 191)
        assert text.text == "usv-guidance: escape"
        gcs.mav.command_long_send(1, 191, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0, 0, 0, 0, 0, 0, 0, 0)
        cmd = wait(comp, lambda m: m.get_type() == "COMMAND_LONG")
        assert (cmd.get_srcSystem(), cmd.target_component) == (255, 191)
        # the autopilot did not take the companion's command as its own (no ACK from 1/1)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            assert m is None or m.command != mav.MAV_CMD_DO_PAUSE_CONTINUE
        assert sitl.handle_errors == 0
        comp.close()
        gcs.close()
