"""The emulated Rover's MAVLink behaviour, driven in memory (contract sections 1-4, 6, 10)."""

from __future__ import annotations

import pytest

from .helpers import guided_armed, make

MANUAL, HOLD, LOITER, AUTO, RTL, GUIDED = 0, 4, 5, 10, 11, 15
ACCEPTED, DENIED, UNSUPPORTED, FAILED = 0, 2, 3, 4


def last_heartbeat(gcs):
    return gcs.take("HEARTBEAT")[-1]


def test_heartbeat_identity_and_one_hertz():
    ap, gcs = make()
    got = gcs.run(2.9)  # sent at boot, 1 s and 2 s
    beats = [m for m in got if m.get_type() == "HEARTBEAT"]
    assert len(beats) == 3
    hb = beats[-1]
    assert (hb.type, hb.autopilot, hb.custom_mode) == (11, 3, MANUAL)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1


@pytest.mark.parametrize(("mode", "armed", "base", "status"), [
    (GUIDED, False, 9, 4), (GUIDED, True, 137, 4), (MANUAL, False, 65, 4),
    (MANUAL, True, 193, 4), (HOLD, False, 1, 3), (HOLD, True, 129, 3),
], ids=["guided", "guided-armed", "manual", "manual-armed", "hold", "hold-armed"])
def test_heartbeat_base_mode_and_status(mode, armed, base, status):
    ap, gcs = make()
    assert gcs.mode(mode) == ACCEPTED
    if armed:
        assert gcs.arm() == ACCEPTED
    gcs.run(1.0)
    hb = last_heartbeat(gcs)
    assert (hb.base_mode, hb.system_status, hb.custom_mode) == (base, status, mode)


def test_extra_heartbeat_right_after_mode_change():
    ap, gcs = make()
    gcs.run(0.1)
    gcs.clear()
    gcs.mode(HOLD)
    kinds = [m.get_type() for m in gcs.inbox]
    assert kinds[:2] == ["HEARTBEAT", "COMMAND_ACK"]
    assert gcs.inbox[0].custom_mode == HOLD


def test_frame_class_changes_mav_type_live():
    ap, gcs = make()
    from pymavlink.dialects.v20 import ardupilotmega as mav
    gcs.send(mav.MAVLink_param_set_message(1, 1, b"FRAME_CLASS", 1, 2))
    gcs.run(1.0)
    assert last_heartbeat(gcs).type == 10


def test_modes_by_command_long_int_and_set_mode():
    from pymavlink.dialects.v20 import ardupilotmega as mav
    ap, gcs = make()
    assert gcs.mode(HOLD) == ACCEPTED and ap.mode == HOLD
    assert gcs.int_(176, 0, 1, GUIDED) == ACCEPTED and ap.mode == GUIDED
    gcs.clear()
    gcs.send(mav.MAVLink_set_mode_message(1, 1, LOITER))
    acks = gcs.take("COMMAND_ACK")
    assert [(a.command, a.result) for a in acks] == [(11, ACCEPTED)]
    assert ap.mode == LOITER


def test_mode_refusals():
    ap, gcs = make()
    assert gcs.long(176, 0, HOLD) == DENIED  # base_mode without CUSTOM_MODE_ENABLED
    assert gcs.mode(42) == FAILED
    assert "Flight mode change failed" in gcs.texts()
    assert gcs.mode(16) == FAILED  # INITIALISING cannot be entered
    assert gcs.mode(AUTO) == FAILED  # no mission
    assert ap.mode == MANUAL


def test_same_mode_is_a_no_op_that_keeps_the_target():
    ap, gcs = guided_armed()
    gcs.local(0x0DFC, x=50, y=0)
    assert ap.guided.sub == "wp"
    assert gcs.mode(GUIDED) == ACCEPTED
    assert ap.guided.sub == "wp" and ap.nav.dest == (50, 0)


def test_arming_acks_text_and_refusals():
    ap, gcs = make()
    assert gcs.mode(RTL) == ACCEPTED
    assert gcs.arm() == FAILED
    assert "Arm: Mode not armable" in gcs.texts()
    assert not ap.armed
    assert gcs.arm(force=2989) == ACCEPTED and ap.armed
    assert "Throttle armed" in gcs.texts()
    assert gcs.arm() == ACCEPTED  # already armed
    assert gcs.long(400, 0) == ACCEPTED and not ap.armed
    assert "Throttle disarmed" in gcs.texts()
    assert gcs.long(400, 0) == ACCEPTED  # already disarmed
    assert gcs.long(400, 2) == UNSUPPORTED


def test_arming_needs_a_position_in_guided():
    ap, gcs = make(position_ready_s=2.0)
    gcs.mode(GUIDED)
    assert gcs.arm() == FAILED
    assert "Arm: Need Position Estimate" in gcs.texts()
    assert gcs.arm(force=21196) == ACCEPTED
    assert gcs.long(400, 0, 21196) == ACCEPTED
    gcs.run(2.1)
    assert gcs.arm() == ACCEPTED


def test_wp_speed_zero_refuses_arming():
    ap, gcs = make(wp_speed_m_s=0.0)
    gcs.mode(GUIDED)
    assert gcs.arm() == FAILED
    assert "Arm: WP_SPEED too low" in gcs.texts()


def test_unknown_command_unsupported_and_targeting():
    from pymavlink.dialects.v20 import ardupilotmega as mav
    ap, gcs = make()
    assert gcs.long(31000) == UNSUPPORTED
    # target_component 0 = me; another target system is not for me (no reply at all)
    gcs.clear()
    gcs.send(mav.MAVLink_command_long_message(1, 0, 176, 0, 1, HOLD, 0, 0, 0, 0, 0))
    assert gcs.take("COMMAND_ACK")[0].result == ACCEPTED
    gcs.send(mav.MAVLink_command_long_message(7, 1, 176, 0, 1, GUIDED, 0, 0, 0, 0, 0))
    assert gcs.take("COMMAND_ACK") == [] and ap.mode == HOLD
    gcs.send(mav.MAVLink_command_long_message(1, 5, 176, 0, 1, GUIDED, 0, 0, 0, 0, 0))
    assert gcs.take("COMMAND_ACK") == [] and ap.mode == HOLD


def test_ack_addresses_the_sender():
    ap, gcs = make()
    gcs.mode(HOLD)
    ack = [m for m in gcs.inbox if m.get_type() == "COMMAND_ACK"][0]
    assert (ack.target_system, ack.target_component, ack.progress) == (255, 190, 0)
