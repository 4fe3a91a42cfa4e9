"""Deadlines as scopes, in the service's clock.

One convention: a limit of ``None`` is no limit. The config's keys say "0 = forever" (YAML
has no None); :func:`limit` turns such a value into ``None`` where it is read, and nothing
below it knows the 0 convention.

:func:`within` is :func:`asyncio.timeout` in the service's :class:`~.vehicle.Clock` (which,
with ``clock: autopilot``, runs at the simulator's pace, not the loop's): the body gets
``TimeoutError`` once ``seconds`` of that clock have passed. :class:`Deadline` is a point in
that clock for a retry loop that decides itself what to do when time is up (a refusal's own
text is a better error than "timeout").
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

from .vehicle import Clock

__all__ = ["limit", "within", "Deadline"]


def limit(seconds: float) -> float | None:
    """A config's "0 = forever" duration as a limit (None: no limit)."""
    return seconds if seconds > 0 else None


@asynccontextmanager
async def within(clock: Clock, seconds: float | None) -> AsyncIterator[None]:
    """``async with within(clock, s):`` the body is cancelled, and ``TimeoutError`` raised, once
    ``s`` seconds of ``clock`` have passed; None: no limit. A limit of 0 or less still runs the
    body up to its first wait."""
    async with asyncio.timeout(None) as scope:
        if seconds is None:
            yield
            return
        loop = asyncio.get_running_loop()

        async def expire() -> None:
            await clock.sleep(seconds)
            scope.reschedule(loop.time())  # due now: asyncio.timeout cancels the body

        watcher = asyncio.create_task(expire(), name="usv-guidance.deadline")
        try:
            yield
        finally:
            watcher.cancel()


@dataclass(frozen=True)
class Deadline:
    """A time of ``clock`` (``at`` None: never)."""

    clock: Clock
    at: float | None

    @classmethod
    def after(cls, clock: Clock, seconds: float | None) -> Deadline:
        return cls(clock, None if seconds is None else clock.now() + seconds)

    @property
    def passed(self) -> bool:
        return self.at is not None and self.clock.now() >= self.at

    def left(self) -> float | None:
        """Seconds to go (0 once passed), None without a deadline: a :func:`within` limit."""
        return None if self.at is None else max(self.at - self.clock.now(), 0.0)
