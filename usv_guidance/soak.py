"""Reliability runs: one mission through a faulty link, and the long soak.

:func:`fly` flies one mission with the mock SITL in its thread and a fault relay and the
service in the caller's event loop. The service talks to the mock only over UDP loopback,
through a :class:`~usv_guidance.faults.FaultProxy` whose models run on sim seconds (the relay's
time scale is the mock's speed-up), so "300 ms latency" or "outage 20:5" mean 300 ms and
20-25 s of the mock's sim time. The :class:`Flight` holds the service's report, its records,
the setpoint times and the sim's truth. Tests (tests/reliability) and docs/reliability.md use it.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from usv_guidance.backends.pymavlink import PymavlinkBackend
from usv_guidance.config import load_config, replace_nested
from usv_guidance.endpoint import parse_endpoint
from usv_guidance.events import EventLog
from usv_guidance.faults import FaultModel, FaultProxy, FaultSpec
from usv_guidance.link import load_signing_key
from usv_guidance.mission import mission_from_scenario
from usv_guidance.scenario import Scenario, parse_scenario
from usv_guidance.service import GuidanceService, RunReport
from usv_guidance.sim.server import MockSitl
from usv_guidance.tlog import TlogWriter
from usv_guidance.vehicle import AutopilotClock

# Obstacles on and beside the line: the planner has to steer round them, so a bad link can
# cause a collision. The margins are wider than the defaults: with the defaults the boat grazes
# these obstacles even on a perfect link (see docs/reliability.md), and a fault test needs a
# clean baseline.
DETOUR = {
    "name": "detour",
    "start": [0, 0],
    "goal": [110, 0],
    "obstacles": [{"center": [55, 2], "radius": 10}, {"center": [85, -12], "radius": 6}],
    "planner": {"safety": {"margin_m": 4.0}},
}
DETOUR_SERVICE = {"obstacle_margin_m": 3.0}
# A short leg for the outage test, which runs the mock slower (see test_link_faults.py).
SHORT = {
    "name": "short",
    "start": [0, 0],
    "goal": [55, 0],
    "obstacles": [{"center": [30, 2], "radius": 6}],
    "planner": {"safety": {"margin_m": 4.0}},
}


@dataclass
class Flight:
    report: RunReport
    records: list[dict[str, Any]]
    collisions: list[Any]
    track: list[Any]
    sim_s: float
    up: FaultModel
    down: FaultModel
    setpoint_times: list[float] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)

    def types(self) -> list[str]:
        return [r["type"] for r in self.records]

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [r for r in self.records if r["type"] == kind]

    @property
    def min_clearance_m(self) -> float:
        return min((s.clearance_m for s in self.track), default=math.inf)

    def summary(self) -> dict[str, Any]:
        """The figures docs/reliability.md reports for one flight."""
        return {
            "outcome": self.report.outcome,
            "reason": self.report.reason,
            "sim_s": round(self.sim_s, 1),
            "mission_s": round(self.report.duration_s, 1),
            "collisions": len(self.collisions),
            "min_clearance_m": round(self.min_clearance_m, 2),
            "setpoints": self.report.setpoints_sent,
            "stale_stops": len(self.of_type("telemetry_stale")),
            "resumes": len(self.of_type("telemetry_fresh")),
            "hold_failed": len(self.of_type("hold_failed")),
            "reboots_seen": len(self.of_type("autopilot_reboot")),
            "lost_down": self.down.stats.lost + self.down.stats.outage_lost,
            "lost_up": self.up.stats.lost + self.up.stats.outage_lost,
            "corrupted": self.up.stats.corrupted + self.down.stats.corrupted,
            "bad_packets": self.counters.get("bad", 0),
        }


def scenario(data: dict[str, Any] | None = None) -> Scenario:
    return parse_scenario(data or DETOUR, source="<test>")


@dataclass
class Rig:
    """What a test action may touch during a flight."""

    sitl: MockSitl
    proxy: FaultProxy
    backend: PymavlinkBackend
    service: GuidanceService


Action = tuple[float, Callable[[Rig], None]]


async def _during(rig: Rig, flight_task: asyncio.Task, actions: list[Action]) -> None:
    """Run (sim_time_s, callable(rig)) actions as the sim clock passes them."""
    for at_s, action in sorted(actions, key=lambda a: a[0]):
        # the sim clock lives in the mock's thread: nothing to await but time
        while rig.sitl.t_s < at_s and not flight_task.done():  # noqa: ASYNC110
            await asyncio.sleep(0.005)
        if flight_task.done():
            return
        action(rig)


async def fly(
    spec: FaultSpec | None = None,
    *,
    data: dict[str, Any] | None = None,
    speedup: float = 20.0,
    seed: int = 0,
    service: dict[str, Any] | None = None,
    sim: dict[str, Any] | None = None,
    actions: list[Action] | None = None,
    models: tuple[FaultModel, FaultModel] | None = None,
    log_dir: Path | None = None,
    wall_timeout_s: float = 60.0,
) -> Flight:
    """Fly ``data`` (default :data:`DETOUR`) with ``spec`` on both directions of the link.

    ``service``/``sim`` override config keys; ``actions`` run at given sim times; ``models``
    replaces the two fault models (service->autopilot, autopilot->service) outright.
    """
    sc = scenario(data)
    cfg = load_config()
    svc_cfg = replace(cfg.service, **(DETOUR_SERVICE if service is None else service))
    sim_cfg = replace(cfg.sim, **(sim or {}))
    planner_cfg = replace_nested(cfg.planner, sc.planner_overrides, source=sc.source, key="planner")
    spec = spec or FaultSpec()
    up = FaultModel(spec, seed=2 * seed) if models is None else models[0]  # service -> autopilot
    down = (  # autopilot -> service
        FaultModel(replace(spec, reboots=()), seed=2 * seed + 1) if models is None else models[1]
    )
    records: list[dict[str, Any]] = []
    with MockSitl(sc, sim_cfg, seed=seed, speedup=speedup, endpoints=["udpin:127.0.0.1:0"]) as sitl:
        sim_port = sitl.addresses[0][1]
        async with FaultProxy(
            ("127.0.0.1", 0), ("127.0.0.1", sim_port), up, down, time_scale=speedup
        ) as proxy:
            port = proxy.listen_address[1]
            stack = contextlib.ExitStack()
            events = tlog = None
            if log_dir is not None:
                events = stack.enter_context(EventLog.create(log_dir / "run.events.jsonl"))
                tlog = TlogWriter.create(log_dir / "run.tlog")
            backend = PymavlinkBackend(
                parse_endpoint(f"udpout:127.0.0.1:{port}"),
                clock=AutopilotClock(),
                autopilot=(svc_cfg.autopilot_sysid, svc_cfg.autopilot_compid),
                source=(svc_cfg.source_sysid, svc_cfg.source_compid),
                tlog=tlog,
                signing_key=load_signing_key(svc_cfg.signing_key_file)
                if svc_cfg.signing_key_file
                else None,
                signing_required=svc_cfg.signing_required,
                command_timeout_s=svc_cfg.command_timeout_s,
                command_retries=svc_cfg.command_retries,
            )
            setpoint_times: list[float] = []
            send = backend.send_setpoint

            def timed_send(sp: Any) -> None:
                setpoint_times.append(backend.clock.now())
                send(sp)

            backend.send_setpoint = timed_send  # type: ignore[method-assign]
            svc = GuidanceService(
                svc_cfg,
                planner_cfg,
                backend,
                mission=mission_from_scenario(sc),
                set_guided=True,
                arm=True,
                events=events,
                on_record=records.append,
                seed=seed,
            )
            with stack:
                async with backend:
                    task = asyncio.ensure_future(svc.run())
                    try:
                        await asyncio.wait_for(
                            asyncio.gather(
                                task, _during(Rig(sitl, proxy, backend, svc), task, actions or [])
                            ),
                            wall_timeout_s,
                        )
                    finally:
                        if not task.done():
                            svc.request_stop("test deadline")
                            with contextlib.suppress(Exception):
                                await asyncio.wait_for(task, 10)
                    report = task.result()
                    counters = backend.counters()
    return Flight(
        report,
        records,
        list(sitl.truth.collisions),
        list(sitl.truth.track),
        sitl.t_s,
        up,
        down,
        setpoint_times,
        counters,
    )
