"""The report's markdown: numbers as the tables print them, tables, and the plots embedded in
the document (matplotlib, Agg backend; a note in their place without it)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["fmt", "pct", "table", "median", "Plots", "plot_paths"]


def fmt(x: Any, nd: int = 2, unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x}{unit}"
    return f"{x:.{nd}f}{unit}"


def pct(x: Any) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out + [""]


def median(values: Sequence[Any]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


class Plots:
    """Draws figures into ``bench_dir`` and returns the markdown lines that embed them."""

    def __init__(self, bench_dir: Path, rel: str) -> None:
        self.dir = bench_dir
        self.rel = rel
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            self.plt: Any = plt
        except ModuleNotFoundError:
            self.plt = None

    def add(self, name: str, title: str, draw: Callable[[Any], None],
            size: tuple[float, float] = (7.0, 4.0), ncols: int = 1) -> list[str]:
        if self.plt is None:
            return [f"*({title}: plot skipped, matplotlib is not installed.)*", ""]
        fig, ax = self.plt.subplots(1, ncols, figsize=size)
        try:
            draw(ax)
            fig.suptitle(title, fontsize=10)
            fig.tight_layout()
            fig.savefig(self.dir / name, dpi=90)
        finally:
            self.plt.close(fig)
        return [f"![{title}]({self.rel}/{name})", ""]


def plot_paths(ax: Any, ex: dict[str, Any]) -> None:
    from matplotlib.patches import Circle, Polygon

    for n, e, r in ex["circles"]:
        ax.add_patch(Circle((e, n), r, color="0.55"))
    for poly in ex["polygons"]:
        ax.add_patch(Polygon([(v[1], v[0]) for v in poly], color="0.55"))
    opt = np.array(ex["optimal"]).reshape(-1, 2)
    if len(opt):
        ax.plot(opt[:, 1], opt[:, 0], "k--", lw=1.2, label="optimum")
    for name, path in ex["paths"].items():
        p = np.array(path).reshape(-1, 2)
        ax.plot(p[:, 1], p[:, 0], lw=1.2, label=name)
        vt = np.array(ex["virtual_targets"].get(name, [])).reshape(-1, 2)
        if len(vt):
            ax.plot(vt[:, 1], vt[:, 0], "*", ms=7)
    ax.plot(ex["start"][1], ex["start"][0], "ko", ms=6)
    ax.plot(ex["goal"][1], ex["goal"][0], "k^", ms=7)
    ax.set_aspect("equal")
    ax.set_xlabel("east, m")
    ax.set_ylabel("north, m")
    ax.legend(fontsize=7, loc="upper left")
