"""The report's goal verdicts on synthetic results (met, missed and by how much)."""

from __future__ import annotations

import math
from pathlib import Path

from usv_guidance.bench import report
from usv_guidance.bench.sweep import option_verdicts


def _summary(suite: str, planner: str, rate: float, ratio: float, collisions: int = 0) -> dict:
    return {"suite": suite, "planner": planner, "success_rate": rate, "ratio_median": ratio,
            "collisions": collisions, "cases": 10, "escapes": 3, "heading_per_100m_median_deg": 9}


def _parts(rate: float, ratio: float, pso: float, step_us: float) -> dict:
    q = {"summary": [_summary("random", "improved", rate, ratio),
                     _summary("traps", "improved", 1.0, 1.05),
                     _summary("traps", "traditional", 0.2, 1.0)],
         "cases": [], "clearance_m": 2.0}
    s = {"pso": [{"size": "default", "ratio_equal": pso}],
         "steps": [{"obstacles": 100, "polygons": 0, "median_us": step_us}]}
    return {"quality": {"data": q}, "speed": {"data": s}}


def _by_name(goals: list) -> dict:
    return {g.name.split()[0] + " " + g.name.split()[1]: g for g in goals}


def test_goals_met() -> None:
    g = _by_name(report.goals(_parts(0.99, 1.05, 3.5, 40.0)))
    assert g["improved success"].met and g["improved median"].met
    assert g["traditional visibly"].met
    assert g["PSO >="].met and g["median planner"].met
    assert g["service loop"].met is None  # the closed loop did not run


def test_goals_missed_say_by_how_much() -> None:
    g = _by_name(report.goals(_parts(0.90, 1.20, 1.5, 60.0)))
    assert not g["improved success"].met and "8.0 %" in g["improved success"].gap
    assert not g["improved median"].met and "12.0 %" in g["improved median"].gap
    assert not g["PSO >="].met and "1.50x short" in g["PSO >="].gap
    assert not g["median planner"].met and "10.0 us" in g["median planner"].gap


def test_collisions_alone_miss_the_success_goal() -> None:
    parts = _parts(1.0, 1.0, 4.0, 10.0)
    parts["quality"]["data"]["summary"][0]["collisions"] = 3
    g = _by_name(report.goals(parts))
    assert not g["improved success"].met and "3 colliding" in g["improved success"].gap


def test_jsonable_turns_nan_into_null() -> None:
    assert report.jsonable({"a": math.nan, "b": [1.0, math.inf]}) == {"a": None, "b": [1.0, None]}


def test_render_with_no_parts(tmp_path: Path) -> None:
    out = report.write_report(tmp_path / "b.md", tmp_path / "bench")
    text = out.read_text()
    assert "No bench part has been run yet" in text and "not measured" in text


def test_sweep_section_renders_the_options_table(tmp_path: Path) -> None:
    row = {"axis": "k_att", "factor": 1.0, "value": "1", "is_default": True, "cases": 2,
           "success_rate": 1.0, "ratio_median": 1.1, "ratio_mean": 1.2, "collisions": 0}
    opt = {"option": "escape.boundary_fallback", "suite": "circles", "cases": 40,
           "success_rate": 1.0, "ratio_mean": 1.08, "collisions": 0}
    data = {"planner": "improved", "scenarios": ["a", "b"], "rows": [row],
            "option_families": {"circles": 40},
            "options": [{**opt, "value": "true", "is_default": True, "ratio_median": 1.07},
                        {**opt, "value": "false", "is_default": False, "ratio_median": 1.08}]}
    bench = tmp_path / "bench"
    report.save_part(bench, "sweep", data, report.part_meta("sweep", "x", 0.0, True, tmp_path))
    text = report.write_report(tmp_path / "b.md", bench).read_text()
    assert "over 40 circles" in text
    assert ("| escape.boundary_fallback | **true** | circles | 40 | **100.0 %** | **1.070** |"
            in text)
    assert "| escape.boundary_fallback | false | circles | 40 | 100.0 % | 1.080 |" in text


def test_option_verdicts_name_the_best_value_over_every_family() -> None:
    def row(value: str, default: bool, suite: str, rate: float, ratio: float) -> dict:
        return {"option": "escape.x", "value": value, "is_default": default, "suite": suite,
                "success_rate": rate, "ratio_median": ratio, "collisions": 0}

    rows = [row("true", True, "circles", 1.0, 1.01), row("true", True, "all", 0.95, 1.04),
            row("false", False, "circles", 0.9, 1.0), row("false", False, "all", 0.97, 1.08)]
    (line,) = option_verdicts(rows)
    assert "best `false` (97.0 %, 1.080)" in line and "the default `true` gives 95.0 %" in line
    rows[1]["success_rate"] = 0.97  # a tie on success: the shorter median path wins
    (line,) = option_verdicts(rows)
    assert "best `true`" in line and line.endswith("the default, kept.")
