"""Write the test ENC cells (``*.000`` beside this script) with GDAL's S-57 writer.

pyogrio cannot write S-57: the driver makes every object-class layer when it creates a cell and
refuses ``CreateLayer``, which pyogrio always calls. GDAL's ``ogr2ogr -append`` writes into those
layers, so this script (run once, by hand; needs ``ogr2ogr`` from gdal-bin, tested with GDAL
3.6.2) writes each S-57 record as a GeoJSON feature (vector primitives: connected nodes, edges,
isolated nodes; then the feature objects that point at them), joins the layers in an OGR VRT and
appends them all into a new cell. The cells are a few kB, committed; the tests read them with
pyogrio as any user's chart::

    python tests/data/enc/make_cells.py

``harbour.000``: around (60.2 N, 21.5 E), in metres north/east of it: an island 200 m square at
(0, 300); a pier (SLCONS line) from (-300, -100) to (-300, 100); depth areas 0-1 m (a bank
100 m square about (300, 0)), 1-2 m (200 m square about (-300, 300)) and 5-10 m (the rest of a
2 km square about the origin, drawn under the others, as a chart's skin of the earth would be);
a rock at 0.3 m (300, -300), a wreck at 8 m (-300, -300), an obstruction of unknown depth
(0, -500); soundings at 0.4 m (500, 500) and 12 m (500, -500).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
LAT0, LON0 = 60.2, 21.5
_M_PER_DEG = 6378100.0 * math.pi / 180.0  # near enough: the tests place nothing closer than 50 m

# S-57 codes: record names (RCNM) and object classes (OBJL).
VI, VC, VE = 110, 120, 130
OBJL = {"LNDARE": 71, "SLCONS": 122, "DEPARE": 42, "UWTROC": 153, "WRECKS": 159,
        "OBSTRN": 86, "SOUNDG": 129}


def lonlat(n: float, e: float) -> list[float]:
    return [LON0 + e / (_M_PER_DEG * math.cos(math.radians(LAT0))), LAT0 + n / _M_PER_DEG]


def square(n: float, e: float, half: float) -> list[tuple[float, float]]:
    """A closed ring, counter-clockwise on the chart (north up, east right)."""
    return [(n - half, e - half), (n - half, e + half), (n + half, e + half),
            (n + half, e - half), (n - half, e - half)]


class Cell:
    def __init__(self) -> None:
        self.layers: dict[str, list[dict]] = {}
        self.rcid = 0

    def _next(self) -> int:
        self.rcid += 1
        return self.rcid

    def _add(self, layer: str, props: dict, geom: dict | None) -> None:
        self.layers.setdefault(layer, []).append(
            {"type": "Feature", "properties": props, "geometry": geom})

    def edge(self, line: list[tuple[float, float]]) -> int:
        """An edge from line[0] to line[-1] between connected nodes; its RCID."""
        ends = []
        for n, e in (line[0], line[-1]):
            rcid = self._next()
            self._add("ConnectedNode", {"RCNM": VC, "RCID": rcid, "RVER": 1, "RUIN": 1},
                      {"type": "Point", "coordinates": lonlat(n, e)})
            ends.append(rcid)
        rcid = self._next()
        self._add("Edge", {"RCNM": VE, "RCID": rcid, "RVER": 1, "RUIN": 1,
                           "NAME_RCNM_0": VC, "NAME_RCID_0": ends[0], "ORNT_0": 255,
                           "USAG_0": 255, "TOPI_0": 1, "MASK_0": 255,
                           "NAME_RCNM_1": VC, "NAME_RCID_1": ends[1], "ORNT_1": 255,
                           "USAG_1": 255, "TOPI_1": 2, "MASK_1": 255},
                  # The nodes are its ends: its own vertices are those between them.
                  {"type": "LineString", "coordinates": [lonlat(n, e) for n, e in line[1:-1]]}
                  if len(line) > 3 else None)
        return rcid

    def node(self, n: float, e: float, depth: float | None = None) -> int:
        rcid = self._next()
        coords = lonlat(n, e) + ([depth] if depth is not None else [])
        geom = ({"type": "MultiPoint", "coordinates": [coords]} if depth is not None
                else {"type": "Point", "coordinates": coords})
        self._add("IsolatedNode", {"RCNM": VI, "RCID": rcid, "RVER": 1, "RUIN": 1}, geom)
        return rcid

    def feature(self, objl: str, prim: int, refs: list[tuple[int, int]], **attrs) -> None:
        """A feature object: PRIM 1 point, 2 line, 3 area; refs (RCNM, RCID) of its spatial
        records (an area's outer ring: its edges in order)."""
        rcid = self._next()
        self._add(objl, {"RCID": rcid, "PRIM": prim, "GRUP": 1 if objl in (
            "LNDARE", "DEPARE") else 2, "OBJL": OBJL[objl], "RVER": 1, "AGEN": 550,
            "FIDN": rcid, "FIDS": 1, "NAME_RCNM": [r[0] for r in refs],
            "NAME_RCID": [r[1] for r in refs], "ORNT": [1] * len(refs),
            "USAG": [1] * len(refs), "MASK": [255] * len(refs), **attrs}, None)

    def area(self, objl: str, rings: list[list[tuple[float, float]]], **attrs) -> None:
        refs = [(VE, self.edge(r)) for r in rings]
        rcid = self._next()
        usag = [1] + [2] * (len(rings) - 1)  # exterior, then interior rings
        self._add(objl, {"RCID": rcid, "PRIM": 3, "GRUP": 1 if objl in ("LNDARE", "DEPARE")
                         else 2, "OBJL": OBJL[objl], "RVER": 1, "AGEN": 550, "FIDN": rcid,
                         "FIDS": 1, "NAME_RCNM": [r[0] for r in refs],
                         "NAME_RCID": [r[1] for r in refs], "ORNT": [1] * len(refs),
                         "USAG": usag, "MASK": [255] * len(refs), **attrs}, None)

    def write(self, out: Path) -> None:
        out.unlink(missing_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            vrt = ["<OGRVRTDataSource>"]
            # Primitives first: the features point at them.
            order = ["IsolatedNode", "ConnectedNode", "Edge"]
            for name in order + sorted(set(self.layers) - set(order)):
                if name not in self.layers:
                    continue
                path = Path(tmp) / f"{name}.geojson"
                path.write_text(json.dumps({"type": "FeatureCollection",
                                            "features": self.layers[name]}))
                vrt.append(f'<OGRVRTLayer name="{name}"><SrcDataSource>{path}</SrcDataSource>'
                           "</OGRVRTLayer>")
            vrt.append("</OGRVRTDataSource>")
            (Path(tmp) / "cell.vrt").write_text("\n".join(vrt))
            subprocess.run(["ogr2ogr", "-f", "S57", "-append", str(out),
                            str(Path(tmp) / "cell.vrt"), "-dsco", "S57_AGEN=550"],
                           check=True)


def harbour() -> Cell:
    c = Cell()
    c.area("DEPARE", [square(0, 0, 1000), square(300, 0, 50), square(-300, 300, 100),
                      square(0, 300, 100)], DRVAL1=5.0, DRVAL2=10.0)
    c.area("DEPARE", [square(300, 0, 50)], DRVAL1=0.0, DRVAL2=1.0)
    c.area("DEPARE", [square(-300, 300, 100)], DRVAL1=1.0, DRVAL2=2.0)
    c.area("LNDARE", [square(0, 300, 100)])
    c.feature("SLCONS", 2, [(VE, c.edge([(-300, -100), (-300, 100)]))])
    c.feature("UWTROC", 1, [(VI, c.node(300, -300))], VALSOU=0.3, WATLEV=3)
    c.feature("WRECKS", 1, [(VI, c.node(-300, -300))], VALSOU=8.0, WATLEV=3)
    c.feature("OBSTRN", 1, [(VI, c.node(0, -500))], WATLEV=3)
    c.feature("SOUNDG", 1, [(VI, c.node(500, 500, 0.4))])
    c.feature("SOUNDG", 1, [(VI, c.node(500, -500, 12.0))])
    return c


def main() -> int:
    harbour().write(HERE / "harbour.000")
    return 0


if __name__ == "__main__":
    sys.exit(main())
