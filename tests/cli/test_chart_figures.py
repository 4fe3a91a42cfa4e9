"""Pictures over ENC charts: depth areas by band, the boat's no-go water apart from land, a
scale bar and lat/lon ticks (``plan --plot``, ``plot --scenario``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import shapely
import yaml

from usv_guidance.api import plan
from usv_guidance.cli import main
from usv_guidance.cli.figures import DEPTH_BANDS, _draw_map, depth_band
from usv_guidance.config import load_config
from usv_guidance.scenario import load_chart_layers, load_scenario
from usv_guidance.scenario.enc import DepthRules

matplotlib.use("Agg")
CELL = Path(__file__).resolve().parents[1] / "data" / "enc" / "harbour.000"


@pytest.fixture
def harbour(tmp_path: Path) -> Path:
    shutil.copy(CELL, tmp_path / "harbour.000")
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"name": "harbour", "origin": {"lat": 60.2, "lon": 21.5},
                                    "charts": ["harbour.000"], "start": [0.0, -800.0],
                                    "goal": [0.0, 800.0]}))
    return path


def test_depth_bands_go_by_least_depth() -> None:
    got = depth_band(np.array([-0.5, 0.0, 1.5, 2.0, 7.0, 15.0, 30.0, np.nan]))
    assert got.tolist() == [0, 1, 1, 2, 3, 4, 5, -1]
    assert [b[2] for b in DEPTH_BANDS][:2] == ["drying", "0-2 m"]


def test_the_layers_hold_depth_areas_and_no_go_water_apart_from_land(harbour: Path) -> None:
    layers = load_chart_layers(harbour)
    assert sorted(layers.depth_m.tolist()) == [0.0, 1.0, 5.0] and layers.limit_m == 1.0
    nogo = shapely.union_all(layers.nogo)
    # the 0-1 m bank and the rock, not the island (land) nor the 1-2 m area
    assert nogo.contains(shapely.points([[300.0, 0.0], [300.0, -300.0]])).all()
    assert not nogo.contains(shapely.points([[0.0, 300.0], [-300.0, 300.0]])).any()
    deeper = load_chart_layers(harbour, DepthRules(draft_m=1.5))
    assert shapely.union_all(deeper.nogo).contains(shapely.Point(-300.0, 300.0))


def test_the_map_shades_bands_hatches_no_go_and_has_scale_and_lat_lon(harbour: Path) -> None:
    import matplotlib.pyplot as plt
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    sc = load_scenario(harbour)
    cfg = load_config()
    fig, ax = plt.subplots()
    try:
        _draw_map(ax, plan(sc), sc, cfg.planner, load_chart_layers(harbour))
        labels = ax.get_legend_handles_labels()[1]
        assert {"0-2 m", "5-10 m", "too shallow (< 1 m)"} <= set(labels)
        assert any(isinstance(a, AnchoredSizeBar) for a in ax.artists)
        sec = [c for c in ax.child_axes]
        assert {s.get_xlabel() or s.get_ylabel() for s in sec} == {"lon (deg)", "lat (deg)"}
    finally:
        plt.close(fig)


def test_plan_plot_draws_the_chart(harbour: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.png"
    assert main(["plan", str(harbour), "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
