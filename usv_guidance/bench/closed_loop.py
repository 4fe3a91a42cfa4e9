"""Closed loop: the guidance service flying the mock SITL over MAVLink on loopback.

Each case runs the mock (:class:`usv_guidance.sim.server.MockSitl`) in a spawned process of its
own, listening on ``udpin:127.0.0.1:<free port>``, as a real SITL would run beside the
companion; the service (:class:`usv_guidance.guidance.service.GuidanceService` over the
pymavlink backend,
``udpout`` to that port) runs here with the config's ``service`` section, arms, selects GUIDED
and flies the scenario. The sim's truth track then gives the same metrics as the offline
quality bench, compared with the offline kinematic plan of the same planner and seed.

Latency is measured in wall time inside the service process: a position is *received* when the
backend's dispatch of a message advances the vehicle state's position sequence; its setpoint is
*computed* when the service builds the setpoint from that position, and *sent* when that
setpoint first leaves through the backend. The service streams on its own timer
(``setpoint_rate_hz``), so sent - received includes the wait for the next stream tick; both
are reported. Latency runs at real time (speedup 1), with the mock in its own process; the
quality cases fly as ``replay`` does (mock and service in one event loop) at speedup 0 (as fast
as possible), where the mock's real-time factor is also read (sim seconds / wall seconds).

Where ArduPilot's real Rover SITL is found (``sitl=`` or $USV_GUIDANCE_ARDUPILOT_SITL), every
scenario shipped in ``configs/scenarios/`` is also flown on it as ``usv-guidance replay
--autopilot real`` flies them (booted at the case's start, the service connecting at once with
no wait for the boot, truth from its SIMSTATE), each beside the same scenario on the mock;
elsewhere that table is skipped with a note saying why.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import multiprocessing
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..api import Companion, replay_real_session, replay_session, session
from ..api.ardupilot import ArduPilotSitlError, find_start_boat
from ..api.replay import REAL_SPEEDUP
from ..config import Config
from ..errors import UsvGuidanceError
from ..planner.geometry import point_segment_distance
from ..planner.kinematic import run as run_offline
from ..planner.metrics import collisions as count_collisions
from ..planner.metrics import min_clearance
from ..scenario import Scenario, load_scenario
from .markdown import Plots, fmt, pct, plot_paths, table
from .quality import path_metrics, scenario_config
from .results import Goal, PartResults

__all__ = ["LoopResult", "fly", "fly_in_loop", "fly_real", "idle_realtime_factor", "resample",
           "max_deviation", "shipped_scenarios", "bench_part", "ClosedLoopResults", "real_section"]

_RANDOM_SUBSET = 6  # random fields flown in the full bench (the quick bench flies none)
# A just-booted Rover arms in GUIDED ~45 s of sim time after boot (sitl/README.md); the service
# must wait that long for it, so the real flights get at least this connect timeout.
_REAL_CONNECT_TIMEOUT_S = 120.0
_SHIPPED = Path(__file__).resolve().parents[1] / "data" / "scenarios"  # = configs/scenarios


def shipped_scenarios() -> list[Scenario]:
    """Every scenario shipped in ``configs/scenarios/``, by file name."""
    return [load_scenario(p) for p in sorted(_SHIPPED.glob("*.yaml"))]


@dataclass(frozen=True)
class LoopResult:
    """One closed-loop flight: the service's report, the truth track and the latencies."""

    scenario: str
    speedup: float
    outcome: str
    reached: bool
    track: np.ndarray  # (N, 2) truth [n, e], m
    hull_contacts: int
    sim_s: float
    wall_s: float
    plan_ms: tuple[float, ...]
    send_ms: tuple[float, ...]
    setpoints_sent: int

    @property
    def realtime_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.nan


# ---------------------------------------------------------------------- the mock's process
def _mock_main(sc: Scenario, sim_cfg: Any, seed: int, speedup: float, conn: Any) -> None:
    """Spawned: run the mock until the parent says stop, then send back the truth."""
    from ..sim.server import MockSitl

    sitl = MockSitl(sc, sim_cfg, seed=seed, speedup=speedup,
                    endpoints=["udpin:127.0.0.1:0"], wait_for_peer=True)
    sitl.start()
    conn.send(sitl.addresses[0][1])
    try:
        conn.poll(None)  # the stop request (or the parent gone)
    finally:
        sitl.stop()
        track = np.array([[s.n_m, s.e_m] for s in sitl.truth.track]).reshape(-1, 2)
        conn.send({"track": track, "contacts": len(sitl.truth.collisions), "sim_s": sitl.t_s,
                   "wall_s": sitl.wall_s})


