"""Who may command the boat: the service listens only to its own autopilot, signs what it
sends when it has a key, refuses unsigned or wrongly signed traffic when signing is required,
and never acts on a command from anyone.

Forged packets are put on the very UDP link the service uses (the fault relay's ``inject``),
so they arrive exactly as the autopilot's own do.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from usv_guidance.mavlink.codec import MavlinkCodec, mavlink, signing_timestamp
from usv_guidance.mavlink.faults import FaultModel, FaultSpec
from usv_guidance.testing.fault_flight import DETOUR_SERVICE, SHORT, Flight, Rig, fly

pytestmark = pytest.mark.slow

KEY = bytes(range(32))
MANUAL = 0
RTL = 11


def _forgeries(codec: MavlinkCodec) -> list[bytes]:
    """What an impostor would send to take the boat: a pilot's mode change (MANUAL), a
    position far away, an ACK, a mission and commands addressed to the service."""
    m = codec.mav
    msgs = [
        m.heartbeat_encode(10, 3, 0x81 | 0x08, MANUAL, 4),  # MAV_TYPE_SURFACE_BOAT, ArduPilot
        m.local_position_ned_encode(10_000, 500.0, 500.0, 0.0, 0.0, 0.0, 0.0),
        m.global_position_int_encode(10_000, 0, 0, 0, 0, 0, 0, 0, 0),
        m.command_ack_encode(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED),
        m.mission_count_encode(1, 191, 3, 0),
        m.command_long_encode(1, 191, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0),
        m.command_long_encode(1, 191, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, RTL, 0, 0, 0, 0, 0),
        m.set_position_target_local_ned_encode(
            0, 1, 191, 1, 0x0CD8, 500, 500, 0, 0, 0, 0, 0, 0, 0, 0, 0
        ),
    ]
    return [codec.encode(msg) for msg in msgs]


def _inject(packets: list[bytes], sent: list[int]) -> callable:  # type: ignore[valid-type]
    def action(rig: Rig) -> None:
        for pkt in packets:
            rig.proxy.inject(pkt, down=True)
        sent[0] += len(packets)

    return action


def _assert_unmoved_by_forgeries(f: Flight) -> None:
    assert f.report.outcome == "reached", (f.report.reason, f.types())
    assert f.collisions == []
    # the only mode changes are the service's own: GUIDED to start, LOITER at the end
    changes = [(r["to"], r["by"]) for r in f.of_type("mode_change")]
    assert [c for c in changes if c[1] == "pilot" and c[0] != "MANUAL"] == [], changes
    assert ("RTL", "service") not in changes and ("MANUAL", "service") not in changes


def test_other_systems_and_components_are_ignored_and_counted() -> None:
    sent = [0]
    impostors = [MavlinkCodec(7, 1), MavlinkCodec(1, 2), MavlinkCodec(255, 190)]
    actions = [
        (t, _inject([p for c in impostors for p in _forgeries(c)], sent)) for t in (15, 25, 35)
    ]
    f = asyncio.run(fly(FaultSpec(), data=SHORT, service=DETOUR_SERVICE, actions=actions))
    _assert_unmoved_by_forgeries(f)
    assert sent[0] == 3 * 3 * 8
    assert f.counters["filtered"] == sent[0]  # every forgery seen, counted, and dropped


class _Tap(FaultModel):
    """A perfect link that keeps every packet it carries."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.packets: list[bytes] = []

    def apply(self, t: float, data: bytes) -> list[tuple[float, bytes]]:
        self.packets.append(data)
        return super().apply(t, data)


def _decode_all(packets: list[bytes]) -> list[mavlink.MAVLink_message]:
    rx = MavlinkCodec(1, 1)  # no key: pymavlink decodes signed packets and flags them
    return [m for p in packets for m in rx.receive_data(p)]


