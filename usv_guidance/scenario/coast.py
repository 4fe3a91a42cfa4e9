"""Coastlines as land: LineStrings with the land on their left, closed against the chart's bounds.

OpenStreetMap draws ``natural=coastline`` ways with the land on the left of the way's direction
(and water on the right); an extract cuts them at its edges. So the ways and the outline of the
chart's bounds are noded together and polygonized, and each face is land where more coastline
segments have it on their left than on their right. A way that neither closes, nor joins
another way's end, nor ends on the bounds cannot say where land is: it is a ConfigError.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from ..errors import ConfigError

__all__ = ["close_coastlines"]


def close_coastlines(lines: Sequence[np.ndarray], where: Sequence[str],
                     bounds: tuple[float, float, float, float], src: str) -> list[Polygon]:
    """The land of coastline ways ``lines`` (each (P, 2) [x, y], x east), within ``bounds``
    (xmin, ymin, xmax, ymax) of the chart; ``where`` names each way in the file ``src``."""
    if not len(lines):
        return []
    _check_ends(lines, where, bounds, src)
    outline = shapely.box(*bounds).exterior
    noded = shapely.union_all([*(shapely.linestrings(ln) for ln in lines), outline])
    faces = shapely.get_parts(shapely.polygonize(shapely.get_parts(noded)))
    if not len(faces):
        return []
    xy = np.concatenate([ln[:-1] for ln in lines])
    d = np.concatenate([np.diff(ln, axis=0) for ln in lines])
    length = np.hypot(d[:, 0], d[:, 1])
    ok = length > 0
    xy, d, length = xy[ok], d[ok], length[ok]
    mid = xy + d / 2
    left = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None] * (length[:, None] * 1e-3)
    tree = shapely.STRtree(faces)
    votes = np.zeros(len(faces))
    for side, sign in ((mid + left, 1.0), (mid - left, -1.0)):
        _, face = tree.query(shapely.points(side), predicate="within")
        np.add.at(votes, face, sign)
    return list(faces[votes > 0])


def _check_ends(lines: Sequence[np.ndarray], where: Sequence[str],
                bounds: tuple[float, float, float, float], src: str) -> None:
    """Every open way's ends join another way or lie on the bounds."""
    ends = np.array([[ln[0], ln[-1]] for ln in lines])  # (L, 2 ends, 2)
    closed = (ends[:, 0] == ends[:, 1]).all(1)
    flat = ends.reshape(-1, 2)
    _, inverse, count = np.unique(flat, axis=0, return_inverse=True, return_counts=True)
    joined = count[inverse.reshape(-1)] > 1
    x0, y0, x1, y1 = bounds
    on_edge = (flat[:, 0] == x0) | (flat[:, 0] == x1) | (flat[:, 1] == y0) | (flat[:, 1] == y1)
    loose = ~(joined | on_edge) & np.repeat(~closed, 2)
    if loose.any():
        k = int(np.flatnonzero(loose)[0])
        raise ConfigError(src, where[k // 2],
                          f"coastline way ends at {flat[k].tolist()}, neither closed, joined to "
                          "another way nor on the chart's bounds (give land as Polygons, or "
                          "coastline ways with the land on their left that run edge to edge)")
