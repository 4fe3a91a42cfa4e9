"""ENC (S-57) charts: land, and water too shallow for the boat's draft, as obstacles.

The cell is ``tests/data/enc/harbour.000`` (6 kB, written by ``make_cells.py`` beside it with
GDAL's S-57 writer; its docstring maps every feature in metres about (60.2 N, 21.5 E)).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from usv_guidance.api import plan
from usv_guidance.cli import main as cli_main
from usv_guidance.config import load_config
from usv_guidance.errors import ConfigError
from usv_guidance.planner.metrics import collisions
from usv_guidance.scenario import load_scenario
from usv_guidance.scenario.charts import chart_land
from usv_guidance.scenario.enc import DepthRules

CELL = Path(__file__).resolve().parents[1] / "data" / "enc" / "harbour.000"
LAT0, LON0 = 60.2, 21.5

# [n, e] m of the cell's features; each is inside its feature by at least 5 m.
ISLAND, PIER = [0.0, 300.0], [-300.0, 0.0]
BANK_0_1M, AREA_1_2M, DEEP_5_10M = [300.0, 0.0], [-300.0, 300.0], [600.0, -200.0]
ROCK_0_3M, WRECK_8M, OBSTRUCTION = [300.0, -300.0], [-300.0, -300.0], [0.0, -500.0]
SOUNDING_0_4M, SOUNDING_12M = [500.0, 500.0], [500.0, -500.0]


def _scenario(tmp_path: Path, chart: str, start=(-800.0, -800.0), goal=(-800.0, 800.0)) -> Path:
    doc = {"origin": {"lat": LAT0, "lon": LON0}, "charts": [chart], "start": list(start),
           "goal": list(goal), "chart_margin_m": 0}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _blocked(tmp_path: Path, depth: DepthRules | None = None, chart: str | None = None
             ) -> dict[str, bool]:
    if chart is None:
        shutil.copy(CELL, tmp_path / "harbour.000")
        chart = "harbour.000"
    obs = load_scenario(_scenario(tmp_path, chart), depth).obstacles
    at = {"island": ISLAND, "pier": PIER, "bank 0-1 m": BANK_0_1M, "area 1-2 m": AREA_1_2M,
          "deep 5-10 m": DEEP_5_10M, "rock 0.3 m": ROCK_0_3M, "wreck 8 m": WRECK_8M,
          "obstruction": OBSTRUCTION, "sounding 0.4 m": SOUNDING_0_4M,
          "sounding 12 m": SOUNDING_12M}
    inside = obs.contains(np.array(list(at.values())))
    return dict(zip(at, (bool(v) for v in inside), strict=True))


def test_land_and_water_shallower_than_draft_plus_safety_depth_are_obstacles(
        tmp_path: Path) -> None:
    blocked = _blocked(tmp_path)  # the defaults: 0.5 m draft + 0.5 m under the keel
    assert blocked == {"island": True, "pier": True, "bank 0-1 m": True, "area 1-2 m": False,
                       "deep 5-10 m": False, "rock 0.3 m": True, "wreck 8 m": False,
                       "obstruction": True, "sounding 0.4 m": True, "sounding 12 m": False}


def test_a_deeper_draft_closes_the_1_to_2_m_area_and_nothing_deeper(tmp_path: Path) -> None:
    blocked = _blocked(tmp_path, DepthRules(draft_m=1.2, safety_depth_m=0.5))
    assert blocked["area 1-2 m"] and not blocked["deep 5-10 m"] and not blocked["wreck 8 m"]
    assert not _blocked(tmp_path, DepthRules(draft_m=0.0, safety_depth_m=0.0))["bank 0-1 m"]


def test_point_dangers_get_the_clearance_radius(tmp_path: Path) -> None:
    shutil.copy(CELL, tmp_path / "harbour.000")
    for radius in (10.0, 25.0):
        obs = load_scenario(_scenario(tmp_path, "harbour.000"),
                            DepthRules(danger_radius_m=radius)).obstacles
        near = np.array(ROCK_0_3M) + [0.0, radius - 1.0]
        far = np.array(ROCK_0_3M) + [0.0, radius + 1.0]
        assert obs.contains(near) and not obs.contains(far)


def test_a_directory_of_cells_reads_every_cell_in_it(tmp_path: Path) -> None:
    (tmp_path / "enc" / "FI5").mkdir(parents=True)
    shutil.copy(CELL, tmp_path / "enc" / "FI5" / "FI5HARB.000")
    (tmp_path / "enc" / "README.txt").write_text("not a cell")
    assert _blocked(tmp_path, chart="enc") == _blocked(tmp_path)


def test_the_config_boat_section_sets_the_depth_for_plan(tmp_path: Path) -> None:
    shutil.copy(CELL, tmp_path / "harbour.000")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("boat: {draft_m: 1.5, safety_depth_m: 0.2}\n")
    assert load_config(cfg).boat == DepthRules(draft_m=1.5, safety_depth_m=0.2)
    assert load_config().boat == DepthRules()
    # A start in the 1-2 m area: water enough for the defaults, not for this boat.
    sc = _scenario(tmp_path, "harbour.000", start=AREA_1_2M, goal=(-800.0, 800.0))
    assert plan(sc).reached
    with pytest.raises(ConfigError, match="start: .* inside an obstacle"):
        plan(sc, config=cfg)
    for bad, key in (("draft_m: -1", "boat.draft_m"),
                     ("danger_radius_m: 0", "boat.danger_radius_m")):  # 0: dangers dropped
        cfg.write_text(f"boat: {{{bad}}}\n")
        with pytest.raises(ConfigError) as exc:
            load_config(cfg)
        assert exc.value.key == key


def test_a_plan_across_the_harbour_keeps_off_the_shallows(tmp_path: Path) -> None:
    shutil.copy(CELL, tmp_path / "harbour.000")
    # Start and goal either side of the obstruction, the island and the 0-1 m bank.
    sc = load_scenario(_scenario(tmp_path, "harbour.000", start=(0.0, -800.0), goal=(0.0, 800.0)))
    assert float(sc.obstacles.segment_clearance(sc.start, sc.goal)) <= 0.0
    r = plan(sc)
    assert r.reached and collisions(r.path, sc.obstacles) == 0


def test_the_service_reader_takes_cells_and_the_boats_depth() -> None:
    shallow = chart_land([CELL], (LAT0, LON0), np.zeros((1, 2)), 0.0)
    deeper = chart_land([CELL], (LAT0, LON0), np.zeros((1, 2)), 0.0,
                        DepthRules(draft_m=1.5))
    assert len(deeper) > len(shallow)


@pytest.mark.parametrize(("content", "words"), [
    (b"\x00garbage, not ISO 8211" * 20, "not a readable S-57 cell"),
    (CELL.read_bytes()[:300], "not a readable S-57 cell"),
])
def test_a_cell_that_does_not_parse_is_one_line_naming_it(tmp_path: Path, content: bytes,
                                                          words: str, capsys) -> None:
    (tmp_path / "bad.000").write_bytes(content)
    with pytest.raises(ConfigError) as exc:
        load_scenario(_scenario(tmp_path, "bad.000"))
    assert exc.value.key == "charts[0]" and words in exc.value.reason
    assert "\n" not in str(exc.value)
    assert cli_main(["plan", str(_scenario(tmp_path, "bad.000"))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err


def test_a_directory_without_cells_says_so(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match=r"no S-57 cells \(\*\.000\)"):
        load_scenario(_scenario(tmp_path, "empty"))
