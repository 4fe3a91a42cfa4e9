"""What a connection reports: :class:`RunReport` (how a run or mission ended, its counts) and
:class:`LoopTimings` (the service's own loop latency)."""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from .backends.base import Setpoint
from .events import json_safe

__all__ = ["RunReport", "LoopTimings"]


@dataclass
class RunReport:
    """How a run ended. outcome: "reached" (every leg), "aborted" (a pilot took over, or a
    safety stop that did not clear), "stopped" (request_stop), "failed" (link or autopilot)."""

    outcome: str = "failed"
    reason: str = ""
    legs: int = 0
    legs_reached: int = 0
    setpoints_sent: int = 0
    traps: int = 0  # trap detections (each starts an escape)
    escapes: int = 0  # escapes ended, whatever their outcome (as ``plan`` counts them)
    events: list[dict[str, Any]] = field(default_factory=list)
    records: int = 0
    duration_s: float = 0.0
    last_setpoint_time: float | None = None
    counters: dict[str, int] = field(default_factory=dict)
    assist: dict[str, Any] = field(default_factory=dict)  # AUTO-assist's figures

    @property
    def reached(self) -> bool:
        return self.outcome == "reached"

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["reached"] = self.reached
        return json_safe(d)

    def since(self, mark: RunReport) -> RunReport:
        """This report's outcome with the counts gathered after ``mark`` (a :meth:`snapshot`):
        one mission's share of a connection's running totals."""
        return RunReport(
            outcome=self.outcome, reason=self.reason, legs=self.legs,
            legs_reached=self.legs_reached,
            setpoints_sent=self.setpoints_sent - mark.setpoints_sent,
            traps=self.traps - mark.traps, escapes=self.escapes - mark.escapes,
            events=self.events[len(mark.events):], records=self.records - mark.records,
            duration_s=self.duration_s, last_setpoint_time=self.last_setpoint_time,
            counters=dict(self.counters), assist=dict(self.assist))

    def snapshot(self) -> RunReport:
        return RunReport(setpoints_sent=self.setpoints_sent, traps=self.traps,
                         escapes=self.escapes, events=list(self.events), records=self.records)


@dataclass
class LoopTimings:
    """The service's own loop latency, in wall milliseconds (the closed-loop bench reads it).

    ``plan_ms``: from the position message that triggered a planner step to the setpoint built
    from it; ``send_ms``: from that setpoint built to its first send. Bounded, newest kept.
    """

    plan_ms: deque[float] = field(default_factory=lambda: deque(maxlen=_TIMINGS_KEPT))
    send_ms: deque[float] = field(default_factory=lambda: deque(maxlen=_TIMINGS_KEPT))
    _position_at: float = math.nan
    _built_at: float | None = None

    def position(self) -> None:
        self._position_at = time.perf_counter()

    def planned(self, sp: Setpoint | None) -> None:
        if sp is None or math.isnan(self._position_at):
            return
        self._built_at = time.perf_counter()
        self.plan_ms.append(1e3 * (self._built_at - self._position_at))

    def sent(self) -> None:
        if self._built_at is not None:
            self.send_ms.append(1e3 * (time.perf_counter() - self._built_at))
            self._built_at = None


_TIMINGS_KEPT = 100_000
