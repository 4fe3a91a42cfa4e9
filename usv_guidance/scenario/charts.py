"""Charts: land from GeoJSON or ESRI shapefiles, as obstacles in the scenario's local frame.

* GeoJSON: an RFC 7946 FeatureCollection in lon/lat WGS 84. Polygon and MultiPolygon features
  are land (or any obstacle); their holes are water. Features without geometry are skipped.
* Shapefiles (``.shp`` with its ``.shx``/``.dbf``, read with pyshp): polygon shapes, taken to be
  lon/lat WGS 84 as GeoJSON is.

Every ring is checked (closed, at least 4 positions, lon/lat in range, not self-intersecting)
and the first problem is a :class:`ConfigError` naming the chart file and the feature. The land
is converted to [north, east] metres about the scenario's origin (ArduPilot's flat-earth model,
:mod:`usv_guidance.geo`), optionally clipped to a box, and cut into the small simple pieces the
planner queries quickly (:mod:`usv_guidance.planner.tiles`).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from ..errors import ConfigError
from ..geo import GeoOrigin, latlon_to_ned
from ..planner.tiles import pieces

__all__ = ["read_chart", "chart_pieces", "chart_land"]

_POLYGON_TYPES = ("Polygon", "MultiPolygon")


def read_chart(path: str | Path, origin: GeoOrigin) -> list[Polygon]:
    """The land polygons of one chart file, in [north, east] metres about ``origin``.

    The file is walked once in Python (its structure); the per-position work (range and
    closure checks, the conversion to metres, building and validating the polygons) is done
    by numpy and shapely over every ring at once. The error raised is still the first problem
    in file order.
    """
    src = str(path)
    p = Path(path)
    if not p.is_file():
        raise ConfigError(src, "", "chart file not found")
    features = _shapefile(p) if p.suffix.lower() == ".shp" else _geojson(p)
    rings = _Rings()
    try:
        for where, geom in features:
            if geom is None:
                continue
            kind = geom.get("type") if isinstance(geom, dict) else None
            if kind not in _POLYGON_TYPES:
                raise ConfigError(src, where, f"geometry type {kind!r} (expected Polygon or "
                                              "MultiPolygon)")
            coords = geom.get("coordinates")
            polys = coords if kind == "MultiPolygon" else [coords]
            if not isinstance(polys, list):
                raise ConfigError(src, where, "coordinates: expected a list of rings")
            for i, poly in enumerate(polys):
                at = (f"{where}.coordinates[{i}]" if kind == "MultiPolygon"
                      else f"{where}.coordinates")
                rings.add_polygon(poly, src, at)
    except ConfigError as exc:  # raised after any problem earlier in the file
        rings.check(src, origin)
        raise exc from None
    return rings.check(src, origin)


def chart_pieces(polygons: Sequence[Polygon], clip: tuple[np.ndarray, np.ndarray] | None
                 ) -> list[np.ndarray]:
    """Chart land (metres) clipped to the box ``clip`` = (lo, hi) [n, e] when given, as pieces."""
    if clip is not None:
        window = box(clip[0][0], clip[0][1], clip[1][0], clip[1][1])
        clipped: list[Polygon] = []
        for poly in polygons:
            if not poly.intersects(window):
                continue
            geom = shapely.intersection(poly, window)
            clipped.extend(g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon))
        polygons = clipped
    return pieces(polygons)


def chart_land(paths: Sequence[str | Path], origin: GeoOrigin | tuple[float, float],
               around: np.ndarray, margin_m: float) -> list[np.ndarray]:
    """The charts' land about ``origin``, clipped to the points ``around`` (N, 2) grown by
    ``margin_m`` (0: not clipped), as obstacle polygons (the pieces of :func:`chart_pieces`)."""
    if not isinstance(origin, GeoOrigin):
        origin = GeoOrigin(*origin)
    land = [poly for p in paths for poly in read_chart(p, origin)]
    pts = np.asarray(around, dtype=float).reshape(-1, 2)
    clip = (pts.min(0) - margin_m, pts.max(0) + margin_m) if margin_m > 0 else None
    return chart_pieces(land, clip)


# ---------------------------------------------------------------------- readers
def _geojson(path: Path) -> Iterator[tuple[str, Any]]:
    src = str(path)
    try:
        data = json.loads(path.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(src, "", f"not a JSON file ({exc.__class__.__name__})") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise ConfigError(src, "type", "expected a GeoJSON FeatureCollection")
    features = data.get("features")
    if not isinstance(features, list):
        raise ConfigError(src, "features", "expected a list of features")
    for i, feat in enumerate(features):
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise ConfigError(src, f"features[{i}]", "expected a GeoJSON Feature")
        yield f"features[{i}].geometry", feat.get("geometry")


def _shapefile(path: Path) -> Iterator[tuple[str, Any]]:
    import shapefile  # pyshp

    src = str(path)
    try:
        reader = shapefile.Reader(str(path))
    except (shapefile.ShapefileException, OSError, ValueError) as exc:
        raise ConfigError(src, "", f"not a readable shapefile ({exc})") from None
    with reader:
        for i, shape in enumerate(reader.iterShapes()):
            if shape.shapeType == shapefile.NULL:
                continue
            yield f"shapes[{i}]", shape.__geo_interface__


# ---------------------------------------------------------------------- checks
class _Rings:
    """Every ring of a chart as read, checked and converted all at once by :meth:`check`."""

    def __init__(self) -> None:
        self.arrays: list[np.ndarray] = []  # (P_i, 2) lon/lat of each ring
        self.where: list[str] = []  # each ring's place in the file
        self.poly: list[int] = []  # the polygon each ring belongs to (its first is the shell)
        self.polys: list[str] = []  # each complete polygon's place in the file

    def add_polygon(self, rings: Any, src: str, where: str) -> None:
        """One GeoJSON polygon (exterior ring, then holes); its rings' structure checked."""
        if not isinstance(rings, (list, tuple)) or not rings:
            raise ConfigError(src, where, "expected a list of linear rings")
        k = len(self.polys)
        for j, ring in enumerate(rings):
            at = f"{where}[{j}]"
            try:
                ll = np.asarray(ring, dtype=float)
            except (TypeError, ValueError):
                raise ConfigError(src, at, "expected [lon, lat] positions") from None
            if ll.ndim != 2 or ll.shape[1] < 2 or len(ll) < 4:
                raise ConfigError(src, at, "expected a closed ring of at least 4 [lon, lat] "
                                           "positions")
            self.arrays.append(ll[:, :2])
            self.where.append(at)
            self.poly.append(k)
        self.polys.append(where)

    def check(self, src: str, origin: GeoOrigin) -> list[Polygon]:
        """The polygons in metres; raises the first bad position, open ring or invalid polygon.

        Order in the file: a polygon's rings (each: positions in range, then closed), then
        the polygon's validity, then the next polygon.
        """
        if not self.arrays:
            return []
        ll = np.concatenate(self.arrays)
        sizes = np.array([len(a) for a in self.arrays])
        first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        ring_of = np.repeat(np.arange(len(sizes)), sizes)
        lon, lat = ll[:, 0], ll[:, 1]
        bad_pos = ~((np.abs(lat) <= 90) & (np.abs(lon) <= 180))  # NaN and inf fail too
        bad_range = np.zeros(len(sizes), dtype=bool)
        bad_range[ring_of[bad_pos]] = True
        open_ring = (ll[first] != ll[first + sizes - 1]).any(axis=1)
        bad = np.flatnonzero(bad_range | open_ring)
        poly = np.asarray(self.poly)
        # Polygons wholly before the first bad ring are built and their validity checked.
        limit = int(poly[bad[0]]) if len(bad) else len(self.polys)
        n, e = latlon_to_ned(lat, lon, origin.lat, origin.lon)
        keep = poly[ring_of] < limit
        built = shapely.polygons(shapely.linearrings(np.column_stack([n, e])[keep],
                                                     indices=ring_of[keep]),
                                 indices=poly[:int(np.count_nonzero(poly < limit))])
        invalid = np.flatnonzero(~shapely.is_valid(built))
        if len(invalid):
            k = int(invalid[0])
            reason = shapely.is_valid_reason(built[k])
            raise ConfigError(src, self.polys[k],
                              f"invalid polygon: {_lonlat_reason(reason, origin)}")
        if len(bad):
            r = int(bad[0])
            if bad_range[r]:
                at = int(np.flatnonzero(bad_pos[first[r]:first[r] + sizes[r]])[0])
                raise ConfigError(src, f"{self.where[r]}[{at}]",
                                  f"lon/lat {ll[first[r] + at].tolist()} out of range")
            raise ConfigError(src, self.where[r], "ring is not closed (the last position must "
                                                  "repeat the first)")
        return list(built)


def _lonlat_reason(reason: str, origin: GeoOrigin) -> str:
    """GEOS's reason ("Self-intersection[n e]") with the place given in lon/lat."""
    from ..geo import ned_to_latlon

    head, _, rest = reason.partition("[")
    try:
        n, e = (float(v) for v in rest.rstrip("]").split()[:2])
    except ValueError:
        return reason
    lat, lon = ned_to_latlon(n, e, origin.lat, origin.lon)
    return f"{head.lower()} near lon {float(lon):.6f}, lat {float(lat):.6f}"
