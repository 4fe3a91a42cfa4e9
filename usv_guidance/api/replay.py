"""Fly a scenario on the built-in mock SITL or on the real ArduPilot SITL, judged on its truth.

The mock (:class:`~usv_guidance.sim.server.MockSitl`) and the service run as two tasks of one
event loop and talk only through UDP on 127.0.0.1, exactly as they would with a real autopilot.
At speedup 0 the mock steps as fast as it can and yields to the loop after every 20 ms tick;
the service's clock follows the mock's time_boot_ms, so its setpoint rate, staleness timeout
and planner cadence are those of sim time. The report is the sim's truth (the boat's true
track, not what the service believes).

On the real autopilot (:func:`replay_real_session`, ``replay(..., autopilot="real")``)
ArduPilot's Rover SITL boots at the scenario's start, facing its first goal; the service flies
it over SERIAL0 exactly as on the mock, and the truth is the simulator's own state (SIMSTATE),
read on SERIAL1 (:mod:`.simstate`). Both reports have the same keys.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import os
import time
from collections.abc import Awaitable, Callable, Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..guidance.events import RunPaths, read_events
from ..guidance.service import GuidanceService, RunReport
from ..mavlink.endpoint import free_udp_port, parse_endpoint
from ..planner.metrics import path_length, smoothness
from ..planner.traffic.tracks import closest_approach
from ..scenario import Scenario
from ..sim.server import MockSitl
from ..sim.truth import TruthRecorder
from .ardupilot import ardupilot_sitl, free_instance, scenario_home
from .companion import Companion, Session, session
from .offline import as_scenario
from .simstate import SimstateTruth, follow_simstate

__all__ = ["replay", "replay_session", "replay_real_session", "AUTOPILOTS", "REAL_SPEEDUP"]

log = logging.getLogger(__name__)

AUTOPILOTS = ("mock", "real")
REAL_SPEEDUP = 20.0  # steady on 2 shared cores (sitl/README.md: 40 once lost GPS health)


async def replay(scenario: str | Path | Scenario, config: str | Path | Config | None = None, *,
                 planner: str | None = None, seed: int = 0, speedup: float | None = None,
                 backend: str = "pymavlink", log_dir: str | Path | None = None,
                 max_sim_s: float | None = None,
                 on_record: Callable[[dict[str, Any]], None] | None = None,
                 autopilot: str = "mock",
                 sitl: str | os.PathLike[str] | None = None,
                 linger_s: float = 0.0) -> dict[str, Any]:
    """Fly ``scenario`` with the service in this event loop; the truth report (``reached``,
    ``collisions``, ``path``, ``path_length``, ``escapes``, ``events``, ...).

    ``autopilot="mock"`` (default): the built-in mock, ``speedup`` 0 (as fast as it goes) unless
    given. ``autopilot="real"``: ArduPilot's SITL, its ``start-boat`` at ``sitl`` (the launcher
    or its folder; default $USV_GUIDANCE_ARDUPILOT_SITL), ``speedup`` :data:`REAL_SPEEDUP`
    unless given. ``linger_s``: sim seconds the autopilot keeps running, and its truth kept,
    after the service ends (what the boat does after its end action)."""
    if autopilot not in AUTOPILOTS:
        raise ConfigError("<api>", "autopilot", f"unknown autopilot {autopilot!r} "
                          f"(known: {', '.join(AUTOPILOTS)})")
    if sitl is not None and autopilot != "real":
        raise ConfigError("<api>", "sitl", "a SITL path is only for autopilot='real'")
    sc = as_scenario(scenario)
    sess = session(config, mission=sc, planner=planner, backend=backend, seed=seed,
                   log_dir=log_dir, name=f"replay-{sc.name}")
    if autopilot == "real":
        return await replay_real_session(sess, sc, sitl=sitl, max_sim_s=max_sim_s,
                                         speedup=REAL_SPEEDUP if speedup is None else speedup,
                                         on_record=on_record, linger_s=linger_s)
    return await replay_session(sess, sc, speedup=speedup or 0.0, max_sim_s=max_sim_s,
                                on_record=on_record, linger_s=linger_s)


def _no_guard(_svc: GuidanceService) -> AbstractContextManager[Any]:
    return contextlib.nullcontext()


async def replay_session(
    session: Session, scenario: Scenario, *, speedup: float = 0.0,
    max_sim_s: float | None = None, on_record: Callable[[dict[str, Any]], None] | None = None,
    sitl_hook: Callable[[Any, GuidanceService], None] | None = None,
    extra_endpoints: tuple[str, ...] = (), service_port: int | None = None,
    mock_endpoint: str | None = None, one_shot: bool = True,
    guard: Callable[[GuidanceService], AbstractContextManager[Any]] | None = None,
    linger_s: float = 0.0,
) -> dict[str, Any]:
    """Fly ``scenario`` on a mock SITL in this event loop; the truth report as a dict.

    ``sitl_hook(sitl, service)`` (tests) is called once both exist, from the mock's task;
    ``extra_endpoints`` are further mock links (a GCS), after the service's. A test that puts a
    relay (e.g. :class:`usv_guidance.mavlink.faults.FaultProxy`) between the two gives the service's
    ``service_port`` and the mock's ``mock_endpoint`` (default: straight to the service).
    ``one_shot=False`` runs the service as ``run`` does (it keeps waiting for the next GUIDED;
    the caller's hook ends it with ``service.request_stop``). ``guard(service)``: a context
    held around the flight (the commands install their signal handlers there). ``linger_s``:
    the mock keeps running that many sim seconds after the service's run ends, its truth
    (``path``, ``path_t_s``) kept; ``service_end_sim_s`` is when the run ended.
    """
    port = service_port if service_port is not None else free_udp_port()
    to_service = mock_endpoint or f"udpout:127.0.0.1:{port}"
    endpoint = parse_endpoint(f"udpin:127.0.0.1:{port}")
    budget = _budget_s(session, scenario, max_sim_s)
    holder: dict[str, Any] = {}
    linger = _Linger(linger_s)

    async def beside(backend: Any, svc: Any) -> None:
        sitl = MockSitl(scenario, session.config.sim, seed=session.seed, speedup=speedup,
                        endpoints=[to_service, *extra_endpoints],
                        signing_key=session.signing_key)
        holder["sitl"] = sitl
        if sitl_hook is not None:
            sitl_hook(sitl, svc)
        sitl.autopilot.hooks.append(lambda ap: _budget(ap, svc, budget))
        sitl.autopilot.hooks.append(lambda ap: linger.tick(ap.t_us / 1e6))
        await sitl.run()

    report, paths, wall, ended = await _fly(dataclasses.replace(session, endpoint=endpoint),
                                            beside, one_shot, on_record, guard, linger)
    sitl = holder.get("sitl")
    if sitl is None:  # pragma: no cover - the mock task never ran
        raise ConfigError("<replay>", "sim", "the mock SITL did not start")
    return _truth_report(report, sitl.truth, sitl.t_s, scenario, session, paths, wall, speedup,
                         "mock", service_end_sim_s=ended)


async def replay_real_session(
    session: Session, scenario: Scenario, *, sitl: str | os.PathLike[str] | None = None,
    speedup: float = REAL_SPEEDUP, max_sim_s: float | None = None,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    guard: Callable[[GuidanceService], AbstractContextManager[Any]] | None = None,
    instance: int | None = None, workdir: str | os.PathLike[str] | None = None,
    params: Sequence[str | os.PathLike[str]] = (),
    linger_s: float = 0.0,
) -> dict[str, Any]:
    """Fly ``scenario`` on ArduPilot's real Rover SITL; the truth report as a dict, with the
    keys of :func:`replay_session`'s.

    SITL (``start-boat`` at ``sitl``, else $USV_GUIDANCE_ARDUPILOT_SITL) boots at the scenario's
    start facing its first goal, in ``instance`` (default: the first free from 100) at
    ``speedup``; the service connects to SERIAL0 at once, with no wait for the boot (its own
    ``service.connect_timeout_s`` must cover the ~45 s of sim time before Rover arms in
    GUIDED). SIMSTATE on SERIAL1 is the truth. The SITL is killed on return, also on error;
    starting and killing it blocks this loop briefly (a second at most, normally).
    Raises :class:`~usv_guidance.api.ardupilot.ArduPilotSitlError` when SITL is not found or
    does not start. ``linger_s``: as :func:`replay_session`'s, SITL and SIMSTATE kept running.
    """
    budget = _budget_s(session, scenario, max_sim_s)
    if scenario.vessels:  # SIM_AIS draws its own random vessels, which never move
        log.warning("%s: its %d vessels are not flown on the real SITL (its AIS simulator "
                    "cannot place or move them): the water only", scenario.name,
                    len(scenario.vessels))
    cfg = session.config.service
    ap_ids = (cfg.autopilot_sysid, cfg.autopilot_compid)
    truth = SimstateTruth(scenario, session.config.sim.hull_radius_m, ap_ids)
    linger = _Linger(linger_s)
    where = instance if instance is not None else free_instance()
    with ardupilot_sitl(sitl, instance=where, speedup=speedup, home=scenario_home(scenario),
                        workdir=workdir, params=params) as running:

        async def beside(_backend: Any, svc: GuidanceService) -> None:
            def over_budget(t: SimstateTruth) -> None:
                linger.tick(t.t_s)
                if t.t_s > budget:
                    svc.request_stop(f"sim time budget of {budget:.0f} s used up")

            await follow_simstate(running.serial_url(1), truth, autopilot=ap_ids,
                                  on_message=over_budget)

        report, paths, wall, ended = await _fly(
            dataclasses.replace(session, endpoint=parse_endpoint(running.url)), beside, True,
            on_record, guard, linger)
    return _truth_report(report, truth.recorder, truth.t_s, scenario, session, paths, wall,
                         speedup, "real", vessels_not_flown=len(scenario.vessels),
                         service_end_sim_s=ended)


async def _fly(sess: Session, beside: Callable[[Any, GuidanceService], Awaitable[None]],
               one_shot: bool, on_record: Callable[[dict[str, Any]], None] | None,
               guard: Callable[[GuidanceService], AbstractContextManager[Any]] | None,
               linger: _Linger,
               ) -> tuple[RunReport, RunPaths | None, float, float]:
    """The service as the commands fly it, with the SITL's side task ``beside`` (kept on for
    ``linger``); wall time, sim time the service ended."""
    wall0 = time.perf_counter()
    async with Companion(sess, one_shot=one_shot, set_guided=one_shot, arm=True,
                         on_record=on_record) as boat:
        assert boat.service is not None
        side = asyncio.ensure_future(beside(boat.backend, boat.service))
        try:
            with (guard or _no_guard)(boat.service):
                report = await boat.run()
            ended = await linger.after(side)
        finally:
            side.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await side
        paths = boat.paths
    return report, paths, time.perf_counter() - wall0, ended


class _Linger:
    """Keeps the SITL's side task on for ``seconds`` of sim time after the service's run ends;
    ``tick`` is fed the sim time from the SITL's side."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self.now_s = 0.0
        self.ended_s: float | None = None
        self._over = asyncio.Event()

    def tick(self, t_s: float) -> None:
        self.now_s = t_s
        if self.ended_s is not None and t_s - self.ended_s >= self.seconds:
            self._over.set()

    async def after(self, side: asyncio.Future[None]) -> float:
        """Wait out the seconds (or the side's end); the sim time the service ended."""
        self.ended_s = self.now_s
        if self.seconds > 0:
            over = asyncio.ensure_future(self._over.wait())
            try:
                await asyncio.wait({side, over}, return_when=asyncio.FIRST_COMPLETED)
            finally:
                over.cancel()
        return self.ended_s


