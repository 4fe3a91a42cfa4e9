"""The event log: JSON Lines, one object per line, each line flushed as it is written.

``EventLog.create(path)`` opens a new file and refuses to overwrite one (``open(..., "x")``);
``log.write(record)`` appends one JSON object and a newline with a single ``write`` on an
unbuffered file, so a SIGKILL leaves at most the line being written incomplete and every earlier
line intact; ``fsync=True`` also calls ``os.fsync`` per line (survives a power cut, costs a disk
round trip per event: call :meth:`EventLog.write` via ``asyncio.to_thread`` then).
``read_events(path)`` reads a log back, skipping a torn last line. :class:`Event` is one record
as a typed, read-only value (what ``GuidanceService.events()`` yields).

:func:`run_stem` names a run's files (``<UTC time>-<name>-<pid>``) and :func:`new_run_paths`
returns fresh, never-overwritten paths for its ``.events.jsonl`` and ``.tlog`` in a log folder.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["obstacle_shapes", "Event", "EventLog", "RunPaths", "read_events", "run_stem",
           "new_run_paths", "json_safe"]


def json_safe(value: Any) -> Any:
    """Dataclasses, numpy arrays and scalars as JSON values; NaN/inf to None (JSON has neither)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return json_safe(dataclasses.asdict(value))
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


@dataclass(frozen=True)
class Event:
    """One record: ``type`` ("mode_change", "escape", "telemetry_stale", ...), ``t`` (service
    clock, s), ``time_boot_s`` (the autopilot's), and ``fields``: the whole JSON record as
    written to the log (read-only), e.g. ``ev.fields["to"]`` of a mode change."""

    type: str
    t: float
    time_boot_s: float
    fields: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> Event:
        return cls(str(record["type"]), float(record.get("t") or 0.0),
                   float(record.get("time_boot_s") or 0.0), MappingProxyType(dict(record)))


class EventLog:
    """An append-only JSON Lines file (see the module docstring)."""

    def __init__(self, fileobj: Any, path: Path, *, fsync: bool = False) -> None:
        self._f = fileobj
        self.path = path
        self.fsync = fsync
        self.lines = 0

    @classmethod
    def create(cls, path: str | Path, *, fsync: bool = False) -> EventLog:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        return cls(open(p, "xb", buffering=0), p, fsync=fsync)  # noqa: SIM115 - closed by close()

    def write(self, record: Mapping[str, Any]) -> None:
        line = json.dumps(json_safe(record), separators=(",", ":"), allow_nan=False) + "\n"
        self._f.write(line.encode("utf-8"))
        if self.fsync:
            os.fsync(self._f.fileno())
        self.lines += 1

    def close(self) -> None:
        if not self._f.closed:
            if self.fsync:
                os.fsync(self._f.fileno())
            self._f.close()

    def __enter__(self) -> EventLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_MAX_LOGGED_VERTICES = 20_000  # a bigger chart is named by its file, not copied into the log


def obstacle_shapes(obs: Any) -> list[dict[str, Any]] | None:
    """The obstacles as scenario entries (``{center, radius}``, ``{polygon}``) for the log."""
    if sum(len(p) for p in obs.polygons) > _MAX_LOGGED_VERTICES:
        return None
    return ([{"center": c, "radius": r} for c, r in zip(obs.centers, obs.radii, strict=True)]
            + [{"polygon": p} for p in obs.polygons])


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """Every complete line of an event log (a torn last line after a crash is skipped)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines(keepends=True):
        if not line.endswith("\n"):
            break
        out.append(json.loads(line))
    return out


def run_stem(name: str, *, now: float | None = None) -> str:
    t = time.gmtime(time.time() if now is None else now)
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name) or "run"
    return f"{time.strftime('%Y%m%dT%H%M%SZ', t)}-{safe}-{os.getpid()}"


@dataclass(frozen=True)
class RunPaths:
    """The files of one run: its event log and its tlog (same stem, never reused)."""

    events: Path
    tlog: Path


def new_run_paths(log_dir: str | Path, name: str) -> RunPaths:
    """Fresh paths in ``log_dir``: a numeric suffix is added while either name exists."""
    d = Path(log_dir)
    stem = run_stem(name)
    for i in _suffixes():
        base = stem if i == 0 else f"{stem}-{i}"
        paths = RunPaths(d / f"{base}.events.jsonl", d / f"{base}.tlog")
        if not paths.events.exists() and not paths.tlog.exists():
            return paths
    raise AssertionError("unreachable")


def _suffixes() -> Iterator[int]:
    i = 0
    while True:
        yield i
        i += 1