def test_service_signs_everything_it_sends(tmp_path: Path) -> None:
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(KEY)
    up, down = _Tap(), _Tap()
    f = asyncio.run(
        fly(
            data=SHORT,
            models=(up, down),
            service={**DETOUR_SERVICE, "signing_key_file": str(key_file)},
        )
    )
    assert f.report.outcome == "reached"
    sent = _decode_all(up.packets)
    assert len(sent) > 100
    assert all(p[0] == 0xFD and p[2] & mavlink.MAVLINK_IFLAG_SIGNED for p in up.packets)
    # and the signatures are right: a receiver holding the key accepts every one
    checker = MavlinkCodec(1, 1, signing_key=KEY, accept_unsigned=False)
    assert len([m for p in up.packets for m in checker.receive_data(p)]) == len(sent)
    assert checker.counters.dropped_unsigned == 0


def test_signing_required_refuses_an_unsigned_autopilot(tmp_path: Path) -> None:
    """The mock does not sign here: with signing required the service hears no heartbeat,
    never arms or switches mode, sends no setpoint, and gives up after its connect timeout."""
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(KEY)
    up = _Tap()
    f = asyncio.run(
        fly(
            data=SHORT,
            models=(up, FaultModel()),
            wall_timeout_s=30,
            service={
                **DETOUR_SERVICE,
                "signing_key_file": str(key_file),
                "signing_required": True,
                "connect_timeout_s": 2.0,
            },
        )
    )
    assert f.report.outcome == "failed" and "no heartbeat" in f.report.reason
    assert f.counters["dropped_unsigned"] > 10 and f.counters["received"] == 0
    kinds = {m.get_type() for m in _decode_all(up.packets)}
    assert kinds <= {"HEARTBEAT", "STATUSTEXT"}, kinds  # no command, no setpoint
    assert f.setpoint_times == []


def test_with_signing_required_spoofs_of_the_autopilot_are_refused(tmp_path: Path) -> None:
    """Both ends keyed (the mock as after SETUP_SIGNING), signing required: forgeries that
    claim the autopilot's own ids (1/1), unsigned or signed with another key, are dropped and
    counted; the mission is flown as if they were not there."""
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(KEY)
    sent = [0]
    spoofers = [MavlinkCodec(1, 1), MavlinkCodec(1, 1, signing_key=bytes(32 * [7]))]
    actions = [(t, _inject([p for c in spoofers for p in _forgeries(c)], sent)) for t in (15, 25)]
    f = asyncio.run(
        fly(
            data=SHORT,
            actions=actions,
            mock={"signing_key": KEY},
            service={**DETOUR_SERVICE, "signing_key_file": str(key_file), "signing_required": True},
        )
    )
    _assert_unmoved_by_forgeries(f)
    assert f.counters["signed_ok"] > 100  # the autopilot's own, verified
    assert f.counters["dropped_unsigned"] >= sent[0] == 2 * 2 * 8


def test_setup_signing_over_the_link_then_signed_flight(tmp_path: Path) -> None:
    """Provisioning as a GCS does it: an unkeyed mock receives SETUP_SIGNING (key + timestamp)
    over the link, re-keys its channels and signs from then on; the service, keyed with the
    same file and requiring signatures, hears it only from then on, and flies the mission."""
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(KEY)
    gcs = MavlinkCodec(255, 190)
    setup = gcs.encode(gcs.mav.setup_signing_encode(1, 1, KEY, signing_timestamp()))
    actions = [(2.0, lambda rig: rig.proxy.inject(setup, down=False))]
    f = asyncio.run(
        fly(
            data=SHORT,
            actions=actions,
            service={**DETOUR_SERVICE, "signing_key_file": str(key_file), "signing_required": True},
        )
    )
    assert f.report.outcome == "reached", (f.report.reason, f.types())
    assert f.counters["signed_ok"] > 100
    assert f.counters["dropped_unsigned"] > 0  # what the mock sent before it was keyed
