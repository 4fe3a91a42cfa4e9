"""The service through a faulty link: a seeded FaultProxy between the mock and the
service drops, duplicates, reorders and corrupts packets in both directions. The mission still
completes with zero truth collisions; the codec counts what it threw away."""

from __future__ import annotations

import asyncio

import pytest

from usv_guidance.api import replay_session
from usv_guidance.mavlink.endpoint import free_udp_port
from usv_guidance.mavlink.faults import FaultModel, FaultProxy, FaultSpec

from .conftest import E2E_TIMEOUT_S, make_session


def _fly_through(session, scenario, spec: FaultSpec, speedup: float) -> dict:
    async def go() -> dict:
        port = free_udp_port()
        # The relay's clock is wall time x time_scale: at a finite speedup its delays are in
        # sim time. At speedup 0 (no fixed scale) only timeless faults (loss, corruption,
        # duplicates) mean anything: a 200 ms wall delay there would be tens of sim seconds.
        async with asyncio.timeout(E2E_TIMEOUT_S), FaultProxy(
                ("127.0.0.1", 0), ("127.0.0.1", port), FaultModel(spec, 1),
                FaultModel(spec, 2), time_scale=speedup or 1.0) as proxy:
            relay = proxy.listen_address[1]
            return await replay_session(session, scenario, speedup=speedup, service_port=port,
                                mock_endpoint=f"udpout:127.0.0.1:{relay}")

    return asyncio.run(go())


@pytest.mark.parametrize(("spec", "speedup"), [
    (FaultSpec(loss=0.3), 0.0),
    (FaultSpec(loss=0.1, duplicate=0.1, corrupt=0.05), 0.0),
    (FaultSpec(loss=0.05, reorder=0.1, latency_ms=300, jitter_ms=100), 20.0),
], ids=["loss30", "dup-corrupt", "latency-reorder"])
def test_mission_completes_through_a_bad_link(tmp_path, short_mission, spec, speedup) -> None:
    r = _fly_through(make_session(tmp_path, short_mission), short_mission, spec, speedup)
    assert r["reached"] and r["collisions"] == 0, (r["service_outcome"], r["reason"],
                                                   r["collision_events"], r["final_error"])
    if spec.corrupt:
        assert r["counters"]["bad"] + r["counters"]["garbage_bytes"] > 0
