"""Charts: land from GeoJSON, shapefiles, GeoPackages or ENC cells, as obstacles in the frame.

* GeoJSON: a FeatureCollection, in lon/lat WGS 84 (RFC 7946) or in the projection its legacy
  ``crs`` member names (``{"type": "name", "properties": {"name": "EPSG:3067"}}``). Polygon and
  MultiPolygon features are land (or any obstacle); their holes are water. LineString and
  MultiLineString features are coastlines with the land on their left (OpenStreetMap's
  ``natural=coastline``), closed into land against the chart's bounds (:mod:`.coast`): ways
  that do not close on themselves need the file's ``bbox``, where the extract was cut.
  Features without geometry are skipped.
* Shapefiles (``.shp`` with its ``.shx``/``.dbf``, read with pyshp): polygon or line shapes, in
  the projection of the ``.prj`` beside it (lon/lat WGS 84 without one); bounds from its header.
* GeoPackages (``.gpkg``, read with pyogrio): every layer's polygons and lines, in the layer's
  own projection; bounds the layers' extent.
* ENC: IHO S-57 cells (``.000``) or directories of them, read with pyogrio: land, and water too
  shallow for the boat's draft (:mod:`.enc`, the table in docs/charts.md).

A projected chart is converted to lon/lat with pyproj (imported only then) before anything else.

Every ring is checked (closed, at least 4 positions, lon/lat in range, not self-intersecting)
and the first problem is a :class:`ConfigError` naming the chart file and the feature. The land
is converted to [north, east] metres about the scenario's origin (ArduPilot's flat-earth model,
:mod:`usv_guidance.geo`), optionally clipped to a box, and cut into the small simple pieces the
planner queries quickly (:mod:`usv_guidance.planner.tiles`).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from ..errors import ConfigError
from ..geo import GeoOrigin, latlon_to_ned, ned_to_latlon
from ..planner.tiles import pieces
from . import chart_cache
from .coast import close_coastlines
from .enc import NOGO, ChartFeatures, DepthRules, enc_cells, read_enc

__all__ = ["read_chart", "chart_pieces", "chart_land", "ChartLayers", "chart_layers"]

_POLYGON_TYPES = ("Polygon", "MultiPolygon")
_LINE_TYPES = ("LineString", "MultiLineString")


@dataclass
class _Source:
    """A vector chart file as read: its features, its projection (None: lon/lat WGS 84) and
    its declared bounds (None: not given)."""

    features: Iterator[tuple[str, Any]]
    crs: Any = None
    bounds: tuple[float, float, float, float] | None = None


def read_chart(path: str | Path, origin: GeoOrigin, depth: DepthRules | None = None
               ) -> list[Polygon]:
    """The land polygons of one chart (a file, or a directory of ENC cells), in [north, east]
    metres about ``origin``; ENC water shallower than ``depth`` asks is land too.

    The file is walked once in Python (its structure); the per-position work (range and
    closure checks, the conversion to metres, building and validating the polygons) is done
    by numpy and shapely over every ring at once. The error raised is still the first problem
    in file order.
    """
    src = str(path)
    p = Path(path)
    if _is_enc(p):
        return _enc_polygons(_enc_features(p, depth), origin)
    if not p.is_file():
        raise ConfigError(src, "", "chart file not found")
    suffix = p.suffix.lower()
    source = (_shapefile(p) if suffix == ".shp" else _geopackage(p) if suffix == ".gpkg"
              else _geojson(p))
    rings = _Rings(_to_lonlat(source.crs, src))
    lines: list[np.ndarray] = []
    line_at: list[str] = []
    try:
        for where, geom in source.features:
            if geom is None:
                continue
            kind = geom.get("type") if isinstance(geom, dict) else None
            if kind not in _POLYGON_TYPES + _LINE_TYPES:
                raise ConfigError(src, where, f"geometry type {kind!r} (expected Polygon, "
                                              "MultiPolygon, or coastline LineStrings)")
            coords = geom.get("coordinates")
            parts = coords if kind in ("MultiPolygon", "MultiLineString") else [coords]
            if not isinstance(parts, (list, tuple)):
                raise ConfigError(src, where, "coordinates: expected a list of rings")
            for i, part in enumerate(parts):
                at = (f"{where}.coordinates[{i}]" if kind.startswith("Multi")
                      else f"{where}.coordinates")
                if kind in _LINE_TYPES:
                    lines.append(_line(part, src, at))
                    line_at.append(at)
                else:
                    rings.add_polygon(part, src, at)
        if lines:  # closed in the chart's own projection, where its bounds are straight
            bounds = source.bounds or _closed_extent(lines, line_at, src)
            for k, poly in enumerate(close_coastlines(lines, line_at, bounds, src)):
                rings.add_polygon([np.asarray(r.coords) for r in (poly.exterior,
                                                                  *poly.interiors)],
                                  src, f"coastline land[{k}]")
    except ConfigError as exc:  # raised after any problem earlier in the file
        rings.check(src, origin)
        raise exc from None
    return rings.check(src, origin)


def chart_pieces(cut: Sequence[np.ndarray], clip: tuple[np.ndarray, np.ndarray] | None
                 ) -> list[np.ndarray]:
    """Pieces (metres) clipped to the box ``clip`` = (lo, hi) [n, e] when given: those inside
    it as they are, those across its edge cut there."""
    if clip is None or not len(cut):
        return list(cut)
    lo, hi = np.asarray(clip[0], dtype=float), np.asarray(clip[1], dtype=float)
    xy = np.concatenate(cut)
    starts = np.concatenate([[0], np.cumsum([len(c) for c in cut])[:-1]])
    mins, maxs = np.minimum.reduceat(xy, starts), np.maximum.reduceat(xy, starts)
    inside = (mins >= lo).all(1) & (maxs <= hi).all(1)
    across = ~inside & (maxs >= lo).all(1) & (mins <= hi).all(1)
    window = box(lo[0], lo[1], hi[0], hi[1])
    parts = shapely.get_parts(shapely.intersection(
        np.array([Polygon(cut[i]) for i in np.flatnonzero(across)], dtype=object), window))
    parts = parts[shapely.get_type_id(parts) == 3]  # Polygon: an edge or corner touched is none
    return [cut[i] for i in np.flatnonzero(inside)] + pieces(parts)


def chart_land(paths: Sequence[str | Path], origin: GeoOrigin | tuple[float, float],
               around: np.ndarray, margin_m: float, depth: DepthRules | None = None
               ) -> list[np.ndarray]:
    """The charts' land about ``origin``, clipped to the points ``around`` (N, 2) grown by
    ``margin_m`` (0: not clipped), as obstacle polygons (the pieces of :func:`chart_pieces`);
    ENC water shallower than ``depth`` asks (default :class:`DepthRules`) counts as land.

    Each chart is read, checked and cut whole, once: its pieces are kept in lon/lat by
    :mod:`.chart_cache`, for any origin and clip box, so a second load only converts them."""
    if not isinstance(origin, GeoOrigin):
        origin = GeoOrigin(*origin)
    cut = [piece for p in paths for piece in _chart_cut(Path(p), origin, depth)]
    pts = np.asarray(around, dtype=float).reshape(-1, 2)
    clip = (pts.min(0) - margin_m, pts.max(0) + margin_m) if margin_m > 0 else None
    return chart_pieces(cut, clip)


def _chart_cut(path: Path, origin: GeoOrigin, depth: DepthRules | None) -> list[np.ndarray]:
    """One chart's pieces in metres about ``origin``, converted from the cache's lon/lat (also
    on a miss, so a first and a second load give the same pieces)."""
    lonlat = chart_cache.load(path, depth)
    if lonlat is None:
        metres = pieces(read_chart(path, origin, depth))
        lonlat = _each(metres, lambda n, e: ned_to_latlon(n, e, origin.lat, origin.lon)[::-1])
        chart_cache.store(path, depth, lonlat)
    return _each(lonlat, lambda lon, lat: latlon_to_ned(lat, lon, origin.lat, origin.lon))


def _each(arrays: list[np.ndarray], convert: Any) -> list[np.ndarray]:
    """``convert(x, y) -> (x', y')`` applied to every (V, 2) array at once."""
    if not arrays:
        return []
    xy = np.concatenate(arrays)
    out = np.column_stack(convert(xy[:, 0], xy[:, 1]))
    return np.split(out, np.cumsum([len(a) for a in arrays])[:-1])


@dataclass(frozen=True)
class ChartLayers:
    """What ENC charts show besides their obstacles, in metres about ``origin``, for drawing:
    the depth areas (``areas``, shapely polygons) and the least depth of each (``depth_m``,
    NaN unknown), and the boat's no-go water (shallow areas, dangers grown by their berth)
    apart from land; ``limit_m`` the depth the boat needs."""

    origin: GeoOrigin
    areas: list[Polygon]
    depth_m: np.ndarray
    nogo: list[Polygon]
    limit_m: float


def chart_layers(paths: Sequence[str | Path], origin: GeoOrigin,
                 depth: DepthRules | None = None) -> ChartLayers:
    """The depth areas and no-go water of the ENC charts among ``paths`` (others add none)."""
    rules = depth or DepthRules()
    feats = ChartFeatures.join([_enc_features(Path(p), rules) for p in paths
                                if _is_enc(Path(p))])
    nogo = feats.kind == NOGO
    water = ChartFeatures(feats.geoms[nogo], feats.kind[nogo], feats.radius_m[nogo])
    areas = _enc_polygons(ChartFeatures(feats.depth_areas, np.zeros(len(feats.depth_m)),
                                        np.zeros(len(feats.depth_m))), origin, parts=False)
    return ChartLayers(origin, areas, feats.depth_m, _enc_polygons(water, origin),
                       rules.limit_m)


def _is_enc(path: Path) -> bool:
    return path.is_dir() or (path.is_file() and path.suffix.lower() == ".000")


def _enc_features(path: Path, depth: DepthRules | None) -> ChartFeatures:
    rules = depth or DepthRules()
    return ChartFeatures.join([read_enc(c, rules) for c in enc_cells(path)])


def _enc_polygons(features: ChartFeatures, origin: GeoOrigin, parts: bool = True
                  ) -> list[Polygon]:
    """ENC features in metres: areas as they are, points and lines grown by their berth; as
    polygons (``parts``), or one (multi)polygon per feature."""
    def to_ne(ll: np.ndarray) -> np.ndarray:
        n, e = latlon_to_ned(ll[:, 1], ll[:, 0], origin.lat, origin.lon)
        return np.column_stack([n, e])

    geoms = shapely.transform(features.geoms, to_ne)
    grow = features.radius_m > 0
    geoms[grow] = shapely.buffer(geoms[grow], features.radius_m[grow], quad_segs=4)
    # A chart's areas are valid by its rules; make_valid rather than refuse a slip in one.
    geoms = shapely.make_valid(geoms)
    if not parts:
        return list(geoms)
    pieces_ = shapely.get_parts(geoms)
    pieces_ = pieces_[shapely.get_type_id(pieces_) == 3]  # the polygons of any collection
    return [g for g in pieces_ if not g.is_empty]


def _line(coords: Any, src: str, where: str) -> np.ndarray:
    try:
        xy = np.asarray(coords, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(src, where, "expected [x, y] positions") from None
    if xy.ndim != 2 or xy.shape[1] < 2 or len(xy) < 2:
        raise ConfigError(src, where, "expected a line of at least 2 [x, y] positions")
    return xy[:, :2]


def _closed_extent(lines: Sequence[np.ndarray], where: Sequence[str], src: str
                   ) -> tuple[float, float, float, float]:
    """Bounds for coastline ways in a file that gives none: any box about them does if every
    way closes on itself (an island); an open way can only end where the extract was cut."""
    for ln, at in zip(lines, where, strict=True):
        if (ln[0] != ln[-1]).any():
            raise ConfigError(src, at, "an open coastline way needs the bounds the extract was "
                                       "cut to: give the FeatureCollection a bbox [west, south, "
                                       "east, north] (or give land as Polygons)")
    xy = np.concatenate(lines)
    lo, hi = xy.min(0) - 1.0, xy.max(0) + 1.0
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


# ---------------------------------------------------------------------- projections
def _crs(value: Any, src: str, key: str) -> Any:
    """A pyproj CRS from what a file says (a name, an EPSG code, WKT); None if WGS 84 lon/lat."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_user_input(value)
    except CRSError:
        text = " ".join(str(value).split())
        raise ConfigError(src, key, f"unknown coordinate reference system "
                                    f"{text[:60]!r} (give an EPSG code or WKT)") from None
    if crs.equals(CRS.from_user_input("OGC:CRS84"), ignore_axis_order=True):
        return None
    return crs


