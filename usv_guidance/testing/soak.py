"""The long soak: hours of sim time of missions through a faulty link.

:func:`soak` is the long run: the mock as its own process (``usv-guidance sim``), the service in
its long-running mode, a GCS link that uploads the next leg whenever the service waits for one,
faults on the service's link, and a :class:`Sample` of the process (RSS, fds, tasks, threads,
missions, setpoints) every ``sample_s`` of sim time. One mission through a faulty link is
:mod:`usv_guidance.testing.fault_flight`.
``python -m usv_guidance.testing.soak --sim-hours 2
--out docs/reliability-soak`` writes the samples (JSON) and the figure (PNG).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..config import load_config
from ..geo import ned_to_latlon
from ..guidance.service import GuidanceService, RunReport
from ..mavlink.codec import MavlinkCodec, mavlink
from ..mavlink.connection import Transport, open_transport
from ..mavlink.endpoint import free_udp_port
from ..mavlink.faults import FaultModel, FaultProxy, FaultSpec
from ..planner.obstacles import Obstacles
from ..scenario import DEFAULT_ORIGIN, Scenario
from .fault_flight import DETOUR, DETOUR_SERVICE, companion, fault_table, scenario

# ------------------------------------------------------------------------------ the soak
# Two ends of a loop, with obstacles between: the boat flies A -> B, B -> A, ... and each leg
# is a new mission uploaded by a GCS (as an operator would), so the service's long-running
# mode (download the mission when GUIDED is selected) is what runs for hours.
LOOP = {**DETOUR, "name": "loop"}
LOOP_ENDS = ((110.0, 0.0), (0.0, 0.0))
SOAK_FAULTS = FaultSpec(
    loss=0.05, latency_ms=100, jitter_ms=50, duplicate=0.02, reorder=0.02, corrupt=0.01
)


@dataclass
class Sample:
    """One look at the process, every ``sample_s`` of sim time."""

    sim_s: float
    wall_s: float
    rss_mb: float
    fds: int
    tasks: int
    threads: int
    missions: int
    setpoints: int
    records: int
    collisions: int


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def _fds() -> int:
    return len(os.listdir("/proc/self/fd"))


class _Gcs:
    """A minimal ground station on its own link: heartbeats, mission upload, GUIDED."""

    def __init__(self, transport: Transport, target: tuple[int, int], origin: tuple[float, float]):
        self.t = transport
        self.codec = MavlinkCodec(255, 190)
        self.target = target
        self.origin = origin
        self.inbox: asyncio.Queue[mavlink.MAVLink_message] = asyncio.Queue(maxsize=1000)

    async def receive(self) -> None:
        while True:
            for msg in self.codec.receive_data(await self.t.recv()):
                if msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"):
                    self.inbox.put_nowait(msg)

    async def heartbeats(self) -> None:
        while True:
            self.send(self.codec.mav.heartbeat_encode(6, 8, 0, 0, 4))  # GCS, invalid autopilot
            await asyncio.sleep(0.05)  # 1 Hz at 20x; the mock does not care how often

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.t.send(self.codec.encode(msg))

    async def upload(self, items: list[tuple[int, float, float, float]], mission_type: int) -> None:
        """The mission protocol's upload of (command, param1, n, e) items; waits for the ACK.
        The last message is sent again after a second of silence (the mock may be starting)."""
        while not self.inbox.empty():
            self.inbox.get_nowait()
        m = self.codec.mav
        last = m.mission_count_encode(*self.target, len(items), mission_type)
        async with asyncio.timeout(60):
            while True:
                self.send(last)
                try:
                    async with asyncio.timeout(1.0):
                        msg = await self.inbox.get()
                except TimeoutError:
                    continue
                if msg.get_type() == "MISSION_ACK":
                    if msg.mission_type == mission_type and msg.type == 0:  # ACCEPTED
                        return
                    continue  # a NAK of a resent item (INVALID_SEQUENCE): the upload goes on
                command, p1, n, e = items[msg.seq]
                lat, lon = ned_to_latlon(n, e, *self.origin)
                last = m.mission_item_int_encode(
                    *self.target,
                    msg.seq,
                    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    command,
                    0,
                    1,
                    p1,
                    0,
                    0,
                    0,
                    round(float(lat) * 1e7),
                    round(float(lon) * 1e7),
                    0,
                    mission_type,
                )

    async def fence(self, obstacles: Obstacles) -> None:
        """The circles as exclusion fence circles: how the service learns them on each leg."""
        items = [
            (mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, float(r), float(c[0]), float(c[1]))
            for c, r in zip(obstacles.centers, obstacles.radii, strict=True)
        ]
        await self.upload(items, mavlink.MAV_MISSION_TYPE_FENCE)

    async def upload_and_guide(self, goal_ne: tuple[float, float]) -> None:
        """Upload home + one waypoint, then select GUIDED (what the service waits for)."""
        wp = mavlink.MAV_CMD_NAV_WAYPOINT
        await self.upload(
            [(wp, 0.0, 0.0, 0.0), (wp, 0.0, *goal_ne)], mavlink.MAV_MISSION_TYPE_MISSION
        )
        self.send(
            self.codec.mav.command_long_encode(
                *self.target, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0
            )
        )


async def soak(
    sim_s: float,
    *,
    spec: FaultSpec = SOAK_FAULTS,
    speedup: float = 20.0,
    sample_s: float = 60.0,
    seed: int = 0,
    log_dir: Path | None = None,
    on_sample: Callable[[Sample], None] | None = None,
) -> tuple[list[Sample], RunReport]:
    """Loop missions for ``sim_s`` of sim time with ``spec`` on the service's link.

    The mock runs as its own process (``usv-guidance sim``), as it would beside a real
    service, so the samples (RSS, fds, tasks, threads) are the service's alone; the mock's
    truth file gives the collisions. A GCS link uploads each next leg once the service says
    it is waiting for one, and selects GUIDED.
    """
    sc = scenario(LOOP)
    cfg = load_config()
    config = replace(cfg, service=replace(cfg.service, **DETOUR_SERVICE))
    up = FaultModel(spec, seed=2 * seed)
    down = FaultModel(replace(spec, reboots=()), seed=2 * seed + 1)
    counts = {"records": 0, "missions": 0}
    waiting = asyncio.Event()

    def on_record(rec: dict[str, Any]) -> None:
        counts["records"] += 1
        if rec["type"] == "mission_complete":
            counts["missions"] += 1
        if rec["type"] == "waiting":
            waiting.set()

    samples: list[Sample] = []
    wall0 = time.monotonic()
    with contextlib.ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        mock = stack.enter_context(_MockProcess(tmp, speedup, seed))
        proxy = FaultProxy(
            ("127.0.0.1", 0), ("127.0.0.1", mock.ports[0]), up, down, time_scale=speedup
        )
        await proxy.start()
        stack.callback(proxy.close)
        gcs_link = await open_transport(f"udpout:127.0.0.1:{mock.ports[1]}")
        stack.callback(gcs_link.close)
        origin = sc.origin or DEFAULT_ORIGIN
        gcs = _Gcs(gcs_link, (cfg.sim.sysid, 1), (origin.lat, origin.lon))
        boat = companion(config, sc, proxy.listen_address[1], one_shot=False,
                          log_dir=log_dir, name="soak", on_record=on_record, seed=seed)

        def sim_now() -> float:
            return backend.state.time_boot_s or 0.0

        def sample() -> Sample:
            s = Sample(
                sim_now(),
                time.monotonic() - wall0,
                _rss_mb(),
                _fds(),
                len(asyncio.all_tasks()),
                threading.active_count(),
                counts["missions"],
                svc.report.setpoints_sent,
                counts["records"],
                mock.collisions(),
            )
            samples.append(s)
            if on_sample is not None:
                on_sample(s)
            return s

        async with boat, asyncio.TaskGroup() as tg:
            backend, svc = boat.backend, boat.service  # sim_now() and sample() read these
            assert svc is not None
            helpers = [
                tg.create_task(gcs.receive(), name="soak.gcs-rx"),
                tg.create_task(gcs.heartbeats(), name="soak.gcs-heartbeat"),
                tg.create_task(
                    _operate(gcs, sc, svc, waiting, sim_now, sample, sim_s, sample_s),
                    name="soak.operator",
                ),
            ]
            report = await tg.create_task(boat.run(), name="soak.service")
            for task in helpers:  # they only end by cancellation
                task.cancel()
    return samples, report


async def _operate(
    gcs: _Gcs,
    sc: Scenario,
    svc: GuidanceService,
    waiting: asyncio.Event,
    sim_now: Callable[[], float],
    sample: Callable[[], Sample],
    sim_s: float,
    sample_s: float,
) -> None:
    """The operator: fence once, then the next leg whenever the service waits for one;
    samples every ``sample_s``; stops the service at ``sim_s``."""
    await gcs.fence(sc.obstacles)  # before the service's first fence download
    leg = 0
    next_sample = 0.0
    while sim_now() < sim_s:
        if waiting.is_set():  # the service finished a leg and waits for the next
            waiting.clear()
            leg += 1
            await gcs.upload_and_guide(LOOP_ENDS[leg % 2])
        if sim_now() >= next_sample:
            sample()
            next_sample += sample_s
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(0.05):
                await waiting.wait()
    sample()
    svc.request_stop("soak over")


class _MockProcess:
    """``usv-guidance sim`` for the soak's scenario in a child process, on two UDP ports."""

    def __init__(self, tmp: Path, speedup: float, seed: int) -> None:
        self.scenario = tmp / "loop.yaml"
        self.scenario.write_text(json.dumps(LOOP))  # JSON is YAML
        self.truth = tmp / "truth.jsonl"
        self.ports = (free_udp_port(), free_udp_port())
        self.argv = [
            sys.executable,
            "-m",
            "usv_guidance.cli",
            "sim",
            str(self.scenario),
            "--master",
            f"udpin:127.0.0.1:{self.ports[0]}",
            "--out",
            f"udpin:127.0.0.1:{self.ports[1]}",
            "--speedup",
            f"{speedup:g}",
            "--seed",
            str(seed),
            "--truth",
            str(self.truth),
        ]
        self.proc: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> _MockProcess:
        self.proc = subprocess.Popen(
            self.argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        return self

    def __exit__(self, *exc: object) -> None:
        assert self.proc is not None
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)

    def collisions(self) -> int:
        """Hull contacts so far: runs of truth samples flagged ``collision`` (the file is
        written as it goes)."""
        if not self.truth.exists():
            return 0
        contacts, prev = 0, False
        with open(self.truth, encoding="utf-8") as f:
            for line in f:
                hit = '"collision": true' in line
                contacts += hit and not prev
                prev = hit
        return contacts


