"""The connection's records: every record to the ``events()`` subscribers at once, and through a
bounded queue to the JSON Lines log and ``on_record``, written by the events loop.

A record never blocks its caller (the receive loop, a signal handler): a full queue is written
at once instead, and a subscriber that stopped reading loses its oldest events.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

from .events import Event, EventLog, json_safe
from .report import RunReport
from .vehicle import Clock, VehicleState

__all__ = ["Recorder"]

_QUEUE = 10_000  # records waiting for the writer before the caller writes them itself
_SUBSCRIBER_QUEUE = 10_000  # events kept for a slow events() consumer before the oldest go


class Recorder:
    """Records stamped with the boat's state (``state()``) and the service clock; counted in
    ``report.records`` as written."""

    def __init__(self, state: Callable[[], VehicleState], clock: Clock, report: RunReport,
                 log: EventLog | None, on_record: Callable[[dict[str, Any]], None] | None
                 ) -> None:
        self._state = state
        self._clock = clock
        self._report = report
        self.log = log
        self.on_record = on_record
        self._queue: asyncio.Queue[dict[str, Any] | None] = asyncio.Queue(maxsize=_QUEUE)
        self._subscribers: list[asyncio.Queue[Event | None]] = []

    def record(self, record_type: str, /, **fields: Any) -> None:
        s = self._state()
        rec: dict[str, Any] = {
            "type": record_type,
            "wall_time": time.time(),
            "time_boot_s": s.time_boot_s,
            "t": self._clock.now(),
            "lat": s.lat,
            "lon": s.lon,
            "position_ned": s.position_ned,
            "mode": s.mode_name,
        }
        rec.update(fields)
        rec = json_safe(rec)
        if self._subscribers:
            ev = Event.from_record(rec)
            for q in self._subscribers:
                _offer(q, ev)
        try:
            self._queue.put_nowait(rec)
        except asyncio.QueueFull:  # never block the caller; write it here instead
            self._write(rec)

    async def writer_loop(self) -> None:
        """The events loop: write records as they come, until :meth:`end`."""
        while True:
            record = await self._queue.get()
            if record is None:
                return
            if self.log is not None and self.log.fsync:
                await asyncio.to_thread(self._write, record)  # a disk sync must not stall us
            else:
                self._write(record)

    def end(self) -> None:
        """No record after this one: the writer loop returns once it has written the rest."""
        self._queue.put_nowait(None)

    def flush(self) -> None:
        """Write whatever the writer loop did not get to, and end every subscription."""
        while not self._queue.empty():
            rec = self._queue.get_nowait()
            if rec is not None:
                self._write(rec)
        for q in self._subscribers:
            _offer(q, None)

    async def events(self) -> AsyncIterator[Event]:
        q: asyncio.Queue[Event | None] = asyncio.Queue(maxsize=_SUBSCRIBER_QUEUE)
        self._subscribers.append(q)
        try:
            while (ev := await q.get()) is not None:
                yield ev
        finally:
            self._subscribers.remove(q)

    def _write(self, record: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.write(record)
        self._report.records += 1
        if self.on_record is not None:
            self.on_record(record)


def _offer(q: asyncio.Queue[Event | None], item: Event | None) -> None:
    """Put without waiting; a full queue (a consumer that stopped reading) loses its oldest."""
    if q.full():
        q.get_nowait()
    q.put_nowait(item)