def _budget_s(session: Session, scenario: Scenario, max_sim_s: float | None) -> float:
    """Sim seconds before the replay gives up: given, or 4x the straight legs plus 300 s."""
    if max_sim_s is not None:
        return max_sim_s
    legs = np.vstack([scenario.start[None, :], scenario.goals])
    return 4.0 * path_length(legs) / session.config.service.cruise_speed_m_s + 300.0


def _budget(ap: Any, svc: Any, budget_s: float) -> None:
    if ap.t_us / 1e6 > budget_s:
        svc.request_stop(f"sim time budget of {budget_s:.0f} s used up")


def _truth_report(report: RunReport, truth: TruthRecorder, sim_s: float, scenario: Scenario,
                  session: Session, paths: RunPaths | None, wall_s: float, speedup: float,
                  autopilot: str, *, service_end_sim_s: float,
                  vessels_not_flown: int = 0) -> dict[str, Any]:
    """The truth of one flight (the mock's record, or SIMSTATE fed through the same recorder);
    ``vessels_not_flown``: the scenario's vessels the autopilot could not put on the water;
    ``service_end_sim_s``: when the service's run ended (the truth may go on past it)."""
    track, contacts = truth.track, truth.collisions
    path = np.array([[r.n_m, r.e_m] for r in track], dtype=float).reshape(-1, 2)
    tolerance = float(session.planner_config.goal_tolerance_m)
    reached_truth = _visits_in_order(path, scenario.goals, tolerance + 1.0)
    sum_deg, max_deg = smoothness(path) if len(path) > 2 else (0.0, 0.0)
    final_error = float(np.hypot(*(path[-1] - scenario.goal))) if len(path) else math.inf
    logged = read_events(paths.events) if paths is not None else []
    return {
        "scenario": scenario.name,
        "planner": session.planner,
        "backend": session.backend,
        "seed": session.seed,
        "speedup": speedup,
        "autopilot": autopilot,
        "reached": bool(report.reached and reached_truth and not contacts
                        and not truth.vessel_collisions),
        "service_outcome": report.outcome,
        "reason": report.reason,
        "legs": report.legs,
        "legs_reached": report.legs_reached,
        "collisions": len(contacts),
        "collision_events": [c.__dict__ for c in contacts],
        "vessel_collisions": len(truth.vessel_collisions),
        "vessel_closest_m": _vessel_closest(truth),
        "vessels_not_flown": vessels_not_flown,
        "path": path.tolist(),
        "path_t_s": [r.t_s for r in track],
        "path_length": path_length(path) if len(path) > 1 else 0.0,
        "final_error": final_error,
        "escapes": sum(e["kind"] == "escape_ended" for e in report.events),
        "traps": sum(e["kind"] == "trap_detected" for e in report.events),
        "events": report.events,
        "duration_s": report.duration_s,
        "sim_s": sim_s,
        "service_end_sim_s": service_end_sim_s,
        "wall_s": wall_s,
        "setpoints_sent": report.setpoints_sent,
        "smoothness": {"heading_change_sum_deg": sum_deg, "heading_change_max_deg": max_deg},
        "counters": report.counters,
        "log": {"events": str(paths.events) if paths else None,
                "tlog": str(paths.tlog) if paths else None, "records": len(logged)},
    }


def _vessel_closest(truth: TruthRecorder) -> dict[str, float]:
    """The smallest true distance from the hull centre to each vessel, m (exact between the
    truth rows, both moving straight between them)."""
    rows = [r for r in truth.track if r.vessels]
    if not rows:
        return {}
    own = np.array([[r.n_m, r.e_m] for r in rows])
    them = np.array([r.vessels for r in rows], dtype=float)  # (N, V, 2)
    return {v.name: closest_approach(own, them[:, i])[0]
            for i, v in enumerate(truth.vessels)}


def _visits_in_order(path: np.ndarray, goals: np.ndarray, tolerance: float) -> bool:
    """True when the track comes within ``tolerance`` of every goal, in order."""
    i = 0
    for g in goals:
        d = np.hypot(*(path[i:] - g).T) if len(path[i:]) else np.zeros(0)
        hits = np.flatnonzero(d <= tolerance)
        if not len(hits):
            return False
        i += int(hits[0])
    return True
