"""Reliability flights: one mission through a faulty link, judged on the mock's truth.

:func:`fly` flies one mission with the mock SITL in its thread and a fault relay and the
service in the caller's event loop. The service talks to the mock only over UDP loopback,
through a :class:`~usv_guidance.mavlink.faults.FaultProxy` whose models run on sim seconds
(the relay's time scale is the mock's speed-up), so "300 ms latency" or "outage 20:5" mean
300 ms and 20-25 s of the mock's sim time. The :class:`Flight` holds the service's report, its
records, the setpoint times and the sim's truth. Tests (tests/testing, tests/guidance) and
docs/reliability.md use it; :data:`FAULT_CASES` / :func:`fault_table` are the report's flight
table (``python -m usv_guidance.testing.soak --faults-table SEEDS`` prints it). The long soak
is :mod:`usv_guidance.testing.soak`.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..api import Companion, session
from ..config import Config, load_config
from ..guidance.backends.codec import CodecBackend
from ..guidance.service import GuidanceService, RunReport
from ..mavlink.faults import FaultModel, FaultProxy, FaultSpec
from ..scenario import Scenario, parse_scenario
from ..sim.server import MockSitl

# Obstacles on and beside the line: the planner has to steer round them, so a bad link can
# cause a collision. The planner's margin is wider than the default: with the default the boat
# can hit these obstacles even on a perfect link (see docs/reliability.md), and a fault test
# needs a clean baseline. The service's margin is pinned (it equals today's default).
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
    """One flight's results: the service's report and records, the sim's truth, the models."""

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
    backend: CodecBackend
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


def companion(config: Config, sc: Scenario, port: int, *, one_shot: bool,
               log_dir: Path | None, name: str,
               on_record: Callable[[dict[str, Any]], None], seed: int) -> Companion:
    """The service on ``udpout:127.0.0.1:port`` exactly as the commands build it (the public
    API's :class:`Companion`), arming and selecting GUIDED itself."""
    sess = session(config, connect=f"udpout:127.0.0.1:{port}", mission=sc, seed=seed,
                   log_dir=log_dir, name=name)
    return Companion(sess, one_shot=one_shot, set_guided=True, arm=True, on_record=on_record)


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
    mock: dict[str, Any] | None = None,
    log_dir: Path | None = None,
    wall_timeout_s: float = 60.0,
) -> Flight:
    """Fly ``data`` (default :data:`DETOUR`) with ``spec`` on both directions of the link.

    ``service``/``sim`` override config keys; ``actions`` run at given sim times; ``models``
    replaces the two fault models (service->autopilot, autopilot->service) outright; ``mock``
    passes keywords to :class:`MockSitl` (``signing_key``, ``reboots_s``). The spec's
    ``reboots`` are handed to the mock too.
    """
    sc = scenario(data)
    cfg = load_config()
    svc_cfg = replace(cfg.service, **(DETOUR_SERVICE if service is None else service))
    sim_cfg = replace(cfg.sim, **(sim or {}))
    config = replace(cfg, service=svc_cfg, sim=sim_cfg)
    spec = spec or FaultSpec()
    if spec.reboots:
        mock = {**(mock or {}), "reboots_s": tuple(spec.reboots)}
    up = FaultModel(spec, seed=2 * seed) if models is None else models[0]  # service -> autopilot
    down = (  # autopilot -> service
        FaultModel(replace(spec, reboots=()), seed=2 * seed + 1) if models is None else models[1]
    )
    records: list[dict[str, Any]] = []
    # on link 0 the mock, like ArduPilot, accepts unsigned packets even with signing on (its
    # "secure channel"): put the service on link 1 when the mock signs
    links = 2 if mock and mock.get("signing_key") else 1
    with MockSitl(
        sc,
        sim_cfg,
        seed=seed,
        speedup=speedup,
        endpoints=["udpin:127.0.0.1:0"] * links,
        **(mock or {}),
    ) as sitl:
        sim_port = sitl.addresses[-1][1]
        async with FaultProxy(
            ("127.0.0.1", 0), ("127.0.0.1", sim_port), up, down, time_scale=speedup or 1.0
        ) as proxy:
            port = proxy.listen_address[1]
            setpoint_times: list[float] = []
            boat = companion(config, sc, port, one_shot=True, log_dir=log_dir, name="flight",
                              on_record=records.append, seed=seed)
            async with boat:
                backend, svc = boat.backend, boat.service
                assert svc is not None
                send = backend.send_setpoint

                def timed_send(sp: Any) -> None:
                    setpoint_times.append(backend.clock.now())
                    send(sp)

                backend.send_setpoint = timed_send  # nothing is streamed before run()
                task = asyncio.ensure_future(boat.run())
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


# ------------------------------------------------------------------------------ the fault table
# (name, spec, fly() keywords): the flights of ``--faults-table`` (docs/reliability.md's table;
# tests/testing/test_fault_flights.py flies the same cases).
FAULT_CASES: list[tuple[str, FaultSpec, dict[str, Any]]] = [
    ("clean link", FaultSpec(), {}),
    (
        "clean link, shipped planner margin",
        FaultSpec(),
        {"data": {k: v for k, v in DETOUR.items() if k != "planner"}},
    ),
    ("loss 30 %", FaultSpec(loss=0.3), {"seed": 2}),
    ("latency 300 +- 100 ms", FaultSpec(latency_ms=300, jitter_ms=100), {}),
    ("duplicate + reorder 20 %", FaultSpec(duplicate=0.2, reorder=0.2), {}),
    ("corrupt 20 %", FaultSpec(corrupt=0.2), {}),
    (
        "all at once",
        FaultSpec(loss=0.3, latency_ms=300, jitter_ms=100, duplicate=0.1, reorder=0.1, corrupt=0.1),
        {"seed": 2},
    ),
    (
        "5 s outage at 12 s",
        FaultSpec(outages=((12.0, 5.0),)),
        {"data": SHORT, "speedup": 4.0, "service": {**DETOUR_SERVICE, "stale_timeout_s": 1.0}},
    ),
    ("autopilot reboot at 30 s", FaultSpec(reboots=(30.0,)), {}),
]


async def fault_table(seeds: int = 1) -> list[dict[str, Any]]:
    """Fly every case of :data:`FAULT_CASES` (``seeds`` times, seed offset) and summarise."""
    rows = []
    for name, spec, kw in FAULT_CASES:
        for k in range(seeds):
            kw2 = {**kw, "seed": kw.get("seed", 0) + k}
            f = await fly(spec, **kw2)
            rows.append({"case": name, "seed": kw2["seed"], **f.summary()})
    return rows
