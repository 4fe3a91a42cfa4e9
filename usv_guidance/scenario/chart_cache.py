"""The charts as converted, kept on disk so a second load skips reading, checking and cutting.

An entry is one chart's pieces (:func:`usv_guidance.planner.tiles.pieces`) in lon/lat, so it
serves any origin (the service's EKF origin moves from boot to boot) and any clip box. It is
keyed by the chart's path, the size and modification time of the chart and of every file beside
it with the same stem (a shapefile's ``.prj``/``.dbf``, a cell's ``.001`` updates; every file of
an ENC directory), the depth rules and this format's version; a newer entry for the same path
replaces the old one. Only a chart that loaded without error is kept.

The directory is ``$USV_GUIDANCE_CHART_CACHE``, else ``$XDG_CACHE_HOME/usv-guidance/charts``
(``~/.cache/...``); ``USV_GUIDANCE_CHART_CACHE=off`` turns the cache off. An entry that cannot
be read or written is a miss, never an error: the chart is converted as if there were no cache.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from .enc import DepthRules

__all__ = ["CACHE_ENV", "cache_dir", "load", "store"]

CACHE_ENV = "USV_GUIDANCE_CHART_CACHE"
_VERSION = 1  # bump when what a chart converts to changes


def cache_dir() -> Path | None:
    """Where entries live, or None when the cache is off."""
    given = os.environ.get(CACHE_ENV)
    if given is not None:
        return None if given.strip().lower() in ("", "off", "0", "no") else Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "usv-guidance" / "charts"


def _files(path: Path) -> list[Path]:
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if p.is_file())
    return sorted(p for p in path.parent.glob(f"{_glob_escape(path.stem)}.*") if p.is_file())


def _glob_escape(text: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in text)


def _entry(path: Path, depth: DepthRules | None) -> tuple[Path, str] | None:
    """The entry's file and the prefix every entry of this chart's path shares."""
    root = cache_dir()
    if root is None:
        return None
    path = path.resolve()
    try:
        stats = [(str(p.relative_to(path.parent)), p.stat().st_size, p.stat().st_mtime_ns)
                 for p in _files(path)]
    except OSError:
        return None
    prefix = hashlib.sha256(str(path).encode()).hexdigest()[:16]
    what = repr((_VERSION, stats, depth or DepthRules()))
    return root / f"{prefix}-{hashlib.sha256(what.encode()).hexdigest()[:16]}.npz", prefix


def load(path: Path, depth: DepthRules | None) -> list[np.ndarray] | None:
    """The chart's pieces, (V, 2) [lon, lat] each, if an entry for it as it is now exists."""
    entry = _entry(path, depth)
    if entry is None or not entry[0].is_file():
        return None
    try:
        with np.load(entry[0]) as z:
            lonlat, sizes = z["lonlat"], z["sizes"]
    except (OSError, ValueError, KeyError, EOFError):
        return None
    if int(sizes.sum()) != len(lonlat):
        return None
    return np.split(lonlat, np.cumsum(sizes)[:-1]) if len(sizes) else []


def store(path: Path, depth: DepthRules | None, pieces_lonlat: list[np.ndarray]) -> None:
    """Keep the chart's pieces (written whole or not at all), replacing its older entries."""
    entry = _entry(path, depth)
    if entry is None:
        return
    file, prefix = entry
    sizes = np.array([len(p) for p in pieces_lonlat], dtype=np.int64)
    lonlat = np.concatenate(pieces_lonlat) if pieces_lonlat else np.zeros((0, 2))
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=file.parent, suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, lonlat=lonlat, sizes=sizes)
        os.replace(tmp, file)
        for old in file.parent.glob(f"{prefix}-*.npz"):
            if old != file:
                old.unlink(missing_ok=True)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