# ------------------------------------------------------------------------------ command line
def _figure(samples: list[Sample], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [s.sim_s / 60.0 for s in samples]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    rates = [0.0] + [
        (b.setpoints - a.setpoints) / max(b.sim_s - a.sim_s, 1e-9)
        for a, b in zip(samples, samples[1:], strict=False)
    ]
    panels = [
        ("resident memory, MB", [s.rss_mb for s in samples]),
        ("open file descriptors / asyncio tasks", [s.fds for s in samples]),
        ("setpoints per sim second (window)", rates),
        ("missions completed", [s.missions for s in samples]),
    ]
    for ax, (label, ys) in zip(axes.flat, panels, strict=True):
        ax.plot(t, ys, marker=".", lw=1)
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 1].plot(t, [s.tasks for s in samples], marker=".", lw=1)
    axes[0, 1].legend(["fds", "tasks"], fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("sim time, min")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """``python -m usv_guidance.testing.soak``: loop missions for hours of sim time, faults on."""
    parser = argparse.ArgumentParser(prog="python -m usv_guidance.testing.soak",
                                     description=main.__doc__)
    parser.add_argument("--sim-hours", type=float, default=2.0)
    parser.add_argument("--speedup", type=float, default=20.0)
    parser.add_argument("--sample-s", type=float, default=60.0, help="sim seconds per sample")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-faults", action="store_true")
    parser.add_argument(
        "--faults-table",
        type=int,
        default=0,
        metavar="SEEDS",
        help="instead of the soak: fly every fault case SEEDS times, print JSON",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="PREFIX",
        help="write PREFIX.json (samples) and PREFIX.png (figure)",
    )
    args = parser.parse_args(argv)
    if args.faults_table:
        print(json.dumps(asyncio.run(fault_table(args.faults_table)), indent=1))
        return 0
    spec = FaultSpec() if args.no_faults else SOAK_FAULTS
    log = logging.getLogger("usv_guidance.testing.soak")
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    def show(s: Sample) -> None:
        log.info(
            "sim %7.0f s  wall %6.1f s  rss %6.1f MB  fds %3d  tasks %3d  missions %4d  "
            "setpoints %7d  collisions %d",
            s.sim_s,
            s.wall_s,
            s.rss_mb,
            s.fds,
            s.tasks,
            s.missions,
            s.setpoints,
            s.collisions,
        )

    with tempfile.TemporaryDirectory() as tmp:
        log_dir = Path(tmp) if args.out is None else args.out.parent / (args.out.name + "-logs")
        samples, report = asyncio.run(
            soak(
                args.sim_hours * 3600.0,
                spec=spec,
                speedup=args.speedup,
                sample_s=args.sample_s,
                seed=args.seed,
                log_dir=log_dir,
                on_sample=show,
            )
        )
        logs = {p.name.split(".", 1)[1]: p.stat().st_size for p in log_dir.iterdir()}
    log.info("service: %s (%s)", report.outcome, report.reason)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        doc = {
            "faults": spec.describe(),
            "outcome": report.outcome,
            "reason": report.reason,
            "speedup": args.speedup,
            "seed": args.seed,
            "log_bytes": logs,
            "samples": [vars(s) for s in samples],
        }
        args.out.with_suffix(".json").write_text(json.dumps(doc, indent=1) + "\n")
        _figure(
            samples,
            args.out.with_suffix(".png"),
            f"soak: {args.sim_hours:g} h sim at {args.speedup:g}x, {spec.describe()}",
        )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
