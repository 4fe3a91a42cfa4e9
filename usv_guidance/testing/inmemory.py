"""The service and the mock autopilot on one in-memory MAVLink link: no sockets, sim time.

:class:`InMemoryLink` joins the mock SITL's sans-I/O core
(:class:`~usv_guidance.sim.autopilot.Autopilot`: ``handle`` / ``step`` / ``outgoing``) to the
service's normal codec backend (``--backend pymavlink``). It does what
:class:`~usv_guidance.sim.server.MockSitl` does, minus the sockets: per 20 ms tick, hand the
autopilot every packet the service sent since the last tick, step it, and queue what it sent
for the service's receive loop, as MAVLink 2 bytes through a codec on each side (the wire
format is exercised, only the socket is gone).
Between ticks it yields to the event loop once, so the service runs as it would beside a mock
at ``--speedup 0``, and its :class:`~usv_guidance.guidance.vehicle.AutopilotClock` follows the
autopilot's time::

    link = InMemoryLink(build_autopilot(scenario, SimConfig()))
    backend = link.backend(service_config)
    async with backend:
        sim = asyncio.create_task(link.run())
        report = await GuidanceService(service_config, planner_config, backend, ...).run()
        link.stop(); await sim

Tests watch and steer the flight through :attr:`InMemoryLink.hooks` (called with the link after
every tick, in sim time), :attr:`InMemoryLink.received` (every message the autopilot got from
the service, with the sim time), :attr:`InMemoryLink.lose` (which of the autopilot's messages
the link loses) and :meth:`InMemoryLink.gcs_command` (a COMMAND_LONG from a ground station,
as a pilot or an operator would send).

:func:`fly_in_memory` is the whole runner the tests share: the service built on such a link
from the default config (with ``service:`` overrides), hooks given the service too, a sim-time
budget, one coroutine flying (``svc.run()``, an assist...), and a :class:`Flight` to judge.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
from collections.abc import Awaitable, Callable, Sequence
from typing import Any

from ..config import load_config
from ..errors import LinkError
from ..guidance.backends.base import LinkOptions
from ..guidance.backends.codec import CodecBackend
from ..guidance.service import GuidanceService, RunReport
from ..guidance.vehicle import AutopilotClock, Clock
from ..mavlink.codec import MavlinkCodec, mavlink
from ..mavlink.endpoint import Endpoint
from ..scenario import Scenario
from ..sim.autopilot import Autopilot
from ..sim.server import build_autopilot

__all__ = ["InMemoryLink", "ServiceEnd", "Flight", "fly_in_memory"]

log = logging.getLogger(__name__)

GCS = (255, 190)  # a ground station's ids (MAVProxy's defaults)


class ServiceEnd:
    """The service's side of the link: the :class:`~usv_guidance.mavlink.connection.Transport`
    protocol over two in-memory queues."""

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.dropped_sends = 0
        self.outbox: list[bytes] = []  # service -> autopilot, taken at the next tick
        self._inbox: list[bytes] = []
        self._ready = asyncio.Event()
        self._closed = False

    async def recv(self) -> bytes:
        while not self._inbox:
            if self._closed:
                raise LinkError(f"{self.endpoint}: closed")
            self._ready.clear()
            await self._ready.wait()
        data = b"".join(self._inbox)
        self._inbox.clear()
        return data

    def send(self, data: bytes) -> None:
        if self._closed:
            self.dropped_sends += 1
            return
        self.outbox.append(data)

    def deliver(self, data: bytes) -> None:
        """Bytes from the autopilot, for the next recv()."""
        if data and not self._closed:
            self._inbox.append(data)
            self._ready.set()

    def close(self) -> None:
        self._closed = True
        self._ready.set()

    @property
    def peers(self) -> list[object]:
        return ["autopilot"]

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None


class InMemoryLink:
    """See the module docstring. ``max_sim_s``: :meth:`run` ends at that sim time."""

    def __init__(self, autopilot: Autopilot, *, max_sim_s: float | None = None) -> None:
        self.autopilot = autopilot
        self.link_id = autopilot.add_link()
        self._gcs_link: int | None = None
        self._codec = MavlinkCodec(autopilot.sysid, 1)  # the autopilot's end
        self._gcs = MavlinkCodec(*GCS)
        self.transport = ServiceEnd(Endpoint("udpin", host="in-memory", text="in-memory"))
        self.hooks: list[Callable[[InMemoryLink], None]] = []
        self.received: list[tuple[float, mavlink.MAVLink_message]] = []
        self.max_sim_s = max_sim_s
        # A lossy link in one direction: autopilot messages for which this is true are lost.
        self.lose: Callable[[mavlink.MAVLink_message], bool] | None = None
        self._stop = False

    @property
    def t_s(self) -> float:
        """Sim time (s)."""
        return self.autopilot.t_us / 1e6

    def backend(self, config: Any, *, clock: Clock | None = None) -> CodecBackend:
        """The service's codec backend (``pymavlink``) on this link, as the commands build it
        from the ``service:`` config (ids, command timeout and retries); the clock follows the
        autopilot unless given."""
        return CodecBackend(self.transport.endpoint, clock=clock or AutopilotClock(),
                            options=LinkOptions.from_service(config), transport=self.transport)

    def gcs_command(self, command: int, *params: float, on_service_link: bool = False) -> None:
        """A COMMAND_LONG from a ground station (sysid 255), applied at once: on its own link,
        or ``on_service_link`` (per-link settings such as SET_MESSAGE_INTERVAL)."""
        if on_service_link:
            link = self.link_id
        else:
            if self._gcs_link is None:
                self._gcs_link = self.autopilot.add_link()
            link = self._gcs_link
        p = (list(params) + [0.0] * 7)[:7]
        msg = self._gcs.mav.command_long_encode(self.autopilot.sysid, 1, command, 0, *p)
        msg.pack(self._gcs.mav)  # a header (source 255/190), as if received
        self.autopilot.handle(msg, link)

    def stop(self) -> None:
        self._stop = True

    async def run(self) -> None:
        """Step the autopilot until :meth:`stop` (or ``max_sim_s``), then close the link."""
        ap = self.autopilot
        end_us = None if self.max_sim_s is None else round(self.max_sim_s * 1e6)
        try:
            while not self._stop and (end_us is None or ap.t_us < end_us):
                self._apply_inbound()
                ap.step()
                out = ap.outgoing(self.link_id)
                if self.lose is not None:
                    out = (m for m in out if not self.lose(m))
                self.transport.deliver(self._codec.encode_all(out))
                if self._gcs_link is not None:
                    for _ in ap.outgoing(self._gcs_link):  # nobody reads the GCS link
                        pass
                for hook in self.hooks:
                    hook(self)
                await asyncio.sleep(0)
        finally:
            self.transport.close()

    def _apply_inbound(self) -> None:
        outbox = self.transport.outbox
        if not outbox:
            return
        data = b"".join(outbox)
        outbox.clear()
        for msg in self._codec.receive_data(data):
            self.received.append((self.t_s, msg))
            self.autopilot.handle(msg, self.link_id)


@dataclasses.dataclass
class Flight:
    """One flight over memory: the service's report, the link (the mock's truth and what it
    received), every record the service wrote."""

    report: RunReport
    link: InMemoryLink
    records: list[dict[str, Any]]

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [r for r in self.records if r["type"] == kind]

    def setpoint_times(self) -> list[float]:
        return [t for t, m in self.link.received if m.get_type().startswith("SET_POSITION")]

    def commands_after(self, t: float, command: int) -> list[float]:
        return [at for at, m in self.link.received
                if at > t and m.get_type() == "COMMAND_LONG" and m.command == command]

    @property
    def distance_m(self) -> float:
        """The true distance flown while armed."""
        tr = [s for s in self.link.autopilot.truth.track if s.armed]
        return sum(math.hypot(b.n_m - a.n_m, b.e_m - a.e_m)
                   for a, b in zip(tr, tr[1:], strict=False))

    @property
    def contacts(self) -> int:
        return len(self.link.autopilot.truth.collisions)


Hook = Callable[[InMemoryLink, GuidanceService], None]


def fly_in_memory(scenario: Scenario,
                  fly: Callable[[GuidanceService], Awaitable[RunReport]], *,
                  service_kwargs: dict[str, Any] | None = None, hooks: Sequence[Hook] = (),
                  prepare: Callable[[InMemoryLink], None] | None = None,
                  max_sim_s: float = 200.0, wall_timeout_s: float = 60.0,
                  **service: Any) -> Flight:
    """The mock of ``scenario`` and a service over memory, ``fly(service)`` to its end.

    ``service``: ``service:`` config overrides; ``service_kwargs``: the service's own
    (mission, arm...); ``prepare(link)``: before anything runs (a mission uploaded);
    ``hooks``: after every tick, with the service; at ``max_sim_s`` the service is asked to
    stop, and the whole flight may take ``wall_timeout_s``."""
    cfg = load_config()
    svc_cfg = dataclasses.replace(cfg.service, **service)
    link = InMemoryLink(build_autopilot(scenario, cfg.sim), max_sim_s=max_sim_s)
    if prepare is not None:
        prepare(link)
    records: list[dict[str, Any]] = []

    async def go() -> RunReport:
        backend = link.backend(svc_cfg)
        async with backend:
            svc = GuidanceService(svc_cfg, cfg.planner, backend, on_record=records.append,
                                  **(service_kwargs or {}))
            for hook in hooks:
                link.hooks.append(lambda lk, h=hook: h(lk, svc))
            link.hooks.append(lambda lk: lk.t_s >= max_sim_s - 1 and svc.request_stop("budget"))
            sim = asyncio.create_task(link.run())
            try:
                async with asyncio.timeout(wall_timeout_s):
                    return await fly(svc)
            finally:
                link.stop()
                await sim

    return Flight(asyncio.run(go()), link, records)