def _to_lonlat(crs: Any, src: str) -> Any:
    """A function (x, y) -> (lon, lat) from ``crs``, or None when it already is lon/lat."""
    if crs is None:
        return None
    from pyproj import Transformer

    tr = Transformer.from_crs(crs, "OGC:CRS84", always_xy=True)
    return lambda x, y: tr.transform(x, y, errcheck=False)


# ---------------------------------------------------------------------- readers
def _geojson(path: Path) -> _Source:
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
    crs = data.get("crs")
    if crs is not None:  # GeoJSON 2008: {"type": "name", "properties": {"name": "EPSG:3067"}}
        props = crs.get("properties") if isinstance(crs, dict) else None
        name = props.get("name") if isinstance(props, dict) else None
        if crs.get("type") != "name" or not isinstance(name, str):
            raise ConfigError(src, "crs", "expected {type: name, properties: {name: "
                                          "'EPSG:....'}}")
        crs = _crs(name, src, "crs.properties.name")
    bbox = data.get("bbox")
    bounds = None
    if isinstance(bbox, list) and len(bbox) in (4, 6):
        b = [float(v) for v in bbox]
        bounds = (b[0], b[1], b[3], b[4]) if len(b) == 6 else (b[0], b[1], b[2], b[3])
    return _Source(_geojson_features(features, src), crs, bounds)


