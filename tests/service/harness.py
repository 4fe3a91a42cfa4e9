"""Test harness: the sim's sans-I/O Autopilot behind a real UDP socket, in this event loop.

At ``speedup=0`` it steps as fast as it can and yields to the loop after every tick, so the
service (same loop, other tasks) sees every message within a tick or two of sim time. Test
hooks: ``pilot_mode(n)`` (a pilot's mode switch), ``drop_positions(seconds)`` (telemetry
outage of positions only, in sim time), ``received`` (every message the mock decoded, with
the sim time it arrived).
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass, field

from usv_guidance.endpoint import open_transport
from usv_guidance.link import MavlinkCodec
from usv_guidance.scenario import Scenario
from usv_guidance.sim import Autopilot, SimConfig, TruthRecorder

_POSITION_IDS = {32, 33}  # LOCAL_POSITION_NED, GLOBAL_POSITION_INT


@dataclass
class Received:
    t_s: float
    msg: object
    mode: str = ""


@dataclass
class LoopbackSitl:
    scenario: Scenario
    port: int  # the service listens here (udpin); the mock sends to it (udpout)
    speedup: float = 0.0
    seed: int = 0
    sim: SimConfig = field(default_factory=SimConfig)
    received: list[Received] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.truth = TruthRecorder(self.scenario.obstacles, self.sim.hull_radius_m, 25)
        kw = {"origin": self.scenario.origin} if self.scenario.origin else {}
        self.ap = Autopilot(self.sim, start_ne=tuple(self.scenario.start), seed=self.seed,
                            truth=self.truth, **kw)
        self.link = self.ap.add_link()
        self.codec = MavlinkCodec(self.ap.sysid, 1)
        self._drop_until_s = -1.0
        self._task: asyncio.Task[None] | None = None

    @property
    def t_s(self) -> float:
        return self.ap.t_us / 1e6

    def pilot_mode(self, mode: int) -> None:
        self.ap.set_mode(mode)

    def drop_positions(self, seconds: float) -> None:
        self._drop_until_s = self.t_s + seconds

    async def __aenter__(self) -> LoopbackSitl:
        self.transport = await open_transport(f"udpout:127.0.0.1:{self.port}")
        self._task = asyncio.ensure_future(self._run())
        self._rx = asyncio.ensure_future(self._receive())
        return self

    async def __aexit__(self, *exc: object) -> None:
        for t in (self._task, self._rx):
            t.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self.transport.close()

    async def _receive(self) -> None:
        while True:
            data = await self.transport.recv()
            for msg in self.codec.receive_data(data):
                self.received.append(Received(self.t_s, msg, self.ap.mode_name))
                self.ap.handle(msg, self.link)

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        wall0, sim0 = loop.time(), self.t_s
        while True:
            self.ap.step()
            for msg in self.ap.outgoing(self.link):
                if self.t_s < self._drop_until_s and msg.get_msgId() in _POSITION_IDS:
                    continue
                self.transport.send(self.codec.encode(msg))
            if self.speedup > 0:
                ahead = (self.t_s - sim0) / self.speedup - (loop.time() - wall0)
                await asyncio.sleep(max(0.0, ahead))
            else:
                await asyncio.sleep(0)

    def setpoints(self) -> list[Received]:
        return [r for r in self.received if r.msg.get_type().startswith("SET_POSITION_TARGET")]
