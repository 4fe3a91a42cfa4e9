"""What a bench part gives the report: its results, the goals judged on them, each with the
reason for a miss drawn from the same results, and its section of the document.

A part's module defines its result type (a :class:`PartResults` subclass) next to the code that
measures: the goals and their explanations are written where the figures are computed, so the
report renders whatever a part returns and never matches a goal by its wording.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

from .markdown import Plots

__all__ = ["Goal", "PartResults"]


@dataclass(frozen=True)
class Goal:
    """One benchmark goal: what, the target, what was measured, met or not, and by how much.

    ``why`` gives the reason for a miss, drawn from the data of the same run. It is called only
    when the report explains a miss, so a verdict needs just the fields it reads (results saved
    by an older bench, or a test's synthetic part, may lack the others)."""

    name: str
    target: str
    measured: str
    met: bool | None  # None: not measured in this report
    gap: str
    why: Callable[[], str] = field(compare=False, repr=False)

    @classmethod
    def not_measured(cls, name: str, reason: str) -> Goal:
        """A goal with no verdict; ``reason`` (e.g. "not run") shows as what was measured."""
        return cls(name, "", reason, None, "", why=lambda: "")


@dataclass(frozen=True)
class PartResults(abc.ABC):
    """One part's results as its run returns them and as ``report.save_part`` stores them
    (``{"meta": ..., "data": ...}``): the data (JSON types), and the run's metadata (command,
    commit, machine; empty until saved)."""

    data: dict[str, Any]
    meta: dict[str, Any] = field(default_factory=dict)

    GOALS: ClassVar[tuple[str, ...]] = ()  # the goals this part judges, by name

    @classmethod
    def from_json(cls, saved: Mapping[str, Any]) -> Self:
        """A result from the JSON that ``report.save_part`` wrote."""
        return cls(data=saved["data"], meta=saved.get("meta") or {})

    @classmethod
    def not_run(cls) -> list[Goal]:
        """The part's goals when it has not been run."""
        return [Goal.not_measured(name, "not run") for name in cls.GOALS]

    def goals(self) -> list[Goal]:
        """The goals judged on these results (none for a part that only reports)."""
        return []

    @abc.abstractmethod
    def section(self, plots: Plots) -> list[str]:
        """The part's section of the report, as markdown lines (plots drawn by ``plots``)."""