def _geojson_features(features: list[Any], src: str) -> Iterator[tuple[str, Any]]:
    for i, feat in enumerate(features):
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise ConfigError(src, f"features[{i}]", "expected a GeoJSON Feature")
        yield f"features[{i}].geometry", feat.get("geometry")


def _shapefile(path: Path) -> _Source:
    import shapefile  # pyshp

    src = str(path)
    try:
        reader = shapefile.Reader(str(path))
    except (shapefile.ShapefileException, OSError, ValueError) as exc:
        raise ConfigError(src, "", f"not a readable shapefile ({exc})") from None
    prj = path.with_suffix(".prj")
    crs = _crs(prj.read_text(errors="replace"), str(prj), "") if prj.is_file() else None
    bounds = tuple(float(v) for v in reader.bbox) if len(reader) else None

    def shapes() -> Iterator[tuple[str, Any]]:
        with reader:
            for i, shape in enumerate(reader.iterShapes()):
                if shape.shapeType == shapefile.NULL:
                    continue
                yield f"shapes[{i}]", shape.__geo_interface__

    return _Source(shapes(), crs, bounds)  # type: ignore[arg-type]


def _geopackage(path: Path) -> _Source:
    import pyogrio
    from pyogrio.errors import DataLayerError, DataSourceError
    from pyogrio.raw import read

    src = str(path)
    try:
        layers = [str(n) for n, g in pyogrio.list_layers(src) if g is not None]
        info = {name: pyogrio.read_info(src, layer=name, force_total_bounds=True)
                for name in layers}
    except (DataSourceError, DataLayerError, OSError) as exc:
        raise ConfigError(src, "", f"not a readable GeoPackage ({_first_line(exc)})") from None
    given = {i["crs"] for i in info.values() if i["crs"]}
    boxes = np.array([i["total_bounds"] for i in info.values()], dtype=float).reshape(-1, 4)
    boxes = boxes[np.isfinite(boxes).all(1)]
    bounds = ((*boxes[:, :2].min(0).tolist(), *boxes[:, 2:].max(0).tolist())
              if len(boxes) else None)
    if len(given) > 1:
        raise ConfigError(src, "", f"layers in different projections ({', '.join(given)}): "
                                   "give one chart file per projection")

    def features() -> Iterator[tuple[str, Any]]:
        for name in layers:
            _, _, wkb, _ = read(src, layer=name, columns=[])
            for i, g in enumerate(shapely.from_wkb(wkb)):
                yield f"{name}[{i}]", None if g is None else g.__geo_interface__

    return _Source(features(), _crs(given.pop(), src, "") if given else None, bounds)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else exc.__class__.__name__


