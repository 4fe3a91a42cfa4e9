"""What a bench part's results give the report: its goals, each judged on the part's data."""

from __future__ import annotations

import dataclasses

__all__ = ["Goal"]


@dataclasses.dataclass(frozen=True)
class Goal:
    """One benchmark goal: what, the target, what was measured, met or not, and by how much."""

    name: str
    target: str
    measured: str
    met: bool | None  # None: not measured in this report
    gap: str
