"""``usv-guidance plan``: outputs, exit codes, overrides, atomic writes, the plot."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from usv_guidance.cli import main

DATA = Path(__file__).parents[2] / "usv_guidance/data/scenarios"
KEYS = {"reached", "collisions", "path", "path_length", "steps", "final_error", "escapes",
        "events", "compute_s", "search_s", "smoothness"}


def test_improved_reaches_and_writes_json_and_events(tmp_path: Path, capsys) -> None:
    out, ev = tmp_path / "r.json", tmp_path / "e.jsonl"
    code = main(["plan", str(DATA / "u_trap.yaml"), "--json", str(out), "--events", str(ev)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert set(doc) >= KEYS
    assert doc["reached"] is True and doc["collisions"] == 0 and doc["escapes"] >= 1
    assert doc["path"][0] == [0.0, 0.0] and len(doc["path"]) == doc["steps"] + 1
    assert set(doc["smoothness"]) == {"heading_change_sum_deg", "heading_change_max_deg"}
    # one CPU time per step that started an escape: the searches
    assert len(doc["search_s"]) == doc["traps"] >= 1 and min(doc["search_s"]) > 0.0
    lines = [json.loads(x) for x in ev.read_text().splitlines()]
    assert lines == doc["events"]
    assert {x["kind"] for x in lines} == {"trap_detected", "escape_ended"}
    assert "u_trap: improved reached the goal" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.jsonl", "r.json"]  # no temp left


def test_traditional_not_reached_exit_1(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    assert main(["plan", str(DATA / "collinear.yaml"), "--planner", "traditional",
                 "--json", str(out)]) == 1
    assert json.loads(out.read_text())["reached"] is False


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("start: [0, 0]\ngoal: [9, 9]\nobstacels: []\n", "obstacels"),
        ("start: [0, 0]\ngoal: [9, 9]\nplanner: {pso: {particles: 0}}\n", "planner.pso.particles"),
        ("start: [0, 0]\ngoal: [9, 9]\nplanner: {stepm: 3}\n", "planner.stepm"),
    ],
    ids=["unknown-key", "bad-override", "unknown-override"],
)
def test_bad_input_exit_2_one_line_nothing_written(tmp_path: Path, capsys, text: str,
                                                    key: str) -> None:
    out = tmp_path / "r.json"
    assert main(["plan", str(_write(tmp_path, text)), "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err and "s.yaml" in err
    assert not out.exists()


def test_bad_config_file_exit_2(tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("planner: {apf: {rho0_m: -1}}\n")
    assert main(["plan", str(DATA / "collinear.yaml"), "--config", str(cfg)]) == 2
    assert "planner.apf.rho0_m" in capsys.readouterr().err


def test_scenario_overrides_apply(tmp_path: Path) -> None:
    sc = _write(tmp_path, "start: [0, 0]\ngoal: [0, 100]\nplanner: {step_m: 10.0}\n")
    out = tmp_path / "r.json"
    assert main(["plan", str(sc), "--json", str(out)]) == 0
    path = json.loads(out.read_text())["path"]
    assert path[1] == [0.0, 10.0]


def test_seed_changes_nothing_but_the_random_draws(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for out in (a, b):
        main(["plan", str(DATA / "collinear.yaml"), "--seed", "5", "--json", str(out)])
    assert json.loads(a.read_text())["path"] == json.loads(b.read_text())["path"]


def test_plot_writes_png(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    png = tmp_path / "p.png"
    assert main(["plan", str(DATA / "u_trap.yaml"), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_without_matplotlib_says_how_to_install(tmp_path: Path, capsys,
                                                     monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import fails
    png = tmp_path / "p.png"
    assert main(["plan", str(DATA / "u_trap.yaml"), "--plot", str(png)]) == 2
    assert "pip install usv-guidance[plot]" in capsys.readouterr().err
    assert not png.exists()


def test_vessels_move_with_the_boat_and_encounters_are_events(tmp_path: Path, capsys) -> None:
    out, ev = tmp_path / "r.json", tmp_path / "e.jsonl"
    code = main(["plan", str(DATA / "head_on_and_crossing.yaml"), "--json", str(out),
                 "--events", str(ev)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert set(doc) >= KEYS | {"t", "vessel_tracks"}
    # t: step_m / nominal speed apart (5 m at 2 m/s), one per path point; the tracks with it
    assert len(doc["t"]) == len(doc["path"]) and doc["t"][1] == pytest.approx(2.5)
    ferry = doc["vessel_tracks"]["ferry"]
    assert len(ferry) == len(doc["path"]) and ferry[0] == [400.0, 4.0]
    assert ferry[10] == pytest.approx([400.0 - 2.0 * doc["t"][10], 4.0])
    enc = [e for e in doc["events"] if e["kind"] == "encounter"]
    assert {(e["vessel"], e["situation"], e["role"], e["action"]) for e in enc} == {
        ("ferry", "head_on", "give_way", "alter_starboard"),
        ("tanker", "crossing_give_way", "give_way", "pass_astern")}
    assert all({"cpa_m", "tcpa_s"} <= set(e) for e in enc)
    assert [json.loads(x) for x in ev.read_text().splitlines()] == doc["events"]
    said = capsys.readouterr().out
    assert "2 encounter records, 0 vessel collisions, closest vessel" in said


def test_plot_draws_the_vessels(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib.axes import Axes

    drawn: list[str] = []
    real_annotate = Axes.annotate

    def annotate(self, text, *a, **kw):
        drawn.append(text)
        return real_annotate(self, text, *a, **kw)

    png = tmp_path / "p.png"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Axes, "annotate", annotate)
        assert main(["plan", str(DATA / "head_on_and_crossing.yaml"), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(drawn) == 2 and all(t.startswith("CPA ") for t in drawn)  # one per vessel