# ---------------------------------------------------------------------- checks
class _Rings:
    """Every ring of a chart as read, checked and converted all at once by :meth:`check`."""

    def __init__(self, to_lonlat: Any = None) -> None:
        self.to_lonlat = to_lonlat  # (x, y) -> (lon, lat) for a projected chart, else None
        self.arrays: list[np.ndarray] = []  # (P_i, 2) lon/lat (or x/y) of each ring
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
        given = np.concatenate(self.arrays)
        ll = given
        if self.to_lonlat is not None:
            ll = np.column_stack(self.to_lonlat(given[:, 0], given[:, 1]))
        sizes = np.array([len(a) for a in self.arrays])
        first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        ring_of = np.repeat(np.arange(len(sizes)), sizes)
        lon, lat = ll[:, 0], ll[:, 1]
        bad_pos = ~((np.abs(lat) <= 90) & (np.abs(lon) <= 180))  # NaN and inf fail too
        bad_range = np.zeros(len(sizes), dtype=bool)
        bad_range[ring_of[bad_pos]] = True
        open_ring = (given[first] != given[first + sizes - 1]).any(axis=1)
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
                what = "lon/lat" if self.to_lonlat is None else "position (no lon/lat in range)"
                raise ConfigError(src, f"{self.where[r]}[{at}]",
                                  f"{what} {given[first[r] + at].tolist()} out of range")
            raise ConfigError(src, self.where[r], "ring is not closed (the last position must "
                                                  "repeat the first)")
        return list(built)


def _lonlat_reason(reason: str, origin: GeoOrigin) -> str:
    """GEOS's reason ("Self-intersection[n e]") with the place given in lon/lat."""
    head, _, rest = reason.partition("[")
    try:
        n, e = (float(v) for v in rest.rstrip("]").split()[:2])
    except ValueError:
        return reason
    lat, lon = ned_to_latlon(n, e, origin.lat, origin.lon)
    return f"{head.lower()} near lon {float(lon):.6f}, lat {float(lat):.6f}"