def _idle_main(sc: Scenario, sim_cfg: Any, sim_s: float, conn: Any) -> None:
    """Spawned: the mock alone, no client, as fast as it goes for ``sim_s``; send sim/wall."""
    from ..sim.server import MockSitl

    sitl = MockSitl(sc, sim_cfg, speedup=0.0, endpoints=["udpin:127.0.0.1:0"],
                    wait_for_peer=False, duration_s=sim_s)
    t0 = time.monotonic()
    sitl.start()
    sitl.wait(600.0)
    wall = time.monotonic() - t0
    sitl.stop()
    conn.send((sitl.t_s, wall))


def idle_realtime_factor(sc: Scenario, config: Config, *, sim_s: float = 300.0) -> float:
    """The mock's real-time factor with no client at all (its own stepping cost alone)."""
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_idle_main, args=(sc, config.sim, sim_s, child),
                       name="usv-bench-mock-idle", daemon=True)
    proc.start()
    try:
        if not parent.poll(120.0):
            raise RuntimeError("the idle mock SITL did not finish within 120 s")
        sim, wall = parent.recv()
    finally:
        proc.join(10.0)
        if proc.is_alive():
            proc.terminate()
    return sim / wall if wall > 0 else math.nan


# ---------------------------------------------------------------------- the service side
def fly(sc: Scenario, config: Config, *, planner: str = "improved", speedup: float = 0.0,
        seed: int = 0, timeout_s: float = 300.0) -> LoopResult:
    """Fly ``sc`` with the service against a mock in its own process; wall time bounded."""
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_mock_main, args=(sc, config.sim, seed, speedup, child),
                       name="usv-bench-mock", daemon=True)
    proc.start()
    try:
        if not parent.poll(30.0):
            raise RuntimeError("the mock SITL did not start within 30 s")
        port = int(parent.recv())
        report, timings = asyncio.run(_service(sc, config, port, planner, seed, timeout_s))
        parent.send("stop")
        if not parent.poll(30.0):
            raise RuntimeError("the mock SITL did not report its truth within 30 s")
        truth = parent.recv()
    finally:
        proc.join(10.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(5.0)
    return LoopResult(
        scenario=sc.name, speedup=speedup, outcome=report.outcome, reached=report.reached,
        track=truth["track"], hull_contacts=int(truth["contacts"]), sim_s=float(truth["sim_s"]),
        wall_s=float(truth["wall_s"]), plan_ms=tuple(timings.plan_ms),
        send_ms=tuple(timings.send_ms),
        setpoints_sent=report.setpoints_sent,
    )


def fly_in_loop(sc: Scenario, config: Config, *, planner: str = "improved", seed: int = 0,
                timeout_s: float = 300.0) -> LoopResult:
    """Fly ``sc`` as ``usv-guidance replay`` does: mock and service as two tasks of one event
    loop over UDP loopback at speedup 0. The mock yields to the loop every tick, so the
    service is never outrun, and the flight is reproducible; a mock in another process at
    speedup 0 runs ahead of the service by however long the OS takes to schedule it."""
    services: list[Any] = []

    def hook(_sitl: Any, svc: Any) -> None:
        services.append(svc)

    with tempfile.TemporaryDirectory(prefix="usv-bench-") as logs:
        sess = session(config, mission=sc, planner=planner, seed=seed, log_dir=logs,
                       name=f"bench-{sc.name}")

        async def go() -> dict[str, Any]:
            async with asyncio.timeout(timeout_s):
                return await replay_session(sess, sc, speedup=0.0, sitl_hook=hook)

        r = asyncio.run(go())
    return _loop_result(sc, r, services[0])


def fly_real(sc: Scenario, config: Config, start_boat: str | os.PathLike[str] | None = None, *,
             planner: str = "improved", seed: int = 0, speedup: float = REAL_SPEEDUP,
             timeout_s: float = 600.0) -> LoopResult:
    """Fly ``sc`` as ``usv-guidance replay --autopilot real`` does: ArduPilot's SITL booted at
    the start, the service on SERIAL0 at once, truth from SIMSTATE; wall time bounded."""
    services: list[Any] = []

    def grab(svc: Any) -> contextlib.AbstractContextManager[None]:
        services.append(svc)
        return contextlib.nullcontext()

    svc_cfg = config.service
    if svc_cfg.connect_timeout_s < _REAL_CONNECT_TIMEOUT_S:
        svc_cfg = dataclasses.replace(svc_cfg, connect_timeout_s=_REAL_CONNECT_TIMEOUT_S)
    with tempfile.TemporaryDirectory(prefix="usv-bench-") as logs:
        sess = session(dataclasses.replace(config, service=svc_cfg), mission=sc,
                       planner=planner, seed=seed, log_dir=logs, name=f"bench-real-{sc.name}")

        async def go() -> dict[str, Any]:
            async with asyncio.timeout(timeout_s):
                return await replay_real_session(sess, sc, sitl=start_boat, speedup=speedup,
                                                 guard=grab)

        r = asyncio.run(go())
    return _loop_result(sc, r, services[0])


def _loop_result(sc: Scenario, r: dict[str, Any], service: Any) -> LoopResult:
    """A replay's truth report (mock or real) as a LoopResult, with the service's timings."""
    timings = service.timings
    return LoopResult(
        scenario=sc.name, speedup=float(r["speedup"]), outcome=r["service_outcome"],
        reached=r["reached"], track=np.asarray(r["path"], dtype=float).reshape(-1, 2),
        hull_contacts=int(r["collisions"]), sim_s=float(r["sim_s"]), wall_s=float(r["wall_s"]),
        plan_ms=tuple(timings.plan_ms), send_ms=tuple(timings.send_ms),
        setpoints_sent=int(r["setpoints_sent"]),
    )


async def _service(sc: Scenario, config: Config, port: int, planner: str, seed: int,
                   timeout_s: float) -> tuple[Any, Any]:
    """The service as ``mission start --arm --set-guided`` flies it, against the mock's port."""
    sess = session(config, connect=f"udpout:127.0.0.1:{port}", mission=sc, planner=planner,
                   seed=seed)
    async with Companion(sess, one_shot=True, set_guided=True, arm=True) as boat:
        assert boat.service is not None
        try:
            async with asyncio.timeout(timeout_s):
                report = await boat.run()
        except TimeoutError:
            boat.request_stop("bench timeout")
            report = boat.report
        return report, boat.service.timings


# ---------------------------------------------------------------------- geometry
def resample(path: np.ndarray, spacing_m: float) -> np.ndarray:
    """The path re-sampled every ``spacing_m`` of arc length (end points kept)."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return p
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if s[-1] <= 0:
        return p[:1]
    t = np.append(np.arange(0.0, s[-1], spacing_m), s[-1])
    return np.column_stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])])


def max_deviation(track: np.ndarray, reference: np.ndarray, *, chunk: int = 2048) -> float:
    """Largest distance from a track point to the reference polyline, m."""
    ref = np.asarray(reference, dtype=float).reshape(-1, 2)
    pts = np.asarray(track, dtype=float).reshape(-1, 2)
    if len(ref) < 2 or not len(pts):
        return math.nan
    a, b = ref[:-1], ref[1:]
    worst = 0.0
    for k in range(0, len(pts), chunk):
        d = point_segment_distance(pts[k:k + chunk, None, :], a, b).min(axis=1)
        worst = max(worst, float(d.max()))
    return worst


# ---------------------------------------------------------------------- the bench part
def _compare(res: LoopResult, sc: Scenario, config: Config, planner: str, seed: int
             ) -> dict[str, Any]:
    cfg = scenario_config(config.planner, sc)
    off = run_offline(planner, cfg, sc.obstacles, sc.start, sc.goals, seed=seed)
    step = cfg.step_m
    track = resample(res.track, step)  # the same spacing as the offline plan's steps
    m = path_metrics(track, sc.obstacles)
    o = path_metrics(off.path, sc.obstacles)
    final = float(np.hypot(*(sc.goal - res.track[-1]))) if len(res.track) else math.nan
    return {
        "scenario": sc.name, "outcome": res.outcome, "reached": res.reached,
        "collisions": res.hull_contacts,
        "segment_collisions": count_collisions(res.track, sc.obstacles),
        "path_length_m": m.length_m, "offline_length_m": o.length_m,
        "offline_reached": off.reached,
        "length_diff": m.length_m / o.length_m - 1 if o.length_m > 0 else math.nan,
        "heading_sum_deg": m.heading_sum_deg, "offline_heading_sum_deg": o.heading_sum_deg,
        "heading_per_100m_deg": m.heading_per_100m_deg,
        # on the truth track itself: the resampled one's chords cut the corners
        "min_clearance_m": min_clearance(res.track, sc.obstacles), "final_error_m": final,
        "max_deviation_m": max_deviation(res.track, off.path),
        "sim_s": res.sim_s, "wall_s": res.wall_s, "realtime_factor": res.realtime_factor,
        "setpoints_sent": res.setpoints_sent,
    }


def _example(res: LoopResult, sc: Scenario, config: Config, planner: str, seed: int
             ) -> dict[str, Any]:
    off = run_offline(planner, scenario_config(config.planner, sc), sc.obstacles, sc.start,
                      sc.goals, seed=seed)
    return {
        "start": sc.start.tolist(), "goal": sc.goal.tolist(),
        "circles": [[*c.tolist(), float(r)] for c, r in
                    zip(sc.obstacles.centers, sc.obstacles.radii, strict=True)],
        "polygons": [p.tolist() for p in sc.obstacles.polygons],
        "optimal": [], "virtual_targets": {},
        "paths": {"sim truth": resample(res.track, 2.0).tolist(),
                  "offline plan": off.path.tolist()},
    }


def _stats(ms: list[float]) -> dict[str, Any]:
    """p50/p99/max, and the p99 without the first tick (the planner's cold start)."""
    a = np.asarray(ms, dtype=float)
    if not len(a):
        return {"samples": 0, "p50_ms": None, "p99_ms": None, "max_ms": None,
                "first_ms": None, "p99_after_first_ms": None}
    rest = a[1:]
    return {"samples": int(len(a)), "p50_ms": float(np.median(a)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
            "first_ms": float(a[0]),
            "p99_after_first_ms": float(np.percentile(rest, 99)) if len(rest) else None}


def _real_part(cases: list[Scenario], config: Config, rows: list[dict[str, Any]],
               sitl: str | os.PathLike[str] | None, planner: str, seed: int,
               progress: Callable[[str], None] | None) -> dict[str, Any]:
    """The paper's cases on the real autopilot, each beside its mock row; or why not."""
    try:
        start_boat = find_start_boat(sitl)
    except ArduPilotSitlError as exc:
        return {"missing": f"the real ArduPilot SITL was not found ({exc})", "cases": []}
    mock = {r["scenario"]: r for r in rows}
    out = []
    for sc in cases:
        # Real SITL's AIS simulator (SIM_AIS) draws its own random vessels that never move:
        # a scenario's traffic cannot be put on it, so such a case flies the water alone.
        note = (f"{len(sc.vessels)} vessels not simulated on real SITL" if sc.vessels
                else None)
        if progress:
            progress(f"{sc.name} on the real autopilot at {REAL_SPEEDUP:g}x")
        try:
            res = fly_real(sc, config, start_boat, planner=planner, seed=seed)
        except (TimeoutError, UsvGuidanceError) as exc:  # one case failing is a result too
            out.append({"scenario": sc.name, "error": str(exc).splitlines()[0] or repr(exc),
                        "mock": mock.get(sc.name), "note": note})
            continue
        out.append({**_compare(res, sc, config, planner, seed), "mock": mock.get(sc.name),
                    "note": note})
    return {"speedup": REAL_SPEEDUP, "connect_timeout_s": max(
        config.service.connect_timeout_s, _REAL_CONNECT_TIMEOUT_S), "cases": out}


def _mock_beside(cases: list[Scenario], rows: list[dict[str, Any]], config: Config,
                 sitl: str | os.PathLike[str] | None, planner: str, seed: int,
                 timeout_s: float, progress: Callable[[str], None] | None
                 ) -> list[dict[str, Any]]:
    """The mock's rows for the real table's cases it has not flown yet (none without SITL)."""
    try:
        find_start_boat(sitl)
    except ArduPilotSitlError:
        return []
    done = {r["scenario"] for r in rows}
    out = []
    for sc in cases:
        if sc.name in done:
            continue
        if progress:
            progress(f"{sc.name} on the mock (beside the real autopilot)")
        res = fly_in_loop(sc, config, planner=planner, seed=seed, timeout_s=timeout_s)
        out.append(_compare(res, sc, config, planner, seed))
    return out


def bench_part(config: Config, *, quick: bool = False, planner: str = "improved",
               seed: int = 0, progress: Callable[[str], None] | None = None,
               sitl: str | os.PathLike[str] | None = None) -> ClosedLoopResults:
    """The closed-loop section: paper cases (+ random fields) at full speed, latency at 1x,
    and the paper cases on ArduPilot's real SITL where it is found (``sitl``: its
    ``start-boat`` or folder; default $USV_GUIDANCE_ARDUPILOT_SITL)."""
    from .suites import paper_cases, random_suite

    papers = paper_cases()
    cases = papers[:1] if quick else papers + random_suite(count=_RANDOM_SUBSET)
    case_timeout = 45.0 if quick else 120.0
    rows, examples, rtf, fast_plan, fast_send = [], {}, [], [], []
    for sc in cases:
        if progress:
            progress(sc.name)
        res = fly_in_loop(sc, config, planner=planner, seed=seed, timeout_s=case_timeout)
        rows.append(_compare(res, sc, config, planner, seed))
        rtf.append(res.realtime_factor)
        fast_plan += res.plan_ms
        fast_send += res.send_ms
        if sc.name in ("collinear", "u_trap"):
            examples[sc.name] = _example(res, sc, config, planner, seed)
    real_cases = papers[:1] if quick else shipped_scenarios()
    beside = _mock_beside(real_cases, rows, config, sitl, planner, seed, case_timeout, progress)
    real = _real_part(real_cases, config, rows + beside, sitl, planner, seed, progress)
    # Latency at real time on the collinear case, for a bounded stretch of the flight.
    lat_case = next(sc for sc in papers if sc.name == "collinear")
    lat_s = 20.0 if quick else 120.0
    if progress:
        progress(f"{lat_case.name} at 1x for {lat_s:.0f} s (latency)")
    lat = fly(lat_case, config, planner=planner, speedup=1.0, seed=seed, timeout_s=lat_s)
    if progress:
        progress("the mock alone, no client (real-time factor)")
    idle = idle_realtime_factor(lat_case, config, sim_s=100.0 if quick else 300.0)
    svc = config.service
    return ClosedLoopResults({
        "planner": planner,
        "step_m": config.planner.step_m,
        "method": (
            "The service (pymavlink backend, config `service` section: telemetry "
            f"{svc.telemetry_rate_hz:g} Hz, setpoints {svc.setpoint_rate_hz:g} Hz, clock "
            f"`{svc.clock}`) flies each case as `usv-guidance replay` does: the mock SITL and the "
            "service as two tasks of one event loop over UDP on 127.0.0.1, at speedup 0 (as fast "
            "as the mock can go, yielding every tick), each bounded to "
            f"{case_timeout:.0f} s of wall time. Metrics come from the sim's truth track "
            f"re-sampled every {config.planner.step_m:g} m (the offline step), against the "
            "offline kinematic plan of the same planner and seed. *Hull contacts* are the "
            f"truth recorder's contact episodes (hull radius {config.sim.hull_radius_m:g} m); "
            "*max deviation* is the farthest truth point from the offline path."),
        "cases": rows,
        "real": real,
        "latency": {**_stats(list(lat.send_ms)), "plan": _stats(list(lat.plan_ms)),
                    "case": lat_case.name, "speedup": 1.0, "wall_s": lat.wall_s,
                    "setpoints_sent": lat.setpoints_sent,
                    "fast": {**_stats(fast_send), "plan": _stats(fast_plan)}},
        "realtime_factor": {"median": float(np.median(rtf)), "min": float(np.min(rtf)),
                            "runs": len(rtf), "idle": idle},
        "examples": examples,
    })


# ---------------------------------------------------------------------- the report's section
_GOALS = ("service loop latency p99 <= 5 ms", "mock SITL >= 100x real time")


@dataclass(frozen=True)
class ClosedLoopResults(PartResults):
    """The closed-loop part: the service flying the mock (and real SITL), loop latency, the
    mock's real-time factor."""

    GOALS = _GOALS

    def goals(self) -> list[Goal]:
        return _goals(self.data, self.meta)

    def section(self, plots: Plots) -> list[str]:
        return _section(self.data, plots)


def _goals(c: dict[str, Any], meta: dict[str, Any]) -> list[Goal]:
    names = _GOALS
    if c.get("latency") is None or c["latency"].get("p99_ms") is None:
        return [Goal.not_measured(n, c.get("missing", "not measured")) for n in names]
    lat = c["latency"]["p99_ms"]
    rtf = c["realtime_factor"]["median"]
    return [
        Goal(names[0], "<= 5 ms", f"{lat:.2f} ms (at 1x, {c['latency']['samples']} ticks)",
             lat <= 5.0,
             "" if lat <= 5.0 else f"{lat - 5.0:.2f} ms over", why=partial(_why_latency, c)),
        Goal(names[1], ">= 100x", f"{rtf:.0f}x", rtf >= 100.0,
             "" if rtf >= 100.0 else f"{100.0 - rtf:.0f}x short",
             why=partial(_why_realtime, c, meta)),
    ]


def _why_latency(c: dict[str, Any]) -> str:
    lat = c["latency"]
    return (f"The first planning tick, which comes straight after the service's start-up "
            f"sequence (GUIDED, arming, mission start), took {fmt(lat['first_ms'], 1)} ms; "
            f"after it the p99 is {fmt(lat['p99_after_first_ms'], 2)} ms over "
            f"{lat['samples'] - 1} ticks. With one planning tick per "
            f"{c.get('step_m', '?')} m of travel the real-time run has few ticks, so its "
            "p99 is close to its maximum.")


def _why_realtime(c: dict[str, Any], meta: dict[str, Any]) -> str:
    rtf = c["realtime_factor"]
    machine = meta["machine"]
    load = machine.get("loadavg", [])
    return (f"Alone, with no client, the mock ran at {fmt(rtf.get('idle'), 0, 'x')}; "
            f"serving the service (which shares the {machine['usable_cores']} cores) it "
            f"ran at {rtf['median']:.0f}x. The load average "
            f"at the end of the part was {' / '.join(str(x) for x in load)}: other work on "
            "this shared machine competes for the same cores.")


def _section(c: dict[str, Any], plots: Plots) -> list[str]:
    lines = ["## 3. Closed loop", ""]
    if c.get("missing"):
        return lines + [f"Not measured: {c['missing']}", ""]
    lines += [c.get("method", ""), ""]
    lines += table(
        ["scenario", "reached", "hull contacts", "sim path", "offline path", "difference",
         "heading sum sim / offline", "final error sim", "max deviation from offline",
         "sim time", "wall time"],
        [[f"`{r['scenario']}`", fmt(r["reached"]), str(r["collisions"]),
          fmt(r["path_length_m"], 0, " m"), fmt(r["offline_length_m"], 0, " m"),
          pct(r["length_diff"]), f"{fmt(r['heading_sum_deg'], 0, '°')} / "
          f"{fmt(r['offline_heading_sum_deg'], 0, '°')}", fmt(r["final_error_m"], 1, " m"),
          fmt(r["max_deviation_m"], 1, " m"), fmt(r["sim_s"], 0, " s"), fmt(r["wall_s"], 1, " s")]
         for r in c["cases"]])
    lines += real_section(c.get("real"))
    lat, rtf = c["latency"], c["realtime_factor"]
    fast = lat["fast"]
    lines += ["**Loop latency**, wall time in the service process, for every position that "
              "made the service plan (it plans once per planner step of travel, not per "
              "telemetry message) and send a new setpoint at once:", ""]
    lines += table(
        ["run", "planning ticks", "received -> computed p50 / p99", "received -> sent p50",
         "p99", "max", "first tick", "p99 after the first"],
        [[name, str(x["samples"]),
          f"{fmt(x['plan']['p50_ms'], 3)} / {fmt(x['plan']['p99_ms'], 3)} ms",
          fmt(x["p50_ms"], 3, " ms"), fmt(x["p99_ms"], 3, " ms"), fmt(x["max_ms"], 3, " ms"),
          fmt(x.get("first_ms"), 3, " ms"), fmt(x.get("p99_after_first_ms"), 3, " ms")]
         for name, x in ((f"`{lat['case']}` at 1x real time, {lat['wall_s']:.0f} s", lat),
                         ("the flights above, speedup 0", fast))])
    lines += ["The goal is judged on every tick of the real-time run, the first included; at "
              "speedup 0 the mock floods the service with telemetry at its full rate (a stress "
              "case), and those flights include the ticks that ran a swarm search.", "",
              f"**Mock SITL real-time factor** (sim seconds per wall second, as fast as "
              f"possible): median {rtf['median']:.0f}x, min {rtf['min']:.0f}x over the "
              f"{rtf['runs']} flights above, serving the service; "
              f"{fmt(rtf.get('idle'), 0, 'x')} alone with no client.", ""]
    for name, ex in c.get("examples", {}).items():
        lines += plots.add(f"loop_{name}.png", f"`{name}`: sim truth against the offline plan",
                           lambda ax, ex=ex: plot_paths(ax, ex), size=(6.5, 6.5))
    return lines


def real_section(real: dict[str, Any] | None) -> list[str]:
    """Every shipped scenario on ArduPilot's real SITL, the mock's row beside each
    (mock / real)."""
    if real is None:  # results saved before the real autopilot was benched
        return []
    lines = ["**On the real autopilot**: ArduPilot's Rover SITL (motorboat), flown as "
             "`usv-guidance replay --autopilot real` flies it.", ""]
    if real.get("missing"):
        return lines + [f"Not measured: {real['missing']}.", ""]
    lines[0] += (f" It boots at the case's start facing the first goal, at speedup "
                 f"{real['speedup']:g}; the service connects at once, with no wait for the boot "
                 "(it follows the autopilot's own readiness; connect timeout "
                 f"{real['connect_timeout_s']:g} s, for the boot) and the truth is the "
                 "simulator's own state (SIMSTATE on a link of its own), judged with the "
                 "mock's hull radius and swept-hull rule. Each cell: mock / real.")
    rows = []
    for r in real["cases"]:
        m = r.get("mock") or {}
        note = r.get("note") or ""
        if "error" in r:
            rows.append([f"`{r['scenario']}`", f"{fmt(m.get('reached'))} / failed: {r['error']}",
                         "", "", "", "", "", note])
            continue
        rows.append([f"`{r['scenario']}`", f"{fmt(m.get('reached'))} / {fmt(r['reached'])}",
                     f"{m.get('collisions', '–')} / {r['collisions']}",
                     f"{fmt(m.get('min_clearance_m'), 1, ' m')} / "
                     f"{fmt(r.get('min_clearance_m'), 1, ' m')}",
                     f"{fmt(m.get('sim_s'), 0, ' s')} / {fmt(r['sim_s'], 0, ' s')}",
                     f"{fmt(m.get('path_length_m'), 0, ' m')} / {fmt(r['path_length_m'], 0, ' m')}",
                     f"{fmt(m.get('final_error_m'), 1, ' m')} / {fmt(r['final_error_m'], 1, ' m')}",
                     note])
    lines += table(["scenario", "reached", "hull contacts", "min clearance", "sim time",
                     "path length", "final error", "note"], rows)
    return lines + ["Real sim time counts the boot (Rover arms in GUIDED about 45 s in); the "
                    "mock is ready at once. *Min clearance*: the truth track's closest approach "
                    "to an obstacle's edge (the hull centre; the safety margin is the planner's "
                    "4 m). Real SITL cannot fly a scenario's vessels (its AIS simulator, "
                    "`SIM_AIS`, draws random vessels that never move), so a case with traffic "
                    "is flown on it without the traffic, as its note says.", ""]
