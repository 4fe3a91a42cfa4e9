"""Who may command the boat: only the configured autopilot, and with signing only signed
packets. A spoofer on the service's own port sends an unsigned HEARTBEAT claiming to be the
autopilot in MANUAL: honoured, it would read as a pilot taking over and abort the mission."""

from __future__ import annotations

import asyncio
import dataclasses

from usv_guidance.link import MavlinkCodec

from .conftest import fly, make_session

KEY = bytes(range(1, 33))


def _spoofer(tasks: list, spoof_id: tuple[int, int]):
    def hook(sitl, svc):
        async def spoof() -> None:
            from usv_guidance.endpoint import open_transport

            port = svc.backend.endpoint.port
            fake = MavlinkCodec(*spoof_id)
            link = await open_transport(f"udpout:127.0.0.1:{port}")
            try:
                while True:
                    link.send(fake.encode(fake.mav.heartbeat_encode(11, 3, 129, 0, 4)))
                    await asyncio.sleep(0.05)
            finally:
                link.close()

        tasks.append(asyncio.ensure_future(spoof()))

    return hook


def test_other_systems_are_ignored_and_counted(tmp_path, short_mission) -> None:
    tasks: list = []
    r = fly(make_session(tmp_path, short_mission), short_mission,
            sitl_hook=_spoofer(tasks, (7, 1)))
    assert r["reached"] and r["service_outcome"] == "reached"
    assert r["counters"]["filtered"] > 10


def test_with_signing_required_an_unsigned_spoof_of_the_autopilot_is_rejected(
        tmp_path, short_mission) -> None:
    tasks: list = []
    session = make_session(tmp_path, short_mission, signing_required=True)
    session = dataclasses.replace(session, signing_key=KEY)
    r = fly(session, short_mission, sitl_hook=_spoofer(tasks, (1, 1)))
    assert r["reached"] and r["service_outcome"] == "reached", r["reason"]
    c = r["counters"]
    assert c["dropped_unsigned"] > 10  # the spoofed heartbeats
    assert c["signed_ok"] > 100  # the mock's signed telemetry


def test_without_signing_the_same_spoof_takes_the_boat_away(tmp_path, short_mission) -> None:
    """The control case: it is the signature, not luck, that saved the previous mission."""
    tasks: list = []
    r = fly(make_session(tmp_path, short_mission), short_mission,
            sitl_hook=_spoofer(tasks, (1, 1)))
    assert r["service_outcome"] != "reached"
