"""Chart land as obstacles the planner can query in time independent of the map's size.

A coastline polygon can have 100,000 vertices and holes (lakes); :class:`.obstacles.Obstacles`
takes simple polygons and, on a large map, screens them by their bounding circles
(``Obstacles.indexed``). So each chart polygon is cut into pieces of at most ``max_vertices``
vertices and without holes: split in two across its longer side (through a hole when it has
one, which opens the hole onto the outline), recursively. The pieces cover the land exactly;
each repels as one obstacle, as the islands of an archipelago do, and a query touches only the
few pieces near it.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import shapely
from shapely.geometry import Polygon, box

__all__ = ["MAX_PIECE_VERTICES", "pieces"]

MAX_PIECE_VERTICES = 128
_MIN_AREA_M2 = 1e-6  # slivers a cut can leave along an edge


def pieces(polygons: Iterable[Polygon], max_vertices: int = MAX_PIECE_VERTICES
           ) -> list[np.ndarray]:
    """Simple, hole-free (V, 2) vertex arrays (not closed) that together cover ``polygons``.

    The polygons already small and hole-free (most islands of a chart) are taken as they are,
    all at once (shapely's vectorised counts and coordinates); only the others are cut.
    """
    polys = np.asarray([p for p in polygons if not p.is_empty], dtype=object)
    if not len(polys):
        return []
    small = ((shapely.get_num_interior_rings(polys) == 0)
             & (shapely.get_num_coordinates(polys) - 1 <= max_vertices))
    out = _outlines(polys[small])
    stack = list(polys[~small])
    while stack:
        poly = stack.pop()
        verts = len(poly.exterior.coords) - 1
        if not poly.interiors and verts <= max_vertices:
            out += _outlines(np.asarray([poly], dtype=object))
            continue
        stack.extend(_halves(poly))
    return out


def _outlines(polys: np.ndarray) -> list[np.ndarray]:
    """The exterior vertices (not closed) of hole-free polygons with some area, in order."""
    polys = polys[shapely.area(polys) > _MIN_AREA_M2]
    if not len(polys):
        return []
    xy, which = shapely.get_coordinates(shapely.get_exterior_ring(polys), return_index=True)
    cuts = np.flatnonzero(np.diff(which)) + 1
    return [ring[:-1] for ring in np.split(xy, cuts)]


def _halves(poly: Polygon) -> list[Polygon]:
    """The two parts of ``poly`` either side of a cut across its longer extent."""
    x0, y0, x1, y1 = poly.bounds
    along_x = x1 - x0 >= y1 - y0
    if poly.interiors:
        cx, cy = Polygon(poly.interiors[0]).representative_point().coords[0]
    else:
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    pad = 1.0
    if along_x:
        boxes = [box(x0 - pad, y0 - pad, cx, y1 + pad), box(cx, y0 - pad, x1 + pad, y1 + pad)]
    else:
        boxes = [box(x0 - pad, y0 - pad, x1 + pad, cy), box(x0 - pad, cy, x1 + pad, y1 + pad)]
    parts: list[Polygon] = []
    for b in boxes:
        geom = shapely.intersection(poly, b)
        parts.extend(g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon))
    return parts
