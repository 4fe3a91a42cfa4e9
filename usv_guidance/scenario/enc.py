"""ENC charts (IHO S-57 ``.000`` cells): land, shallow water and dangers against the boat's draft.

A cell is read with GDAL's S-57 driver (through pyogrio); each object class counts as in
:data:`S57_CLASSES` (the table in ``docs/charts.md``). The boat needs ``draft_m +
safety_depth_m`` of water (:class:`DepthRules`): a depth area whose least depth (DRVAL1) is
shallower is no-go water, and so is every danger (rock, wreck, obstruction, sounding) whose
depth (VALSOU, or a sounding's own depth) is shallower or not known. Point dangers become
circles of ``danger_radius_m``; line ones, strips that wide either side.

The result is a :class:`ChartFeatures` in lon/lat (S-57 is WGS 84 by definition); the chart
reader converts it to the mission frame and caches it (:mod:`.charts`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

from ..errors import ConfigError

__all__ = ["DepthRules", "ChartFeatures", "S57_CLASSES", "LAND", "NOGO", "read_enc",
           "enc_cells"]

LAND, NOGO = 0, 1  # what a feature is to the boat: land, or water it must not enter


@dataclass(frozen=True)
class DepthRules:
    """How deep the water must be, and how wide a berth a charted danger gets."""

    draft_m: float = field(default=0.5, metadata={"min": 0.0, "max": 30.0,
                                                  "help": "the boat's draft, m"})
    safety_depth_m: float = field(default=0.5, metadata={
        "min": 0.0, "max": 30.0, "help": "water wanted under the keel, m"})
    danger_radius_m: float = field(default=10.0, metadata={
        "min": 0.0, "max": 1000.0, "min_exclusive": True,
        "help": "clearance radius about a point danger (rock, wreck, sounding), m"})

    @property
    def limit_m(self) -> float:
        """Water shallower than this (m below chart datum) is no-go."""
        return self.draft_m + self.safety_depth_m


# class -> (what it is to the boat, the depth attribute that can clear it or None, why).
# A class with a depth attribute counts only where that depth is shallower than the limit or
# not given; a class without one always counts.
S57_CLASSES: dict[str, tuple[int, str | None, str]] = {
    "LNDARE": (LAND, None, "land area"),
    "SLCONS": (LAND, None, "shoreline construction: pier, breakwater, quay wall"),
    "DEPARE": (NOGO, "DRVAL1", "depth area: its least depth DRVAL1"),
    "DRGARE": (NOGO, "DRVAL1", "dredged area: its dredged depth DRVAL1"),
    "UNSARE": (NOGO, None, "unsurveyed area: no depth to trust"),
    "UWTROC": (NOGO, "VALSOU", "underwater or awash rock"),
    "WRECKS": (NOGO, "VALSOU", "wreck"),
    "OBSTRN": (NOGO, "VALSOU", "obstruction"),
    "SOUNDG": (NOGO, "DEPTH", "sounding (each point's own depth)"),
}


@dataclass(frozen=True)
class ChartFeatures:
    """A chart's features in lon/lat: ``geoms`` (K,) shapely geometries, ``kind`` (K,) LAND or
    NOGO, ``radius_m`` (K,) the berth a point or line gets (0 for areas); ``depth_areas`` (D,)
    polygons and ``depth_m`` (D,) their least depth (NaN unknown), for drawing depth bands."""

    geoms: np.ndarray
    kind: np.ndarray
    radius_m: np.ndarray
    depth_areas: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    depth_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @staticmethod
    def join(parts: list[ChartFeatures]) -> ChartFeatures:
        if not parts:
            return ChartFeatures(np.zeros(0, dtype=object), np.zeros(0, dtype=int), np.zeros(0))
        return ChartFeatures(*(np.concatenate([getattr(p, k) for p in parts])
                               for k in ("geoms", "kind", "radius_m", "depth_areas", "depth_m")))


def enc_cells(path: Path) -> list[Path]:
    """The S-57 base cells (``*.000``) of a cell file or of a directory (searched recursively);
    GDAL applies each cell's update files (``.001``...) beside it as it reads."""
    if path.is_dir():
        cells = sorted(p for p in path.rglob("*") if p.suffix == ".000" and p.is_file())
        if not cells:
            raise ConfigError(str(path), "", "no S-57 cells (*.000) in this directory")
        return cells
    return [path]


def read_enc(path: Path, rules: DepthRules) -> ChartFeatures:
    """The features of one S-57 cell that count against ``rules``, in lon/lat."""
    import pyogrio
    from pyogrio.errors import DataLayerError, DataSourceError

    src = str(path)
    try:
        layers = {str(name) for name, _ in pyogrio.list_layers(src)}
    except (DataSourceError, DataLayerError, OSError) as exc:
        raise ConfigError(src, "", f"not a readable S-57 cell ({_first_line(exc)})") from None
    if "DSID" not in layers:
        raise ConfigError(src, "", "not an S-57 cell (no DSID record)")
    parts: list[ChartFeatures] = []
    for objl in S57_CLASSES:
        if objl in layers:
            try:
                parts.append(_layer(src, objl, rules))
            except (DataSourceError, DataLayerError) as exc:
                raise ConfigError(src, objl, f"unreadable ({_first_line(exc)})") from None
    return ChartFeatures.join(parts)


def _layer(src: str, objl: str, rules: DepthRules) -> ChartFeatures:
    from pyogrio.raw import read

    kind, attr, _ = S57_CLASSES[objl]
    column = None if attr in (None, "DEPTH") else attr
    _, _, wkb, fields = read(src, layer=objl, columns=[column] if column else [])
    geoms = shapely.from_wkb(wkb)
    keep = ~shapely.is_missing(geoms) & ~shapely.is_empty(geoms)
    if attr == "DEPTH":  # soundings: 3D multipoints, the depth in z
        pts = shapely.get_parts(geoms[keep])
        xyz = shapely.get_coordinates(pts, include_z=True)
        geoms, depth = shapely.points(xyz[:, :2]), xyz[:, 2]
    else:
        geoms = geoms[keep]
        depth = (np.asarray(fields[0], dtype=float)[keep] if column
                 else np.full(len(geoms), np.nan))
    areas, area_depth = np.zeros(0, dtype=object), np.zeros(0)
    if objl in ("DEPARE", "DRGARE"):
        poly = np.isin(shapely.get_type_id(geoms), (3, 6))
        areas, area_depth = geoms[poly], depth[poly]
    counts = np.ones(len(geoms), dtype=bool) if attr is None else ~(depth >= rules.limit_m)
    geoms = geoms[counts]
    is_area = np.isin(shapely.get_type_id(geoms), (3, 6))  # Polygon, MultiPolygon
    radius = np.where(is_area, 0.0, rules.danger_radius_m)
    return ChartFeatures(geoms, np.full(len(geoms), kind), radius, areas, area_depth)


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else exc.__class__.__name__
